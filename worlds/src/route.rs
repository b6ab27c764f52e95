//! Named routes (polylines and loops) and the junction graph used for random exploration.

use rand::Rng;
use rand::SeedableRng;

/// A named route: a polyline (open) or loop (closed) on the floor, in world metres.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Route {
    pub name: String,
    /// Waypoints (x, y) in metres.
    pub points: Vec<[f64; 2]>,
    /// True when the last point connects back to the first.
    pub closed: bool,
}

impl Route {
    /// Segments (start, end) in driving order, including the closing one of a loop.
    pub fn segments(&self) -> Vec<([f64; 2], [f64; 2])> {
        let n = self.points.len();
        let count = if self.closed { n } else { n.saturating_sub(1) };
        (0..count).map(|i| (self.points[i], self.points[(i + 1) % n])).collect()
    }

    /// Total length in metres.
    pub fn length_m(&self) -> f64 {
        self.segments().iter().map(|(a, b)| (b[0] - a[0]).hypot(b[1] - a[1])).sum()
    }

    /// Points every `step_m` metres along the route (first point included, ends of segments included).
    pub fn sample(&self, step_m: f64) -> Vec<[f64; 2]> {
        let step = if step_m > 0.0 && step_m.is_finite() { step_m } else { 0.1 };
        let mut out = Vec::new();
        for (a, b) in self.segments() {
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let n = (len / step).ceil().max(1.0) as usize;
            for k in 0..n {
                let t = k as f64 / n as f64;
                out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            }
        }
        if let Some(last) = self.points.last().filter(|_| !self.closed) {
            out.push(*last);
        }
        out
    }
}

/// A junction (decision point) of the route graph.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Junction {
    /// Unique name.
    pub name: String,
    /// Position (x, y) in metres.
    pub position: [f64; 2],
}

/// Undirected graph of junctions; every edge is a straight drive through free space.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RouteGraph {
    /// Junctions; edges index into this list.
    pub nodes: Vec<Junction>,
    /// Undirected edges as node indices.
    pub edges: Vec<[u32; 2]>,
}

impl RouteGraph {
    /// Index of the junction called `name`.
    pub fn node(&self, name: &str) -> Option<u32> {
        self.nodes.iter().position(|n| n.name == name).map(|i| i as u32)
    }

    /// Neighbours of `node`, in edge order.
    pub fn neighbours(&self, node: u32) -> Vec<u32> {
        self.edges
            .iter()
            .filter_map(|&[a, b]| if a == node { Some(b) } else if b == node { Some(a) } else { None })
            .collect()
    }

    /// A random walk of `steps` moves from `start` (seeded ChaCha8, deterministic): at each junction a
    /// uniformly chosen neighbour other than the one just left, unless it is a dead end. Returns the
    /// visited node indices including `start`; stops early at an isolated node or an unknown `start`.
    pub fn random_walk(&self, start: u32, steps: usize, seed: u64) -> Vec<u32> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        if start as usize >= self.nodes.len() {
            return Vec::new();
        }
        let mut walk = vec![start];
        let mut previous: Option<u32> = None;
        for _ in 0..steps {
            let here = *walk.last().expect("walk starts non-empty");
            let all = self.neighbours(here);
            let onward: Vec<u32> = all.iter().copied().filter(|&n| Some(n) != previous).collect();
            let choices = if onward.is_empty() { all } else { onward };
            if choices.is_empty() {
                break;
            }
            let next = choices[rng.random_range(0..choices.len())];
            previous = Some(here);
            walk.push(next);
        }
        walk
    }

    /// The open route through the junctions `nodes` (indices out of range are skipped).
    pub fn to_route(&self, name: &str, nodes: &[u32]) -> Route {
        Route {
            name: name.to_string(),
            points: nodes.iter().filter_map(|&i| self.nodes.get(i as usize)).map(|n| n.position).collect(),
            closed: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_graph() -> RouteGraph {
        let nodes = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
            .iter()
            .enumerate()
            .map(|(i, p)| Junction { name: format!("n{i}"), position: *p })
            .collect();
        RouteGraph { nodes, edges: vec![[0, 1], [1, 2], [2, 3], [3, 0]] }
    }

    #[test]
    fn loop_length_and_sampling() {
        let r = Route { name: "sq".into(), points: vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]], closed: true };
        assert!((r.length_m() - (3.0 + 5f64.sqrt())).abs() < 1e-12);
        let s = r.sample(0.5);
        assert_eq!(s[0], [0.0, 0.0]);
        assert!(s.windows(2).all(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) <= 0.5 + 1e-12));
    }

    #[test]
    fn walk_is_deterministic_and_follows_edges() {
        let g = square_graph();
        let w = g.random_walk(0, 20, 7);
        assert_eq!(w, g.random_walk(0, 20, 7));
        assert_eq!(w.len(), 21);
        for p in w.windows(2) {
            assert!(g.neighbours(p[0]).contains(&p[1]));
        }
        // On a cycle without backtracking the walk goes round one way.
        assert!(w.windows(3).all(|t| t[0] != t[2]));
        assert_eq!(g.node("n2"), Some(2));
    }
}
