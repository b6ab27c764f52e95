//! Exact relaxation of the experience map: the poses at which RatSLAM's map correction comes to rest,
//! found by one solve per loop closure instead of passes that creep towards them.
//!
//! RatSLAM's correction moves every experience by α × the sum of its links' errors (Milford & Wyeth;
//! OpenRatSLAM's `exp_correction`). It is at rest where each experience's link errors sum to zero: the
//! minimum of Σ wrap(θ_to − θ_from − Δθ)² over the links for the headings, then of
//! Σ |p_to − p_from − R(θ_from) Δp|² for the positions with the displacements turned by those headings.
//! Passes reach it slowly, since each moves a loop's correction only part of the way round the loop
//! (see [`crate::experience_map::Relaxation::Passes`]).
//!
//! The graph an online map builds is a tree (each new experience hangs off the current one by its
//! odometry) plus the k links that closed loops. Let v_e be how far tree link e departs from its own
//! odometry. A loop link sees its residual ρ (with every tree link exact) plus the sum of v along the
//! tree path between its ends, P v. The minimum of vᵀ W⁻¹ v + (ρ + P v)ᵀ Σ⁻¹ (ρ + P v), W the tree links'
//! variances (1 each unless `experience_map.link_variance_per_m` / `_per_rad` weigh them by length and
//! turn) and Σ the loop links' ([`Link::variance`]), is v = −W Pᵀ (Σ + P W Pᵀ)⁻¹ ρ, where
//! (P W Pᵀ)_ij sums the variances of the tree links the paths of loop links i and j share, signed by
//! direction. That k × k matrix grows by one row per closure, and so does its Cholesky factor (O(k²));
//! the rest is a few sweeps over the tree (O(N)). The least-squares poses are fixed up to a turn and a
//! shift of the whole map; the passes keep the map's mean heading and mean position (each moves a link's
//! two ends by opposite amounts), and so does the solve.
//!
//! Undoing a link makes the tree and the factor again, at O(N k + k³). A map that is solved once and
//! then dropped (the trials of the loop closure checks and of the finish's audit) needs no factor:
//! [`TreeSolver::solve_once`] finds λ by conjugate gradients, each product with Σ + P W Pᵀ two sweeps
//! over the tree (O(N + k)), to a residual of [`ITERATIVE_TOLERANCE`] of the right-hand side.

use crate::dataset::Pose2;
use crate::eval::trig;
use echoslam_numerics::wrap_angle_rad;
use crate::experience_map::{Experience, Link};

const NONE: u32 = u32::MAX;

/// Conjugate gradients stop once the residual of Σ + P W Pᵀ λ = ρ is this fraction of |ρ| (2-norm). The
/// error of λ is then at most the condition number times this (about 10⁴ on the office's 3 km maps).
pub(crate) const ITERATIVE_TOLERANCE: f64 = 1e-12;

/// Iterations of conjugate gradients assumed when choosing between them and the factor: they took 170
/// to 340 on the office's 3 km maps (condition numbers 10³ to 10⁴).
const ASSUMED_ITERATIONS: f64 = 300.0;

