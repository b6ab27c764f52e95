//! Odometry drift on two axes: systematic errors scaled by a bias factor b, random errors scaled by a
//! noise factor.
//!
//! The model is BatSLAM 2.0's (Cosys-Lab, 2026) plus wheel-level errors:
//! - **systematic**, all × b (b = 0 a calibrated robot, 0.25 "residual", 1 "uncalibrated"): BatSLAM 2.0's
//!   heading bias (0.6°/m at b = 1) and forward scale error (2 %), and at the wheels
//!   ([`DriftModel::odometry_from_ticks`]) odometry that assumes wrong wheel radii (left and right
//!   separately) or a wrong track;
//! - **random**, all × the noise factor: BatSLAM 2.0's random walk, independent Gaussian noise of σ·√s on
//!   the forward and lateral displacement and on the heading change, s being the distance travelled in the
//!   increment (σ_forward 0.03 m/√m, σ_lateral 0.01 m/√m, σ_heading 1.0°/√m), so the error variance grows
//!   linearly with distance; and slip bursts during which one wheel spins without moving the robot as far
//!   as its encoder says.
//!
//! So the odometry error grows with b from what the noise alone leaves, and b = 0 with noise factor 0 is
//! the clean odometry of the encoders.
//!
//! Every draw comes from ChaCha8 generators seeded from the seed: stream 0 for the random walk (exactly
//! three standard normals per increment, whatever the configuration, so two configurations run with the
//! same seed share their noise: common random numbers for sweeps) and stream 1 for the slip bursts.

use echoslam_slam::{Dataset, Odometry};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Exp1, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::odometry::{arc_increment, arc_length_m, DiffDriveGeometry};

/// Drift model settings. Defaults are BatSLAM 2.0's values with b = 0.25, noise factor 1 and no
/// wheel-level errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriftConfig {
    /// Forward random-walk noise, m per √m travelled (BatSLAM 2.0: 0.03).
    pub forward_sigma_m_per_sqrt_m: f64,
    /// Lateral random-walk noise, m per √m travelled (BatSLAM 2.0: 0.01).
    pub lateral_sigma_m_per_sqrt_m: f64,
    /// Heading random-walk noise, degrees per √m travelled (BatSLAM 2.0: 1.0).
    pub heading_sigma_deg_per_sqrt_m: f64,
    /// Systematic heading bias at b = 1, degrees per metre driven, counter-clockwise positive; reverses
    /// sign when driving backwards, like the bias of unequal wheels (BatSLAM 2.0: 0.6).
    pub heading_bias_deg_per_m: f64,
    /// Systematic scale error of the translation at b = 1, as a fraction (BatSLAM 2.0: 0.02, i.e. the
    /// odometry reports 2 % more distance than driven).
    pub forward_scale_error: f64,
    /// Bias factor b (dimensionless) multiplying every systematic term (heading bias, scale error, wheel
    /// radius and track errors): 0 calibrated, 0.25 residual (the default: a robot after a routine
    /// calibration), 1 uncalibrated, 2 badly uncalibrated.
    pub bias_factor: f64,
    /// Noise factor (dimensionless) multiplying every random term (the random walk's σ and the slip
    /// rate): 1 the configured noise, 0 none.
    pub noise_factor: f64,
    /// Metres of travel that one radian of heading change counts as for the random walk, so that turning
    /// in place still accumulates noise: s = |arc length| + this × |Δθ|. Default 0.165 m, half the
    /// P3-DX track: the distance each wheel rolls per radian of turn on the spot.
    pub turn_equivalent_radius_m: f64,
    /// Relative error of the left wheel radius that odometry assumes at b = 1 (0.01: 1 % too large),
    /// dimensionless.
    pub left_wheel_radius_error: f64,
    /// Relative error of the right wheel radius that odometry assumes at b = 1, dimensionless.
    pub right_wheel_radius_error: f64,
    /// Relative error of the track width that odometry assumes at b = 1 (0.01: 1 % too wide),
    /// dimensionless.
    pub track_error: f64,
    /// Negate every random-walk draw: the mirror image of the seed's noise. A seed and its mirror are
    /// antithetic replicates: in their mean the noise's odd part cancels, so averaged over such pairs the
    /// error grows with b from b = 0 even where the noise dwarfs the bias (drift sweeps pair their seeds).
    pub mirror_noise: bool,
    /// Rate of slip bursts at noise factor 1, per metre travelled (Poisson; bursts never overlap); 0
    /// disables slip.
    pub slip_rate_per_m: f64,
    /// Length of one slip burst, metres travelled.
    pub slip_duration_m: f64,
    /// Fraction of a slipping wheel's rolling that does not move the robot, in [0, 1): its encoder
    /// reports 1/(1 − fraction) times the distance its contact point moved.
    pub slip_fraction: f64,
}

