//! The aliasing safeguard for loop closures.
//!
//! A recognition that would link the current experience to a *distant* old one (not reachable from the
//! current experience within `local_hops` links) is a loop closure candidate. Echo templates alias
//! (similar corridors, repeated rooms), and a false closure corrupts the map for good (the humanoid
//! seed §2.2; BatSLAM 2.0 reports 364 wrong links when single matches were accepted). So a candidate
//! only corrects the map after a sequence of `sequence_length` consistent recognitions:
//!
//! * **order** — each matched experience follows the previous one along the old trajectory: it is
//!   reachable within `max_hops_between_matches` links, all in the same direction (forward along the
//!   old links, or all backward for a reverse traversal);
//! * **odometry** — the displacement the robot's odometry measured between the two recognitions
//!   agrees with the displacement between the two matched experiences in the map (both in the earlier
//!   experience's frame) to within `odometry_tolerance_m` + `odometry_tolerance_fraction` × distance;
//! * **continuity** — at most `max_gap_frames` frames without a candidate between two recognitions;
//! * **heading** — the matched experience's heading in the map lies within `max_heading_difference_deg`
//!   of the robot's current heading estimate. A closure joins poses, headings included, so one that
//!   would turn the robot round is aliasing: mirror-symmetric places (the two ends of a symmetric
//!   corridor) give self-consistent sequences at 180°, which the checks above cannot see.
//!
//! While a sequence is pending the map is left alone: no link, no snap. Up to `max_pending_sequences`
//! sequences are pending at once: a recognition that does not follow one starts its own beside it, so
//! that a stray alias amid a true sequence does not end it. A sequence that takes no recognition for
//! more than `max_gap_frames` frames is reported as rejected (with why its last one was refused).

use serde::{Deserialize, Serialize};

use crate::dataset::Pose2;
use crate::error::SlamError;
use crate::experience_map::{Direction, ExperienceMap};
use crate::ids::ExperienceId;
use echoslam_numerics::wrap_angle_rad;