/// The spanning tree, the loop links and the factor of Σ + P Pᵀ, kept between solves: links are only
/// ever appended, so each solve adds what is new.
#[derive(Clone, Debug)]
pub(crate) struct TreeSolver {
    /// Variance of a tree link: per link, per metre of its displacement, per radian of its turn
    /// (relative to one odometry link; [`crate::experience_map::ExperienceMapConfig`]).
    pub(crate) link_variance: [f64; 3],
    /// Per experience: the variance of the tree link to its parent.
    weight: Vec<f64>,
    /// Links taken in so far.
    known_links: usize,
    /// Per experience: its parent in the tree (`NONE` for a root or a lone experience).
    parent: Vec<u32>,
    /// Per experience: the link to its parent, and whether that link runs parent → child.
    parent_link: Vec<u32>,
    forward: Vec<bool>,
    /// Per experience: the root of its tree.
    root: Vec<u32>,
    /// Per experience: true once it has a parent or a child.
    in_tree: Vec<bool>,
    /// Experiences in a tree, parents before children.
    order: Vec<u32>,
    /// Per experience: the heading integrated along the tree from its root (heading 0), not wrapped (rad).
    tree_yaw: Vec<f64>,
    /// Links that are not in the tree (loop links), in link order.
    loops: Vec<LoopConstraint>,
    /// Cholesky factor L of Σ + P Pᵀ (L Lᵀ), packed by rows: row i holds its i + 1 entries. It holds the
    /// first `factored` loop links; a solve by conjugate gradients leaves the rest out. Shared between
    /// copies of a map until one of them adds a row: a trial copy undoes a link and drops it unread.
    factor: std::sync::Arc<Vec<f64>>,
    factored: usize,
    /// Scratch, one entry per experience: subtree sums, then values integrated down the tree.
    along: Vec<f64>,
    along_y: Vec<f64>,
    /// Scratch: solved headings and positions, and the headings' sines and cosines.
    yaw: Vec<f64>,
    xy: Vec<[f64; 2]>,
    sin: Vec<f64>,
    cos: Vec<f64>,
    /// Scratch, per tree (at its root's index): sums for the mean heading or position, and the count.
    gauge: Vec<[f64; 3]>,
    /// Scratch, one entry per loop link.
    rhs: Vec<f64>,
    rhs_y: Vec<f64>,
    /// Scratch of the conjugate gradients: per experience, and four vectors per loop link.
    cg_node: Vec<f64>,
    cg: [Vec<f64>; 4],
    /// Iterate whatever the costs (tests of the conjugate gradients on small maps).
    #[cfg(test)]
    always_iterate: bool,
}

impl Default for TreeSolver {
    fn default() -> Self {
        Self {
            link_variance: [1.0, 0.0, 0.0],
            weight: Vec::new(),
            known_links: 0,
            parent: Vec::new(),
            parent_link: Vec::new(),
            forward: Vec::new(),
            root: Vec::new(),
            in_tree: Vec::new(),
            order: Vec::new(),
            tree_yaw: Vec::new(),
            loops: Vec::new(),
            factor: Default::default(),
            factored: 0,
            along: Vec::new(),
            along_y: Vec::new(),
            yaw: Vec::new(),
            xy: Vec::new(),
            sin: Vec::new(),
            cos: Vec::new(),
            gauge: Vec::new(),
            rhs: Vec::new(),
            rhs_y: Vec::new(),
            cg_node: Vec::new(),
            cg: Default::default(),
            #[cfg(test)]
            always_iterate: false,
        }
    }
}

/// What the solve keeps of a link that closes a loop of the tree.
#[derive(Clone, Copy, Debug)]
struct LoopConstraint {
    /// The link's index in the map's links.
    link: u32,
    /// Its ends, as positions in the experience arrays.
    from: u32,
    to: u32,
    /// Its heading residual with every tree link exact (rad, wrapped).
    yaw_residual_rad: f64,
    /// Its variance, σ² ([`Link::variance`]; 1 where that is not positive).
    variance: f64,
}

impl TreeSolver {
    /// Moves every experience that is linked to others to the least-squares poses, each tree keeping its
    /// mean heading and mean position. Returns the largest change of an experience (the largest of
    /// |Δx|, |Δy| in m and |Δyaw| in rad).
    ///
    /// The solution depends on the graph and on those means only: it is worked out in each tree's own
    /// frame (root at the origin, heading 0) and then turned and shifted onto the means. A map saved
    /// and read back therefore goes on bit for bit as it would have.
    pub(crate) fn solve(&mut self, experiences: &mut [Experience], links: &[Link]) -> f64 {
        self.take_in(experiences, links, true);
        self.complete_factor();
        self.solve_taken_in(experiences, links, false)
    }

