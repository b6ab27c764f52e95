//! The experience map's parameters: matching tolerances, loop-closure gates, relaxation and its
//! variances, with their validation.

use super::*;

/// Parameters of one experience map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperienceMapConfig {
    /// An experience matches when its view is the current one and its pose cell centre lies within
    /// this distance of the packet, in cells (√(Δx² + Δy² + Δθ²); OpenRatSLAM exp_delta_pc_threshold 2).
    pub match_threshold_cells: f64,
    /// Fraction of a link's error corrected at each end per relaxation pass, with `relaxation =
    /// "passes"` (OpenRatSLAM exp_correction 0.5; above 0.5 the relaxation overshoots and is unstable).
    pub correction: f64,
    /// How the map is relaxed after a loop closure: `"least_squares"` (exact, at each closure) or
    /// `"passes"` (OpenRatSLAM's; see [`Relaxation`]).
    pub relaxation: Relaxation,
    /// Relaxation passes over all links per step, with `relaxation = "passes"` (OpenRatSLAM exp_loops 10;
    /// 20–100 in its datasets).
    pub relaxation_iterations: usize,
    /// With `relaxation = "passes"`: relaxation stops, until the next loop is closed, once no experience moves by this much over a
    /// whole pass, in metres (and the same number in radians for headings). On the bundled office this
    /// skips a third of the passes and changes no reported figure by more than 1.5 %; at 1e-4 the raw
    /// waveform's map stops too early (final map ÷ odometry 0.23 → 0.38).
    pub relaxation_tolerance_m: f64,
    /// A recognised experience near the robot (within `loop_closure.local_hops` links) is travelled to,
    /// and linked, only if the map places the robot within this distance of it, in metres; otherwise the
    /// place becomes a new experience. Pose cells match within `match_threshold_cells` (0.5 m and 20°
    /// together), and every such link writes that slop into the map as if it were odometry: on generated
    /// floors unchecked links alone left maps 2–5× worse than odometry. `inf` gives OpenRatSLAM's rule.
    #[serde(with = "crate::unbounded")]
    pub local_match_tolerance_m: f64,
    /// The same limit for the heading, in degrees.
    #[serde(with = "crate::unbounded")]
    pub local_match_tolerance_deg: f64,
    /// A recognised local experience among the last this many the robot was at lies on its own trail:
    /// odometry alone placed it, so travelling there keeps the robot's pose (now held in that
    /// experience's frame) and the link carries the relative pose the map already has, bending nothing.
    /// An older one (reached through a loop closure) is a recognition (`recognition_variance`); 0 makes
    /// every local experience one, as in OpenRatSLAM. On the training floors 3, 10, 30 and 100 gave the
    /// same figures (6 runs of 72 worse than odometry, against 10 with 0).
    pub own_trail_experiences: usize,
    /// Variance, relative to one odometry link, of the link by which a recognised local experience off
    /// the robot's own trail (an old pass, reached through a loop closure) pulls the map: the
    /// recognition says the robot stands on it, to within the pose cells' slop (`match_threshold_cells`
    /// and the local tolerances). The map bends to it by least-squares weight and the robot stays where
    /// the bent map's odometry puts it. 0: OpenRatSLAM's rule, a link of full weight and the robot's pose
    /// moved onto the experience. On the training floors (seeds 11–14, 72 runs; drift bound 1 m) 0, 1, 30
    /// and 1000 left 5, 4, 5 and 5 runs worse than odometry, 4, 3, 3 and 3 with a wrong link, median final
    /// map ÷ odometry 0.67, 0.69, 0.72 and 0.73.
    pub recognition_variance: f64,
    /// After the robot follows an existing link to a recognised experience off its own trail (an old
    /// pass it drives again), this fraction of the map's offset between the robot and the experience's
    /// position is removed: 1 puts it on the experience (OpenRatSLAM), 0 leaves it where the map's
    /// odometry puts it (dimensionless, in [0, 1]).
    pub arrival_position_gain: f64,
    /// The same fraction for the heading (OpenRatSLAM: 1). A place match fixes where the robot is to
    /// within a pose cell (0.25 m) but which way it faces only to within the match's 20°, and a heading
    /// taken whole from an experience made in a turn swings every pose after it: on the lab (seed 2, raw
    /// waveform) one such arrival turned the rest of the run by 8°, and maps whose closures were all
    /// right ended up to 2.9× odometry's error. On the training floors (seeds 11–18, 144 runs) the gains
    /// (position, heading) (1, 1), (1, 0.5), (1, 0) and (0, 0) left 9, 10, 7 and 6 runs worse than
    /// odometry, 7, 7, 6 and 7 with a wrong link, median final map ÷ odometry 0.68, 0.68, 0.71 and 0.75;
    /// (1, 0) also for the soft recognitions' links (`recognition_variance`) 7, 6 and 0.72.
    pub arrival_heading_gain: f64,
    /// With `relaxation = "least_squares"`: the variance of each odometry link between successive
    /// experiences is `link_variance` + `link_variance_per_m` × its length (m) + `link_variance_per_rad` ×
    /// its turn (rad), the unit of every other link's variance. 1, 0, 0 weighs every link alike, as
    /// RatSLAM's correction does; odometry's errors grow with distance and turning. On the training
    /// floors (seeds 11–14, 72 runs) 4/m alone, 4/m + 1/rad and 4/m + 4/rad each left the same runs
    /// worse than odometry (4) and with a wrong link (3) as 1 per link, at median final map ÷ odometry
    /// 0.66 against 0.65.
    pub link_variance: f64,
    /// Per metre of the link's displacement (1/m).
    pub link_variance_per_m: f64,
    /// Per radian of the link's turn (1/rad).
    pub link_variance_per_rad: f64,
}

