//! The pose cell network: a three-dimensional (x, y, θ) competitive attractor network that wraps around
//! in all three axes (RatSLAM, Milford, Wyeth & Prasser 2004, §3.1 and §4).
//!
//! Each [`PoseCellNetwork::step`] runs the four stages of the paper in order:
//! 1. visual association: the active local view cell strengthens its links to the active pose cells
//!    (Hebbian learning, eq. 3);
//! 2. visual calibration: a recognised view injects activity through its learnt links (eq. 4);
//! 3. path integration: the activity is shifted by the odometry, translation along each θ layer's
//!    direction and rotation across θ, the fractional residue spread over a 2×2×2 cube (§4.3);
//! 4. attractor dynamics: excitation with a 3-D Gaussian, local inhibition with a wider Gaussian,
//!    global inhibition with clamping at zero (eq. 11) and normalisation of the total activity to 1 (§4.4).
//!
//! The packet position is decoded from a population vector (circular means) around the most active cell.
//! The Gaussian kernels are isotropic, hence separable: each convolution is three 1-D passes, and lines
//! without activity are skipped, so a step costs far less than the dense 7³ stencil. A step allocates
//! nothing once the network is built (learning a new view link may grow that view's link list).

use serde::{Deserialize, Serialize};

use crate::error::SlamError;
use crate::ids::ViewId;
use convolution::{gaussian_kernel, is_zero, separable_convolve};

mod convolution;

/// Parameters of the pose cell network. Defaults follow OpenRatSLAM (Ball et al. 2013) scaled to the
/// indoor cell size of the RatSLAM paper (0.25 m × 0.25 m × 10°).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseCellConfig {
    /// Number of cells along x and along y (the network is square in the plane); 30 × 0.25 m = 7.5 m wrap.
    pub dim_xy: usize,
    /// Number of cells along θ; one θ cell spans 360° / dim_theta (36 → 10°).
    pub dim_theta: usize,
    /// Side of one cell in x and y, in metres (RatSLAM §3.2: about 0.25 m indoors).
    pub cell_size_m: f64,
    /// Side of the cubic excitation kernel, in cells (odd; OpenRatSLAM pc_w_e_dim 7).
    pub excitation_kernel_cells: usize,
    /// Variance of the excitation Gaussian, in cells² (OpenRatSLAM pc_w_e_var 1).
    pub excitation_variance_cells2: f64,
    /// Side of the cubic local inhibition kernel, in cells (odd; OpenRatSLAM pc_w_i_dim 5).
    pub inhibition_kernel_cells: usize,
    /// Variance of the local inhibition Gaussian, in cells² (OpenRatSLAM pc_w_i_var 2).
    pub inhibition_variance_cells2: f64,
    /// Fixed inhibition φ subtracted from every cell each step (eq. 11), in units of the total activity 1.
    pub global_inhibition: f64,
    /// Activity a recognised view injects per step (eq. 4), as a fraction of the total activity 1
    /// (OpenRatSLAM pc_vt_inject_energy 0.15).
    pub view_injection_energy: f64,
    /// Hebbian learning rate η of the view → pose cell links (eq. 3; the paper uses 0.20–0.25).
    pub learning_rate: f64,
    /// Temporal decay δ of a link per association (eq. 3; the paper sets it to 0, no forgetting).
    pub link_decay: f64,
    /// Saturation (βV)max of one link (eq. 4), in units of the peak-relative activity learnt per
    /// association (a link learnt at the packet centre saturates after saturation / η associations).
    pub link_saturation: f64,
    /// Activity V (eq. 3) of a recognised view cell during association, relative to a new view's 1: a
    /// recognition teaches its view a new place only weakly, so one pass through an aliased place does
    /// not outweigh the place where the view was learnt.
    pub recognised_view_activity: f64,
    /// Cells whose activity is below this fraction of the peak are not associated with the active view.
    pub association_min_relative_activity: f64,
    /// Radius in cells (per axis) of the box around the peak used for association and decoding
    /// (OpenRatSLAM PC_CELLS_TO_AVG 3).
    pub packet_radius_cells: usize,
    /// The newest templates (by id) do not inject activity: they were learnt moments ago and would drag
    /// the packet back along the path (OpenRatSLAM: ten).
    pub newest_views_without_injection: usize,
    /// Fatigue a view cell gains each time it injects (OpenRatSLAM vt_active_decay 1.0), in activations.
    pub view_fatigue_per_injection: f64,
    /// Fatigue at which a view cell stops injecting; the injection scales by max(0, 1 − fatigue / limit).
    pub view_fatigue_limit: f64,
    /// Fatigue a view cell recovers per step (OpenRatSLAM pc_vt_restore 0.05), in activations.
    pub view_fatigue_recovery_per_step: f64,
}