impl Default for DriftConfig {
    fn default() -> Self {
        DriftConfig {
            forward_sigma_m_per_sqrt_m: 0.03,
            lateral_sigma_m_per_sqrt_m: 0.01,
            heading_sigma_deg_per_sqrt_m: 1.0,
            heading_bias_deg_per_m: 0.6,
            forward_scale_error: 0.02,
            bias_factor: 0.25,
            noise_factor: 1.0,
            mirror_noise: false,
            turn_equivalent_radius_m: 0.165,
            left_wheel_radius_error: 0.0,
            right_wheel_radius_error: 0.0,
            track_error: 0.0,
            slip_rate_per_m: 0.0,
            slip_duration_m: 0.3,
            slip_fraction: 0.2,
        }
    }
}

impl DriftConfig {
    /// A model with no drift at all: zero noise, b = 0, no wheel errors or slip.
    pub fn none() -> Self {
        DriftConfig {
            forward_sigma_m_per_sqrt_m: 0.0,
            lateral_sigma_m_per_sqrt_m: 0.0,
            heading_sigma_deg_per_sqrt_m: 0.0,
            bias_factor: 0.0,
            ..DriftConfig::default()
        }
    }

    /// BatSLAM 2.0's model at bias factor `b`: its random walk and its two systematic terms, nothing at
    /// the wheels.
    pub fn batslam(bias_factor: f64) -> Self {
        DriftConfig {
            bias_factor,
            ..DriftConfig::default()
        }
    }

    /// This model with BatSLAM 2.0's convention: the same random walk and noise factor, BatSLAM 2.0's
    /// systematic terms only (no wheel radius, track or slip errors), at bias factor `b`.
    pub fn batslam_convention(&self, bias_factor: f64) -> Self {
        DriftConfig {
            bias_factor,
            noise_factor: self.noise_factor,
            mirror_noise: self.mirror_noise,
            forward_sigma_m_per_sqrt_m: self.forward_sigma_m_per_sqrt_m,
            lateral_sigma_m_per_sqrt_m: self.lateral_sigma_m_per_sqrt_m,
            heading_sigma_deg_per_sqrt_m: self.heading_sigma_deg_per_sqrt_m,
            turn_equivalent_radius_m: self.turn_equivalent_radius_m,
            ..DriftConfig::default()
        }
    }

    /// True where the model acts at the wheels (radius, track or slip errors at this b and noise), so
    /// that drifting recorded increments needs the track.
    pub fn acts_at_the_wheels(&self) -> bool {
        let systematic = self.bias_factor
            * (self.left_wheel_radius_error.abs()
                + self.right_wheel_radius_error.abs()
                + self.track_error.abs());
        systematic > 0.0 || self.noise_factor * self.slip_rate_per_m > 0.0
    }

    /// The relative wheel radius errors (left, right) and track error at this b.
    fn wheel_errors(&self) -> ([f64; 2], f64) {
        let b = self.bias_factor;
        (
            [
                b * self.left_wheel_radius_error,
                b * self.right_wheel_radius_error,
            ],
            b * self.track_error,
        )
    }

