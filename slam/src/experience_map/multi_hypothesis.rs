//! Multi-hypothesis experience maps (RatSLAM on humanoids, Müller et al., §2.2, eq. 1–3).
//!
//! k ≥ 2 experience maps see the same stream of views, pose cell packets and odometry, and each takes
//! loop closures independently: when the safeguard of [`super::loop_closure`] completes a sequence,
//! map k accepts the closure with its own probability p_k (drawn from a seeded RNG) and otherwise
//! declines it and keeps mapping by odometry. The maps thus hold different hypotheses of the travelled
//! path. Every `ranking_interval_s` (the seed: 2 s) each map is compared with the map of means:
//!
//! * eq. 1 — the mean experience ē_i averages the positions of the experiences of all maps linked to
//!   the same pose cell and view (the experience each map would match to e_i's view and packet);
//! * eq. 2 — d_i = ‖ē_i − e_i‖;
//! * eq. 3 — the aberration Δ_k = (1/n) Σ_{i=|em_k|−n}^{|em_k|−1} (|em_k| − i) d_i over the newest n
//!   experiences; weights grow with age, since older experiences have already been corrected.
//!
//! The map with the largest aberration is rated worst; a map rated worst four times is replaced by a
//! copy of the best ranked map (it keeps its own acceptance probability). The best ranked map gives
//! the pose estimate and the map snapshot. With the feature off there is one map, accepting every
//! verified closure.
//!
//! [`MapHypothesis`] also holds the per-frame logic of one map (create, travel, verify, relax), so the
//! single-map case runs exactly the same code.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::SlamError;
use crate::experience_map::{ExperienceMap, ExperienceMapConfig, FrameAnchor, Link, PoseCellGrid};
use crate::experience_map::loop_closure::{LoopClosureConfig, LoopClosureVerifier, RejectionReason};
use crate::ids::{ExperienceId, ViewId};
use crate::pipeline::SlamEvent;
use crate::pose_cells::PacketCentre;

/// Parameters of the multi-hypothesis experience maps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MultiEmConfig {
    /// Keep several map hypotheses (true) or a single experience map (false).
    pub enabled: bool,
    /// Number of maps k when enabled (the seed uses 4; k ≥ 2).
    pub map_count: usize,
    /// Probability with which each map accepts a verified loop closure, one per map (length
    /// `map_count`); different values give different hypotheses.
    pub acceptance_probabilities: Vec<f64>,
    /// Time between two rankings, in seconds of the run (the seed: 2 s).
    pub ranking_interval_s: f64,
    /// Number n of newest experiences each ranking compares (eq. 3).
    pub ranked_experiences: usize,
    /// A map rated worst this many times is replaced by a copy of the best (the seed: 4).
    pub worst_ratings_before_replacement: u32,
    /// Seed of the acceptance draws.
    pub seed: u64,
}

impl Default for MultiEmConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            map_count: 4,
            acceptance_probabilities: vec![1.0, 0.75, 0.5, 0.25],
            ranking_interval_s: 2.0,
            ranked_experiences: 50,
            worst_ratings_before_replacement: 4,
            seed: 1,
        }
    }
}

impl MultiEmConfig {
    /// Checks every field; `prefix` is this config's path (e.g. `multi_em`).
    pub fn validate(&self, prefix: &str) -> Result<(), SlamError> {
        let e = |field: &str, message: String| {
            Err(SlamError::Config { field: format!("{prefix}.{field}"), message })
        };
        if !self.enabled {
            return Ok(());
        }
        if self.map_count < 2 || self.map_count > 64 {
            return e("map_count", "must be in 2..=64 maps when enabled".into());
        }
        if self.acceptance_probabilities.len() != self.map_count {
            return e(
                "acceptance_probabilities",
                format!("needs one value per map: {} values for {} maps", self.acceptance_probabilities.len(), self.map_count),
            );
        }
        if let Some(i) = self.acceptance_probabilities.iter().position(|p| !(p.is_finite() && (0.0..=1.0).contains(p))) {
            return e(&format!("acceptance_probabilities[{i}]"), "must be a probability in [0, 1]".into());
        }
        if !(self.ranking_interval_s.is_finite() && self.ranking_interval_s > 0.0) {
            return e("ranking_interval_s", "must be a positive number of seconds".into());
        }
        if self.ranked_experiences == 0 {
            return e("ranked_experiences", "must be ≥ 1 experience".into());
        }
        if self.worst_ratings_before_replacement == 0 {
            return e("worst_ratings_before_replacement", "must be ≥ 1 rating".into());
        }
        Ok(())
    }
}