/// Parameters of the loop closure safeguard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopClosureConfig {
    /// Consistent recognitions L needed before a loop closure is accepted (1 = accept at once, as plain
    /// RatSLAM does). On the training floors (seeds 11–14, 72 runs) L 5, 7 and 10 left 7, 5 and 3 runs
    /// with a wrong link (4, 5 and 4 worse than odometry), at median final map ÷ odometry 0.37, 0.48 and
    /// 0.69 (drift bound 1 m); no wrong link comes first, hence 10.
    pub sequence_length: usize,
    /// Experiences reachable from the current one within this many links (either direction) are
    /// local: travelling to them is ordinary motion, not a loop closure.
    pub local_hops: usize,
    /// Two successive recognitions of a sequence must be at most this many links apart along the old
    /// trajectory.
    pub max_hops_between_matches: usize,
    /// Absolute part of the odometric consistency tolerance, in metres.
    pub odometry_tolerance_m: f64,
    /// Part of the odometric consistency tolerance proportional to the distance travelled between the
    /// two recognitions (dimensionless).
    pub odometry_tolerance_fraction: f64,
    /// Frames without a candidate that a pending sequence survives.
    pub max_gap_frames: usize,
    /// Sequences pending at once. With 1 a recognition that does not follow the pending sequence ends
    /// it and starts its own; with more, a stray alias amid a true sequence starts a sequence beside it
    /// and the true one goes on. On the training floors (seeds 11–14 and 15–18, 72 runs each) 1 gave
    /// median final map ÷ odometry 0.550 and 0.659 (0 and 2 runs with a wrong link), 2 gave 0.278 and
    /// 0.455 (1 and 3); 3 and 5 gave the same as 2.
    pub max_pending_sequences: usize,
    /// Largest difference, in degrees, between a matched experience's heading in the map and the
    /// robot's current heading estimate (180 = no heading check). It must exceed the heading drift
    /// accumulated between closures. On the training floors 60 against 90 let one run more of 36
    /// succeed, but on the office, whose heading drifts further, it rejected true closures (antenna sweep
    /// over three seeds: x2-radar spectrogram 0.54 against 0.28 of odometry's error).
    pub max_heading_difference_deg: f64,
    /// A complete sequence closes the loop only if the correction it asks of the map (how far the map
    /// places the robot from the matched experience; see `drift_spread_heading`) is no more than odometry
    /// can have drifted between the two: `drift_tolerance_m` + `drift_tolerance_fraction` × the length of
    /// the shortest path along the map's links from the robot to that experience, in metres. An alias in
    /// another corridor asks a correction far beyond the drift of the path that joins them. On the
    /// training floors (seeds 11–14, 72 runs) 1, 1.5 and 2 m left 4, 4 and 5 runs worse than odometry, 3,
    /// 3 and 5 with a wrong link, median final map ÷ odometry 0.69, 0.65 and 0.64.
    #[serde(with = "crate::unbounded")]
    pub drift_tolerance_m: f64,
    /// Part of the drift bound proportional to that path length (dimensionless). Raise it for odometry
    /// whose distance (not heading) drifts more. On the training floors (seeds 11–14, 72 runs, with the
    /// heading rate 0.4°/m, 1 m and the spread by length alone) 0.02 left 4 runs worse than odometry and
    /// 3 with a wrong link, median final map ÷ odometry 0.67; 0.03 left 4 and 4, median 0.64; 0.05 9 and 9.
    #[serde(with = "crate::unbounded")]
    pub drift_tolerance_fraction: f64,
    /// The position bound applies to what is left of the correction once the heading correction has been
    /// spread along that path, in proportion to each link's length or to each link's turn, whichever
    /// leaves less ([`residual_after_spreading_heading`]; true), instead of to the whole position
    /// correction (false). Odometry drifts mostly in heading, and a heading error swings the rest of the
    /// path round: a true closure's position correction is what its heading correction explains, an alias
    /// (a parallel corridor, a repeated room) leaves its offset unexplained. On the
    /// training floors' complete sequences (seeds 11–14: 137 true closures, 298 aliases within 90°) the
    /// bound 1 m + 3 % on the whole correction (with 20° + 0.2°/m) kept 88 true and 11 aliases; 1 m + 2 %
    /// on what is left (with 20° + 0.4°/m) 116 and 3 spread by length alone, 112 and 3 by turn alone, 119
    /// and 3 by the better of the two.
    pub drift_spread_heading: bool,
    /// The heading correction bound: `drift_heading_tolerance_deg` + `drift_heading_deg_per_m` × the
    /// path length, in degrees (never above `max_heading_difference_deg`).
    #[serde(with = "crate::unbounded")]
    pub drift_heading_tolerance_deg: f64,
    /// Part of the heading bound per metre of that path, degrees per metre. The training floors' true
    /// closures asked up to 0.6°/m over 60–80 m loops; on them (seeds 11–14, 72 runs, 1 m + 3 % on the
    /// residual spread by length) 0.2, 0.3, 0.4 and 0.6°/m gave median final map ÷ odometry 0.80, 0.68,
    /// 0.64 and 0.64 with 3, 4, 4 and 4 runs carrying a wrong link; 0.4 with the fraction 0.02, 0.67 and 3.
    #[serde(with = "crate::unbounded")]
    pub drift_heading_deg_per_m: f64,
    /// The bound learns the odometry's drift: each accepted closure measures a drift rate (its correction
    /// beyond the absolute tolerances over the path), and the rates in use are the larger of the
    /// configured ones and this factor × the median over the latest nine closures. 0: fixed rates.
    #[serde(with = "crate::unbounded")]
    pub drift_learning_factor: f64,
    /// A loop closure is undone once this many verified sequences, rejected by the drift bound, would
    /// have been within it had that closure not been made (it lies on the shortest path that made the
    /// bound tight); the sequence that tips the count then closes its loop. 0: never undo.
    pub undo_after_contradictions: usize,
    /// A closure whose heading bound has reached `max_heading_difference_deg` (the path joining robot
    /// and experience is so long that odometry cannot vouch for the closure's heading: a perpendicular
    /// corridor fits as well as the same one) is provisional. The map takes it at once, but
    /// `Slam::finish` reverts it unless a later closure has confirmed it: one whose path ran through it
    /// or through a link its ride made, and that would have been within its own bound, heading bounded,
    /// without it. A closure that leans on a provisional one without vouching for it so is provisional
    /// too. On the training floors (seeds 11–18, 144 runs, 346 closures) the finish reverted 16, 14 of
    /// them wrong: wrong links in final maps 18 → 4, runs worse than odometry 10 → 4, median final map
    /// ÷ odometry unchanged. Known limit: a chain of closures, each riding on the one before, can
    /// confirm an aliased provisional closure, since each is judged with only the closure it vouches
    /// for reverted (see `revert_resting_closures`). false: every closure is final.
    pub confirm_unbounded_closures: bool,
    /// The finish also reverts every closure resting on one it reverts, transitively: a closure rests on
    /// the closures that may yet fall (provisional ones, and those resting on one) that its path leaned
    /// on, and a confirmation on those that the path without the confirmed closure still ran through;
    /// the closures undone online count as reverted. This undoes chains along an alias (a robot that
    /// rides an aliased corridor closes again along it, each closure vouching for the one before
    /// through the first one's ride): on the training floors (216 runs: 101–106 at seeds 11–18, 107–118
    /// at seeds 11–12) it took the runs with a wrong link from 11 to 3 and those worse than odometry
    /// from 11 to 4, every median unchanged, and the test split not at all. But on the office's long
    /// routes (`bench long`) true chains rest on closures nothing confirms: final map ÷ odometry
    /// (spectrogram / raw waveform / cochleogram) went from 0.07 / 0.22 / 0.08 to 0.07 / 0.87 / 0.08 at
    /// 1 km and from 0.31 / 0.19 / 0.20 to 0.61 / 0.99 / 0.20 at 10 km. Off by default for that reason.
    pub revert_resting_closures: bool,
    /// The audit at the finish: a loop closure is reverted with its rides when, without it, at least
    /// this many more of the verified sequences rejected beyond the drift bound after it was made would
    /// be within it than with it (each judged in the finished map, against the drift the run learnt); the
    /// closure with the largest such gain goes first, and the audit repeats until none qualifies. A
    /// wrong closure bends the map so that the true recognitions after it ask corrections beyond drift;
    /// online undo sees this only when the closure lies on the path the bound is taken along. 0: no audit.
    pub audit_contradictions: usize,
    /// The most closures the audit tries over all its rounds (0: no limit). Each try reverts one closure
    /// and solves the whole map again (by the factor, O(experiences × loop links + loop links³), or by
    /// conjugate gradients where they cost less), so an unbounded audit grows faster than a run's
    /// length; runs of a kilometre stay far inside the budget.
    /// Once it is spent, the round under way reverts the best closure it has tried (closures are tried in
    /// decreasing order of what they could gain) and the audit ends.
    pub audit_max_tries: usize,
    /// The signed heading check: once accepted closures have measured the odometry's heading bias
    /// (each closure whose path drove at least `heading_bias_min_path_m` forward gives its misclosure
    /// per metre driven; the bias is their median over the latest nine), a closure's heading misclosure
    /// must lie within `drift_heading_tolerance_deg` + this × its path length (degrees per metre) of what
    /// the bias predicts for its forward distance. A bias (unequal wheels) turns the robot the same way
    /// on every path, so a true closure's misclosure follows it, while an alias at 90° asks a correction
    /// unrelated to it, often of the other sign. Random walk and wheel slips spread true closures around
    /// the bias, hence the allowance per metre. On the training floors (101–106 at seeds 11–18 and
    /// 107–118 at seeds 11–12, 216 runs, finish audit on) ∞, 0.2 and 0.3 (40 m paths) left 6, 3 and 3
    /// runs with a wrong link, at median final map ÷ odometry 0.41 / 0.73 (the two sets), 0.42 / 0.72
    /// and 0.42 / 0.72; 0.1 (20 m paths) left 2, but at 0.56 / 0.77. inf: no signed check.
    #[serde(with = "crate::unbounded")]
    pub heading_bias_residual_deg_per_m: f64,
    /// Forward distance driven along a closure's path, in metres, from which it measures the heading bias
    /// (shorter paths measure the random walk more than the bias).
    #[serde(with = "crate::unbounded")]
    pub heading_bias_min_path_m: f64,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        Self {
            sequence_length: 10,
            local_hops: 10,
            max_hops_between_matches: 4,
            odometry_tolerance_m: 0.5,
            odometry_tolerance_fraction: 0.2,
            max_gap_frames: 2,
            max_pending_sequences: 2,
            max_heading_difference_deg: 90.0,
            drift_tolerance_m: 1.5,
            drift_tolerance_fraction: 0.02,
            drift_spread_heading: true,
            drift_heading_tolerance_deg: 20.0,
            drift_heading_deg_per_m: 0.4,
            drift_learning_factor: 2.0,
            undo_after_contradictions: 2,
            confirm_unbounded_closures: true,
            revert_resting_closures: false,
            audit_contradictions: 2,
            audit_max_tries: 64,
            heading_bias_residual_deg_per_m: 0.3,
            heading_bias_min_path_m: 40.0,
        }
    }
}