impl Default for PoseCellConfig {
    fn default() -> Self {
        Self {
            dim_xy: 30,
            dim_theta: 36,
            cell_size_m: 0.25,
            excitation_kernel_cells: 7,
            excitation_variance_cells2: 1.0,
            inhibition_kernel_cells: 5,
            inhibition_variance_cells2: 2.0,
            global_inhibition: 0.00002,
            view_injection_energy: 0.15,
            learning_rate: 0.25,
            link_decay: 0.0,
            link_saturation: 1.0,
            recognised_view_activity: 0.25,
            association_min_relative_activity: 0.1,
            packet_radius_cells: 3,
            newest_views_without_injection: 10,
            view_fatigue_per_injection: 1.0,
            view_fatigue_limit: 3.0,
            view_fatigue_recovery_per_step: 0.05,
        }
    }
}

fn config_error(prefix: &str, field: &str, message: impl Into<String>) -> SlamError {
    SlamError::Config { field: echoslam_numerics::input::field_path(prefix, field), message: message.into() }
}

impl PoseCellConfig {
    /// Checks every field; `prefix` is the path of this config in the caller's config (e.g. `pose_cells`).
    pub fn validate(&self, prefix: &str) -> Result<(), SlamError> {
        let e = |field: &str, message: &str| Err(config_error(prefix, field, message));
        if self.dim_xy < 4 || self.dim_xy > 512 {
            return e("dim_xy", "must be in 4..=512 cells");
        }
        if self.dim_theta < 4 || self.dim_theta > 512 {
            return e("dim_theta", "must be in 4..=512 cells");
        }
        if !(self.cell_size_m.is_finite() && self.cell_size_m > 0.0) {
            return e("cell_size_m", "must be a positive number of metres");
        }
        for (field, size) in [
            ("excitation_kernel_cells", self.excitation_kernel_cells),
            ("inhibition_kernel_cells", self.inhibition_kernel_cells),
        ] {
            if size % 2 == 0 || size > self.dim_xy.min(self.dim_theta) {
                return e(field, "must be odd and no larger than the smallest network dimension");
            }
        }
        for (field, v) in [
            ("excitation_variance_cells2", self.excitation_variance_cells2),
            ("inhibition_variance_cells2", self.inhibition_variance_cells2),
            ("link_saturation", self.link_saturation),
            ("view_fatigue_limit", self.view_fatigue_limit),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return e(field, "must be a positive number");
            }
        }
        for (field, v) in [
            ("global_inhibition", self.global_inhibition),
            ("view_injection_energy", self.view_injection_energy),
            ("link_decay", self.link_decay),
            ("view_fatigue_per_injection", self.view_fatigue_per_injection),
            ("view_fatigue_recovery_per_step", self.view_fatigue_recovery_per_step),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return e(field, "must be a number ≥ 0");
            }
        }
        if self.global_inhibition >= 0.01 {
            return e("global_inhibition", "must be < 0.01 (it would erase every packet)");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0 && self.learning_rate <= 1.0) {
            return e("learning_rate", "must be in (0, 1]");
        }
        let v = self.recognised_view_activity;
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return e("recognised_view_activity", "must be in [0, 1]");
        }
        let a = self.association_min_relative_activity;
        if !(a.is_finite() && (0.0..1.0).contains(&a)) {
            return e("association_min_relative_activity", "must be in [0, 1)");
        }
        if 2 * self.packet_radius_cells + 1 > self.dim_xy.min(self.dim_theta) {
            return e("packet_radius_cells", "the box 2·r + 1 must fit in the smallest network dimension");
        }
        Ok(())
    }

    /// Angular size of one θ cell, in radians.
    pub fn theta_cell_rad(&self) -> f64 {
        std::f64::consts::TAU / self.dim_theta as f64
    }
}

/// The decoded activity packet: centre in cell coordinates (continuous, wrapped into [0, dim)) and the
/// activity of the most active cell.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PacketCentre {
    /// Centre along x, in cells.
    pub x_cells: f64,
    /// Centre along y, in cells.
    pub y_cells: f64,
    /// Centre along θ, in cells (multiply by [`PoseCellConfig::theta_cell_rad`] for radians).
    pub theta_cells: f64,
    /// Activity of the most active cell (the total activity is 1).
    pub peak_activity: f64,
}