/// What one frame tells the experience maps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapInput {
    /// The active local view (template) id.
    pub view_id: ViewId,
    /// The pose cell packet after this frame's network step.
    pub packet: PacketCentre,
    /// Odometry increment (body frame): forward metres, leftward metres, turn radians.
    pub odometry: [f64; 3],
    /// Frame time, seconds.
    pub time_s: f64,
}

/// One map hypothesis: an experience map, its loop closure safeguard and its acceptance policy.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MapHypothesis {
    /// The map.
    pub map: ExperienceMap,
    verifier: LoopClosureVerifier,
    /// Probability of accepting a verified closure.
    pub acceptance_probability: f64,
    seed: u64,
    draws: u64,
    /// Times rated worst since the last replacement.
    pub worst_ratings: u32,
    /// Aberration Δ (eq. 3) at the last ranking, metres.
    pub aberration_m: f64,
    /// Per loop closure link: how many rejected sequences it has contradicted so far.
    #[serde(default)]
    contradictions: std::collections::BTreeMap<usize, usize>,
    /// Loop closure links not yet confirmed (see [`LoopClosureConfig::confirm_unbounded_closures`]).
    #[serde(default)]
    provisional: std::collections::BTreeSet<usize>,
    /// Per loop closure link: the closures, provisional or resting on one at the time, that its
    /// acceptance or its confirmation of another leaned on. The finish reverts it with any of them.
    #[serde(default)]
    rests_on: std::collections::BTreeMap<usize, std::collections::BTreeSet<usize>>,
    /// Every loop closure link this map made: the recorded frame it was made at and how many
    /// experiences the map held then.
    #[serde(default)]
    closures_made: std::collections::BTreeMap<usize, (usize, usize)>,
    /// The verified sequences rejected beyond the drift bound: the recorded frame each completed at and
    /// the experience it matched (the finish's audit weighs the closures against them).
    #[serde(default)]
    beyond_drift: Vec<(usize, ExperienceId)>,
}

impl MapHypothesis {
    fn new(
        map_config: &ExperienceMapConfig,
        closure_config: &LoopClosureConfig,
        grid: PoseCellGrid,
        acceptance_probability: f64,
        seed: u64,
    ) -> Result<Self, SlamError> {
        Ok(Self {
            map: ExperienceMap::new(map_config, grid)?,
            verifier: LoopClosureVerifier::new(closure_config)?,
            acceptance_probability,
            seed,
            draws: 0,
            worst_ratings: 0,
            aberration_m: 0.0,
            contradictions: Default::default(),
            provisional: Default::default(),
            rests_on: Default::default(),
            closures_made: Default::default(),
            beyond_drift: Vec::new(),
        })
    }