impl LoopClosureConfig {
    /// Checks every field; `prefix` is this config's path (e.g. `loop_closure`).
    pub fn validate(&self, prefix: &str) -> Result<(), SlamError> {
        let e = |field: &str, message: &str| {
            Err(SlamError::Config { field: format!("{prefix}.{field}"), message: message.into() })
        };
        if self.sequence_length == 0 || self.sequence_length > 1000 {
            return e("sequence_length", "must be in 1..=1000 recognitions");
        }
        if self.local_hops > 10_000 {
            return e("local_hops", "must be ≤ 10000 links");
        }
        if self.max_hops_between_matches == 0 || self.max_hops_between_matches > 1000 {
            return e("max_hops_between_matches", "must be in 1..=1000 links");
        }
        if !(self.odometry_tolerance_m.is_finite() && self.odometry_tolerance_m >= 0.0) {
            return e("odometry_tolerance_m", "must be a number ≥ 0 of metres");
        }
        if !(self.odometry_tolerance_fraction.is_finite() && self.odometry_tolerance_fraction >= 0.0) {
            return e("odometry_tolerance_fraction", "must be a number ≥ 0");
        }
        if self.undo_after_contradictions > 1000 {
            return e("undo_after_contradictions", "must be ≤ 1000 sequences (0: never undo)");
        }
        if self.audit_contradictions > 1000 {
            return e("audit_contradictions", "must be ≤ 1000 sequences (0: no audit)");
        }
        if self.audit_max_tries > 1_000_000 {
            return e("audit_max_tries", "must be ≤ 1000000 closures (0: no limit)");
        }
        if self.max_gap_frames > 1000 {
            return e("max_gap_frames", "must be ≤ 1000 frames");
        }
        if self.max_pending_sequences == 0 || self.max_pending_sequences > 64 {
            return e("max_pending_sequences", "must be in 1..=64 sequences");
        }
        if !(self.max_heading_difference_deg > 0.0 && self.max_heading_difference_deg <= 180.0) {
            return e("max_heading_difference_deg", "must be in (0, 180] degrees");
        }
        for (field, v) in [
            ("drift_tolerance_m", self.drift_tolerance_m),
            ("drift_tolerance_fraction", self.drift_tolerance_fraction),
            ("drift_heading_tolerance_deg", self.drift_heading_tolerance_deg),
            ("drift_heading_deg_per_m", self.drift_heading_deg_per_m),
            ("drift_learning_factor", self.drift_learning_factor),
            ("heading_bias_residual_deg_per_m", self.heading_bias_residual_deg_per_m),
            ("heading_bias_min_path_m", self.heading_bias_min_path_m),
        ] {
            if !(v >= 0.0) {
                return e(field, "must be a number ≥ 0 (inf: no drift bound)");
            }
        }
        Ok(())
    }
}

