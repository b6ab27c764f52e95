//! Graph relaxation: OpenRatSLAM's passes on dense copies of the poses and links, and the entry to the
//! exact least-squares solve ([`super::solver`]).

use super::*;

/// Dense copies of the poses and links that relaxation works on.
#[derive(Clone, Debug, Default)]
pub(super) struct RelaxScratch {
    /// (x, y) of every experience, m.
    xy: Vec<[f64; 2]>,
    /// Heading of every experience, rad.
    yaw: Vec<f64>,
    /// Positions and headings at the start of the current pass.
    start_xy: Vec<[f64; 2]>,
    start_yaw: Vec<f64>,
    /// Headings at the end of the current pass (`yaw` may already hold the next pass's).
    done_yaw: Vec<f64>,
    links: Vec<RelaxLink>,
    /// Where each chain of links starts (a chain's links each start at the previous one's end, so the
    /// pose a link starts from is carried in registers), then the number of links.
    pub(super) chains: Vec<u32>,
    /// Per link, its start's heading in the pass (rad), and that heading's sin and cos.
    headings: Vec<f64>,
    sin: Vec<f64>,
    cos: Vec<f64>,
    /// Map links taken into `links` so far (undone ones are skipped).
    taken: usize,
}

/// A link's end points and displacement, as relaxation reads it.
#[derive(Clone, Copy, Debug)]
struct RelaxLink {
    from: u32,
    to: u32,
    dx_m: f64,
    dy_m: f64,
    dyaw_rad: f64,
}

impl ExperienceMap {
    /// Graph relaxation (OpenRatSLAM's experience map correction): for every link, the position and
    /// heading the link predicts for its to-experience are compared with where it is, and both ends
    /// move by `correction` × the error in opposite directions. Runs up to `relaxation_iterations`
    /// passes, stopping early once a pass moves no experience by `relaxation_tolerance_m`. Returns the
    /// largest move of an experience in the last pass (metres or radians; 0 when nothing needed
    /// relaxing).
    pub fn relax(&mut self) -> f64 {
        let moved = match self.config.relaxation {
            Relaxation::Passes => self.relax_passes(self.config.relaxation_iterations),
            Relaxation::LeastSquares => self.relax_exactly(),
        };
        self.place_reanchored_robot();
        moved
    }

    /// After a soft recognition, the robot is where the relaxed map's odometry puts it.
    fn place_reanchored_robot(&mut self) {
        if let (Some((from, odometry)), Some(current)) = (self.reanchor.take(), self.current) {
            let robot = self.experiences[from.index()].pose.compose(&odometry);
            self.odometry_since = self.experiences[current.index()].pose.between(&robot);
        }
    }

    /// [`relax`](Self::relax) for a map that gains no loop link soon (a trial copy that is judged and
    /// dropped, the map at the end of a run): where it costs less, the least-squares solve finds the
    /// loop links' multipliers by conjugate gradients instead of factoring (see [`solver`]),
    /// and the poses agree with `relax`'s to within its tolerance, not bit for bit. A later `relax`
    /// makes the factor then.
    pub fn relax_once(&mut self) -> f64 {
        if self.config.relaxation == Relaxation::Passes {
            return self.relax();
        }
        let moved = self.solve_least_squares(true);
        self.place_reanchored_robot();
        moved
    }

    /// Moves the map to the least-squares poses ([`Relaxation::LeastSquares`]) if a loop link came since
    /// the last solve. Returns the largest move of an experience (metres or radians; 0 when nothing
    /// needed relaxing).
    pub fn relax_exactly(&mut self) -> f64 {
        self.solve_least_squares(false)
    }

    /// The least-squares solve if a loop link came since the last one: [`TreeSolver::solve`], or with
    /// `once` [`TreeSolver::solve_once`].
    fn solve_least_squares(&mut self, once: bool) -> f64 {
        if !self.needs_relaxation {
            return 0.0;
        }
        self.needs_relaxation = false;
        let c = &self.config;
        self.tree_solver.link_variance = [c.link_variance, c.link_variance_per_m, c.link_variance_per_rad];
        if once {
            self.tree_solver.solve_once(&mut self.experiences, &self.links)
        } else {
            self.tree_solver.solve(&mut self.experiences, &self.links)
        }
    }