    /// The policy draw: true with probability p. Each draw comes from a ChaCha8 stream seeded by the
    /// map's seed and the draw number, so a saved and restored map continues identically.
    fn accepts(&mut self) -> bool {
        if self.acceptance_probability >= 1.0 {
            return true;
        }
        if self.acceptance_probability <= 0.0 {
            return false;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ self.draws.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        self.draws += 1;
        rng.random::<f64>() < self.acceptance_probability
    }

    /// One frame of one map. `report_motion`: push NewExperience / Recognition events (only the map
    /// whose estimate is reported does).
    pub fn step(&mut self, index: usize, input: &MapInput, report_motion: bool, events: &mut Vec<SlamEvent>) {
        let [forward, left, turn] = input.odometry;
        self.map.integrate_odometry(forward, left, turn);
        self.verifier.integrate_odometry(forward, left, turn);
        let matched = self.map.find_match(input.view_id, &input.packet);
        let current = self.map.current();
        let create = |hypothesis: &mut Self, events: &mut Vec<SlamEvent>| {
            let id = hypothesis.map.create_experience(input.view_id, &input.packet, input.time_s);
            if report_motion {
                events.push(SlamEvent::NewExperience { experience: id, view: input.view_id });
            }
        };
        match matched {
            None => {
                let verdict = self.verifier.observe(&mut self.map, None);
                self.report_rejection(index, verdict.rejected, events);
                create(self, events);
            }
            Some(m) if Some(m) == current => {
                let verdict = self.verifier.observe(&mut self.map, None);
                self.report_rejection(index, verdict.rejected, events);
            }
            Some(m) if self.verifier.is_local(&mut self.map, m) => {
                let verdict = self.verifier.observe(&mut self.map, None);
                self.report_rejection(index, verdict.rejected, events);
                if self.map.near(m) {
                    self.map.travel_locally(m, input.time_s);
                    if report_motion {
                        events.push(SlamEvent::Recognition { view: input.view_id, experience: m });
                    }
                } else {
                    // The view and the packet match, but the map puts the robot elsewhere: a new place.
                    create(self, events);
                }
            }
            Some(m) => {
                let verdict = self.verifier.observe(&mut self.map, Some(m));
                self.report_rejection(index, verdict.rejected, events);
                if let Some(sequence) = verdict.accepted {
                    let from = current.unwrap_or(m);
                    // What the closure asks, computed again only if an undo changed the map.
                    let mut drift = self.verifier.closure_drift(&self.map, m);
                    let mut within = drift.as_ref().is_none_or(|d| self.verifier.drift_within(d));
                    if !within && self.undo_contradicted(index, m, events) {
                        within = true;
                        drift = self.verifier.closure_drift(&self.map, m);
                    }
                    if !within {
                        self.beyond_drift.push((self.map.frame_anchors().len(), m));
                        events.push(SlamEvent::LoopClosureRejected {
                            map: index,
                            from_exp: from,
                            to_exp: m,
                            sequence_length: sequence.len(),
                            reason: RejectionReason::BeyondDrift,
                            drift,
                        });
                        create(self, events);
                    } else if self.accepts() {
                        let unbounded = self.verifier.config().confirm_unbounded_closures
                            && drift.as_ref().is_some_and(|d| self.verifier.heading_unbounded(d));
                        // A closure that leans on a provisional one it could not confirm stands or falls with it
                        // (with confirmation off nothing is provisional, and this is false).
                        let leaned = self.uncertain_behind(&self.map, m, None);
                        let provisional = unbounded || !self.confirm_closures_towards(m);
                        if let Some(d) = &drift {
                            self.verifier.learn_drift(d);
                        }
                        let made_at = (self.map.frame_anchors().len(), self.map.experiences().len());
                        if self.map.travel_to(m, input.time_s, true) {
                            let link = self.map.links().len() - 1;
                            self.closures_made.insert(link, made_at);
                            if provisional {
                                self.provisional.insert(link);
                            }
                            if !leaned.is_empty() {
                                self.rests_on.insert(link, leaned);
                            }
                        }
                        events.push(SlamEvent::LoopClosureAccepted {
                            map: index,
                            from_exp: from,
                            to_exp: m,
                            sequence_length: sequence.len(),
                            drift,
                        });
                        if report_motion {
                            events.push(SlamEvent::Recognition { view: input.view_id, experience: m });
                        }
                    } else {
                        events.push(SlamEvent::LoopClosureRejected {
                            map: index,
                            from_exp: from,
                            to_exp: m,
                            sequence_length: sequence.len(),
                            reason: RejectionReason::Declined,
                            drift: None,
                        });
                        create(self, events);
                    }
                }
                // Otherwise the sequence is pending: no experience, no link, until it is decided.
            }
        }
        self.map.relax();
        self.map.record_frame();
    }

    /// A verified sequence towards `m` asks more than the drift bound allows. If the loop closures
    /// that shorten the path from the robot to `m` are to blame, one of them is wrong: the newest one
    /// whose removal would bring the sequence within the bound gains a contradiction, and once it has
    /// `undo_after_contradictions` it is undone. Returns true when the sequence is now within the bound.
    fn undo_contradicted(&mut self, index: usize, m: ExperienceId, events: &mut Vec<SlamEvent>) -> bool {
        let needed = self.verifier.config().undo_after_contradictions;
        let Some(current) = self.map.current() else { return false };
        if needed == 0 {
            return false;
        }
        let mut suspects = self.map.loop_closures_between(current, m, f64::INFINITY).unwrap_or_default();
        suspects.sort_unstable_by(|a, b| b.cmp(a));
        for link in suspects {
            let mut without = self.map.clone();
            without.undo_link(link);
            without.relax_once();
            if !self.verifier.within_drift(&without, m) {
                continue;
            }
            let count = self.contradictions.entry(link).or_insert(0);
            *count += 1;
            if *count < needed {
                return false;
            }
            let contradictions = *count;
            self.contradictions.remove(&link);
            self.provisional.remove(&link);
            let (from_exp, to_exp) = (self.map.links()[link].from, self.map.links()[link].to);
            // The link alone: reverting its ride too, as the finish does, would move the robot off the
            // experiences it travels on mid-run (on the default office run the raw waveform then closes
            // 2 loops instead of 6).
            self.map.undo_link(link);
            self.map.relax();
            events.push(SlamEvent::LoopClosureUndone { map: index, from_exp, to_exp, contradictions });
            return self.verifier.within_drift(&self.map, m);
        }
        false
    }

    /// A closure towards `m` within its bound confirms a provisional closure its path depends on
    /// ([`Self::closures_behind`]) only if, with that closure reverted, it would still be within its
    /// bound and bounded in heading: it must vouch for the provisional closure independently. A closure
    /// that needs the provisional one (the robot rode an aliased corridor and closed again further
    /// along the same alias) agrees with it by construction and confirms nothing. Returns false when
    /// the path still depends on a provisional closure.
    fn confirm_closures_towards(&mut self, m: ExperienceId) -> bool {
        if self.provisional.is_empty() {
            return true;
        }
        let Some(current) = self.map.current() else { return true };
        let mut independent_of_provisional = true;
        for link in self.closures_behind(current, m) {
            if !self.provisional.contains(&link) {
                continue;
            }
            let mut without = self.map.clone();
            revert_closure(&self.closures_made, &mut without, link);
            without.relax_once();
            let independent = self
                .verifier
                .closure_drift(&without, m)
                .is_some_and(|d| self.verifier.drift_within(&d) && !self.verifier.heading_unbounded(&d));
            if independent {
                self.provisional.remove(&link);
                // The confirmation rests on the closures that may yet fall on the path without it.
                let under = self.uncertain_behind(&without, m, Some(link));
                self.rests_on.entry(link).or_default().extend(under);
            } else {
                independent_of_provisional = false;
            }
        }
        independent_of_provisional
    }

    /// The loop closures the shortest path from `from` to `to` depends on: those on it, and those whose
    /// rides on old experiences made a link on it (a link made after the closure and before the next
    /// one that touches an experience older than the closure).
    fn closures_behind(&self, from: ExperienceId, to: ExperienceId) -> std::collections::BTreeSet<usize> {
        closures_behind_in(&self.map, &self.closures_made, from, to)
    }

    /// The closures, other than `except`, that the path in `map` from the robot to `m` depends on
    /// ([`Self::closures_behind`]) and that may yet fall: provisional ones, and those resting on one.
    fn uncertain_behind(
        &self,
        map: &ExperienceMap,
        m: ExperienceId,
        except: Option<usize>,
    ) -> std::collections::BTreeSet<usize> {
        // Only the finish's `revert_resting_closures` reads what closures rest on.
        if !self.verifier.config().revert_resting_closures || (self.provisional.is_empty() && self.rests_on.is_empty()) {
            return Default::default();
        }
        let Some(current) = map.current() else { return Default::default() };
        let may_fall = |l: &usize| self.provisional.contains(l) || self.rests_on.contains_key(l);
        closures_behind_in(map, &self.closures_made, current, m)
            .into_iter()
            .filter(|l| Some(*l) != except && may_fall(l) && map.links()[*l].active)
            .collect()
    }

    /// The end of the run: reverts the closures nothing confirmed (and, with
    /// [`LoopClosureConfig::revert_resting_closures`], those resting on them), newest first, with the rides they led to ([`ExperienceMap::revert_closure`]; each reported as undone
    /// after 0 contradictions), and relaxes the map without them.
    pub fn finish(&mut self, index: usize, events: &mut Vec<SlamEvent>) {
        // With `revert_resting_closures`, the unconfirmed closures take those resting on them (or on a
        // closure undone online) along: chains along an alias confirm each other only through each
        // other's rides.
        let mut reverted = std::mem::take(&mut self.provisional);
        let links = self.map.links();
        let with_resting = self.verifier.config().revert_resting_closures;
        if with_resting {
            reverted.extend(self.closures_made.keys().copied().filter(|&l| !links[l].active));
        }
        while with_resting {
            let more: Vec<usize> = self
                .rests_on
                .iter()
                .filter(|&(l, on)| !reverted.contains(l) && on.iter().any(|p| reverted.contains(p)))
                .map(|(&l, _)| l)
                .collect();
            if more.is_empty() {
                break;
            }
            reverted.extend(more);
        }
        for link in reverted.into_iter().rev() {
            if !self.map.links()[link].active {
                continue;
            }
            let (from_exp, to_exp) = (self.map.links()[link].from, self.map.links()[link].to);
            revert_closure(&self.closures_made, &mut self.map, link);
            events.push(SlamEvent::LoopClosureUndone { map: index, from_exp, to_exp, contradictions: 0 });
        }
        // The run is over, so the solve need not leave a factor for later closures.
        self.map.relax_once();
        self.audit(index, events);
    }

    /// The finish's audit (see [`LoopClosureConfig::audit_contradictions`]): reverts, one at a time, the
    /// closure whose reverting brings the most sequences rejected beyond drift after it was made within
    /// their bound, while that gain reaches the configured count and the budget of tries
    /// ([`LoopClosureConfig::audit_max_tries`]) lasts. Each revert is reported as undone after that many
    /// contradictions.
    fn audit(&mut self, index: usize, events: &mut Vec<SlamEvent>) {
        let needed = self.verifier.config().audit_contradictions;
        if needed == 0 || self.beyond_drift.len() < needed {
            return;
        }
        let mut tries_left = match self.verifier.config().audit_max_tries {
            0 => usize::MAX,
            n => n,
        };
        while tries_left > 0 {
            // Each rejected sequence's shortest path in the map as it stands: its start, length and links.
            let routes: Vec<Option<AuditRoute>> =
                self.beyond_drift.iter().map(|&(frame, m)| AuditRoute::new(&self.map, frame, m)).collect();
            let within_now: Vec<bool> = routes
                .iter()
                .zip(&self.beyond_drift)
                .map(|(route, &(frame, m))| route.as_ref().is_some_and(|r| self.route_within(&self.map, r, frame, m)))
                .collect();
            // Only what was rejected while a closure stood can speak against it, and at most the part of
            // that which is beyond the bound now can come within it: the closures are tried in decreasing
            // order of that most, and those that cannot beat the best so far (ties go to the older link)
            // are not tried at all.
            let rejected = &self.beyond_drift;
            let since = |made_at: usize| (0..rejected.len()).filter(move |&r| rejected[r].0 > made_at);
            let mut tries: Vec<(usize, usize, usize)> = self
                .closures_made
                .iter()
                .filter(|(&link, _)| self.map.links()[link].active)
                .map(|(&link, &(made_at, _))| (since(made_at).filter(|&r| !within_now[r]).count(), link, made_at))
                .collect();
            tries.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
            let mut best: Option<(usize, usize)> = None;
            for (most, link, made_at) in tries {
                if tries_left == 0 || most < needed || best.is_some_and(|(g, l)| most < g || (most == g && link > l)) {
                    break;
                }
                tries_left -= 1;
                let mut without = self.map.clone();
                revert_closure(&self.closures_made, &mut without, link);
                without.relax_once();
                let change = RevertedLinks::between(&self.map, &without);
                let within_with = since(made_at).filter(|&r| within_now[r]).count();
                let within_without = since(made_at)
                    .filter(|&r| {
                        let (frame, m) = self.beyond_drift[r];
                        match &routes[r] {
                            Some(route) if change.keeps(&without, route, frame, m) => {
                                let within = self.route_within(&without, route, frame, m);
                                debug_assert_eq!(within, self.within_bound(&without, frame, m), "kept route of {r}");
                                within
                            }
                            _ => self.within_bound(&without, frame, m),
                        }
                    })
                    .count();
                let gain = within_without.saturating_sub(within_with);
                if gain >= needed && best.is_none_or(|(g, l)| gain > g || (gain == g && link < l)) {
                    best = Some((gain, link));
                }
            }
            let Some((gain, link)) = best else { break };
            let (from_exp, to_exp) = (self.map.links()[link].from, self.map.links()[link].to);
            revert_closure(&self.closures_made, &mut self.map, link);
            self.map.relax_once();
            events.push(SlamEvent::LoopClosureUndone { map: index, from_exp, to_exp, contradictions: gain });
        }
    }

    /// [`within_bound`](Self::within_bound) along a known shortest path.
    fn route_within(&self, map: &ExperienceMap, route: &AuditRoute, frame: usize, m: ExperienceId) -> bool {
        let offset = map.frame_anchors()[frame].offset;
        let drift = self.verifier.drift_along(map, route.from, offset, m, route.steps.clone());
        self.verifier.drift_within(&drift)
    }

    /// Whether `map` puts a sequence that completed at recorded frame `frame` on experience `m` within
    /// the drift bound, judged from that frame's pose.
    fn within_bound(&self, map: &ExperienceMap, frame: usize, m: ExperienceId) -> bool {
        let Some(&FrameAnchor { experience: Some(from), offset }) = map.frame_anchors().get(frame) else { return false };
        self.verifier.drift_from(map, from, offset, m).is_some_and(|d| self.verifier.drift_within(&d))
    }

    fn report_rejection(
        &self,
        index: usize,
        rejected: Vec<(ExperienceId, usize, RejectionReason)>,
        events: &mut Vec<SlamEvent>,
    ) {
        for (to_exp, sequence_length, reason) in rejected {
            let from_exp = self.map.current().unwrap_or(to_exp);
            let drift = None;
            events.push(SlamEvent::LoopClosureRejected { map: index, from_exp, to_exp, sequence_length, reason, drift });
        }
    }
}

/// Undoes loop closure `link` of `map` with the rides it led to, up to the next closure still in the
/// map ([`ExperienceMap::revert_closure`]); `closures_made` holds when each closure was made (the link
/// alone is undone for one it does not hold: a map saved before it kept these records).
/// The shortest path from a rejected sequence's experience to the experience its frame was at, in the
/// map the audit starts a round from.
struct AuditRoute {
    /// The frame's experience.
    from: ExperienceId,
    length_um: u64,
    /// Links from `from` back to the sequence's experience.
    links: Vec<usize>,
    /// Their displacements in the direction of travel ([`ExperienceMap::route_steps`]).
    steps: Vec<crate::dataset::Pose2>,
}

impl AuditRoute {
    fn new(map: &ExperienceMap, frame: usize, m: ExperienceId) -> Option<AuditRoute> {
        let from = map.frame_anchors().get(frame)?.experience?;
        let (length_um, links) = map.shortest_route(m, from)?;
        let steps = map.route_steps(&links, from);
        Some(AuditRoute { from, length_um, links, steps })
    }
}

/// What reverting a closure changed in the map's links, to tell which shortest paths it leaves as they
/// were: it only deactivates links and appends dead-reckoned ones.
struct RevertedLinks {
    /// Per link of the map before: whether the revert deactivated it.
    removed: Vec<bool>,
    /// The appended links' shortest length (µm) and the distance from the nearest of their ends to each
    /// experience in the map before (µm); none appended: no distances.
    added: Option<(u64, Vec<u64>)>,
}

impl RevertedLinks {
    fn between(before: &ExperienceMap, after: &ExperienceMap) -> RevertedLinks {
        let (old, new) = (before.links(), after.links());
        let removed = old.iter().zip(new).map(|(a, b)| a.active && !b.active).collect();
        let appended: Vec<&Link> = new[old.len()..].iter().filter(|l| l.active).collect();
        let added = (!appended.is_empty()).then(|| {
            let ends: Vec<ExperienceId> = appended.iter().flat_map(|l| [l.from, l.to]).collect();
            (appended.iter().map(|l| l.length_um()).min().unwrap_or(0), before.distances_um_from(&ends))
        });
        RevertedLinks { removed, added }
    }