/// What the view cells contribute to one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewInput {
    /// Id of the active local view cell (template).
    pub view_id: ViewId,
    /// True when the template was created this step (association only, no injection).
    pub is_new: bool,
    /// Number of templates that exist now (to recognise the newest ones, which do not inject).
    pub view_count: usize,
}

/// The learnt links of one local view cell to pose cells (β of eq. 3), sorted by cell index.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ViewLinks {
    /// Flat pose cell indices.
    pub cells: Vec<u32>,
    /// Link strengths β, same order as `cells`, each in [0, link_saturation].
    pub strengths: Vec<f32>,
    /// Current fatigue of the view cell, in activations.
    pub fatigue: f32,
}

/// Scratch buffers and kernels, rebuilt from the config; never serialised.
#[derive(Clone, Debug, Default)]
struct Workspace {
    excitation_kernel: Vec<f32>,
    inhibition_kernel: Vec<f32>,
    buffer_a: Vec<f32>,
    buffer_b: Vec<f32>,
    box_sums_x: Vec<f64>,
    box_sums_y: Vec<f64>,
    box_sums_theta: Vec<f64>,
}

/// The pose cell network (see the module documentation).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PoseCellNetwork {
    config: PoseCellConfig,
    /// Activity of every cell, index `(θ · dim_xy + y) · dim_xy + x`; sums to 1.
    activity: Vec<f32>,
    /// Learnt links of every view cell, indexed by view id.
    views: Vec<ViewLinks>,
    /// The packet decoded after the last step.
    centre: PacketCentre,
    #[serde(skip)]
    work: Workspace,
}


fn wrap_index(i: isize, n: usize) -> usize {
    i.rem_euclid(n as isize) as usize
}

/// Signed difference a − b on a circle of `n` cells, in (−n/2, n/2].
pub fn wrapped_difference_cells(a: f64, b: f64, n: usize) -> f64 {
    let n = n as f64;
    let mut d = (a - b).rem_euclid(n);
    if d > n / 2.0 {
        d -= n;
    }
    d
}

/// Circular mean of a histogram over `n` cells, in cells in [0, n).
fn circular_mean_cells(sums: &[f64]) -> f64 {
    let n = sums.len() as f64;
    let (mut s, mut c) = (0.0, 0.0);
    for (i, w) in sums.iter().enumerate() {
        let a = std::f64::consts::TAU * i as f64 / n;
        s += w * a.sin();
        c += w * a.cos();
    }
    (s.atan2(c) / std::f64::consts::TAU * n).rem_euclid(n)
}

impl PoseCellNetwork {
    /// Builds the network with one unit of activity at cell (dim_xy / 2, dim_xy / 2, 0), so the packet
    /// starts in the middle of the plane with heading 0, then settles it with a few attractor steps.
    pub fn new(config: &PoseCellConfig) -> Result<Self, SlamError> {
        config.validate("pose_cells")?;
        let cells = config.dim_xy * config.dim_xy * config.dim_theta;
        let mut network = Self {
            config: config.clone(),
            activity: vec![0.0; cells],
            views: Vec::new(),
            centre: PacketCentre::default(),
            work: Workspace::default(),
        };
        let c = config.dim_xy / 2;
        network.reset_to_cell(c, c, 0);
        Ok(network)
    }

    /// The configuration.
    pub fn config(&self) -> &PoseCellConfig {
        &self.config
    }

    /// Replaces all activity by one unit at cell (x, y, θ) (indices wrap) and settles the packet with
    /// five attractor steps.
    pub fn reset_to_cell(&mut self, x: usize, y: usize, theta: usize) {
        self.activity.iter_mut().for_each(|a| *a = 0.0);
        let i = self.index(x % self.config.dim_xy, y % self.config.dim_xy, theta % self.config.dim_theta);
        self.activity[i] = 1.0;
        for _ in 0..5 {
            self.attractor_dynamics();
        }
        self.decode();
    }