/// Why a pending loop closure sequence was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RejectionReason {
    /// A recognition did not follow the previous one along the old trajectory.
    OutOfOrder,
    /// The odometry between two recognitions disagreed with the map.
    OdometryMismatch,
    /// Too many frames passed without a recognition.
    Interrupted,
    /// The matched experience faces another way than the robot's heading estimate.
    HeadingMismatch,
    /// The sequence was complete but this map's acceptance policy declined it (multi-hypothesis maps).
    Declined,
    /// The sequence was complete but the correction it asks of the map exceeds the drift odometry can
    /// have accumulated between the robot and the matched experience.
    BeyondDrift,
}

/// The outcome of one frame for the safeguard.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Verdict {
    /// A complete sequence: the matched experiences in order; the last is where the loop closes.
    pub accepted: Option<Vec<ExperienceId>>,
    /// Dropped sequences: each one's last matched experience, its length and why (a recognition facing
    /// the other way is reported as a sequence of length 1).
    pub rejected: Vec<(ExperienceId, usize, RejectionReason)>,
}

/// One pending sequence of recognitions.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct PendingSequence {
    /// Matched experiences, in order.
    matches: Vec<ExperienceId>,
    /// Direction the sequence runs along the old links (after its second recognition).
    direction: Option<Direction>,
    /// Odometry since the last recognition, in the robot frame at that moment.
    odometry_since_last: Pose2,
    /// Frames since the last recognition.
    gap_frames: usize,
    /// Why the latest recognition could not extend the sequence (none: it had no recognition).
    refused: Option<RejectionReason>,
}

impl PendingSequence {
    fn start(m: ExperienceId) -> Self {
        Self { matches: vec![m], ..Default::default() }
    }

    fn extend(&mut self, m: ExperienceId, direction: Direction) {
        self.matches.push(m);
        self.direction = Some(direction);
        self.odometry_since_last = Pose2::default();
        self.gap_frames = 0;
        self.refused = None;
    }