    /// True when `route` (shortest in the map before) is still the shortest path the map after gives for
    /// the sequence at `frame` on `m`, link for link. It is if the frame keeps its experience, no link of
    /// the route was deactivated, and every path through an appended link is strictly longer: such a
    /// path runs from `m` to an appended link's end and from one to the frame's experience over links
    /// of the map before, so it is at least those two distances plus the shortest appended link. The
    /// search's choice among paths of one length is then unchanged too: no node of the route can be
    /// reached as early through an appended link, and deactivating links only takes rivals away.
    fn keeps(&self, after: &ExperienceMap, route: &AuditRoute, frame: usize, m: ExperienceId) -> bool {
        after.frame_anchors()[frame].experience == Some(route.from)
            && !route.links.iter().any(|&l| self.removed[l])
            && self.added.as_ref().is_none_or(|(shortest, reach)| {
                reach[m.index()].saturating_add(*shortest).saturating_add(reach[route.from.index()]) > route.length_um
            })
    }
}

/// [`MapHypothesis::closures_behind`] in `map`, whose closures `closures_made` records.
fn closures_behind_in(
    map: &ExperienceMap,
    closures_made: &std::collections::BTreeMap<usize, (usize, usize)>,
    from: ExperienceId,
    to: ExperienceId,
) -> std::collections::BTreeSet<usize> {
    let links = map.links();
    let mut behind = std::collections::BTreeSet::new();
    for l in map.links_between(from, to, f64::INFINITY).unwrap_or_default() {
        if links[l].loop_closure {
            behind.insert(l);
        } else if let Some((&closure, &(_, before))) = closures_made.range(..l).next_back() {
            if links[l].from.index() < before || links[l].to.index() < before {
                behind.insert(closure);
            }
        }
    }
    behind
}

fn revert_closure(
    closures_made: &std::collections::BTreeMap<usize, (usize, usize)>,
    map: &mut ExperienceMap,
    link: usize,
) {
    let Some(&(frame, experiences_before)) = closures_made.get(&link) else {
        map.undo_link(link);
        return;
    };
    let next = closures_made.range(link + 1..).find(|(&l, _)| map.links()[l].active);
    let until = next.map(|(&l, &(f, _))| (f, l));
    map.revert_closure(link, frame, experiences_before, until);
}

/// The experience map layer of the pipeline: one map, or k hypotheses with ranking and replacement.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ExperienceMaps {
    config: MultiEmConfig,
    hypotheses: Vec<MapHypothesis>,
    best: usize,
    last_ranking_s: Option<f64>,
}