    /// Like [`relax`](Self::relax) with an explicit number of passes.
    pub fn relax_passes(&mut self, passes: usize) -> f64 {
        if !self.needs_relaxation {
            return 0.0;
        }
        let c = self.config.correction;
        let tolerance = self.config.relaxation_tolerance_m;
        // The passes run on dense copies (positions 16 B, headings 8 B and links 32 B each, against 120 B
        // and 56 B in the map's own records), which keep a pass in cache. Links are only ever appended, so
        // the compact list grows with the map.
        let RelaxScratch { xy, yaw, start_xy, start_yaw, done_yaw, links, chains, headings, sin, cos, taken } =
            &mut self.relax_scratch;
        let known = links.len();
        let map_links = &self.links[*taken..];
        *taken = self.links.len();
        links.extend(map_links.iter().filter(|l| l.active).map(|l| RelaxLink {
            from: l.from.index() as u32,
            to: l.to.index() as u32,
            dx_m: l.dx_m,
            dy_m: l.dy_m,
            dyaw_rad: l.dyaw_rad,
        }));
        // A chain ends where the next link does not start at the previous one's end.
        chains.pop();
        for i in known..links.len() {
            if i == 0 || links[i].from != links[i - 1].to {
                chains.push(i as u32);
            }
        }
        chains.push(links.len() as u32);
        xy.clear();
        xy.extend(self.experiences.iter().map(|e| [e.pose.x_m, e.pose.y_m]));
        yaw.clear();
        yaw.extend(self.experiences.iter().map(|e| e.pose.yaw_rad));
        for buffer in [&mut *headings, &mut *sin, &mut *cos] {
            buffer.resize(links.len(), 0.0);
        }
        for buffer in [&mut *start_yaw, &mut *done_yaw] {
            buffer.resize(yaw.len(), 0.0);
        }
        start_xy.resize(xy.len(), [0.0; 2]);
        // Slices from here on: the loops then keep their bounds in registers.
        let (xy, yaw, start_xy) = (&mut xy[..], &mut yaw[..], &mut start_xy[..]);
        let (start_yaw, done_yaw) = (&mut start_yaw[..], &mut done_yaw[..]);
        let (links, headings, sin, cos) = (&links[..], &mut headings[..], &mut sin[..], &mut cos[..]);
        // A pass updates link after link, each update reading what the ones before it wrote. A heading's
        // update reads headings only, so the headings of a pass are updated first, each link's start
        // heading kept; their sines and cosines are taken all at once (vectorised); the positions follow.
        // The headings of the next pass are updated in the same loop as this pass's positions: two short
        // independent chains side by side, in place of one long one through sin/cos. Every value is
        // computed exactly as in one pass updating a link's position and heading together.
        let mut moved = 0.0;
        if passes > 0 {
            start_xy.copy_from_slice(xy);
            start_yaw.copy_from_slice(yaw);
            for run in chains.windows(2).map(|w| w[0] as usize..w[1] as usize) {
                let (links, headings) = (&links[run.clone()], &mut headings[run]);
                let mut from = yaw[links[0].from as usize];
                for (link, heading) in links.iter().zip(headings) {
                    *heading = from;
                    from = relax_heading(link, from, yaw, c);
                }
            }
        }
        for pass in 0..passes {
            trig::sin_cos_batch(headings, sin, cos);
            done_yaw.copy_from_slice(yaw);
            let speculate = pass + 1 < passes;
            for run in chains.windows(2).map(|w| w[0] as usize..w[1] as usize) {
                let (links, sin, cos) = (&links[run.clone()], &sin[run.clone()], &cos[run.clone()]);
                let mut from_xy = xy[links[0].from as usize];
                if speculate {
                    let headings = &mut headings[run];
                    let mut from_yaw = yaw[links[0].from as usize];
                    for (((link, &s), &co), heading) in links.iter().zip(sin).zip(cos).zip(headings) {
                        from_xy = relax_position(link, from_xy, xy, s, co, c);
                        *heading = from_yaw;
                        from_yaw = relax_heading(link, from_yaw, yaw, c);
                    }
                } else {
                    for ((link, &s), &co) in links.iter().zip(sin).zip(cos) {
                        from_xy = relax_position(link, from_xy, xy, s, co, c);
                    }
                }
            }
            // Converged when no experience moved by the tolerance over the whole pass. (A link's own
            // error is no test: on a loop with inconsistent odometry it never vanishes, the corrections
            // of an experience's links balance instead.)
            // The same sweep leaves this pass's end as the next one's start.
            moved = largest_move_and_restart(start_xy, xy, start_yaw, done_yaw);
            if moved < tolerance {
                // The next pass's headings are dropped with it.
                yaw.copy_from_slice(done_yaw);
                self.needs_relaxation = false;
                break;
            }
        }
        for ((e, p), &yaw) in self.experiences.iter_mut().zip(xy.iter()).zip(yaw.iter()) {
            e.pose = Pose2 { x_m: p[0], y_m: p[1], yaw_rad: yaw };
        }
        moved
    }

