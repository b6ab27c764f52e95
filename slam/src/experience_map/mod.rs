//! The experience map: a graph of experiences, each a (pose cell centre, local view) pair placed in a
//! planar map frame, joined by links that carry the odometric displacement between them (Milford &
//! Wyeth's experience map as used by OpenRatSLAM; the humanoid seed §1.1 summarises it).
//!
//! An experience is created when the combination of the current view and the pose cell packet is new
//! (no experience of that view lies within `match_threshold_cells` of the packet). Travelling to an
//! existing experience adds a link if there is none; a link that closes a loop leaves the graph
//! inconsistent, and graph relaxation spreads the inconsistency over the loop: by default exactly, to
//! the poses where RatSLAM's correction comes to rest ([`solver`]), or by OpenRatSLAM's passes
//! ([`Relaxation::Passes`]). The robot's pose is the current experience's pose composed with the
//! odometry since the robot arrived there.
//!
//! This module is the graph and its primitives; which match counts as a loop closure, and when one is
//! accepted, is decided by [`loop_closure`] and [`multi_hypothesis`].

pub mod loop_closure;
pub mod multi_hypothesis;
mod relaxation;
mod routes;
pub mod solver;

use serde::{Deserialize, Serialize};

use crate::dataset::Pose2;
use crate::error::SlamError;
use crate::eval::trig;
use crate::ids::{ExperienceId, ViewId};
use crate::pose_cells::{wrapped_difference_cells, PacketCentre};
use echoslam_numerics::wrap_angle_rad;
use relaxation::RelaxScratch;
use routes::SearchScratch;
use solver::TreeSolver;

mod config;
pub use config::{ExperienceMapConfig, Relaxation};

/// Grid geometry the map needs to compare pose cell centres (wrap-around in all three axes).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseCellGrid {
    /// Cells along x and along y.
    pub dim_xy: usize,
    /// Cells along θ.
    pub dim_theta: usize,
}

impl PoseCellGrid {
    /// Distance between two pose cell centres in cells, √(Δx² + Δy² + Δθ²) with wrap-around.
    pub fn distance_cells(&self, a: &PacketCentre, b: &PacketCentre) -> f64 {
        let dx = wrapped_difference_cells(a.x_cells, b.x_cells, self.dim_xy);
        let dy = wrapped_difference_cells(a.y_cells, b.y_cells, self.dim_xy);
        let dt = wrapped_difference_cells(a.theta_cells, b.theta_cells, self.dim_theta);
        (dx * dx + dy * dy + dt * dt).sqrt()
    }
}

/// One experience: a place as the robot experienced it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Experience {
    /// Pose in the map frame (metres, radians); moved by relaxation.
    pub pose: Pose2,
    /// The local view (template) id seen here.
    pub view_id: ViewId,
    /// The pose cell packet centre when the experience was created.
    pub pose_cell: PacketCentre,
    /// Time of creation, in seconds of the run.
    pub time_s: f64,
    /// Indices (into [`ExperienceMap::links`]) of the links leaving this experience.
    pub links_out: Vec<usize>,
    /// Indices of the links arriving here.
    pub links_in: Vec<usize>,
}

/// A directed link: the odometric displacement from one experience to another, in the from-experience
/// frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Link {
    /// The experience the link leaves.
    pub from: ExperienceId,
    /// The experience it arrives at.
    pub to: ExperienceId,
    /// Forward displacement in the from-experience frame, metres.
    pub dx_m: f64,
    /// Leftward displacement in the from-experience frame, metres.
    pub dy_m: f64,
    /// Heading change, radians in (−π, π].
    pub dyaw_rad: f64,
    /// Travel time, seconds.
    pub dt_s: f64,
    /// True for a loop closure link (it joins the current trajectory to an old one).
    pub loop_closure: bool,
    /// False once the link was undone (later evidence contradicted it): it stays in the list, so link
    /// indices keep their meaning, but constrains nothing and joins nothing.
    #[serde(default = "link_is_active")]
    pub active: bool,
    /// Uncertainty of the link in the least-squares solve, as a variance relative to one odometry link
    /// between successive experiences (1; dimensionless): a loop closure whose relative pose is well
    /// known takes less, so the map bends to it. OpenRatSLAM's passes weigh every link alike.
    #[serde(default = "unit_variance")]
    pub variance: f64,
}

