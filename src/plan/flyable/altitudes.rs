//! Sets of altitudes (sorted, disjoint closed intervals) and the free altitudes the
//! obstacles leave over a ground point: what the profile's corridor
//! ([`super::profile`]) and the band search ([`crate::plan::search::bands`]) are made of.
//!
//! May import: `geometry` only.

use crate::geometry::ObstacleIndex;

/// Slack on band tests, metres (rounding of sums over thousands of steps).
pub const BAND_TOL_M: f64 = 1e-6;

/// Altitude intervals, sorted and disjoint.
pub type Set = Vec<(f64, f64)>;

/// The free altitudes at `(x, y)` with `margin` inside `[floor, ceil]`, of the obstacles
/// `near` (those that may stand over the point: [`crate::geometry::GroundLeg::at`]).
pub fn free_set(
    obstacles: &ObstacleIndex,
    near: impl IntoIterator<Item = usize>,
    (x, y): (f64, f64),
    margin: f64,
    (floor, ceil): (f64, f64),
) -> Set {
    let spans = near.into_iter().filter_map(|id| obstacles.obstacles()[id].forbidden_span(x, y, margin)).collect();
    free_of(spans, (floor, ceil))
}

/// The altitudes of `[floor, ceil]` outside every span of `spans`.
pub fn free_of(mut spans: Vec<(f64, f64)>, (floor, ceil): (f64, f64)) -> Set {
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::with_capacity(spans.len() + 1);
    let mut lo = floor;
    for (a, b) in spans {
        if a > lo {
            out.push((lo, a.min(ceil)));
        }
        lo = lo.max(b);
        if lo >= ceil {
            break;
        }
    }
    if lo < ceil {
        out.push((lo, ceil));
    }
    out.retain(|(a, b)| a <= b);
    out
}

/// [`free_set`] with two margins at once, `(wide, tight)` (`tight <= wide`): an obstacle
/// that forbids nothing with the wide margin forbids nothing with the tight one.
pub fn free_sets(
    obstacles: &ObstacleIndex,
    near: impl IntoIterator<Item = usize>,
    (x, y): (f64, f64),
    (wide, tight): (f64, f64),
    floor_ceil: (f64, f64),
) -> (Set, Set) {
    let solids = obstacles.obstacles();
    let (mut w, mut t) = (Vec::new(), Vec::new());
    for id in near {
        if let Some(span) = solids[id].forbidden_span(x, y, wide) {
            w.push(span);
            t.extend(solids[id].forbidden_span(x, y, tight));
        }
    }
    (free_of(w, floor_ceil), free_of(t, floor_ceil))
}

pub fn contains(set: &Set, z: f64) -> bool {
    set.iter().any(|&(a, b)| z >= a - BAND_TOL_M && z <= b + BAND_TOL_M)
}