    /// Sum over all links of the squared position error the link sees (m²): zero on a consistent graph.
    pub fn link_error_m2(&self) -> f64 {
        self.links
            .iter()
            .map(|link| {
                let from = self.experiences[link.from.index()].pose;
                let to = self.experiences[link.to.index()].pose;
                let p = from.compose(&Pose2 { x_m: link.dx_m, y_m: link.dy_m, yaw_rad: link.dyaw_rad });
                (to.x_m - p.x_m).powi(2) + (to.y_m - p.y_m).powi(2)
            })
            .sum()
    }
}

/// The largest change of an experience over a pass, from `start_*` to the pass's end (`xy`, `yaw`): max
/// over experiences of the largest of |Δx|, |Δy| (m) and |wrapped Δyaw| (rad), NaN differences skipped, 0
/// for none. The same sweep then copies the end into `start_*`, the next pass's start. Four running
/// maxima side by side (a maximum does not depend on the order taken) and the wrap without branches,
/// |wrap(d)| = |d| up to π and 2π − |d| up to 2π (both exact), so that the loop vectorises; a block of
/// four with a difference beyond 2π, or a NaN one, is made again through [`wrap_angle_rad`].
pub(super) fn largest_move_and_restart(start_xy: &mut [[f64; 2]], xy: &[[f64; 2]], start_yaw: &mut [f64], yaw: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        return unsafe { largest_move_and_restart_avx2(start_xy, xy, start_yaw, yaw) };
    }
    largest_move_and_restart_portable(start_xy, xy, start_yaw, yaw)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn largest_move_and_restart_avx2(start_xy: &mut [[f64; 2]], xy: &[[f64; 2]], start_yaw: &mut [f64], yaw: &[f64]) -> f64 {
    largest_move_and_restart_portable(start_xy, xy, start_yaw, yaw)
}

#[inline(always)]
fn largest_move_and_restart_portable(
    start_xy: &mut [[f64; 2]],
    xy: &[[f64; 2]],
    start_yaw: &mut [f64],
    yaw: &[f64],
) -> f64 {
    use std::f64::consts::{PI, TAU};
    let n = xy.len().min(start_xy.len()).min(start_yaw.len()).min(yaw.len());
    let (start_xy, xy, start_yaw, yaw) = (&mut start_xy[..n], &xy[..n], &mut start_yaw[..n], &yaw[..n]);
    let larger = |m: f64, d: f64| if d > m { d } else { m };
    let position = |s: [f64; 2], p: [f64; 2]| (p[0] - s[0]).abs().max((p[1] - s[1]).abs());
    let exact = |s: [f64; 2], p: [f64; 2], sy: f64, y: f64| position(s, p).max(wrap_angle_rad(y - sy).abs());
    const LANES: usize = 4;
    let mut lanes = [0.0f64; LANES];
    let blocks = start_xy
        .chunks_exact_mut(LANES)
        .zip(xy.chunks_exact(LANES))
        .zip(start_yaw.chunks_exact_mut(LANES).zip(yaw.chunks_exact(LANES)));
    for ((start_xy, xy), (start_yaw, yaw)) in blocks {
        let (start_xy, xy): (&mut [[f64; 2]; LANES], &[[f64; 2]; LANES]) =
            (start_xy.try_into().expect("a block"), xy.try_into().expect("a block"));
        let (start_yaw, yaw): (&mut [f64; LANES], &[f64; LANES]) =
            (start_yaw.try_into().expect("a block"), yaw.try_into().expect("a block"));
        let mut moves = [0.0f64; LANES];
        let mut beyond_a_turn = false;
        for j in 0..LANES {
            let turn = (yaw[j] - start_yaw[j]).abs();
            beyond_a_turn |= !(turn <= TAU);
            moves[j] = position(start_xy[j], xy[j]).max(if turn <= PI { turn } else { TAU - turn });
        }
        if beyond_a_turn {
            for j in 0..LANES {
                moves[j] = exact(start_xy[j], xy[j], start_yaw[j], yaw[j]);
            }
        }
        for j in 0..LANES {
            lanes[j] = larger(lanes[j], moves[j]);
        }
        *start_xy = *xy;
        *start_yaw = *yaw;
    }
    let mut moved = lanes.into_iter().fold(0.0, larger);
    for i in n / LANES * LANES..n {
        moved = larger(moved, exact(start_xy[i], xy[i], start_yaw[i], yaw[i]));
        start_xy[i] = xy[i];
        start_yaw[i] = yaw[i];
    }
    moved
}