    /// Its report when dropped: last matched experience, length, why.
    fn rejection(&self) -> (ExperienceId, usize, RejectionReason) {
        let last = *self.matches.last().expect("a pending sequence has a recognition");
        (last, self.matches.len(), self.refused.unwrap_or(RejectionReason::Interrupted))
    }
}

/// The loop closure safeguard (see the module documentation).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LoopClosureVerifier {
    config: LoopClosureConfig,
    /// The pending sequences, oldest first (at most `max_pending_sequences`).
    #[serde(default)]
    sequences: Vec<PendingSequence>,
    /// Drift rates that the accepted closures measured: position (m per m of path beyond the absolute
    /// tolerance) and heading (degrees per m), oldest first.
    #[serde(default)]
    measured_drift: Vec<[f64; 2]>,
    /// Heading misclosures per metre driven forward that the accepted closures measured (degrees per
    /// metre, counter-clockwise positive), oldest first.
    #[serde(default)]
    measured_heading_bias: Vec<f64>,
}

/// What a loop closure asks of the map, against the path that joins its two ends.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosureDrift {
    /// The position correction the drift bound applies to, in metres.
    pub position_m: f64,
    /// The heading correction, in degrees (absolute).
    pub heading_deg: f64,
    /// Length of the shortest path along the map's links from the matched experience to the robot,
    /// in metres.
    pub path_m: f64,
    /// The heading misclosure of that path as its links measured it (their turns summed, then wrapped
    /// to ±180°), degrees, counter-clockwise positive: the heading error odometry accumulated along it.
    #[serde(default)]
    pub misclosure_deg: f64,
    /// The forward distance driven along that path (each step's forward displacement, negative where
    /// the path runs against a link), metres: what a heading bias per metre driven scales with.
    #[serde(default)]
    pub forward_m: f64,
    /// The turns along that path summed without wrapping, degrees: what a track-width error scales with.
    #[serde(default)]
    pub turn_deg: f64,
}

/// The position misclosure of a chain of displacements that should return to its start (`steps` composed
/// in order), once its heading misclosure is taken out of the steps' turns: the part of a loop's
/// misclosure that a heading drift along the loop does not explain. Odometry's heading drifts with
/// distance (unequal wheel radii) and with turning (a wrong track width), so the misclosure is spread
/// both ways, in proportion to each step's length and to each step's turn, and the smaller residual is
/// the one returned.
pub fn residual_after_spreading_heading(steps: &[Pose2]) -> Pose2 {
    let chain = steps.iter().fold(Pose2::default(), |a, s| a.compose(s));
    let spread = |share: &dyn Fn(&Pose2) -> f64| {
        let total: f64 = steps.iter().map(share).sum();
        if !(total > 0.0) {
            return chain;
        }
        steps.iter().fold(Pose2::default(), |a, s| {
            let turn = s.yaw_rad - chain.yaw_rad * share(s) / total;
            a.compose(&Pose2 { yaw_rad: turn, ..*s })
        })
    };
    let by_length = spread(&|s| s.x_m.hypot(s.y_m));
    let by_turn = spread(&|s| s.yaw_rad.abs());
    if by_turn.x_m.hypot(by_turn.y_m) < by_length.x_m.hypot(by_length.y_m) {
        by_turn
    } else {
        by_length
    }
}

/// How many of the latest accepted closures the learnt drift rate takes its median over.
const DRIFT_SAMPLES: usize = 9;

impl LoopClosureVerifier {
    /// A safeguard with nothing pending.
    pub fn new(config: &LoopClosureConfig) -> Result<Self, SlamError> {
        config.validate("loop_closure")?;
        let config = config.clone();
        Ok(Self { config, sequences: Vec::new(), measured_drift: Vec::new(), measured_heading_bias: Vec::new() })
    }

    /// The configuration.
    pub fn config(&self) -> &LoopClosureConfig {
        &self.config
    }

    /// Length of the longest pending sequence (0 when none).
    pub fn pending_len(&self) -> usize {
        self.sequences.iter().map(|s| s.matches.len()).max().unwrap_or(0)
    }

    /// Checks restored pending sequences against a map of `experiences` experiences: each has a
    /// recognition, and each names an experience the map has. Returns what is wrong.
    pub fn check_pending(&self, experiences: usize) -> Result<(), String> {
        if self.sequences.iter().any(|s| s.matches.is_empty()) {
            return Err("a pending loop closure sequence has no recognition".into());
        }
        match self.sequences.iter().flat_map(|s| s.matches.iter()).find(|&&e| e.index() >= experiences) {
            Some(e) => Err(format!("a pending loop closure sequence names experience {e} of {experiences}")),
            None => Ok(()),
        }
    }

