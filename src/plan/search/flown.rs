//! How alike two candidates are as flown (issue 23): on their shortcut waypoint polylines,
//! the paths smoothing and the autopilot fly, not on the graph edges they came from. Two
//! graph paths that zigzag through different Voronoi vertices often shortcut to the same
//! few legs (on the paper's mission 12 of 15 candidates were one path): the rendezvous then
//! has one path to choose from, however many it was given.
//!
//! * [`same_flown_path`]: every point of each polyline within [`FLOWN_SAME_TOLERANCE_M`] of
//!   the other (a Hausdorff distance): a duplicate, dropped;
//! * [`flown_overlap`]: the share of either polyline's length that lies within that
//!   tolerance of the other (the larger share), in `[0, 1]`: held to `[planner] max_overlap`.

use crate::geometry::Vec3;

/// Two flown paths closer than this everywhere are one path; a stretch of one within this
/// of the other is shared. Well inside the clearance (15 m by default) and the turn radii
/// (100 m and more): the autopilot cannot tell such paths apart.
pub const FLOWN_SAME_TOLERANCE_M: f64 = 10.0;
/// Polylines are sampled at this spacing (and at every waypoint) to measure them.
pub const FLOWN_SAMPLE_M: f64 = FLOWN_SAME_TOLERANCE_M / 2.0;

/// Distance from `p` to the polyline `w` (a single point if it has one waypoint).
fn distance_to_polyline(p: Vec3, w: &[Vec3]) -> f64 {
    if w.len() == 1 {
        return p.metric_distance(&w[0]);
    }
    w.windows(2)
        .map(|s| {
            let d = s[1] - s[0];
            let l2 = d.norm_squared();
            let t = if l2 > 0.0 { ((p - s[0]).dot(&d) / l2).clamp(0.0, 1.0) } else { 0.0 };
            p.metric_distance(&(s[0] + d * t))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Samples of polyline `w`, each with the length it stands for: every waypoint and points
/// at most [`FLOWN_SAMPLE_M`] apart between them.
fn samples(w: &[Vec3]) -> Vec<(Vec3, f64)> {
    let mut out = Vec::new();
    for s in w.windows(2) {
        let len = s[0].metric_distance(&s[1]);
        let n = (len / FLOWN_SAMPLE_M).ceil().max(1.0) as usize;
        let step = len / n as f64;
        // The midpoints of n equal pieces, each standing for its piece.
        out.extend((0..n).map(|i| (s[0] + (s[1] - s[0]) * ((i as f64 + 0.5) / n as f64), step)));
    }
    out
}

/// Length of polyline `a` within [`FLOWN_SAME_TOLERANCE_M`] of polyline `b`, and `a`'s length.
fn shared_length(a: &[Vec3], b: &[Vec3]) -> (f64, f64) {
    let s = samples(a);
    let total: f64 = s.iter().map(|(_, l)| l).sum();
    let shared = s.iter().filter(|(p, _)| distance_to_polyline(*p, b) <= FLOWN_SAME_TOLERANCE_M).map(|(_, l)| l).sum();
    (shared, total)
}

/// The larger of the shares of `a`'s and `b`'s lengths that lie within
/// [`FLOWN_SAME_TOLERANCE_M`] of the other polyline, in `[0, 1]` (1 for a polyline without
/// length).
pub fn flown_overlap(a: &[Vec3], b: &[Vec3]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return 0.0;
    }
    let share = |(shared, total): (f64, f64)| if total > 0.0 { (shared / total).clamp(0.0, 1.0) } else { 1.0 };
    share(shared_length(a, b)).max(share(shared_length(b, a)))
}

/// Whether `a` and `b` are the same flown path: every waypoint and sample of each within
/// [`FLOWN_SAME_TOLERANCE_M`] of the other, the ends included.
pub fn same_flown_path(a: &[Vec3], b: &[Vec3]) -> bool {
    let near = |x: &[Vec3], y: &[Vec3]| {
        x.iter().all(|&p| distance_to_polyline(p, y) <= FLOWN_SAME_TOLERANCE_M)
            && samples(x).iter().all(|(p, _)| distance_to_polyline(*p, y) <= FLOWN_SAME_TOLERANCE_M)
    };
    !a.is_empty() && !b.is_empty() && near(a, b) && near(b, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vec3 {
        Vec3::new(x, y, 200.0)
    }

    #[test]
    fn the_same_legs_through_other_points_are_one_path() {
        let a = [v(0.0, 0.0), v(1000.0, 0.0), v(1000.0, 1000.0)];
        // Same legs, an extra waypoint on the first and a corner 6 m off.
        let b = [v(0.0, 0.0), v(400.0, 3.0), v(1004.0, 4.0), v(1000.0, 1000.0)];
        assert!(same_flown_path(&a, &b) && same_flown_path(&b, &a));
        assert!(flown_overlap(&a, &b) > 0.999, "{}", flown_overlap(&a, &b));
        // 30 m off at the corner: another path, sharing most of its length.
        let c = [v(0.0, 0.0), v(1030.0, 0.0), v(1000.0, 1000.0)];
        assert!(!same_flown_path(&a, &c));
        let o = flown_overlap(&a, &c);
        assert!(o > 0.6 && o < 0.7, "{o}");
    }

    #[test]
    fn overlap_is_the_shared_share_of_either_path() {
        let a = [v(0.0, 0.0), v(1000.0, 0.0), v(2000.0, 0.0)];
        // Shares the first 1000 m, then leaves at right angles for 1000 m.
        let b = [v(0.0, 0.0), v(1000.0, 0.0), v(1000.0, 1000.0)];
        let o = flown_overlap(&a, &b);
        assert!((o - 0.505).abs() < 0.01, "{o}");
        // A path 50 m to the side shares nothing but its ends' neighbourhood.
        let c = [v(0.0, 0.0), v(0.0, 50.0), v(2000.0, 50.0), v(2000.0, 0.0)];
        assert!(flown_overlap(&a, &c) < 0.02, "{}", flown_overlap(&a, &c));
        // A short path lying on a long one overlaps it wholly.
        let d = [v(200.0, 0.0), v(500.0, 2.0)];
        assert!(flown_overlap(&a, &d) > 0.999 && !same_flown_path(&a, &d));
    }
}