/// `set` with `z` in it (as a point interval where it is not).
pub fn with_point(mut set: Set, z: f64) -> Set {
    if !contains(&set, z) {
        set.push((z, z));
        set.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    set
}

/// Every interval of `set` grown by `down` below and `up` above, merged.
pub fn grown(set: &Set, down: f64, up: f64) -> Set {
    let mut out: Set = Vec::with_capacity(set.len());
    grown_into(set, down, up, &mut out);
    out
}

/// [`grown`] into `out` (its old contents dropped; no allocation once it is large enough).
pub fn grown_into(set: &[(f64, f64)], down: f64, up: f64, out: &mut Set) {
    out.clear();
    for &(a, b) in set {
        let (a, b) = (a - down, b + up);
        match out.last_mut() {
            Some(l) if a <= l.1 => l.1 = l.1.max(b),
            _ => out.push((a, b)),
        }
    }
}

/// The intersection of two sets.
pub fn meet(p: &Set, q: &Set) -> Set {
    let mut out = Vec::new();
    meet_into(p, q, &mut out);
    out
}

/// [`meet`] into `out` (its old contents dropped).
pub fn meet_into(p: &[(f64, f64)], q: &[(f64, f64)], out: &mut Set) {
    out.clear();
    let (mut i, mut j) = (0, 0);
    while i < p.len() && j < q.len() {
        let (a, b) = (p[i].0.max(q[j].0), p[i].1.min(q[j].1));
        if a <= b {
            out.push((a, b));
        }
        if p[i].1 < q[j].1 { i += 1 } else { j += 1 }
    }
}

/// The union of two sets.
pub fn union(p: &Set, q: &Set) -> Set {
    let mut all: Set = p.iter().chain(q).copied().collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    grown(&all, 0.0, 0.0)
}

/// The altitudes of `p` not in `q`, without pieces narrower than `sliver`.
pub fn minus(p: &Set, q: &Set, sliver: f64) -> Set {
    let mut out = Vec::new();
    for &(a, b) in p {
        // `lo`: the lowest altitude of this interval not yet known to be in `q` (itself in
        // `q` once an interval of `q` ends there).
        let (mut lo, mut lo_in_q) = (a, false);
        for &(c, d) in q.iter().filter(|&&(c, d)| d >= a && c <= b) {
            if c > lo && c - lo >= sliver {
                out.push((lo, c.min(b)));
            }
            if d >= lo {
                (lo, lo_in_q) = (d, true);
            }
        }
        if (b > lo || (b == lo && !lo_in_q)) && b - lo >= sliver {
            out.push((lo, b));
        }
    }
    out
}

/// The point of `set` nearest to `z` (`set` not empty).
pub fn nearest(set: &Set, z: f64) -> f64 {
    set.iter().map(|&(a, b)| z.clamp(a, b)).min_by(|x, y| (x - z).abs().total_cmp(&(y - z).abs())).unwrap_or(z)
}

pub fn show(set: &Set) -> String {
    if set.is_empty() {
        return "none".into();
    }
    set.iter().map(|(a, b)| format!("{a:.1}..{b:.1} m")).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec3;

    #[test]
    fn altitude_sets_unite_and_subtract_as_intervals_do() {
        let p: Set = vec![(0.0, 10.0), (20.0, 30.0)];
        let q: Set = vec![(5.0, 22.0), (40.0, 50.0)];
        assert_eq!(union(&p, &q), vec![(0.0, 30.0), (40.0, 50.0)]);
        assert_eq!(minus(&p, &q, 0.0), vec![(0.0, 5.0), (22.0, 30.0)]);
        assert_eq!(minus(&q, &p, 0.0), vec![(10.0, 20.0), (40.0, 50.0)]);
        // Pieces narrower than the sliver are not kept; nothing of a covered set is left.
        assert_eq!(minus(&vec![(0.0, 10.0)], &vec![(0.2, 9.9)], 0.5), Vec::<(f64, f64)>::new());
        assert_eq!(minus(&p, &union(&p, &q), 0.0), Vec::<(f64, f64)>::new());
        assert_eq!(minus(&vec![(5.0, 5.0)], &Vec::new(), 0.0), vec![(5.0, 5.0)]);
        // Every altitude of p is in (p - q) or in q.
        for k in 0..=300 {
            let z = k as f64 * 0.1;
            if contains(&p, z) {
                assert!(contains(&minus(&p, &q, 0.0), z) || contains(&q, z), "{z}");
            }
        }
    }

    #[test]
    fn two_margins_at_once_are_the_free_sets_of_each() {
        let obstacles = ObstacleIndex::new(vec![
            crate::geometry::Obstacle::Sphere { center: Vec3::new(0.0, 0.0, 100.0), radius: 30.0 },
            crate::geometry::Obstacle::Cylinder { cx: 20.0, cy: 0.0, radius: 5.0, base_z: 0.0, top_z: 40.0 },
        ]);
        for x in [-40.0, -10.0, 0.0, 12.0, 25.0, 33.0, 60.0] {
            let (w, t) = free_sets(&obstacles, 0..2, (x, 3.0), (20.0, 10.0), (0.0, 300.0));
            assert_eq!(w, free_set(&obstacles, 0..2, (x, 3.0), 20.0, (0.0, 300.0)), "{x}");
            assert_eq!(t, free_set(&obstacles, 0..2, (x, 3.0), 10.0, (0.0, 300.0)), "{x}");
        }
    }
}
