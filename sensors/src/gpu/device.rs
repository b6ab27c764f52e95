//! The wgpu side of batch synthesis: adapter and device, the compute pipeline of `synth.wgsl`, and one
//! dispatch per chunk of channel jobs (bins × jobs), read back as signal-band spectra.

use rustfft::num_complex::{Complex32, Complex64};
use wgpu::util::DeviceExt;

use super::plan::DirectPlan;

/// Bins per workgroup: `@workgroup_size` (64) × `BINS` (8) in the shader.
const WORKGROUP_BINS: u32 = 64 * 8;

/// One channel to synthesise: its pulse's plan, and the path delays and gains (B per path).
pub struct ChannelJob<'a> {
    /// Index into the plans passed to [`GpuDevice::synthesise`].
    pub plan: usize,
    /// Path delays, s.
    pub delays_s: &'a [f64],
    /// B gains per path, path-major.
    pub gains: &'a [Complex64],
}

/// A compute device with the synthesis pipeline and each plan's bin tables uploaded once.
pub struct GpuDevice {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::ComputePipeline,
    info: wgpu::AdapterInfo,
    max_binding_bytes: u64,
    max_jobs_per_dispatch: u32,
    /// Bin tables of all plans: coefficients and first band indices, and each plan's first entry.
    bin_coef: wgpu::Buffer,
    bin_band: wgpu::Buffer,
    bin_base: Vec<u32>,
}

