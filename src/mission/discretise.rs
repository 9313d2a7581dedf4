//! Lines, arcs and loops -> the waypoint polyline an autopilot flies.
//!
//! An autopilot flies straight between waypoints and switches to the next one within its
//! acceptance radius, so the polyline must both hug the curve (chord deviation under a
//! tolerance) and keep waypoints far enough apart that the switching does not skip them
//! (spacing at least a minimum). The polyline is chosen greedily along the path: each
//! chord is the longest that stays within the tolerance of the curve, measured against a
//! dense sampling of it, and never shorter than the minimum spacing.

use crate::geometry::obstacle::point_segment_distance;
use crate::geometry::{Path, Vec3};

/// Arc length between the dense samples against which chord deviation is measured; the
/// sampling itself can then hide at most r(1 - cos(step / 2r)), under 0.1 mm here.
const DENSE_STEP_M: f64 = 0.25;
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

/// The waypoint polyline of `path`: its start, then every waypoint up to and including its end.
pub fn discretise(path: &Path, opt: DiscretiseOptions) -> Result<Vec<Vec3>, DiscretiseError> {
    let dense = dense_samples(path);
    if dense.len() < 2 {
        return Err(DiscretiseError::Empty);
    }
    let tol = opt.chord_tolerance_m * (1.0 - TOLERANCE_MARGIN);
    let last = dense.len() - 1;
    let deviation = |i: usize, j: usize| -> f64 {
        dense[i + 1..j].iter().map(|&p| point_segment_distance(p, dense[i], dense[j])).fold(0.0, f64::max)
    };
    let mut out = vec![dense[0]];
    let mut i = 0;
    while i < last {
        // Longest chord within the tolerance.
        let mut j = i + 1;
        while j < last && deviation(i, j + 1) <= tol {
            j += 1;
        }
        // Never closer than the minimum spacing (except that the path must end at its end).
        if dense[i].dist(dense[j]) < opt.min_spacing_m && j < last {
            let mut k = j;
            while k < last && dense[i].dist(dense[k]) < opt.min_spacing_m {
                k += 1;
            }
            let dev = deviation(i, k);
            if dev > opt.chord_tolerance_m {
                return Err(DiscretiseError::SpacingConflict {
                    at: dense[i],
                    spacing_m: opt.min_spacing_m,
                    deviation_m: dev,
                    tolerance_m: opt.chord_tolerance_m,
                });
            }
            j = k;
        }
        // A last stub shorter than the spacing: end this chord at the end instead, if the
        // tolerance allows; otherwise pull this waypoint back so the stub is long enough.
        if j < last && dense[j].dist(dense[last]) < opt.min_spacing_m {
            if deviation(i, last) <= tol {
                j = last;
            } else {
                let mut k = j;
                while k > i + 1 && dense[k].dist(dense[last]) < opt.min_spacing_m {
                    k -= 1;
                }
                if dense[i].dist(dense[k]) >= opt.min_spacing_m || i == 0 {
                    j = k;
                }
            }
        }
        out.push(dense[j]);
        i = j;
    }
    Ok(out)
}

/// Line ends and arcs sampled every [`DENSE_STEP_M`].
fn dense_samples(path: &Path) -> Vec<Vec3> {
    let mut out: Vec<Vec3> = Vec::new();
    let mut push = |p: Vec3| {
        if out.last().is_none_or(|q: &Vec3| q.dist(p) > 1e-9) {
            out.push(p);
        }
    };
    for seg in &path.segments {
        match seg.as_arc() {
            Some(a) => {
                let n = ((a.length() / DENSE_STEP_M).ceil() as usize).max(8);
                for k in 0..=n {
                    push(a.point_at_angle(a.sweep * k as f64 / n as f64));
                }
            }
            None => {
                push(seg.start());
                push(seg.end());
            }
        }
    }
    out
}

/// Length of a polyline.
pub fn polyline_length(points: &[Vec3]) -> f64 {
    points.windows(2).map(|w| w[0].dist(w[1])).sum()
}

/// Largest distance from the dense sampling of `path` to the polyline (for checks).
pub fn max_deviation(path: &Path, polyline: &[Vec3]) -> f64 {
    dense_samples(path)
        .into_iter()
        .map(|p| polyline.windows(2).map(|w| point_segment_distance(p, w[0], w[1])).fold(f64::INFINITY, f64::min))
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Arc, Segment};
    use std::f64::consts::PI;

    fn turn(r: f64, sweep: f64) -> Path {
        let a = Arc::new(Vec3::new(100.0, r, 100.0), Vec3::EZ, Vec3::new(100.0, 0.0, 100.0), sweep);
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
        assert!(w.last().unwrap().dist(p.end().unwrap()) < 1e-9);
        assert!(max_deviation(&p, &w) <= 2.0);
        for s in w.windows(2) {
            assert!(s[0].dist(s[1]) >= 15.0 - 1e-9, "{s:?}");
        }
        assert!(w.len() > 4, "the arc needs interior waypoints: {w:?}");
        assert!(polyline_length(&w) <= p.length() + 1e-9);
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
        let p = Path::new(vec![Segment::Line { start: Vec3::ZERO, end: Vec3::new(1000.0, 0.0, 0.0) }]);
        let w = discretise(&p, DiscretiseOptions { chord_tolerance_m: 2.0, min_spacing_m: 15.0 }).unwrap();
        assert_eq!(w, vec![Vec3::ZERO, Vec3::new(1000.0, 0.0, 0.0)]);
    }
}