    /// Sets the activity directly (e.g. for a multi-packet start in experiments); it is normalised to
    /// a total of 1. Errors if the length differs from the network or the values are negative / NaN or
    /// all zero.
    pub fn set_activity(&mut self, activity: &[f32]) -> Result<(), SlamError> {
        if activity.len() != self.activity.len() {
            return Err(SlamError::Config {
                field: "pose_cells.activity".into(),
                message: format!("expected {} cells, got {}", self.activity.len(), activity.len()),
            });
        }
        if activity.iter().any(|a| !(a.is_finite() && *a >= 0.0)) {
            return Err(SlamError::Config {
                field: "pose_cells.activity".into(),
                message: "every cell must be finite and ≥ 0".into(),
            });
        }
        let total: f64 = activity.iter().map(|&a| a as f64).sum();
        if total <= 0.0 {
            return Err(SlamError::Config {
                field: "pose_cells.activity".into(),
                message: "total activity must be > 0".into(),
            });
        }
        for (dst, &src) in self.activity.iter_mut().zip(activity) {
            *dst = (src as f64 / total) as f32;
        }
        self.decode();
        Ok(())
    }

    /// Checks a deserialised network against the config it should have been built with: sizes, finite
    /// non-negative activity, link indices in range. Returns what is wrong.
    pub fn check_state(&self, expected: &PoseCellConfig) -> Result<(), String> {
        if &self.config != expected {
            return Err("the network's parameters differ from the saved config".into());
        }
        let cells = self.config.dim_xy * self.config.dim_xy * self.config.dim_theta;
        if self.activity.len() != cells {
            return Err(format!("{} activity values for {cells} cells", self.activity.len()));
        }
        if self.activity.iter().any(|a| !(a.is_finite() && *a >= 0.0)) {
            return Err("activity must be finite and ≥ 0".into());
        }
        if self.activity.iter().map(|&a| a as f64).sum::<f64>() <= 0.0 {
            return Err("no activity".into());
        }
        for (id, links) in self.views.iter().enumerate() {
            let sorted = links.cells.windows(2).all(|w| w[0] < w[1]);
            let in_range = links.cells.iter().all(|&c| (c as usize) < cells);
            let finite = links.strengths.iter().all(|b| b.is_finite() && *b >= 0.0) && links.fatigue.is_finite();
            if links.cells.len() != links.strengths.len() || !sorted || !in_range || !finite {
                return Err(format!("links of view {id} are inconsistent"));
            }
        }
        Ok(())
    }

    /// Dimensions (x, y, θ) in cells.
    pub fn dims(&self) -> [usize; 3] {
        [self.config.dim_xy, self.config.dim_xy, self.config.dim_theta]
    }

    /// Activity of every cell, index `(θ · dim_y + y) · dim_x + x`; sums to 1.
    pub fn activity(&self) -> &[f32] {
        &self.activity
    }

    /// Flat index of cell (x, y, θ).
    pub fn index(&self, x: usize, y: usize, theta: usize) -> usize {
        (theta * self.config.dim_xy + y) * self.config.dim_xy + x
    }

    /// The packet decoded after the last step.
    pub fn centre(&self) -> PacketCentre {
        self.centre
    }

    /// Packet heading in radians in [0, 2π).
    pub fn heading_rad(&self) -> f64 {
        self.centre.theta_cells * self.config.theta_cell_rad()
    }

    /// Distance in cells between two packet centres with wrap-around in all three axes (the metric of
    /// OpenRatSLAM's exp_delta_pc_threshold: √(Δx² + Δy² + Δθ²), all in cells).
    pub fn centre_distance_cells(&self, a: &PacketCentre, b: &PacketCentre) -> f64 {
        let dx = wrapped_difference_cells(a.x_cells, b.x_cells, self.config.dim_xy);
        let dy = wrapped_difference_cells(a.y_cells, b.y_cells, self.config.dim_xy);
        let dt = wrapped_difference_cells(a.theta_cells, b.theta_cells, self.config.dim_theta);
        (dx * dx + dy * dy + dt * dt).sqrt()
    }

    /// Learnt links of a view cell, if it has any.
    pub fn view_links(&self, view_id: ViewId) -> Option<&ViewLinks> {
        self.views.get(view_id.index())
    }

