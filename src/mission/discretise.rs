//! Lines, arcs and loops -> the waypoint polyline an autopilot flies.
//!
//! An autopilot flies straight between waypoints and switches to the next one within its
//! acceptance radius, so the polyline must both hug the curve (chord deviation under a
//! tolerance) and keep waypoints far enough apart that the switching does not skip them
//! (spacing at least a minimum). The polyline is chosen greedily along the path: each
//! chord is the longest that stays within the tolerance of the curve, measured against a
//! dense sampling of it, and never shorter than the minimum spacing; then waypoints on arcs
//! are pushed outward so that the polyline is as long as the curve (see [`discretise`]).

use crate::geometry::obstacle::point_segment_distance;
use crate::geometry::{DIRECTION_MIN_NORM, Path, Vec3};

/// Arc length between the dense samples against which chord deviation is measured; the
/// sampling itself can then hide at most r(1 - cos(step / 2r)), under 0.1 mm here.
const DENSE_STEP_M: f64 = 0.25;
/// Lines are sampled too (more coarsely: they add no deviation of their own) so that a chord
/// stretched to the minimum spacing can end part-way along a line.
const LINE_STEP_M: f64 = 1.0;
/// Share of the tolerance kept as margin for what the dense sampling cannot see.
const TOLERANCE_MARGIN: f64 = 1e-3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscretiseOptions {
    /// Largest distance between the path and the polyline, metres.
    pub chord_tolerance_m: f64,
    /// Smallest distance between consecutive waypoints, metres.
    pub min_spacing_m: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiscretiseError {
    #[error("empty path")]
    Empty,
    #[error(
        "cannot discretise the turn near [{x:.1}, {y:.1}, {z:.1}]: a chord of the minimum spacing {spacing_m:.1} m deviates {deviation_m:.2} m from it, more than the chord tolerance {tolerance_m:.2} m; raise discretise.chord_tolerance_m or lower acceptance_radius_m / discretise.min_spacing_factor",
        x = at.x, y = at.y, z = at.z
    )]
    SpacingConflict { at: Vec3, spacing_m: f64, deviation_m: f64, tolerance_m: f64 },
}

/// Largest heading change between consecutive waypoints (unless the minimum spacing needs
/// more): an autopilot follows gentle waypoint corners closely, sharp ones it cuts.
pub const MAX_TURN_PER_WAYPOINT_RAD: f64 = 0.35;
/// Sweeps of the length-restoring adjustment (it converges geometrically; 8 is plenty).
const RESTORE_SWEEPS: usize = 8;

/// The waypoint polyline of `path`: its start, then every waypoint up to and including its end.
///
/// Vertices are first chosen on the curve (greedily, as described in the module doc), then
/// those on arcs are pushed outward from their arc's centre until each polyline piece is
/// as long as the curve it replaces: a chord inside an arc is shorter than the arc, and an
/// autopilot that follows the curve would arrive late by the difference. The push-out also
/// lowers the deviation (the polyline then crosses the arc instead of lying inside it).
pub fn discretise(path: &Path, opt: DiscretiseOptions) -> Result<Vec<Vec3>, DiscretiseError> {
    let dense = dense_samples(path);
    if dense.len() < 2 {
        return Err(DiscretiseError::Empty);
    }
    let pts: Vec<Vec3> = dense.iter().map(|d| d.p).collect();
    let tol = opt.chord_tolerance_m * (1.0 - TOLERANCE_MARGIN);
    let last = dense.len() - 1;
    let deviation = |i: usize, j: usize| -> f64 {
        pts[i + 1..j].iter().map(|&p| point_segment_distance(p, pts[i], pts[j])).fold(0.0, f64::max)
    };
    let turn = |i: usize, j: usize| -> f64 { dense[i].t.dot(&dense[j].t).clamp(-1.0, 1.0).acos() };
    let mut chosen = vec![0usize];
    let mut i = 0;
    while i < last {
        // Longest chord within the tolerance and the turn limit.
        let mut j = i + 1;
        while j < last && deviation(i, j + 1) <= tol && turn(i, j + 1) <= MAX_TURN_PER_WAYPOINT_RAD {
            j += 1;
        }
        // Never closer than the minimum spacing (except that the path must end at its end).
        if pts[i].metric_distance(&pts[j]) < opt.min_spacing_m && j < last {
            let mut k = j;
            while k < last && pts[i].metric_distance(&pts[k]) < opt.min_spacing_m {
                k += 1;
            }
            let dev = deviation(i, k);
            if dev > opt.chord_tolerance_m {
                return Err(DiscretiseError::SpacingConflict {
                    at: pts[i],
                    spacing_m: opt.min_spacing_m,
                    deviation_m: dev,
                    tolerance_m: opt.chord_tolerance_m,
                });
            }
            j = k;
        }
        // A last stub shorter than the spacing: end this chord at the end instead, if the
        // tolerance allows; otherwise pull this waypoint back so the stub is long enough.
        if j < last && pts[j].metric_distance(&pts[last]) < opt.min_spacing_m {
            if deviation(i, last) <= tol {
                j = last;
            } else {
                let mut k = j;
                while k > i + 1 && pts[k].metric_distance(&pts[last]) < opt.min_spacing_m {
                    k -= 1;
                }
                if pts[i].metric_distance(&pts[k]) >= opt.min_spacing_m || i == 0 {
                    j = k;
                }
            }
        }
        chosen.push(j);
        i = j;
    }
    let mut out: Vec<Vec3> = chosen.iter().map(|&k| pts[k]).collect();
    restore_lengths(&mut out, &chosen, &dense, tol, opt.min_spacing_m);
    Ok(out)
}

