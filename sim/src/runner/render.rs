//! Rendering the frames' echoes, on the CPU engines in parallel or in batches on the GPU, and writing
//! them out in frame order.

use super::*;

/// What rendering a run's frames needs: the world, the sensors with their scenes of it, the GPU
/// renderers if any, each sensor's mounts and which sensors share traces and transfers.
pub(super) struct Rendering<'a> {
    pub(super) world: &'a World,
    pub(super) sensors: &'a [SensorRuntime],
    /// One per sensor ([`EchoEngine::prepare`]).
    pub(super) scenes: Vec<EchoScene>,
    pub(super) gpu: Option<Vec<BatchRenderer>>,
    /// Per sensor: the index of its emitter mount and of its receiver mounts in the frames' mount poses.
    pub(super) sensor_mounts: &'a [(usize, Vec<usize>)],
    pub(super) sharing: Sharing,
}

/// Renders the echoes of `pending` in parallel on the current rayon pool (the engines and scenes shared,
/// one scratch per sensor and worker) and writes the frames in index order; empties `pending`.
pub(super) fn render_and_write(pending: &mut Vec<Frame>, sink: &mut Sink<'_>, rendering: &Rendering<'_>) -> Result<(), SimError> {
    if pending.is_empty() {
        return Ok(());
    }
    let Rendering { world, sensors, scenes, gpu, sensor_mounts, sharing } = rendering;
    let world = *world;
    let rendered: Vec<Result<Vec<EchoBlock>, SimError>> = if sensors.is_empty() {
        pending.iter().map(|_| Ok(Vec::new())).collect()
    } else if let Some(renderers) = gpu {
        render_batch_on_gpu(pending, world, sensors, scenes, renderers, sensor_mounts)?.into_iter().map(Ok).collect()
    } else {
        pending
            .par_iter()
            .map_init(
                || sensors.iter().map(|s| s.engine.scratch()).collect::<Vec<_>>(),
                |scratches, p| {
                    let mut blocks = Vec::with_capacity(sensors.len());
                    let mut traced: Vec<Option<Paths>> = vec![None; sensors.len()];
                    let mut transfers: Vec<Option<PathTransfers>> = vec![None; sensors.len()];
                    for (i, (s, (emitter, receivers))) in sensors.iter().zip(sensor_mounts.iter()).enumerate() {
                        let (engine, scene, scratch) = (&s.engine, &scenes[i], &mut scratches[i]);
                        let failed = |e: SensorError| SimError::Render {
                            frame: p.index,
                            sensor: s.name.clone(),
                            message: e.to_string(),
                        };
                        let from = sharing.trace_from[i];
                        if !sharing.shares_trace[i] {
                            // A trace of its own: traced and rendered in one step (its floor's paths only).
                            let rx: Vec<Pose3> = receivers.iter().map(|&k| p.mount_poses[k]).collect();
                            let source = PathSource::Trace { world, scene, emitter: &p.mount_poses[*emitter], receivers: &rx };
                            let echo = engine.render(scratch, source, p.index).map_err(failed)?;
                            blocks.push(echo_block(&echo, s, p.index)?);
                            continue;
                        }
                        if traced[from].is_none() {
                            let rx: Vec<Pose3> = receivers.iter().map(|&k| p.mount_poses[k]).collect();
                            traced[from] = Some(engine.trace(world, scene, &p.mount_poses[*emitter], &rx).map_err(failed)?);
                        }
                        let paths = traced[from].as_ref().expect("traced above");
                        let shared = if sharing.shares_transfers[i] {
                            let from = sharing.transfer_from[i];
                            if transfers[from].is_none() {
                                transfers[from] = Some(engine.path_transfers(world, scene, paths).map_err(failed)?);
                            }
                            transfers[from].as_ref()
                        } else {
                            None
                        };
                        let source = PathSource::Paths { world, scene, paths, transfers: shared };
                        let echo = engine.render(scratch, source, p.index).map_err(failed)?;
                        blocks.push(echo_block(&echo, s, p.index)?);
                    }
                    Ok(blocks)
                },
            )
            .collect()
    };
    for (mut frame, echoes) in pending.drain(..).zip(rendered) {
        frame.echoes = echoes?;
        if let Some(w) = &mut sink.disk {
            w.append(&frame)?;
        }
        match &mut sink.kept {
            Kept::Dropped => {}
            Kept::Memory(frames) => frames.push(frame),
            Kept::Fed(feed) => {
                let index = frame.index;
                if feed(Feed::Frame(frame)).is_break() {
                    return Err(SimError::Stopped { frame: index });
                }
            }
        }
    }
    Ok(())
}