    /// Checks every field; the error path starts with `drift.`.
    pub fn validate(&self) -> Result<(), DriftError> {
        let invalid = |field: &str, message: String| DriftError::InvalidConfig {
            path: format!("drift.{field}"),
            message,
        };
        let non_negative = |field: &str, value: f64| {
            if value.is_finite() && value >= 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    field,
                    format!("must be finite and ≥ 0, got {value}"),
                ))
            }
        };
        let above_minus_one = |field: &str, value: f64| {
            if value.is_finite() && value > -1.0 {
                Ok(())
            } else {
                Err(invalid(
                    field,
                    format!("must be finite and > −1 (a relative error), got {value}"),
                ))
            }
        };
        non_negative(
            "forward_sigma_m_per_sqrt_m",
            self.forward_sigma_m_per_sqrt_m,
        )?;
        non_negative(
            "lateral_sigma_m_per_sqrt_m",
            self.lateral_sigma_m_per_sqrt_m,
        )?;
        non_negative(
            "heading_sigma_deg_per_sqrt_m",
            self.heading_sigma_deg_per_sqrt_m,
        )?;
        if !self.heading_bias_deg_per_m.is_finite() {
            return Err(invalid(
                "heading_bias_deg_per_m",
                format!("must be finite, got {}", self.heading_bias_deg_per_m),
            ));
        }
        above_minus_one("forward_scale_error", self.forward_scale_error)?;
        non_negative("bias_factor", self.bias_factor)?;
        non_negative("noise_factor", self.noise_factor)?;
        // Beyond 100 × BatSLAM 2.0's "uncalibrated" the odometry is no longer odometry (at b = 100 the
        // heading bias alone is 60°/m): a factor that large is a typo, not a study.
        for (field, value) in [("bias_factor", self.bias_factor), ("noise_factor", self.noise_factor)] {
            if value > MAX_FACTOR {
                return Err(invalid(field, format!("must be ≤ {MAX_FACTOR}, got {value:e}")));
            }
        }
        if self.bias_factor * self.forward_scale_error <= -1.0 {
            return Err(invalid(
                "forward_scale_error",
                format!(
                    "bias_factor × forward_scale_error = {} must be > −1 (the reported distance must stay positive)",
                    self.bias_factor * self.forward_scale_error
                ),
            ));
        }
        non_negative("turn_equivalent_radius_m", self.turn_equivalent_radius_m)?;
        let (radius_errors, track_error) = self.wheel_errors();
        for (field, scaled) in [
            ("forward_scale_error", self.bias_factor * self.forward_scale_error),
            ("left_wheel_radius_error", radius_errors[0]),
            ("right_wheel_radius_error", radius_errors[1]),
            ("track_error", track_error),
        ] {
            if !(scaled.is_finite() && scaled > -1.0 && scaled <= MAX_RELATIVE_ERROR) {
                return Err(invalid(
                    field,
                    format!(
                        "bias_factor × {field} = {scaled} must be in (−1, {MAX_RELATIVE_ERROR}] (a relative error)"
                    ),
                ));
            }
        }
        // The applied terms, each at most MAX_FACTOR × BatSLAM 2.0's value, as for the factors.
        for (field, factor, value, batslam, unit) in [
            ("forward_sigma_m_per_sqrt_m", "noise_factor", self.noise_factor * self.forward_sigma_m_per_sqrt_m, 0.03, "m/√m"),
            ("lateral_sigma_m_per_sqrt_m", "noise_factor", self.noise_factor * self.lateral_sigma_m_per_sqrt_m, 0.01, "m/√m"),
            ("heading_sigma_deg_per_sqrt_m", "noise_factor", self.noise_factor * self.heading_sigma_deg_per_sqrt_m, 1.0, "°/√m"),
            ("heading_bias_deg_per_m", "bias_factor", self.bias_factor * self.heading_bias_deg_per_m.abs(), 0.6, "°/m"),
        ] {
            let limit = MAX_FACTOR * batslam;
            if value > limit {
                return Err(invalid(
                    field,
                    format!("{factor} × |{field}| = {value:e} {unit} must be ≤ {limit} {unit} ({MAX_FACTOR} × BatSLAM 2.0's {batslam})"),
                ));
            }
        }
        if self.turn_equivalent_radius_m > MAX_TURN_RADIUS_M {
            return Err(invalid(
                "turn_equivalent_radius_m",
                format!("must be ≤ {MAX_TURN_RADIUS_M} m, got {}", self.turn_equivalent_radius_m),
            ));
        }
        non_negative("slip_rate_per_m", self.slip_rate_per_m)?;
        if self.slip_rate_per_m > MAX_SLIP_RATE_PER_M {
            return Err(invalid(
                "slip_rate_per_m",
                format!("must be ≤ {MAX_SLIP_RATE_PER_M} bursts per metre (one every centimetre), got {}", self.slip_rate_per_m),
            ));
        }
        non_negative("slip_duration_m", self.slip_duration_m)?;
        if self.slip_rate_per_m > 0.0 && self.slip_duration_m <= 0.0 {
            return Err(invalid(
                "slip_duration_m",
                "must be > 0 when slip_rate_per_m > 0".to_string(),
            ));
        }
        if !(self.slip_fraction.is_finite() && (0.0..1.0).contains(&self.slip_fraction)) {
            return Err(invalid(
                "slip_fraction",
                format!("must be in [0, 1), got {}", self.slip_fraction),
            ));
        }
        Ok(())
    }
}