    /// True when `candidate` is local to the current experience (ordinary travel, no safeguard).
    pub fn is_local(&self, map: &mut ExperienceMap, candidate: ExperienceId) -> bool {
        match map.current() {
            None => true,
            Some(current) => map.hops_between(current, candidate, self.config.local_hops, Direction::Either).is_some(),
        }
    }

    /// Adds the frame's odometry increment (body frame).
    pub fn integrate_odometry(&mut self, forward_m: f64, left_m: f64, turn_rad: f64) {
        let step = Pose2 { x_m: forward_m, y_m: left_m, yaw_rad: turn_rad };
        for sequence in &mut self.sequences {
            sequence.odometry_since_last = sequence.odometry_since_last.compose(&step);
        }
    }

    /// Drops the pending sequences without a verdict (e.g. after the map was replaced).
    pub fn clear(&mut self) {
        self.sequences.clear();
    }

    /// One frame: `candidate` is the distant experience recognised this frame, if any.
    ///
    /// Each pending sequence that the candidate follows (order, odometry) takes it; the others count
    /// the frame as one without a recognition, so a stray alias between two recognitions of a true
    /// sequence does not break it. A candidate that no sequence takes starts one of its own; beyond
    /// `max_pending_sequences` the shortest pending one (the oldest of equals) is dropped for it.
    pub fn observe(&mut self, map: &mut ExperienceMap, candidate: Option<ExperienceId>) -> Verdict {
        let mut verdict = Verdict::default();
        let Some(m) = candidate else {
            self.miss_all(&mut verdict);
            return verdict;
        };
        if !self.heading_agrees(map, m) {
            // The candidate can neither extend a pending sequence nor start one: it is aliasing (a
            // mirror-image place), and to the pending sequences a frame without a recognition.
            self.miss_all(&mut verdict);
            verdict.rejected.push((m, 1, RejectionReason::HeadingMismatch));
            return verdict;
        }
        let mut taken = false;
        for k in 0..self.sequences.len() {
            let last = *self.sequences[k].matches.last().expect("a pending sequence has a recognition");
            if last == m {
                // Still at the same old experience (slow motion): neither progress nor a break.
                self.sequences[k].gap_frames = 0;
                taken = true;
                continue;
            }
            match self.consistent(map, &self.sequences[k], m) {
                Ok(direction) => {
                    self.sequences[k].extend(m, direction);
                    taken = true;
                }
                Err(reason) => {
                    let sequence = &mut self.sequences[k];
                    sequence.refused = Some(reason);
                    sequence.gap_frames += 1;
                }
            }
        }
        self.drop_interrupted(&mut verdict);
        // Two sequences that now end at the same experience the same way are one: keep the longer.
        let mut k = 0;
        while k < self.sequences.len() {
            let (last, direction) = (self.sequences[k].matches.last().copied(), self.sequences[k].direction);
            let twin = (0..k).find(|&j| {
                self.sequences[j].matches.last().copied() == last && self.sequences[j].direction == direction
            });
            match twin {
                Some(j) => {
                    let shorter = if self.sequences[j].matches.len() >= self.sequences[k].matches.len() { k } else { j };
                    self.sequences.remove(shorter);
                    if shorter == j {
                        continue;
                    }
                }
                None => k += 1,
            }
        }
        if !taken {
            if self.sequences.len() >= self.config.max_pending_sequences {
                let weakest = (0..self.sequences.len())
                    .min_by_key(|&j| self.sequences[j].matches.len())
                    .expect("max_pending_sequences ≥ 1");
                let dropped = self.sequences.remove(weakest);
                verdict.rejected.push(dropped.rejection());
            }
            self.sequences.push(PendingSequence::start(m));
        }
        if let Some(done) = self.sequences.iter().position(|s| s.matches.len() >= self.config.sequence_length) {
            verdict.accepted = Some(self.sequences.swap_remove(done).matches);
            self.clear();
        }
        verdict
    }

    /// A frame without a recognition for every pending sequence.
    fn miss_all(&mut self, verdict: &mut Verdict) {
        for sequence in &mut self.sequences {
            sequence.gap_frames += 1;
        }
        self.drop_interrupted(verdict);
    }

