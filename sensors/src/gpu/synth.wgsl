// Direct synthesis of channel spectra (see plan.rs): one invocation per (channel job, block of BINS bins of
// the signal band), an exact sum over the job's paths:
//   Y[k] = Σ_{i<4} c_i[k] Σ_p a_{p,b0+i} e^{−j2π k d_p}.
// The phase k·d_p is computed in 32-bit fixed point (wrapping u32 multiply: exact modulo one cycle), and
// e^{−jθ} by quadrant from the top bits plus short polynomials on |θ| ≤ π/4 (error < 4·10⁻⁷), so the
// result does not depend on the accuracy of the platform's sin/cos.

struct Job {
    // First entry of this job's pulse in bin_coef / bin_band.
    bin_base: u32,
    // Bins of the signal band.
    bin_count: u32,
    // Absolute index of the first bin.
    k_first: u32,
    // First path in path_phase.
    path_base: u32,
    // Number of paths.
    path_count: u32,
    // Bands B (gains per path).
    bands: u32,
    // First gain in path_gain (path-major, B per path).
    gain_base: u32,
    // First output value in spectrum.
    out_base: u32,
}

@group(0) @binding(0) var<storage, read> jobs: array<Job>;
// Per bin two entries: (c_0.re, c_0.im, c_1.re, c_1.im), (c_2.re, c_2.im, c_3.re, c_3.im).
@group(0) @binding(1) var<storage, read> bin_coef: array<vec4<f32>>;
// Per bin: b0, the first band with a weight.
@group(0) @binding(2) var<storage, read> bin_band: array<u32>;
// Per path: D_p = frac(d_p)·2³².
@group(0) @binding(3) var<storage, read> path_phase: array<u32>;
// Per path and band: a_{p,b} (re, im).
@group(0) @binding(4) var<storage, read> path_gain: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read_write> spectrum: array<vec2<f32>>;

fn cmul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

// e^{−j2π·phase/2³²}.
fn phasor(phase: u32) -> vec2<f32> {
    // Round to the nearest quarter cycle: q, and the remainder r ∈ [−1/8, 1/8) cycle.
    let shifted = phase + 0x20000000u;
    let q = shifted >> 30u;
    let r = bitcast<i32>((shifted & 0x3FFFFFFFu) - 0x20000000u);
    let t = f32(r) * 1.4629180792671596e-9; // 2π / 2³²
    let t2 = t * t;
    let s = t * (1.0 + t2 * (-1.6666666666666666e-1 + t2 * (8.333333333333333e-3 + t2 * (-1.984126984126984e-4 + t2 * 2.7557319223985893e-6))));
    let c = 1.0 + t2 * (-0.5 + t2 * (4.1666666666666664e-2 + t2 * (-1.388888888888889e-3 + t2 * 2.48015873015873e-5)));
    // cos and sin of q·π/2 + t.
    var cs = vec2<f32>(c, s);
    if (q == 1u) {
        cs = vec2<f32>(-s, c);
    } else if (q == 2u) {
        cs = vec2<f32>(-c, -s);
    } else if (q == 3u) {
        cs = vec2<f32>(s, -c);
    }
    return vec2<f32>(cs.x, -cs.y);
}

// Bins per invocation: the phasor of the first bin comes from the fixed-point phase, the next ones by
// rotation with the per-bin step e^{−j2π d_p} (f32 error grows by ~6·10⁻⁸ per step).
const BINS: u32 = 8u;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let job = jobs[gid.y];
    let i0 = gid.x * BINS;
    if (i0 >= job.bin_count) {
        return;
    }
    let last = job.bin_count - 1u;
    var b0: array<u32, BINS>;
    for (var r = 0u; r < BINS; r = r + 1u) {
        b0[r] = bin_band[job.bin_base + min(i0 + r, last)];
    }
    let top = job.bands - 1u;
    // Most blocks lie between two band centres: one set of four gains per path serves all their bins.
    let one_band = b0[0] == b0[BINS - 1u];
    var acc: array<array<vec2<f32>, 4>, BINS>;
    for (var r = 0u; r < BINS; r = r + 1u) {
        for (var i = 0u; i < 4u; i = i + 1u) {
            acc[r][i] = vec2<f32>(0.0, 0.0);
        }
    }
    let k0 = job.k_first + i0;
    for (var p = 0u; p < job.path_count; p = p + 1u) {
        let d = path_phase[job.path_base + p];
        let step = phasor(d);
        var e = phasor(k0 * d);
        let g = job.gain_base + p * job.bands;
        if (one_band) {
            var a: array<vec2<f32>, 4>;
            for (var i = 0u; i < 4u; i = i + 1u) {
                a[i] = path_gain[g + min(b0[0] + i, top)];
            }
            for (var r = 0u; r < BINS; r = r + 1u) {
                for (var i = 0u; i < 4u; i = i + 1u) {
                    acc[r][i] = acc[r][i] + cmul(a[i], e);
                }
                e = cmul(e, step);
            }
        } else {
            for (var r = 0u; r < BINS; r = r + 1u) {
                for (var i = 0u; i < 4u; i = i + 1u) {
                    acc[r][i] = acc[r][i] + cmul(path_gain[g + min(b0[r] + i, top)], e);
                }
                e = cmul(e, step);
            }
        }
    }
    for (var r = 0u; r < BINS; r = r + 1u) {
        let i = i0 + r;
        if (i <= last) {
            let c01 = bin_coef[2u * (job.bin_base + i)];
            let c23 = bin_coef[2u * (job.bin_base + i) + 1u];
            spectrum[job.out_base + i] = cmul(c01.xy, acc[r][0]) + cmul(c01.zw, acc[r][1]) + cmul(c23.xy, acc[r][2]) + cmul(c23.zw, acc[r][3]);
        }
    }
}