    /// [`solve`](Self::solve) for a map that is dropped afterwards: λ by conjugate gradients where the
    /// factor does not hold every loop link, and no factor rows made (see the module documentation).
    /// The poses agree with [`solve`](Self::solve)'s to the error that [`ITERATIVE_TOLERANCE`] leaves.
    pub(crate) fn solve_once(&mut self, experiences: &mut [Experience], links: &[Link]) -> f64 {
        self.take_in(experiences, links, false);
        self.solve_taken_in(experiences, links, true)
    }

    fn solve_taken_in(&mut self, experiences: &mut [Experience], links: &[Link], iterative: bool) -> f64 {
        let n = experiences.len();
        // Headings: the loop links' residuals are fixed once the tree is, so only λ changes with k.
        self.rhs.clear();
        self.rhs.extend(self.loops.iter().map(|l| l.yaw_residual_rad));
        let mut rhs = std::mem::take(&mut self.rhs);
        self.solve_loops(&mut rhs, iterative);
        self.rhs = rhs;
        self.along.clear();
        self.along.resize(n, 0.0);
        for (l, &lambda) in self.loops.iter().zip(&self.rhs) {
            self.along[l.to as usize] += lambda;
            self.along[l.from as usize] -= lambda;
        }
        self.subtree_sums(false);
        self.yaw.clear();
        self.yaw.extend(experiences.iter().map(|e| e.pose.yaw_rad));
        // δ(child) = δ(parent) − S(child); heading = tree heading + δ (`along` holds δ after this loop).
        for &c in &self.order {
            let (c, p) = (c as usize, self.parent[c as usize]);
            let delta = if p == NONE { 0.0 } else { self.along[p as usize] - self.weight[c] * self.along[c] };
            self.along[c] = delta;
            self.yaw[c] = self.tree_yaw[c] + delta;
        }
        // The turn that keeps each tree's mean heading: the root's turn, plus the mean of what is left
        // (small, so that the wrapped differences average properly).
        self.gauge.clear();
        self.gauge.resize(n, [0.0; 3]);
        for &c in &self.order {
            let (c, r) = (c as usize, self.root[c as usize] as usize);
            if c == r {
                self.gauge[r][2] = wrap_angle_rad(experiences[r].pose.yaw_rad - self.yaw[r]);
            }
            let rest = wrap_angle_rad(experiences[c].pose.yaw_rad - self.yaw[c] - self.gauge[r][2]);
            self.gauge[r][0] += rest;
            self.gauge[r][1] += 1.0;
        }
        for &c in &self.order {
            let g = self.gauge[self.root[c as usize] as usize];
            self.yaw[c as usize] += g[2] + g[0] / g[1];
        }
        self.sin.resize(n, 0.0);
        self.cos.resize(n, 0.0);
        trig::sin_cos_batch(&self.yaw, &mut self.sin, &mut self.cos);
        let turned = |sin: &[f64], cos: &[f64], link: &Link| {
            let (s, c) = (sin[link.from.index()], cos[link.from.index()]);
            [c * link.dx_m - s * link.dy_m, s * link.dx_m + c * link.dy_m]
        };
        // Positions with every tree link exact, each root at the origin.
        self.xy.clear();
        self.xy.resize(n, [0.0; 2]);
        for &c in &self.order {
            let (c, p) = (c as usize, self.parent[c as usize]);
            if p == NONE {
                continue;
            }
            let d = turned(&self.sin, &self.cos, &links[self.parent_link[c] as usize]);
            let from = self.xy[p as usize];
            self.xy[c] = if self.forward[c] { [from[0] + d[0], from[1] + d[1]] } else { [from[0] - d[0], from[1] - d[1]] };
        }
        self.rhs.clear();
        self.rhs_y.clear();
        for l in &self.loops {
            let d = turned(&self.sin, &self.cos, &links[l.link as usize]);
            let (a, b) = (self.xy[l.from as usize], self.xy[l.to as usize]);
            self.rhs.push(b[0] - a[0] - d[0]);
            self.rhs_y.push(b[1] - a[1] - d[1]);
        }
        let (mut rhs, mut rhs_y) = (std::mem::take(&mut self.rhs), std::mem::take(&mut self.rhs_y));
        self.solve_loops(&mut rhs, iterative);
        self.solve_loops(&mut rhs_y, iterative);
        (self.rhs, self.rhs_y) = (rhs, rhs_y);
        self.along.iter_mut().for_each(|v| *v = 0.0);
        self.along_y.clear();
        self.along_y.resize(n, 0.0);
        for ((l, &lx), &ly) in self.loops.iter().zip(&self.rhs).zip(&self.rhs_y) {
            self.along[l.to as usize] += lx;
            self.along[l.from as usize] -= lx;
            self.along_y[l.to as usize] += ly;
            self.along_y[l.from as usize] -= ly;
        }
        self.subtree_sums(true);
        // δ down the tree: the positions with the loop links' corrections; then the shift that keeps
        // each tree's mean position.
        self.gauge.iter_mut().for_each(|g| *g = [0.0; 3]);
        for &c in &self.order {
            let (c, p) = (c as usize, self.parent[c as usize]);
            let delta = if p == NONE {
                [0.0, 0.0]
            } else {
                let w = self.weight[c];
                [self.along[p as usize] - w * self.along[c], self.along_y[p as usize] - w * self.along_y[c]]
            };
            self.along[c] = delta[0];
            self.along_y[c] = delta[1];
            self.xy[c] = [self.xy[c][0] + delta[0], self.xy[c][1] + delta[1]];
            let g = &mut self.gauge[self.root[c] as usize];
            g[0] += experiences[c].pose.x_m - self.xy[c][0];
            g[1] += experiences[c].pose.y_m - self.xy[c][1];
            g[2] += 1.0;
        }
        let mut moved = 0.0f64;
        for &c in &self.order {
            let (c, g) = (c as usize, self.gauge[self.root[c as usize] as usize]);
            let new = Pose2 { x_m: self.xy[c][0] + g[0] / g[2], y_m: self.xy[c][1] + g[1] / g[2], yaw_rad: wrap_angle_rad(self.yaw[c]) };
            let old = experiences[c].pose;
            let change = (new.x_m - old.x_m).abs().max((new.y_m - old.y_m).abs()).max(wrap_angle_rad(new.yaw_rad - old.yaw_rad).abs());
            moved = moved.max(change);
            experiences[c].pose = new;
        }
        moved
    }