/// Replicate `r` of a study seeded at `seed`: replicates come in antithetic pairs, 2k drawing the noise
/// of seed + k and 2k + 1 its mirror image ([`DriftConfig::mirror_noise`]). Returns the replicate's
/// configuration and seed.
pub fn antithetic_replicate(config: &DriftConfig, seed: u64, r: u64) -> (DriftConfig, u64) {
    let mirrored = DriftConfig {
        mirror_noise: config.mirror_noise ^ (r % 2 == 1),
        ..config.clone()
    };
    (mirrored, seed.wrapping_add(r / 2))
}

/// Largest bias or noise factor accepted.
pub const MAX_FACTOR: f64 = 100.0;
/// Largest applied relative error of distance, wheel radius or track (MAX_FACTOR × BatSLAM 2.0's 2 %
/// distance error: odometry three times the truth).
pub const MAX_RELATIVE_ERROR: f64 = 2.0;
/// Largest turn-equivalent radius, metres.
pub const MAX_TURN_RADIUS_M: f64 = 10.0;
/// Largest slip-burst rate, bursts per metre.
pub const MAX_SLIP_RATE_PER_M: f64 = 100.0;

/// Errors of drift settings and of datasets whose odometry is recomputed.
#[derive(Debug, thiserror::Error)]
pub enum DriftError {
    /// A [`DriftConfig`] field is out of range.
    #[error("{path}: {message}")]
    InvalidConfig { path: String, message: String },
    /// The dataset header cannot turn ticks into odometry.
    #[error("dataset header: {field}: {message}")]
    Header { field: String, message: String },
    /// A frame has no wheel ticks to recompute its odometry from.
    #[error("frame {index}: no wheel ticks (recomputing odometry needs the raw encoder counts)")]
    MissingTicks { index: u64 },
    /// A frame's recorded odometry increment is not finite.
    #[error("frame {index}: odometry increment is not finite")]
    BadOdometry { index: u64 },
    /// A frame's ticks cannot be differenced with the previous frame's.
    #[error("frame {index}: {message}")]
    BadTicks { index: u64, message: String },
}

/// Slip bursts as a renewal process over distance travelled: exponential gaps (rate λ per metre), then a
/// burst of fixed length on one wheel chosen at random.
#[derive(Clone, Debug)]
struct SlipState {
    rng: ChaCha8Rng,
    /// Distance left until the next burst starts, metres (∞ without slip).
    gap_left_m: f64,
    /// Distance left in the current burst, metres (0 outside a burst).
    burst_left_m: f64,
    /// Wheel of the current burst: 0 left, 1 right.
    wheel: usize,
}