impl Link {
    /// Length of the link's displacement in whole micrometres: the shortest-path searches add these, so
    /// their order is total and their sums exact.
    pub fn length_um(&self) -> u64 {
        (self.dx_m.hypot(self.dy_m) * 1e6).round() as u64
    }
}

fn link_is_active() -> bool {
    true
}

fn unit_variance() -> f64 {
    1.0
}

/// Where one frame lies in the map: the experience the robot was at and the odometry since it arrived
/// there, in that experience's frame. As relaxation moves the experience, the frame moves with it, so
/// the frames of the final map are the whole trajectory as the finished map places it (RadarSLAM
/// Fig. 5 and Table I compare the experience map, not the online estimate).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameAnchor {
    /// The current experience at the frame (none before the first one).
    pub experience: Option<ExperienceId>,
    /// Odometry since that experience (before the first experience: since the start), metres/radians.
    pub offset: Pose2,
}

/// The experience map (see the module documentation).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ExperienceMap {
    config: ExperienceMapConfig,
    grid: PoseCellGrid,
    experiences: Vec<Experience>,
    links: Vec<Link>,
    /// Experiences of each view id.
    by_view: Vec<Vec<ExperienceId>>,
    current: Option<ExperienceId>,
    /// Odometry since the robot was at the current experience, in that experience's frame.
    odometry_since: Pose2,
    /// Time the robot was at the current experience.
    current_time_s: f64,
    /// True while some link may be inconsistent (relaxation has work to do).
    needs_relaxation: bool,
    /// Where each recorded frame lies in the map: the experience it was at and the odometry since.
    #[serde(default)]
    frame_anchors: Vec<FrameAnchor>,
    /// Each recorded frame's odometry increment (body frame of the frame before), so that the frames
    /// of an undone ride on old experiences can be placed by dead reckoning ([`Self::revert_closure`]).
    #[serde(default)]
    frame_increments: Vec<Pose2>,
    /// Odometry integrated since the last recorded frame.
    #[serde(default)]
    increment_since_frame: Pose2,
    /// The experiences the robot was at most recently, oldest first (at most `own_trail_experiences`).
    #[serde(default)]
    recent_arrivals: std::collections::VecDeque<ExperienceId>,
    /// After a soft recognition, until the next relaxation: the experience the robot came from and the
    /// odometry since it, which place the robot once the map has moved.
    #[serde(skip)]
    reanchor: Option<(ExperienceId, Pose2)>,
    #[serde(skip)]
    scratch: SearchScratch,
    #[serde(skip)]
    relax_scratch: RelaxScratch,
    #[serde(skip)]
    tree_solver: TreeSolver,
    /// Each link's length as [`Link::length_um`] gives it, for the shortest-path searches (empty after
    /// loading a saved map: the searches then work it out per link).
    #[serde(skip)]
    link_lengths_um: Vec<u64>,
}

/// Which links a bounded search may follow.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Direction {
    /// Along links, from → to.
    Forward,
    /// Against links, to → from.
    Backward,
    /// Both ways.
    Either,
}

impl ExperienceMap {
    /// An empty map. `grid` is the pose cell geometry used to compare packet centres.
    pub fn new(config: &ExperienceMapConfig, grid: PoseCellGrid) -> Result<Self, SlamError> {
        config.validate("experience_map")?;
        Ok(Self {
            config: config.clone(),
            grid,
            experiences: Vec::new(),
            links: Vec::new(),
            by_view: Vec::new(),
            current: None,
            odometry_since: Pose2::default(),
            current_time_s: 0.0,
            needs_relaxation: false,
            frame_anchors: Vec::new(),
            frame_increments: Vec::new(),
            increment_since_frame: Pose2::default(),
            recent_arrivals: Default::default(),
            reanchor: None,
            scratch: SearchScratch::default(),
            relax_scratch: RelaxScratch::default(),
            tree_solver: TreeSolver::default(),
            link_lengths_um: Vec::new(),
        })
    }