/// One link's heading update in a relaxation pass: start (`from`, its heading now) and end move by `c` ×
/// the heading error in opposite directions. Returns the end's new heading. (A link from an experience
/// to itself takes a branch of its own, so that no select sits on the chain of updates.)
#[inline(always)]
fn relax_heading(link: &RelaxLink, from: f64, yaw: &mut [f64], c: f64) -> f64 {
    if link.to == link.from {
        return relax_heading_of_a_self_link(link, from, yaw, c);
    }
    let to = yaw[link.to as usize];
    let e = wrap_angle_rad(to - (from + link.dyaw_rad)) * c;
    yaw[link.from as usize] = wrap_angle_rad(from + e);
    let t = wrap_angle_rad(to - e);
    yaw[link.to as usize] = t;
    t
}

/// [`relax_heading`] of a link from an experience to itself: its end is where the update of its start
/// left it, moved back by the same correction.
#[cold]
#[inline(never)]
fn relax_heading_of_a_self_link(link: &RelaxLink, from: f64, yaw: &mut [f64], c: f64) -> f64 {
    let e = wrap_angle_rad(yaw[link.to as usize] - (from + link.dyaw_rad)) * c;
    let t = wrap_angle_rad(wrap_angle_rad(from + e) - e);
    yaw[link.to as usize] = t;
    t
}

/// One link's position update in a relaxation pass, the displacement turned by the start's heading
/// (sin `s`, cos `co`) as it was when the link's heading was updated. Returns the end's new position.
#[inline(always)]
fn relax_position(link: &RelaxLink, from: [f64; 2], xy: &mut [[f64; 2]], s: f64, co: f64, c: f64) -> [f64; 2] {
    if link.to == link.from {
        return relax_position_of_a_self_link(link, from, xy, s, co, c);
    }
    let to = xy[link.to as usize];
    let (ex, ey) = position_correction(link, from, to, s, co, c);
    xy[link.from as usize] = [from[0] + ex, from[1] + ey];
    let t = [to[0] - ex, to[1] - ey];
    xy[link.to as usize] = t;
    t
}

/// [`relax_position`] of a link from an experience to itself: its end is where the update of its start
/// left it, moved back by the same correction.
#[cold]
#[inline(never)]
fn relax_position_of_a_self_link(link: &RelaxLink, from: [f64; 2], xy: &mut [[f64; 2]], s: f64, co: f64, c: f64) -> [f64; 2] {
    let (ex, ey) = position_correction(link, from, xy[link.to as usize], s, co, c);
    let t = [(from[0] + ex) - ex, (from[1] + ey) - ey];
    xy[link.to as usize] = t;
    t
}

/// `c` × the difference between a link's end (`to`) and where the link puts it from `from` (m).
#[inline(always)]
fn position_correction(link: &RelaxLink, from: [f64; 2], to: [f64; 2], s: f64, co: f64, c: f64) -> (f64, f64) {
    let predicted_x = from[0] + co * link.dx_m - s * link.dy_m;
    let predicted_y = from[1] + s * link.dx_m + co * link.dy_m;
    ((to[0] - predicted_x) * c, (to[1] - predicted_y) * c)
}
