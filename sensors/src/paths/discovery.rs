//! Candidate plane sequences: enumerated exhaustively when few, else discovered by Fibonacci ray sets
//! launched from the emitter, the receivers and the centres of their discovery cells (kept per cell).

use super::*;
use rustc_hash::FxHashSet;

/// The candidate sequences discovered from each cell's centre, for one prepared world. Each entry is a
/// function of the world, the configuration and the cell alone, so which pulse filled it (and in which
/// thread) does not change any trace.
#[derive(Default)]
pub(crate) struct DiscoveredCells {
    /// The tracer configuration the entries were discovered with.
    pub(super) config: Option<PathTracerConfig>,
    pub(super) cells: std::collections::HashMap<[i64; 3], Arc<CellSequences>>,
}

/// What discovery from one cell's centre found, sorted and distinct: as found (paths leaving the cell) and
/// reversed (paths arriving there).
pub(super) struct CellSequences {
    pub(super) forward: Vec<PlaneSequence>,
    pub(super) reversed: Vec<PlaneSequence>,
}

/// The sorted union of sorted, distinct lists.
pub(super) fn merge_sorted(lists: &[&[PlaneSequence]]) -> Vec<PlaneSequence> {
    let mut merged: Vec<PlaneSequence> = Vec::new();
    for list in lists {
        if merged.is_empty() {
            merged = list.to_vec();
            continue;
        }
        let mut out = Vec::with_capacity(merged.len() + list.len());
        let (mut a, mut b) = (merged.iter().peekable(), list.iter().peekable());
        loop {
            match (a.peek(), b.peek()) {
                (Some(x), Some(y)) => match x.cmp(y) {
                    std::cmp::Ordering::Less => out.push(*a.next().expect("peeked")),
                    std::cmp::Ordering::Greater => out.push(*b.next().expect("peeked")),
                    std::cmp::Ordering::Equal => {
                        out.push(*a.next().expect("peeked"));
                        b.next();
                    }
                },
                (Some(_), None) => out.extend(a.by_ref().copied()),
                (None, Some(_)) => out.extend(b.by_ref().copied()),
                (None, None) => break,
            }
        }
        merged = out;
    }
    merged
}


/// Longest element sequence (the validated bound of `max_order`).
pub(super) const MAX_SEQUENCE: usize = 12;

/// An element sequence (plane / sphere ids, emitter side first) stored inline: sorting and deduplicating
/// tens of thousands of discovered sequences needs no allocation and no pointer chasing. Ordered like
/// the `Vec<u32>` of its elements (lexicographic, a prefix first): unused slots are 0, below any element,
/// and the length breaks ties.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(super) struct PlaneSequence {
    elements: [u32; MAX_SEQUENCE],
    len: u8,
}

impl PlaneSequence {
    pub(super) fn from_slice(elements: &[u32]) -> PlaneSequence {
        let mut s = PlaneSequence::default();
        for &e in elements {
            s.push(e);
        }
        s
    }

    pub(super) fn as_slice(&self) -> &[u32] {
        &self.elements[..self.len as usize]
    }

    pub(super) fn len(&self) -> usize {
        self.len as usize
    }

    pub(super) fn push(&mut self, e: u32) {
        self.elements[self.len as usize] = e;
        self.len += 1;
    }

    pub(super) fn pop(&mut self) {
        self.len -= 1;
        self.elements[self.len as usize] = 0;
    }

    pub(super) fn reverse(&mut self) {
        self.elements[..self.len as usize].reverse();
    }
}

/// All plane sequences of `seq.len()` without immediate repeats, written into `set`.
pub(super) fn enumerate_sequences(
    planes: u32,
    depth: usize,
    seq: &mut Vec<u32>,
    set: &mut Vec<PlaneSequence>,
) {
    if depth == seq.len() {
        set.push(PlaneSequence::from_slice(seq));
        return;
    }
    for p in 0..planes {
        if depth > 0 && seq[depth - 1] == p {
            continue;
        }
        seq[depth] = p;
        enumerate_sequences(planes, depth + 1, seq, set);
    }
}