    /// One network iteration (RatSLAM §4): calibration by the active view, path integration by the
    /// body-frame odometry increment (`forward_m`, `left_m`, `turn_rad`), attractor dynamics, then the
    /// association of the active view with the packet that results. Associating after the update is the
    /// paper's association stage of the next iteration applied to this iteration's view: the view is
    /// linked to where the network believes the robot is once the view has had its say, so a
    /// recognition never first teaches its own view the stale, drifted pose. Returns the decoded
    /// packet. Non-finite odometry is refused (the caller names the frame).
    pub fn step(
        &mut self,
        forward_m: f64,
        left_m: f64,
        turn_rad: f64,
        view: Option<ViewInput>,
    ) -> Result<PacketCentre, SlamError> {
        if !(forward_m.is_finite() && left_m.is_finite() && turn_rad.is_finite()) {
            return Err(SlamError::Config {
                field: "odometry".into(),
                message: format!("non-finite increment ({forward_m}, {left_m}, {turn_rad})"),
            });
        }
        self.ensure_workspace();
        for links in &mut self.views {
            links.fatigue = (links.fatigue - self.config.view_fatigue_recovery_per_step as f32).max(0.0);
        }
        if let Some(view) = view {
            let old_enough = view.view_id.index() + self.config.newest_views_without_injection < view.view_count;
            if !view.is_new && old_enough {
                self.inject(view.view_id);
            }
        }
        self.path_integrate(forward_m, left_m, turn_rad);
        self.attractor_dynamics();
        self.decode();
        if let Some(view) = view {
            let activity = if view.is_new { 1.0 } else { self.config.recognised_view_activity };
            self.associate(view.view_id, activity as f32);
        }
        Ok(self.centre)
    }

    fn ensure_workspace(&mut self) {
        if self.work.buffer_a.len() == self.activity.len() {
            return;
        }
        let c = &self.config;
        let n = self.activity.len();
        self.work = Workspace {
            excitation_kernel: gaussian_kernel(c.excitation_kernel_cells, c.excitation_variance_cells2),
            inhibition_kernel: gaussian_kernel(c.inhibition_kernel_cells, c.inhibition_variance_cells2),
            buffer_a: vec![0.0; n],
            buffer_b: vec![0.0; n],
            box_sums_x: vec![0.0; c.dim_xy],
            box_sums_y: vec![0.0; c.dim_xy],
            box_sums_theta: vec![0.0; c.dim_theta],
        };
    }

    /// The index of the most active cell (the first in memory order on ties).
    fn peak_index(&self) -> usize {
        // Activity is ≥ 0 and not all zero, so θ layers of zeros cannot hold the first maximum.
        let layer = self.config.dim_xy * self.config.dim_xy;
        let mut best = 0;
        let mut best_value = f32::NEG_INFINITY;
        for (t, values) in self.activity.chunks_exact(layer).enumerate() {
            if best_value >= 0.0 && is_zero(values) {
                continue;
            }
            for (k, &a) in values.iter().enumerate() {
                if a > best_value {
                    best_value = a;
                    best = t * layer + k;
                }
            }
        }
        best
    }

    fn unflatten(&self, i: usize) -> (usize, usize, usize) {
        let n = self.config.dim_xy;
        (i % n, (i / n) % n, i / (n * n))
    }

    /// Visual association, RatSLAM eq. 3: β ← β + η·(P/P_peak)·V − δ for the cells of the box around
    /// the peak, V the view cell's activity (1 for a new view, `recognised_view_activity` for a
    /// recognised one); β clamped to [0, (βV)max]. Activity is taken relative to the peak so a link's
    /// growth per association does not depend on how wide the packet is.
    fn associate(&mut self, view_id: ViewId, view_activity: f32) {
        let view_id = view_id.index();
        if self.views.len() <= view_id {
            self.views.resize_with(view_id + 1, ViewLinks::default);
        }
        let peak = self.peak_index();
        let peak_activity = self.activity[peak];
        if peak_activity <= 0.0 {
            return;
        }
        let (px, py, pt) = self.unflatten(peak);
        let r = self.config.packet_radius_cells as isize;
        let eta = self.config.learning_rate as f32;
        let decay = self.config.link_decay as f32;
        let saturation = self.config.link_saturation as f32;
        let threshold = self.config.association_min_relative_activity as f32;
        let (nxy, nt) = (self.config.dim_xy, self.config.dim_theta);
        let links = &mut self.views[view_id];
        for dt in -r..=r {
            let t = wrap_index(pt as isize + dt, nt);
            for dy in -r..=r {
                let y = wrap_index(py as isize + dy, nxy);
                for dx in -r..=r {
                    let x = wrap_index(px as isize + dx, nxy);
                    let cell = (t * nxy + y) * nxy + x;
                    let relative = self.activity[cell] / peak_activity;
                    if relative < threshold {
                        continue;
                    }
                    let gain = eta * relative * view_activity - decay;
                    match links.cells.binary_search(&(cell as u32)) {
                        Ok(k) => {
                            links.strengths[k] = (links.strengths[k] + gain).clamp(0.0, saturation);
                        }
                        Err(k) if gain > 0.0 => {
                            links.cells.insert(k, cell as u32);
                            links.strengths.insert(k, gain.min(saturation));
                        }
                        Err(_) => {}
                    }
                }
            }
        }
    }