    /// Drops the sequences past `max_gap_frames` frames without a recognition they could take.
    fn drop_interrupted(&mut self, verdict: &mut Verdict) {
        let max_gap = self.config.max_gap_frames;
        for sequence in self.sequences.iter().filter(|s| s.gap_frames > max_gap) {
            verdict.rejected.push(sequence.rejection());
        }
        self.sequences.retain(|s| s.gap_frames <= max_gap);
    }

    /// True when closing the loop at experience `m` asks a correction within the drift bound: position
    /// and heading offsets of `m` from the robot's map pose against the shortest path joining them.
    pub fn within_drift(&self, map: &ExperienceMap, m: ExperienceId) -> bool {
        self.closure_drift(map, m).is_none_or(|drift| self.drift_within(&drift))
    }

    /// True when a closure asking `drift` of the map is within the drift bound.
    pub fn drift_within(&self, drift: &ClosureDrift) -> bool {
        let [position_m, heading_deg] = self.bounds(drift.path_m);
        drift.heading_deg <= self.config.max_heading_difference_deg
            && drift.position_m <= position_m
            && drift.heading_deg <= heading_deg
            && self.follows_heading_bias(drift)
    }

    /// The signed heading check (see [`LoopClosureConfig::heading_bias_residual_deg_per_m`]): true
    /// until a bias has been measured.
    fn follows_heading_bias(&self, drift: &ClosureDrift) -> bool {
        let c = &self.config;
        if c.heading_bias_residual_deg_per_m.is_infinite() {
            return true;
        }
        let Some(bias) = self.heading_bias() else { return true };
        let residual = wrap_angle_rad((drift.misclosure_deg - bias * drift.forward_m).to_radians()).abs().to_degrees();
        residual <= c.drift_heading_tolerance_deg + c.heading_bias_residual_deg_per_m * drift.path_m
    }

    /// The odometry's heading bias measured so far (degrees per metre driven), if any closure did.
    pub fn heading_bias(&self) -> Option<f64> {
        let all = &self.measured_heading_bias;
        let recent = &all[all.len().saturating_sub(DRIFT_SAMPLES)..];
        let mut samples = [0.0; DRIFT_SAMPLES];
        let samples = &mut samples[..recent.len()];
        samples.copy_from_slice(recent);
        samples.sort_by(f64::total_cmp);
        samples.get(samples.len() / 2).copied()
    }

    /// True when the heading bound for `drift` has reached `max_heading_difference_deg`: odometry no
    /// longer constrains the closure's heading (see [`LoopClosureConfig::confirm_unbounded_closures`]).
    pub fn heading_unbounded(&self, drift: &ClosureDrift) -> bool {
        self.bounds(drift.path_m)[1] >= self.config.max_heading_difference_deg
    }

    /// The drift bound for a path of `path_m` metres with the rates in use: position (m) and heading (°).
    fn bounds(&self, path_m: f64) -> [f64; 2] {
        let c = &self.config;
        let [fraction, heading_per_m] = self.drift_rates();
        let bound = |tolerance: f64, rate: f64| if rate.is_infinite() { f64::INFINITY } else { tolerance + rate * path_m };
        [bound(c.drift_tolerance_m, fraction), bound(c.drift_heading_tolerance_deg, heading_per_m)]
    }

    /// What closing the loop at `m` asks of the map: the heading correction, the position correction
    /// the bound applies to (see [`LoopClosureConfig::drift_spread_heading`]) and the length of the
    /// path along the map's links that joins the robot to `m`. None when no path joins them.
    pub fn closure_drift(&self, map: &ExperienceMap, m: ExperienceId) -> Option<ClosureDrift> {
        self.drift_from(map, map.current()?, map.odometry_since_current(), m)
    }

    /// [`closure_drift`](Self::closure_drift) for a robot standing at `since` in experience `from`'s
    /// frame (a recorded frame's anchor, for one).
    pub fn drift_from(
        &self,
        map: &ExperienceMap,
        from: ExperienceId,
        since: Pose2,
        m: ExperienceId,
    ) -> Option<ClosureDrift> {
        Some(self.drift_along(map, from, since, m, map.path_steps(m, from, f64::INFINITY)?))
    }