/// Push waypoints lying on arcs outward from the arc centre so that the two polyline pieces
/// at each are as long as the curve between its neighbours (Gauss-Seidel over the vertices;
/// ends and vertices on lines stay where they are).
fn restore_lengths(out: &mut [Vec3], chosen: &[usize], dense: &[Dense], tol: f64, min_spacing: f64) {
    let n = out.len();
    if n < 3 {
        return;
    }
    for _ in 0..RESTORE_SWEEPS {
        for k in 1..n - 1 {
            let Some(c) = dense[chosen[k]].center else { continue };
            let on_curve = dense[chosen[k]].p;
            let Some(dir) = (on_curve - c).try_normalize(DIRECTION_MIN_NORM) else { continue };
            let want = dense[chosen[k + 1]].s - dense[chosen[k - 1]].s;
            let (a, b) = (out[k - 1], out[k + 1]);
            let len = |d: f64| (on_curve + dir * d).metric_distance(&a) + b.metric_distance(&(on_curve + dir * d));
            if len(0.0) >= want {
                out[k] = on_curve;
                continue;
            }
            // The length grows with the push-out; bracket and bisect.
            let mut hi = 0.05 * (a.metric_distance(&b) + 1e-3);
            while len(hi) < want && hi < 1e3 {
                hi *= 2.0;
            }
            let mut lo = 0.0;
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if len(mid) < want { lo = mid } else { hi = mid }
            }
            // Never beyond the tolerance: the curve between the neighbours must stay within
            // it of the two pieces (the speed trim absorbs whatever length is left).
            let deviation = |d: f64| {
                let v = on_curve + dir * d;
                dense[chosen[k - 1]..=chosen[k + 1]]
                    .iter()
                    .map(|q| point_segment_distance(q.p, a, v).min(point_segment_distance(q.p, v, b)))
                    .fold(0.0, f64::max)
            };
            let mut push = 0.5 * (lo + hi);
            if deviation(push) > tol {
                let (mut ok, mut bad) = (0.0, push);
                for _ in 0..40 {
                    let mid = 0.5 * (ok + bad);
                    if deviation(mid) <= tol { ok = mid } else { bad = mid }
                }
                push = ok;
            }
            out[k] = on_curve + dir * push;
        }
    }
    // A vertex moved before its neighbour can leave a piece out of tolerance: put such
    // pieces' ends back on the curve (where every piece was within it) until none is left.
    let piece_deviation = |out: &[Vec3], k: usize| {
        dense[chosen[k]..=chosen[k + 1]]
            .iter()
            .map(|q| point_segment_distance(q.p, out[k], out[k + 1]))
            .fold(0.0, f64::max)
    };
    loop {
        // Out of tolerance, or pulled under the minimum spacing that it had on the curve.
        let short = |out: &[Vec3], k: usize| {
            out[k].metric_distance(&out[k + 1]) < min_spacing
                && dense[chosen[k]].p.metric_distance(&dense[chosen[k + 1]].p) >= min_spacing
        };
        let bad: Vec<usize> = (0..n - 1).filter(|&k| piece_deviation(out, k) > tol || short(out, k)).collect();
        let mut changed = false;
        for k in bad {
            for v in [k, k + 1] {
                let on_curve = dense[chosen[v]].p;
                if out[v] != on_curve {
                    out[v] = on_curve;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
}

/// A dense sample: point, arc length from the start, unit tangent, and the centre of the
/// arc it lies on (`None` on lines).
#[derive(Debug, Clone, Copy)]
struct Dense {
    p: Vec3,
    s: f64,
    t: Vec3,
    center: Option<Vec3>,
}

/// Arcs sampled every [`DENSE_STEP_M`], lines every [`LINE_STEP_M`].
fn dense_samples(path: &Path) -> Vec<Dense> {
    let mut out: Vec<Dense> = Vec::new();
    let mut base = 0.0;
    let mut push = |d: Dense| {
        if out.last().is_none_or(|q: &Dense| q.p.metric_distance(&d.p) > 1e-9) {
            out.push(d);
        }
    };
    for seg in &path.segments {
        let len = seg.length();
        match seg.as_arc() {
            Some(a) => {
                let n = ((a.length() / DENSE_STEP_M).ceil() as usize).max(8);
                for k in 0..=n {
                    let t = a.sweep * k as f64 / n as f64;
                    // The exact start: point_at_angle(0) = center + (start - center) rounds.
                    let p = if k == 0 { a.start } else { a.point_at_angle(t) };
                    // Arc ends are joints with the next piece: they are not pushed out.
                    let center = (k > 0 && k < n).then_some(a.center);
                    let along =
                        if a.rise == 0.0 { a.radius * t } else { a.length() * t / a.sweep.max(f64::MIN_POSITIVE) };
                    push(Dense { p, s: base + along, t: a.tangent_at_angle(t), center });
                }
            }
            None => {
                let n = ((len / LINE_STEP_M).ceil() as usize).max(1);
                let t = seg.start_tangent().unwrap_or(Vec3::zeros());
                for k in 0..=n {
                    let f = k as f64 / n as f64;
                    push(Dense { p: seg.start().lerp(&seg.end(), f), s: base + len * f, t, center: None });
                }
            }
        }
        base += len;
    }
    out
}

/// Length of a polyline.
pub fn polyline_length(points: &[Vec3]) -> f64 {
    points.windows(2).map(|w| w[0].metric_distance(&w[1])).sum()
}

/// Largest distance from the dense sampling of `path` to the polyline (for checks).
pub fn max_deviation(path: &Path, polyline: &[Vec3]) -> f64 {
    dense_samples(path)
        .into_iter()
        .map(|d| d.p)
        .map(|p| polyline.windows(2).map(|w| point_segment_distance(p, w[0], w[1])).fold(f64::INFINITY, f64::min))
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Arc, Segment};
    use std::f64::consts::PI;

    fn turn(r: f64, sweep: f64) -> Path {
        let a = Arc::new(Vec3::new(100.0, r, 100.0), Vec3::z_axis(), Vec3::new(100.0, 0.0, 100.0), sweep);
        let e = a.end();
        let t = a.tangent_at_angle(sweep);
        Path::new(vec![
            Segment::Line { start: Vec3::new(0.0, 0.0, 100.0), end: Vec3::new(100.0, 0.0, 100.0) },
            a.into(),
            Segment::Line { start: e, end: e + t * 200.0 },
        ])
    }

    #[test]
    fn turn_respects_tolerance_and_spacing() {
        let p = turn(60.0, PI / 2.0);
        let opt = DiscretiseOptions { chord_tolerance_m: 2.0, min_spacing_m: 15.0 };
        let w = discretise(&p, opt).unwrap();
        assert_eq!(w[0], p.start().unwrap());
        assert!(w.last().unwrap().metric_distance(&p.end().unwrap()) < 1e-9);
        assert!(max_deviation(&p, &w) <= 2.0);
        for s in w.windows(2) {
            assert!(s[0].metric_distance(&s[1]) >= 15.0 - 1e-9, "{s:?}");
        }
        assert!(w.len() > 4, "the arc needs interior waypoints: {w:?}");
        assert!(polyline_length(&w) <= p.length() + 1e-9);
    }

    #[test]
    fn polyline_is_as_long_as_the_curve() {
        for (r, sweep) in [(18.0, PI / 2.0), (25.0, 3.0 * PI), (60.0, 1.0)] {
            let p = turn(r, sweep);
            let w = discretise(&p, DiscretiseOptions { chord_tolerance_m: 2.0, min_spacing_m: 9.0 }).unwrap();
            let (lp, lc) = (polyline_length(&w), p.length());
            // Inscribed chords would be short by about r phi^2 / 24 per chord; pushed out, only
            // the pieces next to the arc's ends keep a trace of it.
            assert!((lp - lc).abs() < 2e-4 * lc, "r {r}: polyline {lp} vs curve {lc}");
            assert!(max_deviation(&p, &w) <= 2.0);
        }
    }

    #[test]
    fn incompatible_options_are_an_error() {
        let p = turn(10.0, PI);
        let e = discretise(&p, DiscretiseOptions { chord_tolerance_m: 0.5, min_spacing_m: 15.0 }).unwrap_err();
        assert!(matches!(e, DiscretiseError::SpacingConflict { .. }), "{e}");
        assert!(e.to_string().contains("chord_tolerance_m"));
    }

    #[test]
    fn a_straight_path_is_its_two_ends() {
        let p = Path::new(vec![Segment::Line { start: Vec3::zeros(), end: Vec3::new(1000.0, 0.0, 0.0) }]);
        let w = discretise(&p, DiscretiseOptions { chord_tolerance_m: 2.0, min_spacing_m: 15.0 }).unwrap();
        assert_eq!(w.len(), 2);
        assert_eq!(w[0], Vec3::zeros());
        assert!(w[1].metric_distance(&Vec3::new(1000.0, 0.0, 0.0)) < 1e-9);
    }
}
