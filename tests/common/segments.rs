//! A flown path's geometry recomputed from the segments' definitions, independently of
//! the planner's own (`geometry::Segment::point_at`): what the tests that check plans
//! (`any_field`, `arrive_apart`) measure with. Included by path (`#[path]`), not through
//! `common`.

use rendezvous::geometry::{Segment, Vec3};

/// Point of a segment at arc length `s`, computed here from its definition (a line from
/// `start` to `end`; an arc from `start` turning by the right-hand rule about `axis`
/// through `center`, rising `rise_m` linearly with its angle: a helix when not 0).
pub fn point(seg: &Segment, s: f64) -> Vec3 {
    match *seg {
        Segment::Line { start, end } => {
            let len = (end - start).norm();
            if len == 0.0 { start } else { start + (end - start) * (s / len) }
        }
        Segment::Arc { center, axis, radius_m, start, sweep_rad, rise_m } => {
            let e1 = start - center;
            let e2 = axis.into_inner().cross(&e1);
            let t = s / (radius_m * sweep_rad).hypot(rise_m) * sweep_rad;
            center + e1 * t.cos() + e2 * t.sin() + Vec3::new(0.0, 0.0, rise_m * t / sweep_rad)
        }
    }
}

/// Length of a segment from its definition (a helix: its turn's length and its rise).
pub fn length(seg: &Segment) -> f64 {
    match *seg {
        Segment::Line { start, end } => (end - start).norm(),
        Segment::Arc { radius_m, sweep_rad, rise_m, .. } => (radius_m * sweep_rad).hypot(rise_m),
    }
}
