//! A route follower's plan, made as it is driven. The legs (traversals in one direction) are counted,
//! not listed, and a leg's points come one at a time as the robot nears them, so memory holds about a
//! lap of points whatever the lap count. Arc lengths are summed in driving order, as an unrolled
//! polyline would sum them, so the pursuit is the same as over the whole plan laid out at once.

use super::Polyline;

/// Which way a leg runs along the route's points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Direction {
    Forward,
    Backward,
}

/// One leg: `repeats` traversals of the route in one direction, worth `laps` laps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct LegSpec {
    pub direction: Direction,
    /// Traversals of the route one after another (a loop's laps in one direction), count.
    pub repeats: u32,
    /// Laps the leg counts for (0 for an open route's uncounted transit).
    pub laps: f64,
}

/// The legs of a route's laps, in driving order: a loop drives its forward, reverse and closing laps
/// as one leg each; an open route alternates direction, forward first, a traversal counting as a lap
/// while laps of its direction remain.
#[derive(Clone, Copy, Debug)]
pub(super) struct RoutePlan {
    closed: bool,
    laps: u32,
    reverse_laps: u32,
    closing_laps: u32,
}

impl RoutePlan {
    pub fn new(closed: bool, laps: u32, reverse_laps: u32, closing_laps: u32) -> Self {
        RoutePlan { closed, laps, reverse_laps, closing_laps }
    }

    /// Number of legs.
    pub fn leg_count(&self) -> u64 {
        if self.closed {
            [self.laps, self.reverse_laps, self.closing_laps].iter().filter(|&&n| n > 0).count() as u64
        } else {
            let (f, r) = self.open_counts();
            if f > r { 2 * f - 1 } else { 2 * r }
        }
    }

    /// Leg `k` (from 0), or None past the last.
    pub fn leg(&self, k: u64) -> Option<LegSpec> {
        if k >= self.leg_count() {
            return None;
        }
        if self.closed {
            let legs = [
                (Direction::Forward, self.laps),
                (Direction::Backward, self.reverse_laps),
                (Direction::Forward, self.closing_laps),
            ];
            let (direction, repeats) = legs.into_iter().filter(|&(_, n)| n > 0).nth(k as usize)?;
            Some(LegSpec { direction, repeats, laps: f64::from(repeats) })
        } else {
            let (f, r) = self.open_counts();
            let (direction, counted) =
                if k.is_multiple_of(2) { (Direction::Forward, k / 2 < f) } else { (Direction::Backward, k / 2 < r) };
            Some(LegSpec { direction, repeats: 1, laps: if counted { 1.0 } else { 0.0 } })
        }
    }

    /// Laps of the whole plan.
    pub fn total_laps(&self) -> f64 {
        f64::from(self.laps) + f64::from(self.reverse_laps) + f64::from(self.closing_laps)
    }

    /// An open route's forward and reverse traversals that count as laps.
    fn open_counts(&self) -> (u64, u64) {
        (u64::from(self.laps) + u64::from(self.closing_laps), u64::from(self.reverse_laps))
    }
}

/// A leg's polyline, made as it is driven: the part from half a lap behind the robot to a stated
/// distance ahead is held.
#[derive(Clone, Debug)]
pub(super) struct LegLine {
    route: Vec<[f64; 2]>,
    closed: bool,
    direction: Direction,
    repeats: u32,
    /// The next point to add: its traversal and its index within the traversal.
    next: (u32, usize),
    held: Polyline,
    end: [f64; 2],
    /// Length of one traversal, metres.
    traversal_m: f64,
}

impl LegLine {
    /// The leg of `spec` over `route`'s points (at least 2, a nonzero traversal length).
    pub fn new(route: &[[f64; 2]], closed: bool, spec: LegSpec) -> Self {
        let mut line = LegLine {
            route: route.to_vec(),
            closed,
            direction: spec.direction,
            repeats: spec.repeats,
            next: (0, 0),
            held: Polyline::new(Vec::new()),
            end: [0.0, 0.0],
            traversal_m: 0.0,
        };
        line.held.push(line.start());
        let one = Polyline::new(std::iter::once(line.start()).chain((0..line.traversal_points()).map(|j| line.point(j))).collect());
        line.traversal_m = one.length_m();
        line.end = one.points[one.points.len() - 1];
        line
    }

    /// Length of one traversal of the route, metres.
    pub fn traversal_m(&self) -> f64 {
        self.traversal_m
    }

    /// The leg's last point.
    pub fn end(&self) -> [f64; 2] {
        self.end
    }

    /// The leg's length, once its last point is held; infinite before.
    pub fn length_when_complete_m(&self) -> f64 {
        if self.complete() { self.held.length_m() } else { f64::INFINITY }
    }

    /// The leg's length estimated from its traversals (exact for one), metres.
    pub fn planned_length_m(&self) -> f64 {
        f64::from(self.repeats) * self.traversal_m
    }

    /// Holds the leg up to `ahead_m` of arc length (or its end). A leg of several traversals drops
    /// its points before `behind_m`; a single traversal, no longer than its route, is kept whole.
    pub fn hold(&mut self, behind_m: f64, ahead_m: f64) {
        while !self.complete() && self.held.length_m() < ahead_m {
            let (repeat, j) = self.next;
            self.held.push(self.point(j));
            self.next = if j + 1 == self.traversal_points() { (repeat + 1, 0) } else { (repeat, j + 1) };
        }
        if self.repeats > 1 {
            self.held.drop_before(behind_m);
        }
    }