impl GpuDevice {
    /// Opens the first adapter wgpu offers (high-performance preferred; a software Vulkan such as Mesa's
    /// lavapipe counts) and uploads the bin tables of `plans`. Errors name what is missing.
    pub fn new(plans: &[DirectPlan]) -> Result<GpuDevice, String> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| format!("no Vulkan adapter ({e}); install a GPU driver or Mesa's software Vulkan (mesa-vulkan-drivers)"))?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("echoslam synthesis"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| format!("adapter `{}`: no device ({e})", info.name))?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("synth.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("synth.wgsl").into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("direct synthesis"),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let mut coef = Vec::new();
        let mut band = Vec::new();
        let mut bin_base = Vec::with_capacity(plans.len());
        for plan in plans {
            bin_base.push(u32::try_from(band.len()).map_err(|_| "bin tables exceed 2³² entries".to_string())?);
            for c in plan.coefficients() {
                coef.extend(c.iter().flat_map(|c| [c.re as f32, c.im as f32]));
            }
            band.extend_from_slice(plan.band_first());
        }
        let bin_coef = storage(&device, "bin_coef", bytemuck::cast_slice(&coef));
        let bin_band = storage(&device, "bin_band", bytemuck::cast_slice(&band));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(format!("adapter `{}`: pipeline setup failed: {e}", info.name));
        }
        Ok(GpuDevice {
            device,
            queue,
            pipeline,
            info,
            max_binding_bytes: limits.max_storage_buffer_binding_size.min(limits.max_buffer_size),
            max_jobs_per_dispatch: limits.max_compute_workgroups_per_dimension,
            bin_coef,
            bin_band,
            bin_base,
        })
    }

    /// Adapter name and driver, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Cpu, Vulkan)`.
    pub fn description(&self) -> String {
        format!("{} ({:?}, {:?}, driver {})", self.info.name, self.info.device_type, self.info.backend, self.info.driver_info)
    }

    /// Signal-band spectra of `jobs` (one vector per job, `plans[job.plan].bin_count()` values), in
    /// job order. Paths outside a plan's delay range are skipped, as on the CPU.
    pub fn synthesise(&self, plans: &[DirectPlan], jobs: &[ChannelJob]) -> Result<Vec<Vec<Complex32>>, String> {
        let mut out = Vec::with_capacity(jobs.len());
        let mut start = 0;
        while start < jobs.len() {
            // Grow the chunk while every buffer stays within the binding limit.
            let (mut paths, mut gains, mut bins) = (0u64, 0u64, 0u64);
            let mut end = start;
            while end < jobs.len() && (end - start) < self.max_jobs_per_dispatch as usize {
                let j = &jobs[end];
                let p = j.delays_s.len() as u64;
                let b = plans[j.plan].bands() as u64;
                let n = plans[j.plan].bin_count() as u64;
                let fits = 4 * (paths + p) <= self.max_binding_bytes
                    && 8 * (gains + p * b) <= self.max_binding_bytes
                    && 8 * (bins + n) <= self.max_binding_bytes;
                if !fits && end > start {
                    break;
                }
                if !fits {
                    return Err(format!("one channel ({p} paths, {n} bins) exceeds the adapter's buffer limit of {} bytes", self.max_binding_bytes));
                }
                paths += p;
                gains += p * b;
                bins += n;
                end += 1;
            }
            out.extend(self.synthesise_chunk(plans, &jobs[start..end])?);
            start = end;
        }
        Ok(out)
    }

    fn synthesise_chunk(&self, plans: &[DirectPlan], jobs: &[ChannelJob]) -> Result<Vec<Vec<Complex32>>, String> {
        let mut table = Vec::with_capacity(8 * jobs.len());
        let mut phase: Vec<u32> = Vec::new();
        let mut gain: Vec<f32> = Vec::new();
        let mut out_len = 0usize;
        let mut max_bins = 0u32;
        for j in jobs {
            let plan = &plans[j.plan];
            let bands = plan.bands();
            let path_base = phase.len();
            let gain_base = gain.len() / 2;
            for (p, &tau) in j.delays_s.iter().enumerate() {
                if !plan.contributes(tau) {
                    continue;
                }
                phase.push(plan.phase_step(tau));
                for g in &j.gains[p * bands..(p + 1) * bands] {
                    gain.extend_from_slice(&[g.re as f32, g.im as f32]);
                }
            }
            let bins = plan.bin_count() as u32;
            max_bins = max_bins.max(bins);
            let to_u32 = |v: usize, what: &str| u32::try_from(v).map_err(|_| format!("{what} {v} exceeds 2³²"));
            table.extend_from_slice(&[
                self.bin_base[j.plan],
                bins,
                to_u32(plan.k_first(), "first bin")?,
                to_u32(path_base, "path index")?,
                to_u32(phase.len() - path_base, "path count")?,
                to_u32(bands, "bands")?,
                to_u32(gain_base, "gain index")?,
                to_u32(out_len, "output index")?,
            ]);
            out_len += bins as usize;
        }
        // Storage bindings must not be empty.
        if phase.is_empty() {
            phase.push(0);
            gain.extend_from_slice(&[0.0, 0.0]);
        }
        let out_bytes = (8 * out_len.max(1)) as u64;
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let jobs_buf = storage(&self.device, "jobs", bytemuck::cast_slice(&table));
        let phase_buf = storage(&self.device, "path_phase", bytemuck::cast_slice(&phase));
        let gain_buf = storage(&self.device, "path_gain", bytemuck::cast_slice(&gain));
        let spectrum = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("spectrum"),
            size: out_bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: out_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = self.pipeline.get_bind_group_layout(0);
        let entries: Vec<wgpu::BindGroupEntry> = [&jobs_buf, &self.bin_coef, &self.bin_band, &phase_buf, &gain_buf, &spectrum]
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        let bind = self.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("synthesis"), layout: &layout, entries: &entries });
        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("synthesis") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("synthesis"), timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(max_bins.div_ceil(WORKGROUP_BINS).max(1), jobs.len() as u32, 1);
        }
        encoder.copy_buffer_to_buffer(&spectrum, 0, &readback, 0, out_bytes);
        self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(format!("adapter `{}`: dispatch failed: {e}", self.info.name));
        }
        let (sender, receiver) = std::sync::mpsc::channel();
        readback.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            // The receiver waits below; a send error only means it gave up.
            let _ = sender.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| format!("adapter `{}`: {e}", self.info.name))?;
        receiver
            .recv()
            .map_err(|_| "readback callback never ran".to_string())?
            .map_err(|e| format!("adapter `{}`: readback failed: {e}", self.info.name))?;
        let values: Vec<f32> = {
            let view = readback.slice(..).get_mapped_range().map_err(|e| format!("readback mapping: {e}"))?;
            bytemuck::cast_slice::<u8, f32>(&view).to_vec()
        };
        readback.unmap();
        let mut out = Vec::with_capacity(jobs.len());
        let mut at = 0usize;
        for j in jobs {
            let n = plans[j.plan].bin_count();
            out.push(values[2 * at..2 * (at + n)].chunks_exact(2).map(|c| Complex32::new(c[0], c[1])).collect());
            at += n;
        }
        Ok(out)
    }
}

fn storage(device: &wgpu::Device, label: &str, contents: &[u8]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage: wgpu::BufferUsages::STORAGE })
}