    /// Number of links that close loops of the tree (the size of Σ + P Pᵀ).
    #[cfg(test)]
    pub(crate) fn loop_count(&self) -> usize {
        self.loops.len()
    }

    /// Takes in the links added since the last call. A new experience hangs off the tree, a link within
    /// a tree becomes a loop link (one new row of the factor); a link that joins two trees (only a map
    /// read from a file can hold one) makes the whole structure again.
    fn take_in(&mut self, experiences: &[Experience], links: &[Link], factor: bool) {
        let n = experiences.len();
        let known = self.parent.len();
        self.parent.resize(n, NONE);
        self.parent_link.resize(n, NONE);
        self.forward.resize(n, true);
        self.root.extend(known as u32..n as u32);
        self.in_tree.resize(n, false);
        self.tree_yaw.resize(n, 0.0);
        self.weight.resize(n, 0.0);
        for index in self.known_links..links.len() {
            let link = &links[index];
            let (a, b) = (link.from.index(), link.to.index());
            if a == b || !link.active {
                continue; // a link from an experience to itself, or an undone one, constrains nothing
            }
            if self.root[a] == self.root[b] {
                self.push_loop(index, link, factor);
            } else if !self.in_tree[b] {
                self.attach(b, a, index, true, link);
            } else if !self.in_tree[a] {
                self.attach(a, b, index, false, link);
            } else {
                self.rebuild(experiences, links, factor);
                return;
            }
        }
        self.known_links = links.len();
    }