    /// Points held now.
    #[cfg(test)]
    pub fn held_points(&self) -> usize {
        self.held.points.len()
    }

    /// True when the leg drives the route more than once, so that its laps look alike.
    pub fn repeats_route(&self) -> bool {
        self.repeats > 1
    }

    /// The point at arc length `s` (clamped to what is held).
    pub fn point_at(&self, s: f64) -> [f64; 2] {
        self.held.point_at(s)
    }

    /// Arc length of the held point nearest to `p` within [s_min, s_max] (see [`Polyline::project`]).
    pub fn project(&self, p: [f64; 2], s_min: f64, s_max: f64) -> f64 {
        self.held.project(p, s_min, s_max)
    }

    fn complete(&self) -> bool {
        self.next.0 >= self.repeats
    }

    fn start(&self) -> [f64; 2] {
        match (self.direction, self.closed) {
            (Direction::Backward, false) => self.route[self.route.len() - 1],
            _ => self.route[0],
        }
    }

    /// Points a traversal adds after the leg's start: a loop returns to its first point.
    fn traversal_points(&self) -> usize {
        if self.closed { self.route.len() } else { self.route.len() - 1 }
    }

    /// The `j`-th point a traversal adds.
    fn point(&self, j: usize) -> [f64; 2] {
        let n = self.route.len();
        match (self.direction, self.closed) {
            (Direction::Forward, true) => self.route[(j + 1) % n],
            (Direction::Backward, true) => self.route[(n - 1 - j) % n],
            (Direction::Forward, false) => self.route[j + 1],
            (Direction::Backward, false) => self.route[n - 2 - j],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The whole leg laid out at once, as the plan's legs were before they were made lazily.
    fn unrolled(route: &[[f64; 2]], closed: bool, spec: LegSpec) -> Polyline {
        let mut line = LegLine::new(route, closed, spec);
        line.hold(0.0, f64::INFINITY);
        line.held
    }

    fn square() -> Vec<[f64; 2]> {
        vec![[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.1, 3.0]]
    }

    #[test]
    fn legs_are_counted_as_the_laps_ask() {
        let legs = |plan: RoutePlan| (0..plan.leg_count()).map(|k| plan.leg(k).expect("leg")).collect::<Vec<_>>();
        let closed = legs(RoutePlan::new(true, 2, 0, 3));
        assert_eq!(closed.len(), 2);
        assert_eq!((closed[0].direction, closed[0].repeats), (Direction::Forward, 2));
        assert_eq!((closed[1].direction, closed[1].repeats), (Direction::Forward, 3));
        let open = legs(RoutePlan::new(false, 2, 0, 0));
        assert_eq!(open.iter().map(|l| l.laps).collect::<Vec<_>>(), vec![1.0, 0.0, 1.0]);
        let open = legs(RoutePlan::new(false, 1, 2, 0));
        assert_eq!(open.iter().map(|l| l.laps).collect::<Vec<_>>(), vec![1.0, 1.0, 0.0, 1.0]);
        assert!(RoutePlan::new(false, 1, 2, 0).leg(4).is_none());
        // Four thousand million laps are a few counters, not a list.
        let many = RoutePlan::new(true, u32::MAX, u32::MAX, u32::MAX);
        assert_eq!(many.leg_count(), 3);
        assert_eq!(many.total_laps(), 3.0 * f64::from(u32::MAX));
        assert_eq!(RoutePlan::new(false, u32::MAX, 0, u32::MAX).leg_count(), 4 * u64::from(u32::MAX) - 1);
    }

    #[test]
    fn a_held_leg_is_the_unrolled_leg_bit_for_bit() {
        let route = square();
        for (closed, direction, repeats) in
            [(true, Direction::Forward, 3), (true, Direction::Backward, 2), (false, Direction::Backward, 1)]
        {
            let spec = LegSpec { direction, repeats, laps: f64::from(repeats) };
            let whole = unrolled(&route, closed, spec);
            let mut line = LegLine::new(&route, closed, spec);
            // Drive along in 0.37 m steps holding a lap behind and 2 m ahead, as the follower does.
            let mut s = 0.0;
            while s < whole.length_m() {
                line.hold(s - line.traversal_m() / 2.0, s + 2.0);
                assert!(line.held.points.len() <= 2 * route.len() + 4, "held {} points", line.held.points.len());
                for q in [s, s + 0.5, s + 1.9] {
                    assert_eq!(line.point_at(q), whole.point_at(q), "point at {q}");
                }
                let p = whole.point_at(s + 0.2);
                let p = [p[0] + 0.05, p[1] - 0.03];
                assert_eq!(line.project(p, s, s + 1.1), whole.project(p, s, s + 1.1));
                s += 0.37;
            }
            assert_eq!(line.length_when_complete_m(), whole.length_m());
            assert_eq!(line.end(), whole.points[whole.points.len() - 1]);
            assert!((line.planned_length_m() - whole.length_m()).abs() < 1e-12 * whole.length_m());
        }
        // The reverse loop leaves the start towards the last waypoint; an open reverse leg starts at the end.
        let back = unrolled(&route, true, LegSpec { direction: Direction::Backward, repeats: 1, laps: 1.0 });
        assert_eq!(back.points, vec![[0.0, 0.0], [0.1, 3.0], [4.0, 3.0], [4.0, 0.0], [0.0, 0.0]]);
        let back = unrolled(&route, false, LegSpec { direction: Direction::Backward, repeats: 1, laps: 1.0 });
        assert_eq!(back.points, vec![[0.1, 3.0], [4.0, 3.0], [4.0, 0.0], [0.0, 0.0]]);
    }
}
