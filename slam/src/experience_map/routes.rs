//! Searches of the experience graph: shortest paths by link length (in micrometres, so sums are exact
//! and ties break the same way everywhere), bounded hop counts, and the odometric steps along a path.

use super::*;

/// No link: a search's start, or an experience it did not reach.
const NO_LINK: usize = usize::MAX;

/// Reusable buffers for the bounded graph searches.
#[derive(Clone, Debug, Default)]
pub(super) struct SearchScratch {
    stamp: Vec<u32>,
    generation: u32,
    frontier: Vec<usize>,
    next: Vec<usize>,
}

impl ExperienceMap {
    /// Every link on the shortest path along links from `from` to `to`, if one is at most `max_m` long.
    pub fn links_between(&self, from: ExperienceId, to: ExperienceId, max_m: f64) -> Option<Vec<usize>> {
        self.shortest_path(from, to, max_m).map(|(_, path)| path)
    }

    /// The shortest path from `from` to `to` with no length limit (see
    /// [`path_length_between`](Self::path_length_between)): its length in micrometres (the sum of
    /// [`Link::length_um`]) and its links, from `to` back to `from`.
    pub fn shortest_route(&self, from: ExperienceId, to: ExperienceId) -> Option<(u64, Vec<usize>)> {
        self.shortest_path_um(from, to, u64::MAX / 2)
    }

    /// Length in micrometres of the shortest path from any of `sources` to each experience (`u64::MAX`
    /// where none reaches): Dijkstra from all of them at once.
    pub fn distances_um_from(&self, sources: &[ExperienceId]) -> Vec<u64> {
        self.dijkstra_um(sources, None, u64::MAX / 2).0.into_iter().map(|(d, _)| d).collect()
    }

    fn link_length_um(&self, l: usize) -> u64 {
        self.link_lengths_um.get(l).copied().unwrap_or_else(|| self.links[l].length_um())
    }

    /// The loop closure links on the shortest path along links from `from` to `to` (see
    /// [`path_length_between`](Self::path_length_between)), if one is at most `max_m` long.
    pub fn loop_closures_between(&self, from: ExperienceId, to: ExperienceId, max_m: f64) -> Option<Vec<usize>> {
        self.shortest_path(from, to, max_m).map(|(_, path)| path.into_iter().filter(|&l| self.links[l].loop_closure).collect())
    }

    /// True when a link joins `a` and `b` in either direction.
    pub fn linked(&self, a: ExperienceId, b: ExperienceId) -> bool {
        let e = &self.experiences[a.index()];
        e.links_out.iter().any(|&l| self.links[l].to == b)
            || e.links_in.iter().any(|&l| self.links[l].from == b)
    }

    /// Number of links on the shortest path from `from` to `to` following `direction`, if at most
    /// `max_hops` (0 when they are the same experience). Breadth-first, allocation-free once warm.
    pub fn hops_between(
        &mut self,
        from: ExperienceId,
        to: ExperienceId,
        max_hops: usize,
        direction: Direction,
    ) -> Option<usize> {
        let (from, to) = (from.index(), to.index());
        if from >= self.experiences.len() || to >= self.experiences.len() {
            return None;
        }
        if from == to {
            return Some(0);
        }
        let s = &mut self.scratch;
        if s.stamp.len() < self.experiences.len() {
            s.stamp.resize(self.experiences.len() + 1024, 0);
        }
        s.generation = s.generation.wrapping_add(1);
        if s.generation == 0 {
            s.stamp.iter_mut().for_each(|v| *v = 0);
            s.generation = 1;
        }
        let generation = s.generation;
        s.frontier.clear();
        s.frontier.push(from);
        s.stamp[from] = generation;
        for hop in 1..=max_hops {
            s.next.clear();
            for &node in &s.frontier {
                let e = &self.experiences[node];
                let forward = matches!(direction, Direction::Forward | Direction::Either);
                let backward = matches!(direction, Direction::Backward | Direction::Either);
                let outgoing = e.links_out.iter().filter(|_| forward).map(|&l| self.links[l].to.index());
                let incoming = e.links_in.iter().filter(|_| backward).map(|&l| self.links[l].from.index());
                for n in outgoing.chain(incoming) {
                    if n == to {
                        return Some(hop);
                    }
                    if s.stamp[n] != generation {
                        s.stamp[n] = generation;
                        s.next.push(n);
                    }
                }
            }
            std::mem::swap(&mut s.frontier, &mut s.next);
            if s.frontier.is_empty() {
                break;
            }
        }
        None
    }