    /// Hangs the lone experience `child` off `parent` by `link` (which runs parent → child when `forward`).
    fn attach(&mut self, child: usize, parent: usize, index: usize, forward: bool, link: &Link) {
        if !self.in_tree[parent] {
            // A lone experience becomes a root, the origin of its tree's own frame.
            self.in_tree[parent] = true;
            self.tree_yaw[parent] = 0.0;
            self.order.push(parent as u32);
        }
        let [per_link, per_m, per_rad] = self.link_variance;
        let variance = per_link + per_m * link.dx_m.hypot(link.dy_m) + per_rad * link.dyaw_rad.abs();
        self.weight[child] = variance.max(1e-9);
        self.parent[child] = parent as u32;
        self.parent_link[child] = index as u32;
        self.forward[child] = forward;
        self.root[child] = self.root[parent];
        self.in_tree[child] = true;
        self.tree_yaw[child] =
            if forward { self.tree_yaw[parent] + link.dyaw_rad } else { self.tree_yaw[parent] - link.dyaw_rad };
        self.order.push(child as u32);
    }

    /// Adds a loop link; with `factor`, and while the factor holds every loop link before it, also its
    /// row of the factor ([`factor_next`](Self::factor_next)).
    fn push_loop(&mut self, index: usize, link: &Link, factor: bool) {
        let (a, b) = (link.from.index(), link.to.index());
        let yaw_residual_rad = wrap_angle_rad(self.tree_yaw[b] - self.tree_yaw[a] - link.dyaw_rad);
        let variance = if link.variance > 0.0 { link.variance } else { 1.0 };
        self.loops.push(LoopConstraint { link: index as u32, from: a as u32, to: b as u32, yaw_residual_rad, variance });
        if factor && self.factored + 1 == self.loops.len() {
            self.factor_next();
        }
    }

    /// Makes the factor's rows for the loop links it does not hold yet.
    fn complete_factor(&mut self) {
        while self.factored < self.loops.len() {
            self.factor_next();
        }
    }

    /// The factor's next row: loop link `factored`'s row of Σ + P Pᵀ from its tree path, then forward
    /// substitution against the rows before it.
    fn factor_next(&mut self) {
        let LoopConstraint { from: a, to: b, variance, .. } = self.loops[self.factored];
        let (a, b) = (a as usize, b as usize);
        // P's row for this link: +1 on the tree links from the common ancestor down to `b`, −1 down to
        // `a`; a tree link's entry is the subtree sum of +1 at b and −1 at a below it. Integrated down
        // the tree, the difference between another loop link's ends is the signed overlap of the paths.
        self.along.clear();
        self.along.resize(self.parent.len(), 0.0);
        self.along[b] += 1.0;
        self.along[a] -= 1.0;
        integrate_down_tree(&self.order, &self.parent, &self.weight, &mut self.along);
        let phi = &self.along;
        let overlap = |from: u32, to: u32| phi[to as usize] - phi[from as usize];
        let k = self.factored;
        let mut row: Vec<f64> = self.loops[..k].iter().map(|l| overlap(l.from, l.to)).collect();
        let diagonal = variance + overlap(a as u32, b as u32);
        // Forward substitution L y = row; then the diagonal entry √(m_kk − |y|²) (≥ √σ²: Σ + P Pᵀ ≥ Σ).
        for i in 0..k {
            let start = i * (i + 1) / 2;
            let li = &self.factor[start..start + i + 1];
            let s = dot(&li[..i], &row[..i]);
            row[i] = (row[i] - s) / li[i];
        }
        let squares: f64 = row.iter().map(|y| y * y).sum();
        let factor = std::sync::Arc::make_mut(&mut self.factor);
        factor.extend_from_slice(&row);
        factor.push((diagonal - squares).max(variance).sqrt());
        self.factored += 1;
    }

