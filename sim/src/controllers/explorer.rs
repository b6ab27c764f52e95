//! A random walk over the route graph, a random branch at every junction (RatSLAM's "random path at
//! intersections").

use super::*;

/// Random-exploration settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorerConfig {
    /// Cruise speed, m/s.
    pub speed_m_s: f64,
    /// Pure-pursuit look-ahead distance, metres.
    pub look_ahead_m: f64,
    /// Route waypoints closer than this are one graph node (a junction when routes meet), metres.
    pub merge_distance_m: f64,
    /// Heading error above which the robot stops and turns in place, degrees.
    pub turn_in_place_deg: f64,
    /// Probability of turning back at a node that is not a dead end (0 = never), dimensionless.
    pub turn_back_probability: f64,
}

impl Default for ExplorerConfig {
    fn default() -> Self {
        ExplorerConfig {
            speed_m_s: 0.4,
            look_ahead_m: 0.6,
            merge_distance_m: 0.05,
            turn_in_place_deg: 60.0,
            turn_back_probability: 0.0,
        }
    }
}

/// The route graph: nodes (merged waypoints of every route) and undirected edges along the routes.
#[derive(Clone, Debug, Default)]
pub struct WaypointGraph {
    pub nodes: Vec<[f64; 2]>,
    pub neighbours: Vec<Vec<usize>>,
}

impl WaypointGraph {
    /// Builds the graph of all routes of `world`, merging waypoints closer than `merge_distance_m`.
    pub fn from_routes(routes: &[Route], merge_distance_m: f64) -> Self {
        let mut g = WaypointGraph::default();
        for route in routes {
            let ids: Vec<usize> = route.points.iter().map(|&p| g.node(p, merge_distance_m)).collect();
            for w in ids.windows(2) {
                g.link(w[0], w[1]);
            }
            if route.closed && ids.len() > 2 {
                g.link(ids[ids.len() - 1], ids[0]);
            }
        }
        g
    }

    fn node(&mut self, p: [f64; 2], merge: f64) -> usize {
        if let Some(i) = self.nodes.iter().position(|q| (q[0] - p[0]).hypot(q[1] - p[1]) <= merge) {
            return i;
        }
        self.nodes.push(p);
        self.neighbours.push(Vec::new());
        self.nodes.len() - 1
    }

    fn link(&mut self, a: usize, b: usize) {
        if a != b && !self.neighbours[a].contains(&b) {
            self.neighbours[a].push(b);
            self.neighbours[b].push(a);
        }
    }

    /// Nodes with three or more edges.
    pub fn junctions(&self) -> Vec<usize> {
        (0..self.nodes.len()).filter(|&i| self.neighbours[i].len() >= 3).collect()
    }
}

/// Drives a random walk over the route graph: at each node a uniformly random edge other than the one it
/// came from (turning back only at dead ends, or with `turn_back_probability`).
#[derive(Debug)]
pub struct Explorer {
    graph: WaypointGraph,
    path: Polyline,
    /// Last two nodes of the planned path (previous, current end).
    tail: (usize, usize),
    s_m: f64,
    pursuit: Pursuit,
    turn_back_probability: f64,
    rng: ChaCha8Rng,
}

impl Explorer {
    pub fn new(
        config: &ExplorerConfig,
        limits: &MotionLimits,
        world: &World,
        start: Pose2,
        seed: u64,
    ) -> Result<Self, ControllerError> {
        let p = "controller.explorer";
        positive(p, "speed_m_s", config.speed_m_s)?;
        positive(p, "look_ahead_m", config.look_ahead_m)?;
        positive(p, "merge_distance_m", config.merge_distance_m)?;
        angle_0_180(p, "turn_in_place_deg", config.turn_in_place_deg)?;
        if !(0.0..=1.0).contains(&config.turn_back_probability) {
            return Err(config_error(&format!("{p}.turn_back_probability"), "must be in [0, 1]"));
        }
        let graph = WaypointGraph::from_routes(&world.routes, config.merge_distance_m);
        if graph.nodes.len() < 2 {
            return Err(config_error(
                "controller.kind",
                format!("explorer: world {} has no route graph (no routes)", world.name),
            ));
        }
        let here = [start.x_m, start.y_m];
        let nearest = (0..graph.nodes.len())
            .min_by(|&a, &b| dist(graph.nodes[a], here).total_cmp(&dist(graph.nodes[b], here)))
            .expect("graph has nodes");
        // First edge: the neighbour best aligned with the start heading.
        let heading = [start.yaw_rad.cos(), start.yaw_rad.sin()];
        let next = graph.neighbours[nearest]
            .iter()
            .copied()
            .max_by(|&a, &b| {
                let score = |n: usize| {
                    let d = [graph.nodes[n][0] - graph.nodes[nearest][0], graph.nodes[n][1] - graph.nodes[nearest][1]];
                    (d[0] * heading[0] + d[1] * heading[1]) / d[0].hypot(d[1]).max(1e-9)
                };
                score(a).total_cmp(&score(b))
            })
            .ok_or_else(|| config_error("controller.kind", "explorer: the start node has no edges"))?;
        let path = Polyline::new(vec![graph.nodes[nearest], graph.nodes[next]]);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(3);
        Ok(Explorer {
            graph,
            path,
            tail: (nearest, next),
            s_m: 0.0,
            pursuit: Pursuit {
                speed_m_s: config.speed_m_s,
                look_ahead_m: config.look_ahead_m,
                turn_in_place_rad: config.turn_in_place_deg.to_radians(),
                max_yaw_rate_rad_s: limits.max_yaw_rate_deg_s.to_radians(),
            },
            turn_back_probability: config.turn_back_probability,
            rng,
        })
    }

    /// Appends the next node chosen at random at the path's end.
    pub(super) fn extend(&mut self) {
        let (prev, cur) = self.tail;
        let options: Vec<usize> = self.graph.neighbours[cur].iter().copied().filter(|&n| n != prev).collect();
        let turn_back = self.turn_back_probability > 0.0 && self.rng.random::<f64>() < self.turn_back_probability;
        let next =
            if options.is_empty() || turn_back { prev } else { options[self.rng.random_range(0..options.len())] };
        self.path.push(self.graph.nodes[next]);
        self.tail = (cur, next);
    }

    /// Graph nodes visited or planned so far (for tests and plots).
    pub fn planned_points(&self) -> &[[f64; 2]] {
        &self.path.points
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl Controller for Explorer {
    fn command(&mut self, obs: &Observation) -> VelocityCommand {
        let p = [obs.pose.x_m, obs.pose.y_m];
        while self.path.length_m() < self.s_m + 2.0 * self.pursuit.look_ahead_m + 1.0 {
            self.extend();
        }
        let search = self.pursuit.look_ahead_m + 0.5;
        self.s_m = self.s_m.max(self.path.project(p, self.s_m, self.s_m + search));
        let goal = self.path.point_at(self.s_m + self.pursuit.look_ahead_m);
        self.pursuit.command(obs.pose, goal)
    }

    fn teleported(&mut self, pose: Pose2) {
        // Re-plan from the node nearest the new pose.
        let here = [pose.x_m, pose.y_m];
        let g = &self.graph;
        let nearest = (0..g.nodes.len()).min_by(|&a, &b| dist(g.nodes[a], here).total_cmp(&dist(g.nodes[b], here)));
        if let Some(n) = nearest {
            let prev = g.neighbours[n].first().copied().unwrap_or(n);
            self.path = Polyline::new(vec![g.nodes[n]]);
            self.tail = (prev, n);
            self.s_m = 0.0;
        }
    }
}