    /// Checks a deserialised map: every index in range, poses finite, at most `view_count` views.
    /// Returns what is wrong.
    pub fn check_state(&self, view_count: usize) -> Result<(), String> {
        let n = self.experiences.len();
        if self.current.is_some_and(|c| c.index() >= n) {
            return Err("current experience out of range".into());
        }
        if self.by_view.len() > view_count {
            return Err(format!("experiences of {} views, but only {view_count} views exist", self.by_view.len()));
        }
        if self.by_view.iter().flatten().any(|&id| id.index() >= n) {
            return Err("view index refers to a missing experience".into());
        }
        if self.links.iter().any(|l| l.from.index() >= n || l.to.index() >= n) {
            return Err("a link refers to a missing experience".into());
        }
        if self.frame_anchors.iter().any(|a| a.experience.is_some_and(|e| e.index() >= n)) {
            return Err("a frame anchor refers to a missing experience".into());
        }
        if !self.frame_increments.is_empty() && self.frame_increments.len() != self.frame_anchors.len() {
            return Err(format!(
                "{} frame increments for {} frame anchors",
                self.frame_increments.len(),
                self.frame_anchors.len()
            ));
        }
        for (id, e) in self.experiences.iter().enumerate() {
            let p = e.pose;
            if !(p.x_m.is_finite() && p.y_m.is_finite() && p.yaw_rad.is_finite()) {
                return Err(format!("experience {id} has a non-finite pose"));
            }
            if e.links_out.iter().chain(&e.links_in).any(|&l| l >= self.links.len()) {
                return Err(format!("experience {id} refers to a missing link"));
            }
            if e.view_id.index() >= view_count {
                return Err(format!("experience {id} refers to missing view {}", e.view_id));
            }
        }
        Ok(())
    }

    /// The configuration.
    pub fn config(&self) -> &ExperienceMapConfig {
        &self.config
    }

    /// All experiences, by id.
    pub fn experiences(&self) -> &[Experience] {
        &self.experiences
    }

    /// Experience `id`; panics if it is not in this map, like slice indexing.
    pub fn experience(&self, id: ExperienceId) -> &Experience {
        &self.experiences[id.index()]
    }

    /// All links, in creation order.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// Number of experiences.
    pub fn len(&self) -> usize {
        self.experiences.len()
    }

    /// True when there is no experience yet.
    pub fn is_empty(&self) -> bool {
        self.experiences.is_empty()
    }

    /// The experience the robot is at (the last one it created or travelled to).
    pub fn current(&self) -> Option<ExperienceId> {
        self.current
    }

    /// Odometry since the robot was at the current experience, in that experience's frame.
    pub fn odometry_since_current(&self) -> Pose2 {
        self.odometry_since
    }

    /// Number of experiences of each view id (index = view id), RadarSLAM Fig. 7B's template sharing.
    pub fn experiences_per_view(&self) -> Vec<usize> {
        self.by_view.iter().map(Vec::len).collect()
    }

    /// The robot's pose in the map frame: current experience ⊕ odometry since (the odometry alone
    /// before the first experience).
    pub fn pose(&self) -> Pose2 {
        match self.current {
            Some(c) => self.experiences[c.index()].pose.compose(&self.odometry_since),
            None => self.odometry_since,
        }
    }

    /// Records where the robot is now (current experience and odometry since) as the next frame's
    /// anchor; call once per frame, after the map was updated.
    pub fn record_frame(&mut self) {
        self.frame_anchors.push(FrameAnchor { experience: self.current, offset: self.odometry_since });
        if self.frame_increments.len() + 1 == self.frame_anchors.len() {
            self.frame_increments.push(std::mem::take(&mut self.increment_since_frame));
        }
    }