/// The drift model: owns its random state; feed it the increments of one run in order.
#[derive(Clone, Debug)]
pub struct DriftModel {
    config: DriftConfig,
    noise_rng: ChaCha8Rng,
    slip: SlipState,
}

impl DriftModel {
    /// A model for one run; `seed` fixes every draw.
    pub fn new(config: &DriftConfig, seed: u64) -> Result<DriftModel, DriftError> {
        config.validate()?;
        let noise_rng = ChaCha8Rng::seed_from_u64(seed);
        let mut slip_rng = ChaCha8Rng::seed_from_u64(seed);
        slip_rng.set_stream(1);
        let mut slip = SlipState {
            rng: slip_rng,
            gap_left_m: f64::INFINITY,
            burst_left_m: 0.0,
            wheel: 0,
        };
        slip.gap_left_m = next_gap_m(&mut slip.rng, config.noise_factor * config.slip_rate_per_m);
        Ok(DriftModel {
            config: config.clone(),
            noise_rng,
            slip,
        })
    }

    pub fn config(&self) -> &DriftConfig {
        &self.config
    }

    /// BatSLAM 2.0's corruption of one clean increment (previous body frame):
    /// with d the signed arc length of the increment ([`arc_length_m`]), s = |d| + r_turn·|Δθ|, a the
    /// noise factor (negated with [`DriftConfig::mirror_noise`]) and n₁, n₂, n₃ ~ N(0, 1),
    /// dx' = dx·(1 + b·k) + a·σ_f·√s·n₁, dy' = dy·(1 + b·k) + a·σ_l·√s·n₂, Δθ' = Δθ + b·β·d + a·σ_θ·√s·n₃,
    /// k the forward scale error and β the heading bias per metre. Non-finite input stays non-finite.
    pub fn apply(&mut self, clean: Odometry) -> Odometry {
        let c = &self.config;
        let signed_length_m = arc_length_m(&clean);
        let travelled_m = signed_length_m.abs() + c.turn_equivalent_radius_m * clean.dyaw_rad.abs();
        let root_m = travelled_m.sqrt();
        let noise: [f64; 3] = std::array::from_fn(|_| self.noise_rng.sample(StandardNormal));
        let scale = 1.0 + c.bias_factor * c.forward_scale_error;
        let a = if c.mirror_noise {
            -c.noise_factor
        } else {
            c.noise_factor
        };
        Odometry {
            dx_m: clean.dx_m * scale + a * c.forward_sigma_m_per_sqrt_m * root_m * noise[0],
            dy_m: clean.dy_m * scale + a * c.lateral_sigma_m_per_sqrt_m * root_m * noise[1],
            dyaw_rad: clean.dyaw_rad
                + c.bias_factor * c.heading_bias_deg_per_m.to_radians() * signed_length_m
                + a * c.heading_sigma_deg_per_sqrt_m.to_radians() * root_m * noise[2],
        }
    }

    /// The drifted odometry of tick increments (left, right) on a robot of `geometry` (the true wheel
    /// radii and track): [`DriftModel::odometry_from_wheel_travel`] of the wheels' true travel.
    pub fn odometry_from_ticks(
        &mut self,
        delta_ticks: [i64; 2],
        geometry: &DiffDriveGeometry,
    ) -> Odometry {
        let true_travel_m = geometry.wheel_travel_m(delta_ticks);
        self.odometry_from_wheel_travel(true_travel_m, geometry.track_m)
    }