    /// Solves (Σ + P W Pᵀ) λ = `b` in place: by the factor where it holds every loop link, else (with
    /// `iterative`, where they cost less than the missing rows) by conjugate gradients, falling back to
    /// completing the factor if they do not reach [`ITERATIVE_TOLERANCE`] within 10 k + 100 iterations.
    fn solve_loops(&mut self, b: &mut [f64], iterative: bool) {
        if iterative && self.iterating_costs_less() && self.conjugate_gradients(b) {
            return;
        }
        self.complete_factor();
        solve_packed(&self.factor, b);
    }

    /// Whether the three solves of a relaxation by conjugate gradients ([`ASSUMED_ITERATIONS`] each, a
    /// product with Σ + P W Pᵀ about 4 N + 8 k operations) cost less than the factor's missing rows
    /// (each about 3 N for its tree path and i²/2 for its substitution). The factor wins on maps with
    /// few loop links per experience (the radar's), iterating on maps that are mostly loops.
    fn iterating_costs_less(&self) -> bool {
        let (n, k, f) = (self.parent.len() as f64, self.loops.len() as f64, self.factored as f64);
        let rows = (k - f) * 3.0 * n + (k * k * k - f * f * f) / 6.0;
        let iterating = 3.0 * ASSUMED_ITERATIONS * (4.0 * n + 8.0 * k);
        #[cfg(test)]
        if self.always_iterate {
            return f < k;
        }
        f < k && iterating < rows
    }

    /// Conjugate gradients from λ = 0 for (Σ + P W Pᵀ) λ = `b`, the result in `b`. Returns false (and
    /// leaves `b`) when the residual did not reach [`ITERATIVE_TOLERANCE`] of |b|.
    fn conjugate_gradients(&mut self, b: &mut [f64]) -> bool {
        let k = b.len();
        let mut cg = std::mem::take(&mut self.cg);
        let [x, r, p, product] = &mut cg;
        for v in [&mut *x, &mut *r, &mut *p, &mut *product] {
            v.clear();
            v.resize(k, 0.0);
        }
        r.copy_from_slice(b);
        p.copy_from_slice(b);
        let mut rr = dot(r, r);
        let stop = ITERATIVE_TOLERANCE * ITERATIVE_TOLERANCE * rr;
        let mut converged = rr <= stop;
        for _ in 0..10 * k + 100 {
            if converged {
                break;
            }
            self.apply(p, product);
            let alpha = rr / dot(p, product);
            for i in 0..k {
                x[i] += alpha * p[i];
                r[i] -= alpha * product[i];
            }
            let next = dot(r, r);
            let beta = next / rr;
            for i in 0..k {
                p[i] = r[i] + beta * p[i];
            }
            rr = next;
            converged = rr <= stop;
        }
        if converged {
            b.copy_from_slice(x);
        }
        self.cg = cg;
        converged
    }

    /// `product` = (Σ + P W Pᵀ) `x`: Pᵀ x is the subtree sum of ±x at the loop links' ends on each tree
    /// link, W P Pᵀ x integrated down the tree differs between a loop link's ends by its row's product.
    fn apply(&mut self, x: &[f64], product: &mut [f64]) {
        let node = &mut self.cg_node;
        node.clear();
        node.resize(self.parent.len(), 0.0);
        for (l, &v) in self.loops.iter().zip(x) {
            node[l.to as usize] += v;
            node[l.from as usize] -= v;
        }
        integrate_down_tree(&self.order, &self.parent, &self.weight, node);
        for ((l, &v), out) in self.loops.iter().zip(x).zip(product.iter_mut()) {
            *out = l.variance * v + node[l.to as usize] - node[l.from as usize];
        }
    }

    /// Replaces `along` (and `along_y` with `both`) on every experience by the sum over its subtree
    /// (children before parents).
    fn subtree_sums(&mut self, both: bool) {
        for &c in self.order.iter().rev() {
            let (c, p) = (c as usize, self.parent[c as usize]);
            if p != NONE {
                self.along[p as usize] += self.along[c];
                if both {
                    self.along_y[p as usize] += self.along_y[c];
                }
            }
        }
    }