    /// Undoes loop closure `link`, made at recorded frame `frame` when the map held `experiences_before`
    /// experiences, together with what the robot's rides on old experiences after it added, up to
    /// `until` (the recorded frame and link index of the next loop closure, if one was made since).
    /// Frames anchored to old experiences in that span are placed by dead reckoning from the robot's own
    /// experience before them; the links that joined the robot's own experiences to old ones there are
    /// undone, and each own experience the robot reached from an old one is joined by that dead
    /// reckoning instead; a robot still on the old experiences is put back on its own. So the map is as
    /// if the closure had never been made.
    pub fn revert_closure(
        &mut self,
        link: usize,
        frame: usize,
        experiences_before: usize,
        until: Option<(usize, usize)>,
    ) {
        self.undo_link(link);
        let n = self.frame_anchors.len();
        let (end_frame, end_link) = until.unwrap_or((n, self.links.len()));
        if frame == 0 || frame >= n || self.frame_increments.len() != n {
            return;
        }
        let old = |e: ExperienceId| e.index() < experiences_before;
        for l in link + 1..end_link.min(self.links.len()) {
            let k = &self.links[l];
            if !k.loop_closure && (old(k.from) || old(k.to)) {
                self.undo_link(l);
            }
        }
        let base = self.frame_anchors[frame - 1];
        let (mut own, mut reckoned) = (base.experience, base.offset);
        for k in frame..end_frame.min(n) {
            reckoned = reckoned.compose(&self.frame_increments[k]);
            let anchor = self.frame_anchors[k];
            match anchor.experience {
                Some(e) if !old(e) => {
                    if let Some(from) = own.filter(|&from| from != e && !self.linked(from, e)) {
                        let d = reckoned.compose(&anchor.offset.inverse());
                        self.push_dead_reckoned_link(from, e, d);
                    }
                    own = Some(e);
                    reckoned = anchor.offset;
                }
                _ => self.frame_anchors[k] = FrameAnchor { experience: own, offset: reckoned },
            }
        }
        // A robot still riding on the old experiences goes on from where dead reckoning puts it.
        if until.is_none() && self.current.is_some_and(old) && own.is_some() {
            self.current = own;
            self.odometry_since = reckoned.compose(&self.increment_since_frame);
        }
    }

    /// Adds an odometry link from `from` to `to` measuring `d` (unit variance), timed by the two
    /// experiences' times.
    fn push_dead_reckoned_link(&mut self, from: ExperienceId, to: ExperienceId, d: Pose2) {
        let dt_s = self.experiences[to.index()].time_s - self.experiences[from.index()].time_s;
        self.push_link_with(from, to, dt_s, false, Pose2 { yaw_rad: wrap_angle_rad(d.yaw_rad), ..d }, 1.0);
        self.needs_relaxation = true;
    }

    /// The anchor of every recorded frame, in order.
    pub fn frame_anchors(&self) -> &[FrameAnchor] {
        &self.frame_anchors
    }

    /// Every recorded frame's pose as the map places it now: its experience's (relaxed) pose ⊕ the
    /// odometry since (the odometry alone before the first experience), in the map frame.
    pub fn frame_poses(&self) -> Vec<Pose2> {
        self.frame_anchors
            .iter()
            .map(|a| match a.experience {
                Some(e) => self.experiences[e.index()].pose.compose(&a.offset),
                None => a.offset,
            })
            .collect()
    }

    /// Adds an odometry increment (body frame of the previous frame).
    pub fn integrate_odometry(&mut self, forward_m: f64, left_m: f64, turn_rad: f64) {
        let increment = Pose2 { x_m: forward_m, y_m: left_m, yaw_rad: turn_rad };
        self.odometry_since = self.odometry_since.compose(&increment);
        self.increment_since_frame = self.increment_since_frame.compose(&increment);
    }