    /// The drifted odometry of the wheels' true travel (left, right, metres) on a robot of true track
    /// `track_m`: the travels are recomputed with the radii and track that odometry assumes
    /// (× (1 + b·relative error)), the slipping wheel's travel is inflated by 1 + φ·f/(1 − f) (φ the
    /// fraction of this increment inside a burst, f the slip fraction), the arc is integrated exactly
    /// ([`arc_increment`]), and [`DriftModel::apply`] adds the random walk and bias. Slip distance is
    /// counted as the mean absolute wheel travel, so turning in place can slip too.
    pub fn odometry_from_wheel_travel(
        &mut self,
        true_travel_m: [f64; 2],
        track_m: f64,
    ) -> Odometry {
        let (radius_errors, track_error) = self.config.wheel_errors();
        let mut reported_m = [0, 1].map(|k| true_travel_m[k] * (1.0 + radius_errors[k]));
        let slip_fraction = self.config.slip_fraction;
        let step_m = 0.5 * (true_travel_m[0].abs() + true_travel_m[1].abs());
        let slipping_m = self.advance_slip(step_m);
        for k in 0..2 {
            if slipping_m[k] > 0.0 {
                reported_m[k] *=
                    1.0 + slipping_m[k] / step_m * slip_fraction / (1.0 - slip_fraction);
            }
        }
        let assumed_track_m = track_m * (1.0 + track_error);
        self.apply(arc_increment(reported_m[0], reported_m[1], assumed_track_m))
    }

    /// The drifted odometry of a recorded increment (no wheel ticks) on a robot of track `track_m`: the
    /// increment's arc is split into wheel travels (d ∓ Δθ·T/2), drifted as
    /// [`DriftModel::odometry_from_wheel_travel`] would, and whatever of the increment is not an arc
    /// (a lateral slide) is kept. Without wheel-level errors this is [`DriftModel::apply`] of the
    /// increment itself, and the track is not used.
    pub fn odometry_from_increment(&mut self, recorded: Odometry, track_m: f64) -> Odometry {
        if !self.config.acts_at_the_wheels() {
            // The slip process is idle without slip: the draws stay those of the tick path.
            return self.apply(recorded);
        }
        let length_m = arc_length_m(&recorded);
        let half_turn_m = 0.5 * recorded.dyaw_rad * track_m;
        let travel_m = [length_m - half_turn_m, length_m + half_turn_m];
        let arc = arc_increment(travel_m[0], travel_m[1], track_m);
        let drifted = self.odometry_from_wheel_travel(travel_m, track_m);
        Odometry {
            dx_m: drifted.dx_m + (recorded.dx_m - arc.dx_m),
            dy_m: drifted.dy_m + (recorded.dy_m - arc.dy_m),
            dyaw_rad: drifted.dyaw_rad + (recorded.dyaw_rad - arc.dyaw_rad),
        }
    }

    /// Moves the slip process `step_m` metres on; returns the distance each wheel (left, right) spent
    /// slipping within the step.
    fn advance_slip(&mut self, step_m: f64) -> [f64; 2] {
        let mut slipping_m = [0.0; 2];
        let rate = self.config.noise_factor * self.config.slip_rate_per_m;
        if rate <= 0.0 || !(step_m > 0.0 && step_m.is_finite()) {
            return slipping_m;
        }
        let s = &mut self.slip;
        let mut remaining_m = step_m;
        while remaining_m > 0.0 {
            if s.burst_left_m > 0.0 {
                let take = remaining_m.min(s.burst_left_m);
                slipping_m[s.wheel] += take;
                s.burst_left_m -= take;
                remaining_m -= take;
                if s.burst_left_m <= 0.0 {
                    s.burst_left_m = 0.0;
                    s.gap_left_m = next_gap_m(&mut s.rng, rate);
                }
            } else {
                let take = remaining_m.min(s.gap_left_m);
                s.gap_left_m -= take;
                remaining_m -= take;
                if s.gap_left_m <= 0.0 {
                    s.burst_left_m = self.config.slip_duration_m;
                    s.wheel = usize::from(s.rng.random::<bool>());
                }
            }
        }
        slipping_m
    }
}

/// Exponential gap with rate `rate_per_m` (∞ for rate 0).
fn next_gap_m(rng: &mut ChaCha8Rng, rate_per_m: f64) -> f64 {
    if rate_per_m > 0.0 {
        let unit: f64 = rng.sample(Exp1);
        unit / rate_per_m
    } else {
        f64::INFINITY
    }
}

