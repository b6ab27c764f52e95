//! Exact nearest-view search over the coarse index: lower bounds first, exact distances only where a
//! bound cannot rule a template out.

use super::*;

/// Exact nearest view under `value(i, |q − b_i|²)` (monotone in the squared distance for each i, and
/// `value(i, lower bound)` a lower bound of it). Every view whose value is ≤ `radius(best)` gets its
/// exact value, recorded in `scratch.evaluated`; `sq_limit(i, r)` is a squared distance beyond which
/// view i's value exceeds r, where a visited view's distance is given up. Ties go to the lower id.
pub(super) fn search(
    store: &TemplateStore,
    s: &mut Scratch,
    parallel_min: usize,
    query: &[f32],
    value: impl Fn(usize, f64) -> f64,
    radius: impl Fn(f64) -> f64,
    sq_limit: impl Fn(usize, f64) -> f32,
) -> (usize, f64) {
    s.evaluated.clear();
    if !store.has_coarse() {
        store.exact_sq_distances(query, &mut s.bounds, parallel_min);
        s.evaluated.extend(
            s.bounds
                .iter()
                .enumerate()
                .map(|(i, &d)| (i, value(i, d as f64))),
        );
        return argmin_pairs(&s.evaluated);
    }
    store.project_into(&query[..store.dim], &mut s.query_coarse);
    store.coarse_sq_distances(&s.query_coarse, &mut s.bounds, parallel_min);
    let lower = |i: usize, b: f32| value(i, (b as f64) * (1.0 - BOUND_SLACK));
    // Seed with the template of smallest bound, then visit every bound ≤ radius(best), nearest first.
    let mut seed = 0;
    let mut seed_bound = f64::INFINITY;
    for (i, &b) in s.bounds.iter().enumerate() {
        let v = lower(i, b);
        if v < seed_bound {
            seed_bound = v;
            seed = i;
        }
    }
    let mut best = (
        seed,
        value(seed, store::sq_dist(query, store.padded_row(seed)) as f64),
    );
    s.evaluated.push(best);
    let cutoff = radius(best.1);
    s.order.clear();
    s.order.extend(
        s.bounds
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != seed)
            .map(|(i, &b)| (lower(i, b), i))
            .filter(|&(v, _)| v <= cutoff),
    );
    // The nearest bounds first, so the radius shrinks early; then the rest in the order of the store, so
    // that rows are read front to back (the order changes the work, not the result: the best's ties go
    // to the lower id, and the candidates are sorted). Sorting every visited bound cost as much as the
    // distances, and visiting them in bound order made every row read a cache miss.
    let by_bound = |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    let nearest = SORTED_NEAREST_BOUNDS.min(s.order.len());
    s.nearest.clear();
    s.nearest.extend_from_slice(&s.order);
    if nearest < s.nearest.len() {
        s.nearest.select_nth_unstable_by(nearest, by_bound);
        s.nearest.truncate(nearest);
    }
    s.nearest.sort_by(by_bound);
    // The sorted nearest are the likeliest to lie within the radius: their f32 rows are read at once.
    // Past them, most candidates lie beyond it and are ruled out from their bfloat16 rows first.
    let mut visit = |bound: f64, i: usize, evaluated: &mut Vec<(usize, f64)>, half_first: bool| -> bool {
        let r = radius(best.1);
        if bound > r {
            return false;
        }
        // A template beyond the radius can be neither the best nor a candidate (both lie within it, and it
        // only shrinks): its distance is given up once past it.
        let limit = sq_limit(i, r);
        if half_first && store.half_exceeds(i, query, limit, BOUND_SLACK) {
            return true;
        }
        if let Some(d_sq) = store::sq_dist_within(query, store.padded_row(i), limit) {
            let v = value(i, d_sq as f64);
            evaluated.push((i, v));
            if v < best.1 || (v == best.1 && i < best.0) {
                best = (i, v);
            }
        }
        true
    };
    for &(bound, i) in &s.nearest {
        // Past a sorted bound beyond the radius, every bound is beyond it.
        if !visit(bound, i, &mut s.evaluated, false) {
            return best;
        }
    }
    if let Some(&last) = s.nearest.last().filter(|_| nearest < s.order.len()) {
        for &(bound, i) in &s.order {
            if by_bound(&(bound, i), &last) == std::cmp::Ordering::Greater {
                visit(bound, i, &mut s.evaluated, true);
            }
        }
    }
    best
}

/// Bounds visited in sorted order by [`search`] before the rest.
pub(super) const SORTED_NEAREST_BOUNDS: usize = 64;

/// The least f32 that is ≥ `x` (+∞ beyond f32's range or for NaN).
pub(super) fn f32_at_least(x: f64) -> f32 {
    let f = x as f32;
    if x.is_nan() {
        f32::INFINITY
    } else if (f as f64) < x {
        f.next_up()
    } else {
        f
    }
}


pub(super) fn argmin(values: &[f64]) -> (usize, f64) {
    values.iter().copied().enumerate().fold(
        (0, f64::INFINITY),
        |b, (i, v)| if v < b.1 { (i, v) } else { b },
    )
}

pub(super) fn argmin_pairs(pairs: &[(usize, f64)]) -> (usize, f64) {
    pairs.iter().copied().fold(
        (0, f64::INFINITY),
        |b, (i, v)| if v < b.1 { (i, v) } else { b },
    )
}