    /// The experience of `view_id` whose pose cell centre is nearest the packet, if within the match
    /// threshold (ties: the lower id).
    pub fn find_match(&self, view_id: ViewId, packet: &PacketCentre) -> Option<ExperienceId> {
        let mut best: Option<(ExperienceId, f64)> = None;
        for &id in self.by_view.get(view_id.index())? {
            let d = self.grid.distance_cells(&self.experiences[id.index()].pose_cell, packet);
            if d <= self.config.match_threshold_cells && best.is_none_or(|(_, bd)| d < bd) {
                best = Some((id, d));
            }
        }
        best.map(|(id, _)| id)
    }

    /// Creates an experience at the robot's pose, linked from the current one by the odometry since,
    /// and makes it current. Returns its id.
    pub fn create_experience(&mut self, view_id: ViewId, packet: &PacketCentre, time_s: f64) -> ExperienceId {
        let id = ExperienceId::new(self.experiences.len());
        self.experiences.push(Experience {
            pose: self.pose(),
            view_id,
            pose_cell: *packet,
            time_s,
            links_out: Vec::new(),
            links_in: Vec::new(),
        });
        if self.by_view.len() <= view_id.index() {
            self.by_view.resize_with(view_id.index() + 1, Vec::new);
        }
        self.by_view[view_id.index()].push(id);
        if let Some(from) = self.current {
            // The new experience sits exactly where the link puts it: no inconsistency.
            self.push_link(from, id, time_s, false);
        }
        self.arrive(id, time_s);
        id
    }

    /// Travels to an existing experience: adds a link from the current one (by the odometry since) if
    /// there is none in either direction, and makes it current. Returns true when a link was added.
    pub fn travel_to(&mut self, id: ExperienceId, time_s: f64, loop_closure: bool) -> bool {
        let mut added = false;
        if let Some(from) = self.current {
            if from != id && !self.linked(from, id) {
                self.push_link(from, id, time_s, loop_closure);
                self.needs_relaxation = true;
                added = true;
            }
        }
        self.arrive(id, time_s);
        added
    }

    /// Travels to `id`, an experience near the robot: on the robot's own trail keeping its pose, otherwise
    /// as a recognition (see [`ExperienceMapConfig::own_trail_experiences`] and
    /// [`ExperienceMapConfig::recognition_variance`]). Returns true when a link was added.
    pub fn travel_locally(&mut self, id: ExperienceId, time_s: f64) -> bool {
        if !self.recent_arrivals.contains(&id) {
            let variance = self.config.recognition_variance;
            let Some(from) = self.current else { return self.travel_to(id, time_s, false) };
            if variance == 0.0 || from == id {
                return self.travel_to(id, time_s, false);
            }
            if self.linked(from, id) {
                let kept = self.offset_kept_on_arrival(id);
                self.arrive(id, time_s);
                self.odometry_since = kept;
                return false;
            }
            let odometry = self.odometry_since;
            self.push_link_with(from, id, time_s - self.current_time_s, false, odometry, variance);
            self.needs_relaxation = true;
            self.arrive(id, time_s);
            self.reanchor = Some((from, odometry));
            return true;
        }
        let Some(from) = self.current else {
            self.arrive(id, time_s);
            return false;
        };
        let offset = self.experiences[id.index()].pose.between(&self.pose());
        let added = from != id && !self.linked(from, id);
        if added {
            let displacement = self.experiences[from.index()].pose.between(&self.experiences[id.index()].pose);
            self.push_link_with(from, id, time_s - self.current_time_s, false, displacement, 1.0);
        }
        self.arrive(id, time_s);
        self.odometry_since = offset;
        added
    }

    /// The robot's pose in `id`'s frame after a recognition of `id`: the part of the map's offset that
    /// the arrival gains leave ([`ExperienceMapConfig::arrival_position_gain`]).
    fn offset_kept_on_arrival(&self, id: ExperienceId) -> Pose2 {
        let offset = self.experiences[id.index()].pose.between(&self.pose());
        let (keep_xy, keep_yaw) = (1.0 - self.config.arrival_position_gain, 1.0 - self.config.arrival_heading_gain);
        Pose2 { x_m: keep_xy * offset.x_m, y_m: keep_xy * offset.y_m, yaw_rad: keep_yaw * offset.yaw_rad }
    }