impl Default for ExperienceMapConfig {
    fn default() -> Self {
        Self {
            match_threshold_cells: 2.0,
            correction: 0.5,
            relaxation: Relaxation::default(),
            relaxation_iterations: 10,
            relaxation_tolerance_m: 1e-5,
            local_match_tolerance_m: 0.3,
            local_match_tolerance_deg: 10.0,
            own_trail_experiences: 10,
            recognition_variance: 1.0,
            arrival_position_gain: 1.0,
            arrival_heading_gain: 0.0,
            link_variance: 1.0,
            link_variance_per_m: 0.0,
            link_variance_per_rad: 0.0,
        }
    }
}

/// How the experience map is relaxed.
/// TOML: `"least_squares"` or `"passes"` (the older `"least-squares"` is read too).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relaxation {
    /// OpenRatSLAM's correction: passes over the links, each moving both ends of a link by `correction` ×
    /// its error, `relaxation_iterations` per step (stopping once a pass moves no experience by
    /// `relaxation_tolerance_m`). Each pass moves a loop's correction only part of the way round it: on
    /// the 600 m office default (an office lap is ~700 experiences), 10 passes per step left the final
    /// map far from relaxed (mean error ÷ odometry's, seed 1: spectrogram 0.14, raw waveform 0.85,
    /// cochleogram 0.56; with 100 passes 0.12, 0.47, 0.35).
    Passes,
    /// The poses where RatSLAM's correction comes to rest (every experience's link errors summing to
    /// zero: least squares over the links), solved exactly at each step that adds a loop link
    /// ([`solver`]). The map's mean position and mean heading stay where they were, as under
    /// the passes.
    #[default]
    #[serde(alias = "least-squares")]
    LeastSquares,
}

impl ExperienceMapConfig {
    /// Checks every field; `prefix` is this config's path (e.g. `experience_map`).
    pub fn validate(&self, prefix: &str) -> Result<(), SlamError> {
        let e = |field: &str, message: &str| {
            Err(SlamError::Config { field: format!("{prefix}.{field}"), message: message.into() })
        };
        if !(self.match_threshold_cells.is_finite() && self.match_threshold_cells > 0.0) {
            return e("match_threshold_cells", "must be a positive number of cells");
        }
        if !(self.correction.is_finite() && self.correction > 0.0 && self.correction <= 0.5) {
            return e("correction", "must be in (0, 0.5] (above 0.5 the relaxation is unstable)");
        }
        if self.relaxation_iterations > 10_000 {
            return e("relaxation_iterations", "must be ≤ 10000 per step");
        }
        if !(self.relaxation_tolerance_m.is_finite() && self.relaxation_tolerance_m >= 0.0) {
            return e("relaxation_tolerance_m", "must be a number ≥ 0 of metres");
        }
        if !(self.local_match_tolerance_m > 0.0) {
            return e("local_match_tolerance_m", "must be a number > 0 of metres (inf: no check)");
        }
        if !(self.recognition_variance.is_finite() && (0.0..=1e12).contains(&self.recognition_variance)) {
            return e("recognition_variance", "must be a number in [0, 1e12] (0: OpenRatSLAM's snap)");
        }
        for (field, v) in [
            ("link_variance", self.link_variance),
            ("link_variance_per_m", self.link_variance_per_m),
            ("link_variance_per_rad", self.link_variance_per_rad),
        ] {
            if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
                return e(field, "must be a number in [0, 1e6]");
            }
        }
        if self.link_variance + self.link_variance_per_m + self.link_variance_per_rad <= 0.0 {
            return e("link_variance", "link_variance, link_variance_per_m and link_variance_per_rad cannot all be 0");
        }
        for (field, gain) in [("arrival_position_gain", self.arrival_position_gain), ("arrival_heading_gain", self.arrival_heading_gain)] {
            if !(0.0..=1.0).contains(&gain) {
                return e(field, "must be a fraction in [0, 1]");
            }
        }
        if !(self.local_match_tolerance_deg > 0.0) {
            return e("local_match_tolerance_deg", "must be a number > 0 of degrees (inf: no check)");
        }
        Ok(())
    }
}