impl Context<'_> {
    /// All candidate element sequences (plane / sphere ids, emitter first), deduplicated and sorted.
    pub(super) fn candidate_sequences(&self) -> Vec<PlaneSequence> {
        let planes = self.prepared.planes.len();
        let spheres = self.prepared.spheres.len();
        let max_order = self.cfg.max_order as usize;
        // Collected, then sorted and deduplicated: the order a BTreeSet would give, at a fraction of the cost.
        let mut set: Vec<PlaneSequence> = Vec::new();
        let mut exhaustive = vec![false; max_order + 1];
        // Exhaustive enumeration per order where affordable.
        for order in 1..=max_order {
            let count = if order == 1 {
                Some(planes + spheres)
            } else {
                (planes.saturating_sub(1))
                    .checked_pow(order as u32 - 1)
                    .and_then(|c| c.checked_mul(planes))
            };
            if count.is_some_and(|c| c <= self.cfg.exhaustive_sequence_limit) {
                exhaustive[order] = true;
                if order == 1 {
                    set.extend((0..planes as u32).map(|p| PlaneSequence::from_slice(&[p])));
                    set.extend((0..spheres as u32).map(|s| PlaneSequence::from_slice(&[SPHERE_BASE + s])));
                } else {
                    let mut seq = vec![0u32; order];
                    enumerate_sequences(planes as u32, 0, &mut seq, &mut set);
                }
            }
        }
        if exhaustive[1..].iter().all(|&e| e) || self.cfg.discovery_rays == 0 {
            set.sort_unstable();
            set.dedup();
            return set;
        }
        // Discovery by ray launching from the emitter and (reversed) from distant receivers.
        let mut seeds: Vec<(Vec3, bool)> = vec![(self.emitter_position(), false)];
        if self.cfg.discover_from_receivers {
            for r in 0..self.receivers.len() {
                let p = self.receiver_position(r);
                let near = seeds.iter().any(|(s, _)| (*s - p).norm() <= 0.05);
                // Shared cells cost a reversal, not rays: every receiver gets its own.
                if !near || self.cfg.discovery_cell_m > 0.0 {
                    seeds.push((p, true));
                }
            }
        }
        let rays = self.discovery_directions;
        let mut exact: Vec<(Vec3, bool)> = Vec::new();
        let mut shared: Vec<([i64; 3], bool, Arc<CellSequences>)> = Vec::new();
        for &(position, reversed) in &seeds {
            match self.discovery_cell(position) {
                // Two ears in one cell need its reversed list once.
                Some((key, _)) if shared.iter().any(|(k, r, _)| *k == key && *r == reversed) => {}
                Some((key, centre)) => {
                    shared.push((key, reversed, self.cell_sequences(key, centre, rays, &exhaustive)))
                }
                None => exact.push((position, reversed)),
            }
        }
        if exact.is_empty() {
            // The enumerated sequences are distinct already.
            set.sort_unstable();
        } else {
            // Rays find the same sequences over and over: deduplicate through a hash set first, so that
            // only the distinct ones are sorted (the sort fixes the order; the set's order is irrelevant).
            let mut distinct: FxHashSet<PlaneSequence> =
                set.drain(..).collect();
            for seqs in self.discover_all(&exact, rays, &exhaustive) {
                distinct.extend(seqs);
            }
            set = distinct.into_iter().collect();
            set.sort_unstable();
        }
        if shared.is_empty() {
            return set;
        }
        // The cells' lists are sorted already: merged, not hashed again.
        let mut lists: Vec<&[PlaneSequence]> = vec![&set];
        lists.extend(shared.iter().map(|(_, reversed, c)| if *reversed { &c.reversed[..] } else { &c.forward[..] }));
        merge_sorted(&lists)
    }

    /// The discovery rays from every `(origin, reversed)` seed, in parallel; each ray's sequences reversed
    /// for reversed seeds (receivers: the path runs back to them).
    pub(super) fn discover_all(&self, seeds: &[(Vec3, bool)], rays: &[Vec3], exhaustive: &[bool]) -> Vec<Vec<PlaneSequence>> {
        seeds
            .iter()
            .flat_map(|&(origin, reversed)| rays.iter().map(move |&d| (origin, d, reversed)))
            .collect::<Vec<_>>()
            .par_iter()
            .map(|&(origin, dir, reversed)| {
                let mut out = Vec::new();
                let mut prefix = PlaneSequence::default();
                self.discover(
                    origin,
                    dir,
                    self.cfg.max_path_length_m,
                    self.cfg.transmission.max_crossings,
                    &mut prefix,
                    exhaustive,
                    &mut out,
                );
                if reversed {
                    for s in &mut out {
                        s.reverse();
                    }
                }
                out
            })
            .collect()
    }

    /// The discovery cell holding `position` and its centre, when cells are on and nothing lies between
    /// the two (a centre behind a wall would see another room).
    pub(super) fn discovery_cell(&self, position: Vec3) -> Option<([i64; 3], Vec3)> {
        let edge = self.cfg.discovery_cell_m;
        if edge <= 0.0 {
            return None;
        }
        let key = position.0.map(|c| (c / edge).floor() as i64);
        let centre = Vec3(key.map(|k| (k as f64 + 0.5) * edge));
        let delta = centre - position;
        let distance = delta.norm();
        let clear = distance <= SURFACE_EPSILON_M
            || !self.prepared.bvh.any(position, delta * (1.0 / distance), distance);
        clear.then_some((key, centre))
    }

    /// The sequences discovered from the centre of cell `key` (sorted, distinct): from the shared table, or
    /// discovered now and kept. No lock is held while discovering, so two pulses may both discover a new
    /// cell; they find the same sequences, and the first to finish keeps them.
    pub(super) fn cell_sequences(&self, key: [i64; 3], centre: Vec3, rays: &[Vec3], exhaustive: &[bool]) -> Arc<CellSequences> {
        if let Ok(cells) = self.prepared.cells.lock() {
            if cells.config.as_ref() == Some(self.cfg) {
                if let Some(found) = cells.cells.get(&key) {
                    return found.clone();
                }
            }
        }
        let mut distinct: FxHashSet<PlaneSequence> =
            Default::default();
        for seqs in self.discover_all(&[(centre, false)], rays, exhaustive) {
            distinct.extend(seqs);
        }
        let mut forward: Vec<PlaneSequence> = distinct.into_iter().collect();
        forward.sort_unstable();
        let mut reversed: Vec<PlaneSequence> = forward
            .iter()
            .map(|s| {
                let mut s = *s;
                s.reverse();
                s
            })
            .collect();
        reversed.sort_unstable();
        let sequences = Arc::new(CellSequences { forward, reversed });
        if let Ok(mut cells) = self.prepared.cells.lock() {
            if cells.config.as_ref() != Some(self.cfg) {
                cells.config = Some(self.cfg.clone());
                cells.cells.clear();
            }
            return cells.cells.entry(key).or_insert(sequences).clone();
        }
        sequences
    }

    /// Follows one discovery ray, recording every element-sequence prefix of non-exhaustive orders. At a
    /// passable wall the ray both reflects and goes on through it; the hits straight on come from one
    /// traversal ([`Context::crossing_chain`]).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn discover(
        &self,
        origin: Vec3,
        dir: Vec3,
        budget_m: f64,
        crossings_left: u32,
        prefix: &mut PlaneSequence,
        exhaustive: &[bool],
        out: &mut Vec<PlaneSequence>,
    ) {
        if prefix.len() >= self.cfg.max_order as usize || budget_m <= 0.0 {
            return;
        }
        let steps = if self.cfg.transmission.enabled {
            crossings_left as usize + 1
        } else {
            1
        };
        self.crossing_chain(origin, dir, budget_m, steps, Restart::FromHit, |i, origin, budget_m, hit| {
            let point = origin + dir * hit.distance_m;
            let element = self.element(hit.triangle);
            let remaining = budget_m - hit.distance_m;
            if element != NO_ELEMENT {
                prefix.push(element);
                if !exhaustive[prefix.len()] {
                    out.push(*prefix);
                }
                let n = self.surface_normal(hit.triangle, point);
                let reflected = dir - n * (2.0 * dir.dot(n));
                // Curved elements only reflect at first order: stop there.
                if element < SPHERE_BASE {
                    self.discover(
                        point,
                        reflected,
                        remaining,
                        crossings_left - i as u32,
                        prefix,
                        exhaustive,
                        out,
                    );
                }
                prefix.pop();
            }
            // Going on through the wall needs budget left (the straight branch of the recursion).
            remaining > 0.0
        });
    }

    /// The chain of casts along unit `dir` that a ray crossing walls makes: cast `i` from `origin_i` within
    /// `max_i` (see [`Context::cast`]), then the next from the hit on, as `restart` says; at most `steps`
    /// casts, ending after the first hit on a material that does not transmit. `visit(i, origin_i, max_i,
    /// hit)` is called in order (the hit as that cast returns it); returning false stops the chain.
    ///
    /// One BVH traversal collects the chain's candidate triangles; each cast is then replayed on them with
    /// the same ray origin and arithmetic as the cast itself (so the same hit distance to the bit). Where
    /// the replay could disagree with a real cast (two hits within a nanometre, or the nearest candidate at
    /// the edge of the collected ones) that cast is made for real.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn crossing_chain(
        &self,
        origin: Vec3,
        dir: Vec3,
        max_m: f64,
        steps: usize,
        restart: Restart,
        mut visit: impl FnMut(usize, Vec3, f64, Hit) -> bool,
    ) {
        const BUFFER: usize = 8;
        /// Hits closer than this are ties whose order only a real cast settles, m.
        const TIE_M: f64 = 1e-9;
        let passes = |tri: u32| self.prepared.material_transmits[self.material(tri) as usize];
        let bvh = &self.prepared.bvh;
        let mut buffer = [(0.0f64, 0u32); BUFFER];
        let k = steps.min(BUFFER);
        let start = origin + dir * SURFACE_EPSILON_M;
        // Beyond the chain's reach by a margin, so that hits at its very end are collected too.
        let reach_t = (max_m - SURFACE_EPSILON_M).max(0.0) + 1e-6;
        let (found, horizon_t) = if self.one_traversal_per_chain && k > 1 {
            bvh.nearest(start, dir, reach_t, &mut buffer[..k], |t| !passes(t), 10.0 * TIE_M)
        } else {
            (0, 0.0)
        };
        let replay = found > 0;
        // Every hit nearer than the horizon is collected; the chain's whole reach when it was not cut.
        let complete = horizon_t >= reach_t;
        let (mut ray_origin, mut ray_max, mut travelled) = (origin, max_m, 0.0);
        for i in 0..steps {
            let hit = if replay {
                let start = ray_origin + dir * SURFACE_EPSILON_M;
                let max = (ray_max - SURFACE_EPSILON_M).max(0.0);
                let mut best: Option<(f64, usize)> = None;
                let mut tie = false;
                for (j, &(_, slot)) in buffer[..found].iter().enumerate() {
                    let Some(t) = bvh.slot_hit(slot, start, dir) else { continue };
                    match best {
                        Some((bt, _)) if (t - bt).abs() < TIE_M => tie = true,
                        Some((bt, _)) if t >= bt => {}
                        _ if t <= max => {
                            tie = best.is_some_and(|(bt, _)| bt - t < TIE_M);
                            best = Some((t, j));
                        }
                        _ => {}
                    }
                }
                let uncertain = tie
                    || match best {
                        Some((_, j)) => buffer[j].0 >= horizon_t - TIE_M,
                        None => !complete,
                    };
                if uncertain {
                    self.cast(ray_origin, dir, ray_max)
                } else {
                    best.map(|(t, j)| Hit {
                        distance_m: t + SURFACE_EPSILON_M,
                        triangle: bvh.slot_triangle(buffer[j].1),
                    })
                }
            } else {
                self.cast(ray_origin, dir, ray_max)
            };
            let Some(hit) = hit else { return };
            if !visit(i, ray_origin, ray_max, hit) || !passes(hit.triangle) {
                return;
            }
            match restart {
                Restart::FromHit => {
                    ray_origin = ray_origin + dir * hit.distance_m;
                    ray_max -= hit.distance_m;
                }
                Restart::FromStart => {
                    travelled += hit.distance_m;
                    ray_origin = origin + dir * travelled;
                    ray_max = max_m - travelled;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