    /// Closes a loop at experience `id` with a measured relative pose: the robot stands at `offset` in
    /// `id`'s frame (metres, radians), known to within `variance` (relative to one odometry link; > 0).
    /// The link from the current experience carries the odometry since composed with the inverse of
    /// `offset`, and the robot stays at `offset` from `id`. Returns false (and changes nothing) when the
    /// two are already linked, or there is no current experience, or `variance` is not positive.
    pub fn close_loop(&mut self, id: ExperienceId, time_s: f64, offset: Pose2, variance: f64) -> bool {
        let Some(from) = self.current else { return false };
        if from == id || self.linked(from, id) || !(variance > 0.0 && variance.is_finite()) {
            return false;
        }
        let displacement = self.odometry_since.compose(&offset.inverse());
        self.push_link_with(from, id, time_s - self.current_time_s, true, displacement, variance);
        self.needs_relaxation = true;
        self.arrive(id, time_s);
        self.odometry_since = offset;
        true
    }

    fn arrive(&mut self, id: ExperienceId, time_s: f64) {
        if self.current != Some(id) && self.config.own_trail_experiences > 0 {
            if self.recent_arrivals.len() >= self.config.own_trail_experiences {
                self.recent_arrivals.pop_front();
            }
            self.recent_arrivals.push_back(id);
        }
        self.current = Some(id);
        self.odometry_since = Pose2::default();
        self.current_time_s = time_s;
    }

    fn push_link(&mut self, from: ExperienceId, to: ExperienceId, time_s: f64, loop_closure: bool) {
        self.push_link_with(from, to, time_s - self.current_time_s, loop_closure, self.odometry_since, 1.0);
    }

    /// Adds a link from `from` to `to` measuring `d`, `dt_s` seconds long.
    fn push_link_with(
        &mut self,
        from: ExperienceId,
        to: ExperienceId,
        dt_s: f64,
        loop_closure: bool,
        d: Pose2,
        variance: f64,
    ) {
        let index = self.links.len();
        self.links.push(Link {
            from,
            to,
            dx_m: d.x_m,
            dy_m: d.y_m,
            dyaw_rad: d.yaw_rad,
            dt_s,
            loop_closure,
            active: true,
            variance,
        });
        if self.link_lengths_um.len() == index {
            self.link_lengths_um.push(self.links[index].length_um());
        }
        self.experiences[from.index()].links_out.push(index);
        self.experiences[to.index()].links_in.push(index);
    }

    /// Undoes link `index`: it no longer constrains the map nor joins its experiences (searches, the
    /// solve and the passes skip it), and the map is relaxed again without it at the next step.
    pub fn undo_link(&mut self, index: usize) {
        let Some(link) = self.links.get_mut(index) else { return };
        if !link.active {
            return;
        }
        link.active = false;
        let (from, to) = (link.from, link.to);
        self.experiences[from.index()].links_out.retain(|&l| l != index);
        self.experiences[to.index()].links_in.retain(|&l| l != index);
        // Both relaxations take their links in again from the start.
        self.tree_solver = TreeSolver::default();
        self.relax_scratch = RelaxScratch::default();
        self.needs_relaxation = true;
    }

    /// True when the map places the robot within the local match tolerances of experience `id`.
    pub fn near(&self, id: ExperienceId) -> bool {
        let offset = self.offset_to(id);
        offset.x_m.hypot(offset.y_m) <= self.config.local_match_tolerance_m
            && offset.yaw_rad.abs().to_degrees() <= self.config.local_match_tolerance_deg
    }

    /// Where experience `id` lies seen from the robot's pose in the map (its frame): the correction a
    /// link from here to `id` would ask of the map, metres and radians.
    pub fn offset_to(&self, id: ExperienceId) -> Pose2 {
        self.pose().between(&self.experiences[id.index()].pose)
    }

}

#[cfg(test)]
mod tests;