/// A copy of `dataset` with drifted odometry from a fresh [`DriftModel`]`(config, seed)`:
/// - where every frame has raw wheel ticks, odometry is recomputed from them (clean, with the header's
///   ticks per revolution, wheel radius and track) and drifted through
///   [`DriftModel::odometry_from_ticks`]; ticks are cumulative from zero at the start of the run, so
///   frame 0's increment is its ticks minus (0, 0);
/// - where no frame has them (a recording with odometry increments only), each recorded increment is
///   drifted through [`DriftModel::odometry_from_increment`]: the same two axes on top of whatever drift
///   the recording already carries; wheel-level errors then need the header's track.
///
/// Echoes, poses and ground truth are untouched; the header's provenance gains a `drift` entry with the
/// config, the seed and which odometry was drifted.
pub fn reapply_drift(
    dataset: &Dataset,
    config: &DriftConfig,
    seed: u64,
) -> Result<Dataset, DriftError> {
    let header = &dataset.header;
    let mut model = DriftModel::new(config, seed)?;
    let header_error = |e: crate::odometry::OdometryError| {
        let (field, message) = match e {
            crate::odometry::OdometryError::Invalid { path, message } => (path, message),
            other => ("wheel geometry".to_string(), other.to_string()),
        };
        let field = field.replace("[left]", "").replace("[right]", "");
        DriftError::Header { field, message }
    };
    let with_ticks = dataset
        .frames
        .iter()
        .filter(|f| f.wheel_ticks.is_some())
        .count();
    let from_ticks = with_ticks > 0;
    let mut odometry = Vec::with_capacity(dataset.frames.len());
    if from_ticks {
        let radius = header.wheel_radius_m;
        let geometry = DiffDriveGeometry::new(
            header.ticks_per_revolution,
            [radius, radius],
            header.track_m,
        )
        .map_err(header_error)?;
        let mut previous = [0i64; 2];
        for frame in &dataset.frames {
            let ticks = frame
                .wheel_ticks
                .ok_or(DriftError::MissingTicks { index: frame.index })?;
            let delta = match (
                ticks[0].checked_sub(previous[0]),
                ticks[1].checked_sub(previous[1]),
            ) {
                (Some(left), Some(right)) => [left, right],
                _ => {
                    return Err(DriftError::BadTicks {
                        index: frame.index,
                        message: format!(
                            "ticks {ticks:?} minus the previous frame's {previous:?} overflow"
                        ),
                    })
                }
            };
            odometry.push(model.odometry_from_ticks(delta, &geometry));
            previous = ticks;
        }
    } else {
        let track_m = header.track_m;
        if config.acts_at_the_wheels() && !(track_m.is_finite() && track_m > 0.0) {
            return Err(DriftError::Header {
                field: "track_m".to_string(),
                message: format!(
                    "must be finite and > 0 to drift recorded increments at the wheels (radius, \
                     track or slip errors), got {track_m}; set the track or drift without those terms"
                ),
            });
        }
        for frame in &dataset.frames {
            let recorded = frame.odometry;
            if ![recorded.dx_m, recorded.dy_m, recorded.dyaw_rad]
                .iter()
                .all(|v| v.is_finite())
            {
                return Err(DriftError::BadOdometry { index: frame.index });
            }
            odometry.push(model.odometry_from_increment(recorded, track_m));
        }
    }

    let mut out = dataset.clone();
    for (frame, odometry) in out.frames.iter_mut().zip(odometry) {
        frame.odometry = odometry;
    }
    let entry = serde_json::json!({
        "config": serde_json::to_value(config).unwrap_or(serde_json::Value::Null),
        "seed": seed,
        "odometry": if from_ticks { "recomputed from wheel ticks" } else { "recorded increments drifted" },
    });
    match &mut out.header.provenance {
        serde_json::Value::Object(map) => {
            map.insert("drift".to_string(), entry);
        }
        serde_json::Value::Null => out.header.provenance = serde_json::json!({ "drift": entry }),
        other => {
            let previous = other.take();
            out.header.provenance = serde_json::json!({ "previous": previous, "drift": entry });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