/// Which sensor's trace and path transfers each sensor renders from (its own index where none is shared).
pub(super) struct Sharing {
    pub(super) trace_from: Vec<usize>,
    pub(super) transfer_from: Vec<usize>,
    /// Whether another sensor renders from the same trace.
    pub(super) shares_trace: Vec<bool>,
    /// Whether another sensor renders from the same transfers (only then are they kept for the frame).
    pub(super) shares_transfers: Vec<bool>,
}

/// For each of `n` items, the first one (itself, if no earlier one) for which `alike(earlier, item)` holds.
pub(super) fn first_alike(n: usize, alike: impl Fn(usize, usize) -> bool) -> Vec<usize> {
    (0..n).map(|i| (0..i).find(|&j| alike(j, i)).unwrap_or(i)).collect()
}

/// The echo as a dataset block, checked against the sensor's configured shape.
pub(super) fn echo_block(echo: &echoslam_sensors::engine::Echo, s: &SensorRuntime, frame: u64) -> Result<EchoBlock, SimError> {
    let (channels, samples) = (s.info.channels, s.info.samples);
    let mut data = Vec::with_capacity(channels * samples);
    for ch in &echo.channels {
        data.extend_from_slice(ch);
    }
    if echo.channels.len() != channels || data.len() != channels * samples {
        return Err(SimError::Render {
            frame,
            sensor: s.name.clone(),
            message: format!(
                "echo shape {}×{} differs from the configured {channels}×{samples}",
                echo.channels.len(),
                echo.channels.first().map_or(0, Vec::len)
            ),
        });
    }
    Ok(EchoBlock { channels, samples, data })
}

/// Which backend renders a run, and why when it is not the one asked for.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RenderBackendUsed {
    pub backend: Backend,
    /// The adapter in use, or why `Auto` fell back to the CPU.
    pub note: Option<String>,
}

/// One GPU batch renderer per sensor when `backend` asks for the GPU and one is available (`None`: the
/// CPU engines render).
pub(super) fn gpu_renderers(
    sensors: &[SensorRuntime],
    backend: Backend,
) -> Result<(Option<Vec<BatchRenderer>>, RenderBackendUsed), SimError> {
    if backend == Backend::Cpu || sensors.is_empty() {
        return Ok((None, RenderBackendUsed { backend: Backend::Cpu, note: None }));
    }
    let mut renderers = Vec::with_capacity(sensors.len());
    for s in sensors {
        let renderer = BatchRenderer::new(s.engine.clone(), backend)
            .map_err(|e| SimError::Sensor { sensor: s.name.clone(), message: format!("render backend {backend}: {e}") })?;
        renderers.push(renderer);
    }
    let used = RenderBackendUsed { backend: renderers[0].backend(), note: renderers[0].note().map(str::to_string) };
    if used.backend == Backend::Cpu {
        return Ok((None, used));
    }
    Ok((Some(renderers), used))
}

/// Every pending frame's echoes, one GPU batch per sensor; blocks in frame order.
pub(super) fn render_batch_on_gpu(
    pending: &[Frame],
    world: &World,
    sensors: &[SensorRuntime],
    scenes: &[EchoScene],
    renderers: &[BatchRenderer],
    sensor_mounts: &[(usize, Vec<usize>)],
) -> Result<Vec<Vec<EchoBlock>>, SimError> {
    let mut blocks: Vec<Vec<EchoBlock>> = pending.iter().map(|_| Vec::with_capacity(sensors.len())).collect();
    for (((s, scene), renderer), (emitter, receivers)) in sensors.iter().zip(scenes).zip(renderers).zip(sensor_mounts) {
        let requests: Vec<PulseRequest> = pending
            .iter()
            .map(|p| PulseRequest {
                emitter: p.mount_poses[*emitter],
                receivers: receivers.iter().map(|&k| p.mount_poses[k]).collect(),
                pulse_index: p.index,
            })
            .collect();
        let echoes = renderer.render(world, scene, &requests).map_err(|e| match e {
            BatchError::Sensor { request, source } => {
                SimError::Render { frame: pending[request].index, sensor: s.name.clone(), message: source.to_string() }
            }
            other => SimError::Render { frame: pending[0].index, sensor: s.name.clone(), message: other.to_string() },
        })?;
        for ((frame_blocks, echo), p) in blocks.iter_mut().zip(&echoes).zip(pending) {
            frame_blocks.push(echo_block(echo, s, p.index)?);
        }
    }
    Ok(blocks)
}