impl ExperienceMaps {
    /// One map (multi-EM off) or `map_count` hypotheses.
    pub fn new(
        map_config: &ExperienceMapConfig,
        closure_config: &LoopClosureConfig,
        config: &MultiEmConfig,
        grid: PoseCellGrid,
    ) -> Result<Self, SlamError> {
        config.validate("multi_em")?;
        let probabilities = if config.enabled { config.acceptance_probabilities.clone() } else { vec![1.0] };
        let hypotheses = probabilities
            .iter()
            .enumerate()
            .map(|(k, &p)| {
                let seed = config.seed.wrapping_add((k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
                MapHypothesis::new(map_config, closure_config, grid, p, seed)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { config: config.clone(), hypotheses, best: 0, last_ranking_s: None })
    }

    /// Checks deserialised maps (see [`ExperienceMap::check_state`]). Returns what is wrong.
    pub fn check_state(&self, view_count: usize) -> Result<(), String> {
        if self.hypotheses.is_empty() || self.best >= self.hypotheses.len() {
            return Err("no map, or the best map index is out of range".into());
        }
        let expected = if self.config.enabled { self.config.map_count } else { 1 };
        if self.hypotheses.len() != expected {
            return Err(format!("{} maps, the config asks for {expected}", self.hypotheses.len()));
        }
        for (k, h) in self.hypotheses.iter().enumerate() {
            h.map.check_state(view_count).map_err(|m| format!("map {k}: {m}"))?;
            h.verifier.check_pending(h.map.experiences().len()).map_err(|m| format!("map {k}: {m}"))?;
            let links = h.map.links().len();
            let named = h.closures_made.keys().chain(&h.provisional).chain(h.contradictions.keys());
            let named = named.chain(h.rests_on.iter().flat_map(|(l, on)| std::iter::once(l).chain(on)));
            if let Some(l) = named.copied().find(|&l| l >= links) {
                return Err(format!("map {k}: a loop closure record names link {l} of {links}"));
            }
            let (frames, experiences) = (h.map.frame_anchors().len(), h.map.experiences().len());
            if let Some(&(f, e)) = h.beyond_drift.iter().find(|&&(f, e)| f >= frames || e.index() >= experiences) {
                return Err(format!(
                    "map {k}: a rejected sequence names frame {f} of {frames} or experience {e} of {experiences}"
                ));
            }
        }
        Ok(())
    }

    /// All hypotheses (one when multi-EM is off).
    pub fn hypotheses(&self) -> &[MapHypothesis] {
        &self.hypotheses
    }

    /// Index of the best ranked map (the one whose estimate is reported).
    pub fn best_index(&self) -> usize {
        self.best
    }

    /// The best ranked map.
    pub fn best(&self) -> &ExperienceMap {
        &self.hypotheses[self.best].map
    }

    /// The end of the run for every map (see [`MapHypothesis::finish`]).
    pub fn finish(&mut self, events: &mut Vec<SlamEvent>) {
        for (k, hypothesis) in self.hypotheses.iter_mut().enumerate() {
            hypothesis.finish(k, events);
        }
    }

    /// One frame for every map, then a ranking when one is due.
    pub fn step(&mut self, input: &MapInput, events: &mut Vec<SlamEvent>) {
        let best = self.best;
        for (k, hypothesis) in self.hypotheses.iter_mut().enumerate() {
            hypothesis.step(k, input, k == best, events);
        }
        if self.hypotheses.len() < 2 {
            return;
        }
        match self.last_ranking_s {
            None => self.last_ranking_s = Some(input.time_s),
            Some(last) if input.time_s - last >= self.config.ranking_interval_s => {
                self.last_ranking_s = Some(input.time_s);
                self.rank(events);
            }
            Some(_) => {}
        }
    }

    /// Mean position (eq. 1) of the experiences of all maps that match `view_id` at `packet`, in
    /// metres, and how many maps contributed.
    pub fn mean_position_m(&self, view_id: ViewId, packet: &PacketCentre) -> Option<([f64; 2], usize)> {
        let mut sum = [0.0, 0.0];
        let mut n = 0;
        for h in &self.hypotheses {
            if let Some(id) = h.map.find_match(view_id, packet) {
                let p = h.map.experience(id).pose;
                sum[0] += p.x_m;
                sum[1] += p.y_m;
                n += 1;
            }
        }
        (n > 0).then(|| ([sum[0] / n as f64, sum[1] / n as f64], n))
    }

    /// Aberration Δ(ēm, em_k) of map `k` (eq. 3), metres.
    pub fn aberration_m(&self, k: usize) -> f64 {
        let experiences = self.hypotheses[k].map.experiences();
        let total = experiences.len();
        let n = self.config.ranked_experiences.min(total);
        if n == 0 {
            return 0.0;
        }
        let mut sum = 0.0;
        for (i, e) in experiences.iter().enumerate().skip(total - n) {
            let weight = (total - i) as f64;
            let (mean, _) = self.mean_position_m(e.view_id, &e.pose_cell).unwrap_or(([e.pose.x_m, e.pose.y_m], 1));
            sum += weight * (mean[0] - e.pose.x_m).hypot(mean[1] - e.pose.y_m);
        }
        sum / n as f64
    }

    /// Ranks the maps, rates the worst, replaces a map rated worst often enough by a copy of the best.
    fn rank(&mut self, events: &mut Vec<SlamEvent>) {
        let aberrations: Vec<f64> = (0..self.hypotheses.len()).map(|k| self.aberration_m(k)).collect();
        for (h, &a) in self.hypotheses.iter_mut().zip(&aberrations) {
            h.aberration_m = a;
        }
        // Lowest index wins ties, for both best and worst.
        let best = (0..aberrations.len()).fold(0, |b, k| if aberrations[k] < aberrations[b] { k } else { b });
        let worst = (0..aberrations.len()).fold(0, |w, k| if aberrations[k] > aberrations[w] { k } else { w });
        self.best = best;
        if aberrations[worst] <= aberrations[best] + 1e-9 {
            return; // All maps agree: nobody is worse.
        }
        let h = &mut self.hypotheses[worst];
        h.worst_ratings += 1;
        if h.worst_ratings >= self.config.worst_ratings_before_replacement {
            let copy = self.hypotheses[best].clone();
            let h = &mut self.hypotheses[worst];
            h.map = copy.map;
            h.verifier = copy.verifier;
            // What refers to the map's links goes with it.
            h.contradictions = copy.contradictions;
            h.provisional = copy.provisional;
            h.rests_on = copy.rests_on;
            h.closures_made = copy.closures_made;
            h.beyond_drift = copy.beyond_drift;
            h.worst_ratings = 0;
            h.aberration_m = copy.aberration_m;
            events.push(SlamEvent::MapReplaced { replaced: worst, by: best });
        }
    }
}

#[cfg(test)]
mod tests;