    /// Makes the tree again from all links: breadth first from each tree's lowest experience, links
    /// taken in their order; every other link closes a loop.
    fn rebuild(&mut self, experiences: &[Experience], links: &[Link], factor: bool) {
        *self = TreeSolver { along: std::mem::take(&mut self.along), link_variance: self.link_variance, ..Default::default() };
        let n = experiences.len();
        self.parent = vec![NONE; n];
        self.parent_link = vec![NONE; n];
        self.forward = vec![true; n];
        self.root = (0..n as u32).collect();
        self.in_tree = vec![false; n];
        self.tree_yaw = vec![0.0; n];
        self.weight = vec![0.0; n];
        let mut in_tree_link = vec![false; links.len()];
        let mut queue = std::collections::VecDeque::new();
        for start in 0..n {
            if self.in_tree[start] {
                continue;
            }
            queue.push_back(start);
            while let Some(u) = queue.pop_front() {
                let e = &experiences[u];
                let mut adjacent: Vec<usize> = e.links_out.iter().chain(&e.links_in).copied().collect();
                adjacent.sort_unstable();
                for index in adjacent {
                    let link = &links[index];
                    let (from, to) = (link.from.index(), link.to.index());
                    let (other, forward) = if from == u { (to, true) } else { (from, false) };
                    if other == u || self.in_tree[other] {
                        continue;
                    }
                    in_tree_link[index] = true;
                    self.attach(other, u, index, forward, link);
                    queue.push_back(other);
                }
            }
        }
        for (index, link) in links.iter().enumerate() {
            if !in_tree_link[index] && link.from != link.to && link.active {
                self.push_loop(index, link, factor);
            }
        }
        self.known_links = links.len();
    }
}

/// Replaces values placed on experiences by φ: each tree link's subtree sum s (children before parents),
/// integrated down the tree as φ(child) = φ(parent) + w(child) · s(child), roots at 0. With ±1 at a loop
/// link's ends placed, φ(to) − φ(from) of another loop link is the weighted, signed overlap of their tree
/// paths: one row of P W Pᵀ, or with any x placed, (P W Pᵀ x) for every loop link at once.
fn integrate_down_tree(order: &[u32], parent: &[u32], weight: &[f64], values: &mut [f64]) {
    for &c in order.iter().rev() {
        let (c, p) = (c as usize, parent[c as usize]);
        if p != NONE {
            values[p as usize] += values[c];
        }
    }
    for &c in order {
        let (c, p) = (c as usize, parent[c as usize]);
        values[c] = if p == NONE { 0.0 } else { values[p as usize] + weight[c] * values[c] };
    }
}

/// Solves L Lᵀ x = b in place, L packed by rows (see [`TreeSolver::factor`]).
fn solve_packed(factor: &[f64], x: &mut [f64]) {
    let k = x.len();
    let row = |i: usize| &factor[i * (i + 1) / 2..i * (i + 1) / 2 + i + 1];
    for i in 0..k {
        let li = row(i);
        let s = dot(&li[..i], &x[..i]);
        x[i] = (x[i] - s) / li[i];
    }
    for i in (0..k).rev() {
        let li = row(i);
        x[i] /= li[i];
        let xi = x[i];
        for (xj, l) in x[..i].iter_mut().zip(&li[..i]) {
            *xj -= l * xi;
        }
    }
}

/// Σ aᵢ bᵢ in four running sums side by side (one sum is a chain of dependent adds, four times slower).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut sums = [0.0f64; 4];
    let (blocks_a, blocks_b) = (a.chunks_exact(4), b.chunks_exact(4));
    let rest: f64 = blocks_a.remainder().iter().zip(blocks_b.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in blocks_a.zip(blocks_b) {
        for k in 0..4 {
            sums[k] += x[k] * y[k];
        }
    }
    (sums[0] + sums[1]) + (sums[2] + sums[3]) + rest
}

#[cfg(test)]
mod tests;