    /// Visual calibration, RatSLAM eq. 4: the view injects `view_injection_energy` × its fatigue factor,
    /// spread over its learnt cells in proportion to the saturated link strengths min(β, (βV)max).
    fn inject(&mut self, view_id: ViewId) {
        let limit = self.config.view_fatigue_limit as f32;
        let Some(links) = self.views.get_mut(view_id.index()) else { return };
        let factor = (1.0 - links.fatigue / limit).max(0.0);
        links.fatigue += self.config.view_fatigue_per_injection as f32;
        let total: f64 = links.strengths.iter().map(|&b| b as f64).sum();
        if factor <= 0.0 || total <= 0.0 {
            return;
        }
        let scale = (self.config.view_injection_energy * factor as f64 / total) as f32;
        for (&cell, &beta) in links.cells.iter().zip(&links.strengths) {
            self.activity[cell as usize] += beta * scale;
        }
    }

    /// Path integration (RatSLAM §4.3, eq. 5–9): every θ layer is shifted by the odometric translation
    /// seen from its preferred direction, the integer part as a whole-cell shift and the fractional part
    /// spread bilinearly (2×2 in x, y); then the layers are shifted across θ by the rotation, again with
    /// the fraction spread over two layers: together the 2×2×2 residue cube.
    fn path_integrate(&mut self, forward_m: f64, left_m: f64, turn_rad: f64) {
        if forward_m == 0.0 && left_m == 0.0 && turn_rad == 0.0 {
            return;
        }
        let (nxy, nt) = (self.config.dim_xy, self.config.dim_theta);
        let layer = nxy * nxy;
        let theta_cell = self.config.theta_cell_rad();
        let out = &mut self.work.buffer_a;
        out.iter_mut().for_each(|v| *v = 0.0);
        if forward_m != 0.0 || left_m != 0.0 {
            for t in 0..nt {
                let src = &self.activity[t * layer..(t + 1) * layer];
                if is_zero(src) {
                    continue;
                }
                // The layer's preferred heading, rotated half the turn (midpoint of the arc).
                let heading = t as f64 * theta_cell + 0.5 * turn_rad;
                let (s, c) = heading.sin_cos();
                let shift_x = (forward_m * c - left_m * s) / self.config.cell_size_m;
                let shift_y = (forward_m * s + left_m * c) / self.config.cell_size_m;
                let (ix, fx) = (shift_x.floor() as isize, (shift_x - shift_x.floor()) as f32);
                let (iy, fy) = (shift_y.floor() as isize, (shift_y - shift_y.floor()) as f32);
                let weights = [(1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy];
                let dst = &mut out[t * layer..(t + 1) * layer];
                for y in 0..nxy {
                    let row = &src[y * nxy..(y + 1) * nxy];
                    if is_zero(row) {
                        continue;
                    }
                    let y0 = wrap_index(y as isize + iy, nxy);
                    let y1 = (y0 + 1) % nxy;
                    for (x, &v) in row.iter().enumerate() {
                        if v == 0.0 {
                            continue;
                        }
                        let x0 = wrap_index(x as isize + ix, nxy);
                        let x1 = (x0 + 1) % nxy;
                        dst[y0 * nxy + x0] += v * weights[0];
                        dst[y0 * nxy + x1] += v * weights[1];
                        dst[y1 * nxy + x0] += v * weights[2];
                        dst[y1 * nxy + x1] += v * weights[3];
                    }
                }
            }
        } else {
            out.copy_from_slice(&self.activity);
        }
        // Rotation across θ.
        let shift_t = turn_rad / theta_cell;
        let it = shift_t.floor() as isize;
        let ft = (shift_t - shift_t.floor()) as f32;
        self.activity.iter_mut().for_each(|v| *v = 0.0);
        for t in 0..nt {
            let src = &out[t * layer..(t + 1) * layer];
            if is_zero(src) {
                continue;
            }
            let t0 = wrap_index(t as isize + it, nt);
            let t1 = (t0 + 1) % nt;
            for (k, &v) in src.iter().enumerate() {
                self.activity[t0 * layer + k] += v * (1.0 - ft);
                self.activity[t1 * layer + k] += v * ft;
            }
        }
    }

    /// Attractor dynamics (RatSLAM §4.4): excitation A = W_E ∗ P, local inhibition P = A − W_I ∗ A (both
    /// kernels normalised, as in OpenRatSLAM), global inhibition P = max(P − φ, 0) (eq. 11), normalisation.
    fn attractor_dynamics(&mut self) {
        self.ensure_workspace();
        let dims = [self.config.dim_xy, self.config.dim_xy, self.config.dim_theta];
        let Workspace { excitation_kernel, inhibition_kernel, buffer_a, buffer_b, .. } = &mut self.work;
        // A = W_E ∗ P into buffer_a (buffer_b is the middle-pass scratch), then W_I ∗ A into buffer_b
        // (the activity, no longer needed, is the scratch).
        separable_convolve(&self.activity, buffer_a, buffer_b, excitation_kernel, dims);
        separable_convolve(buffer_a, buffer_b, &mut self.activity, inhibition_kernel, dims);
        let phi = self.config.global_inhibition as f32;
        let layer = dims[0] * dims[1];
        let mut total = 0.0f64;
        for ((p, a), b) in self.activity.chunks_exact_mut(layer).zip(buffer_a.chunks_exact(layer)).zip(buffer_b.chunks_exact(layer)) {
            // A cell without excitation ends at max(−b − φ, 0) = 0 (activity, kernels and φ are ≥ 0), so a
            // θ layer without any is zero; and only the cells that stay add to the total (adding 0 to it
            // changes nothing), which takes the rest out of the sum's chain of additions.
            if is_zero(a) {
                p.fill(0.0);
                continue;
            }
            for ((p, &a), &b) in p.iter_mut().zip(a).zip(b) {
                let v = a - b - phi;
                if v > 0.0 {
                    *p = v;
                    total += v as f64;
                } else {
                    *p = 0.0;
                }
            }
        }
        if !(total > 0.0 && total.is_finite()) {
            // Everything was inhibited away (only possible with extreme parameters): keep the strongest
            // excited cell so the network never loses its pose.
            let (mut best, mut best_value) = (0, f32::NEG_INFINITY);
            for (i, &a) in buffer_a.iter().enumerate() {
                if a > best_value {
                    best = i;
                    best_value = a;
                }
            }
            self.activity.iter_mut().for_each(|v| *v = 0.0);
            self.activity[best] = 1.0;
            return;
        }
        let inv = (1.0 / total) as f32;
        self.activity.iter_mut().for_each(|v| *v *= inv);
    }

    /// Decodes the packet: the most active cell, then per-axis circular means of the activity summed
    /// over the (2r + 1)³ box around it (OpenRatSLAM's population vector, wrap-safe).
    fn decode(&mut self) {
        self.ensure_workspace();
        let peak = self.peak_index();
        let (px, py, pt) = self.unflatten(peak);
        let r = self.config.packet_radius_cells as isize;
        let (nxy, nt) = (self.config.dim_xy, self.config.dim_theta);
        let w = &mut self.work;
        w.box_sums_x.iter_mut().for_each(|v| *v = 0.0);
        w.box_sums_y.iter_mut().for_each(|v| *v = 0.0);
        w.box_sums_theta.iter_mut().for_each(|v| *v = 0.0);
        for dt in -r..=r {
            let t = wrap_index(pt as isize + dt, nt);
            for dy in -r..=r {
                let y = wrap_index(py as isize + dy, nxy);
                for dx in -r..=r {
                    let x = wrap_index(px as isize + dx, nxy);
                    let a = self.activity[(t * nxy + y) * nxy + x] as f64;
                    w.box_sums_x[x] += a;
                    w.box_sums_y[y] += a;
                    w.box_sums_theta[t] += a;
                }
            }
        }
        self.centre = PacketCentre {
            x_cells: circular_mean_cells(&w.box_sums_x),
            y_cells: circular_mean_cells(&w.box_sums_y),
            theta_cells: circular_mean_cells(&w.box_sums_theta),
            peak_activity: self.activity[peak] as f64,
        };
    }
}

#[cfg(test)]
mod tests;