    /// [`drift_from`](Self::drift_from) along given `steps`: the link displacements of the shortest path
    /// from `m` to `from`, as [`ExperienceMap::route_steps`] gives them.
    pub fn drift_along(
        &self,
        map: &ExperienceMap,
        from: ExperienceId,
        since: Pose2,
        m: ExperienceId,
        mut steps: Vec<Pose2>,
    ) -> ClosureDrift {
        let offset = (map.experience(from).pose.compose(&since)).between(&map.experience(m).pose);
        steps.push(since);
        let path_m: f64 = steps.iter().map(|s| s.x_m.hypot(s.y_m)).sum();
        let position_m = if self.config.drift_spread_heading {
            let left = residual_after_spreading_heading(&steps);
            left.x_m.hypot(left.y_m)
        } else {
            offset.x_m.hypot(offset.y_m)
        };
        let turn_rad: f64 = steps.iter().map(|s| s.yaw_rad).sum();
        ClosureDrift {
            position_m,
            heading_deg: offset.yaw_rad.abs().to_degrees(),
            path_m,
            misclosure_deg: wrap_angle_rad(turn_rad).to_degrees(),
            forward_m: steps.iter().map(|s| s.x_m).sum(),
            turn_deg: turn_rad.to_degrees(),
        }
    }

    /// The drift bound's rates in use: the configured ones, or `drift_learning_factor` × the median of
    /// what the latest accepted closures measured where that is larger (position fraction, degrees per m).
    pub fn drift_rates(&self) -> [f64; 2] {
        let c = &self.config;
        let configured = [c.drift_tolerance_fraction, c.drift_heading_deg_per_m];
        if c.drift_learning_factor <= 0.0 || self.measured_drift.is_empty() {
            return configured;
        }
        let mut out = configured;
        for (k, rate) in out.iter_mut().enumerate() {
            let mut samples: Vec<f64> = self.measured_drift.iter().map(|d| d[k]).collect();
            samples.sort_by(f64::total_cmp);
            let median = samples[samples.len() / 2];
            *rate = rate.max(c.drift_learning_factor * median);
        }
        out
    }

    /// Records the drift rates a closure asking `drift` of the map measures (call before the map takes
    /// the closure): its correction beyond the absolute tolerances over the path that joins its ends.
    pub fn learn_drift(&mut self, drift: &ClosureDrift) {
        let c = &self.config;
        if !(drift.path_m > 0.0) {
            return;
        }
        let position = (drift.position_m - c.drift_tolerance_m).max(0.0) / drift.path_m;
        let heading = (drift.heading_deg - c.drift_heading_tolerance_deg).max(0.0) / drift.path_m;
        if drift.forward_m.abs() >= c.heading_bias_min_path_m && drift.misclosure_deg.is_finite() {
            self.measured_heading_bias.push(drift.misclosure_deg / drift.forward_m);
            if self.measured_heading_bias.len() > DRIFT_SAMPLES {
                self.measured_heading_bias.remove(0);
            }
        }
        self.measured_drift.push([position, heading]);
        if self.measured_drift.len() > DRIFT_SAMPLES {
            self.measured_drift.remove(0);
        }
    }

    /// True when experience `m` faces the robot's current heading estimate to within the limit.
    fn heading_agrees(&self, map: &ExperienceMap, m: ExperienceId) -> bool {
        let difference = wrap_angle_rad(map.experience(m).pose.yaw_rad - map.pose().yaw_rad);
        difference.abs().to_degrees() <= self.config.max_heading_difference_deg
    }

    /// Checks that `next` follows the sequence's last recognition along the old trajectory in its
    /// direction, and that the odometry since then agrees with the map displacement to `next`.
    fn consistent(
        &self,
        map: &mut ExperienceMap,
        sequence: &PendingSequence,
        next: ExperienceId,
    ) -> Result<Direction, RejectionReason> {
        let last = *sequence.matches.last().expect("a pending sequence has a recognition");
        let hops = self.config.max_hops_between_matches;
        let direction = match sequence.direction {
            Some(d) => map.hops_between(last, next, hops, d).map(|_| d),
            None => map
                .hops_between(last, next, hops, Direction::Forward)
                .map(|_| Direction::Forward)
                .or_else(|| map.hops_between(last, next, hops, Direction::Backward).map(|_| Direction::Backward)),
        }
        .ok_or(RejectionReason::OutOfOrder)?;
        let in_map = map.experience(last).pose.between(&map.experience(next).pose);
        let odo = sequence.odometry_since_last;
        let travelled = odo.x_m.hypot(odo.y_m);
        let mismatch = (in_map.x_m - odo.x_m).hypot(in_map.y_m - odo.y_m);
        let tolerance = self.config.odometry_tolerance_m + self.config.odometry_tolerance_fraction * travelled;
        if mismatch > tolerance {
            return Err(RejectionReason::OdometryMismatch);
        }
        Ok(direction)
    }
}

#[cfg(test)]
mod tests;