    /// Length in metres of the shortest path along links (either direction; each link as long as its
    /// odometric displacement) from `from` to `to`, if at most `max_m`: how far odometry alone carries the
    /// robot between two experiences, hence how much drift can separate them in the map. Dijkstra, bounded.
    pub fn path_length_between(&self, from: ExperienceId, to: ExperienceId, max_m: f64) -> Option<f64> {
        self.shortest_path(from, to, max_m).map(|(length, _)| length)
    }

    /// Dijkstra from `from` to `to` over the links, each as long as its displacement, bounded by `max_m`:
    /// the path's length in metres and its links (indices, from `to` back to `from`).
    fn shortest_path(&self, from: ExperienceId, to: ExperienceId, max_m: f64) -> Option<(f64, Vec<usize>)> {
        let limit = (max_m.max(0.0) * 1e6).min(u64::MAX as f64 / 2.0) as u64;
        self.shortest_path_um(from, to, limit).map(|(length, path)| (length as f64 * 1e-6, path))
    }

    /// [`shortest_path`](Self::shortest_path) in micrometres, bounded by `limit` µm.
    fn shortest_path_um(&self, from: ExperienceId, to: ExperienceId, limit: u64) -> Option<(u64, Vec<usize>)> {
        let n = self.experiences.len();
        if from.index() >= n || to.index() >= n {
            return None;
        }
        let (best, reached) = self.dijkstra_um(&[from], Some(to.index()), limit);
        let length = reached?;
        let mut path = Vec::new();
        let mut at = to.index();
        while best[at].1 != NO_LINK {
            let l = best[at].1;
            path.push(l);
            let link = &self.links[l];
            at = if link.from.index() == at { link.to.index() } else { link.from.index() };
        }
        Some((length, path))
    }

    /// Dijkstra over the links from `sources` (those in range), up to `limit` µm, stopping once `target`
    /// is reached: per experience the best distance found (`u64::MAX` unreached) and the link it came by
    /// (`NO_LINK` for a source and the unreached), and `target`'s distance if reached. Distances are
    /// integer micrometres, so the heap's order is total and deterministic.
    fn dijkstra_um(
        &self,
        sources: &[ExperienceId],
        target: Option<usize>,
        limit: u64,
    ) -> (Vec<(u64, usize)>, Option<u64>) {
        use std::cmp::Reverse;
        use std::collections::BinaryHeap;
        let n = self.experiences.len();
        let mut best = vec![(u64::MAX, NO_LINK); n];
        let mut heap = BinaryHeap::new();
        for s in sources.iter().map(|s| s.index()).filter(|&s| s < n) {
            best[s].0 = 0;
            heap.push(Reverse((0u64, s)));
        }
        while let Some(Reverse((d, node))) = heap.pop() {
            if Some(node) == target {
                return (best, Some(d));
            }
            if d > best[node].0 {
                continue;
            }
            let e = &self.experiences[node];
            for &l in e.links_out.iter().chain(&e.links_in) {
                let link = &self.links[l];
                let other = if link.from.index() == node { link.to.index() } else { link.from.index() };
                let next = d + self.link_length_um(l);
                if next <= limit && next < best[other].0 {
                    best[other] = (next, l);
                    heap.push(Reverse((next, other)));
                }
            }
        }
        (best, None)
    }

    /// The link displacements met along the shortest path from `from` to `to` (see
    /// [`path_length_between`](Self::path_length_between)), each turned to the direction of travel, if
    /// the path is at most `max_m` long: composed in order they carry `from`'s pose to `to`'s as the
    /// links measured it.
    pub fn path_steps(&self, from: ExperienceId, to: ExperienceId, max_m: f64) -> Option<Vec<Pose2>> {
        let (_, path) = self.shortest_path(from, to, max_m)?;
        Some(self.route_steps(&path, to))
    }

    /// The link displacements along `path` (links from `to` back to the start, as
    /// [`shortest_route`](Self::shortest_route) gives them), each turned to the direction of travel,
    /// from the start to `to`.
    pub fn route_steps(&self, path: &[usize], to: ExperienceId) -> Vec<Pose2> {
        let mut at = to;
        let mut steps = Vec::with_capacity(path.len());
        for &l in path {
            let link = &self.links[l];
            let d = Pose2 { x_m: link.dx_m, y_m: link.dy_m, yaw_rad: link.dyaw_rad };
            if link.to == at {
                steps.push(d);
                at = link.from;
            } else {
                steps.push(d.inverse());
                at = link.to;
            }
        }
        steps.reverse();
        steps
    }
}
