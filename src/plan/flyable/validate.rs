//! One check for every flyable path the planner hands out, whichever stage built it:
//! the smoothing, the rendezvous lengthening, or a test. It recomputes everything from
//! the segments alone (no trust in the stage's bookkeeping) and lists every violation.

use super::envelope::{self, SlopeLimits};
use super::field::{BOUNDS_TOL_M, BoundsExit, bounds_exit, segment_hit};
use super::turn_radius::{TurnRadiusError, min_turn_radius, plane_inclination};
use crate::geometry::obstacle::point_segment_distance;
use crate::geometry::{Arc, DIRECTION_MIN_NORM, ObstacleIndex, Segment, Vec3, Vec3Ext};
use crate::scenario::{Aircraft, Bounds};

/// Largest position gap at a joint, metres.
pub const MAX_GAP_M: f64 = 1e-3;
/// Largest direction change at a joint, radians.
pub const MAX_KINK_RAD: f64 = 1e-6;
/// A segment shorter than this is a point of the path, not a direction: its own tangent is
/// rounding (a line of 5e-8 m left between two transitions that meet exactly points
/// anywhere within 1e-5 rad), so the direction is measured across it, from the segment
/// before to the one after, and a line this short has no gradient of its own.
pub const MIN_DIRECTED_M: f64 = 1e-6;
/// Relative slack on the radius bound (rounding in the radius formula and arc centres).
pub const RADIUS_REL_TOL: f64 = 1e-9;
/// Slack on the sensor-range bound, metres (rounding of the closest approach).
pub const SENSOR_TOL_M: f64 = 1e-6;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Violation {
    #[error("the path has no segments")]
    Empty,
    #[error("segment {segment} is not finite")]
    NonFinite { segment: usize },
    #[error("gap of {gap_m:.3e} m between segments {joint} and {}", joint + 1)]
    Gap { joint: usize, gap_m: f64 },
    #[error("direction changes by {angle_rad:.3e} rad between segments {joint} and {next}")]
    Kink { joint: usize, next: usize, angle_rad: f64 },
    #[error("the path starts {angle_rad:.3e} rad off the UAV's course")]
    StartCourse { angle_rad: f64 },
    #[error("arc {segment} has radius {radius_m:.6} m, below the bound {bound_m:.6} m of its plane")]
    RadiusBelowBound { segment: usize, radius_m: f64, bound_m: f64 },
    #[error("arc {segment}: no turn possible in its plane ({reason})")]
    NoTurnPossible { segment: usize, reason: TurnRadiusError },
    #[error("the path passes {distance_m:.3} m from waypoint {waypoint}, beyond the sensor range {limit_m:.3} m")]
    SensorRange { waypoint: usize, distance_m: f64, limit_m: f64 },
    #[error("segment {segment} passes {distance_m:.3} m from obstacle {obstacle} (clearance {margin_m:.3} m)")]
    Clearance { segment: usize, obstacle: usize, distance_m: f64, margin_m: f64 },
    #[error("segment {segment} leaves the flyable box: {exit}")]
    OutOfBounds { segment: usize, exit: BoundsExit },
    #[error("arc {segment} is not level (its plane is inclined {inclination_deg:.3} deg): the autopilot turns flat")]
    NotLevel { segment: usize, inclination_deg: f64 },
    #[error(
        "segment {segment} climbs {rise_m:.2} m over {run_m:.2} m, gradient {gradient:.4} beyond the autopilot's limit {limit:.4}"
    )]
    TooSteep { segment: usize, rise_m: f64, run_m: f64, gradient: f64, limit: f64 },
    #[error("the path starts {distance_m:.3e} m from the UAV")]
    Start { distance_m: f64 },
    #[error("the path ends {distance_m:.3e} m from the target")]
    End { distance_m: f64 },
}

/// What a path must satisfy.
#[derive(Debug, Clone, Copy)]
pub struct Requirements<'a> {
    pub start: Vec3,
    pub target: Vec3,
    /// The UAV's course: the path must start along it.
    pub course: Option<Vec3>,
    /// The aircraft, with `airspeed_mps` the speed the path is flown at.
    pub aircraft: &'a Aircraft,
    pub obstacles: &'a ObstacleIndex,
    /// The flyable box: every point of the path lies in it (within [`BOUNDS_TOL_M`]).
    pub bounds: &'a Bounds,
    /// Waypoints whose turn the algorithm claims stays within `sensor_range_m`.
    pub sensor_waypoints: &'a [Vec3],
}

/// Every violation of `req` by the path `segments`, in path order; empty means valid.
pub fn validate(segments: &[Segment], req: &Requirements) -> Vec<Violation> {
    let mut v = Vec::new();
    let (Some(first), Some(last)) = (segments.first(), segments.last()) else {
        v.push(Violation::Empty);
        return v;
    };
    for (i, s) in segments.iter().enumerate() {
        let finite = match s {
            Segment::Line { start, end } => start.is_finite() && end.is_finite(),
            Segment::Arc { center, axis, radius_m, start, sweep_rad, rise_m } => {
                center.is_finite()
                    && axis.is_finite()
                    && start.is_finite()
                    && radius_m.is_finite()
                    && sweep_rad.is_finite()
                    && rise_m.is_finite()
            }
        };
        if !finite {
            v.push(Violation::NonFinite { segment: i });
            return v;
        }
    }
    let ac = req.aircraft;
    // Autopilot guidance: turns are level and altitude changes on lines, so the path is
    // G1 in its horizontal projection (the autopilot's pitch takes the gradient changes).
    let flat = envelope::is_flat(ac);
    let tangent = |t: Option<Vec3>| -> Option<Vec3> {
        let t = t?;
        if flat { Vec3::new(t.x, t.y, 0.0).try_normalize(DIRECTION_MIN_NORM) } else { Some(t) }
    };
    let d0 = first.start().metric_distance(&req.start);
    if d0 > MAX_GAP_M {
        v.push(Violation::Start { distance_m: d0 });
    }
    // The segments that have a direction of their own (see [`MIN_DIRECTED_M`]).
    let directed: Vec<usize> = (0..segments.len()).filter(|&i| segments[i].length() >= MIN_DIRECTED_M).collect();
    let start_dir = directed.first().map_or(first, |&i| &segments[i]);
    if let (Some(c), Some(t)) = (tangent(req.course), tangent(start_dir.start_tangent())) {
        let a = angle(c, t);
        if a > MAX_KINK_RAD {
            v.push(Violation::StartCourse { angle_rad: a });
        }
    }
    for (i, w) in segments.windows(2).enumerate() {
        let gap = w[0].end().metric_distance(&w[1].start());
        if gap > MAX_GAP_M {
            v.push(Violation::Gap { joint: i, gap_m: gap });
        }
    }
    for w in directed.windows(2) {
        let (i, j) = (w[0], w[1]);
        if let (Some(a), Some(b)) = (tangent(segments[i].end_tangent()), tangent(segments[j].start_tangent())) {
            let k = angle(a, b);
            if k > MAX_KINK_RAD {
                v.push(Violation::Kink { joint: i, next: j, angle_rad: k });
            }
        }
    }
    envelope_violations(segments, ac, flat, &mut v);
    for (k, &w) in req.sensor_waypoints.iter().enumerate() {
        // Autopilot guidance: a waypoint's height is the profile's, and a climbing turn
        // passes it above or below: the claim is on the ground track.
        let d = segments
            .iter()
            .map(|s| if flat { ground_distance_to_point(s, w) } else { distance_to_point(s, w) })
            .fold(f64::INFINITY, f64::min);
        if d > ac.sensor_range_m + SENSOR_TOL_M {
            v.push(Violation::SensorRange { waypoint: k, distance_m: d, limit_m: ac.sensor_range_m });
        }
    }
    for (i, s) in segments.iter().enumerate() {
        if let Some((obstacle, d)) = segment_hit(s, req.obstacles, ac.clearance_m) {
            v.push(Violation::Clearance { segment: i, obstacle, distance_m: d, margin_m: ac.clearance_m });
        }
    }
    for (i, s) in segments.iter().enumerate() {
        if let Some(exit) = bounds_exit(s, req.bounds, BOUNDS_TOL_M) {
            v.push(Violation::OutOfBounds { segment: i, exit });
        }
    }
    let d1 = last.end().metric_distance(&req.target);
    if d1 > MAX_GAP_M {
        v.push(Violation::End { distance_m: d1 });
    }
    v
}

/// The violations of the aircraft's envelope by each segment, in path order: for autopilot
/// guidance (`flat`) level arcs on at least the envelope's radius and lines within the
/// gradients, otherwise arcs on at least the bound of their plane.
fn envelope_violations(segments: &[Segment], ac: &Aircraft, flat: bool, v: &mut Vec<Violation>) {
    for (i, s) in segments.iter().enumerate() {
        if flat {
            match s {
                Segment::Arc { axis, radius_m, rise_m, .. } => {
                    let inclination = axis.z.abs().min(1.0).acos();
                    if inclination > MAX_KINK_RAD {
                        v.push(Violation::NotLevel { segment: i, inclination_deg: inclination.to_degrees() });
                    }
                    // A helix climbs along its turn: within the gradients like a line.
                    let run = s.as_arc().map_or(0.0, |a| a.turn_length());
                    let lim = SlopeLimits::of(ac);
                    if *rise_m != 0.0 && !lim.allows_rise(run, *rise_m) {
                        v.push(Violation::TooSteep {
                            segment: i,
                            rise_m: *rise_m,
                            run_m: run,
                            gradient: rise_m.abs() / run.max(f64::MIN_POSITIVE),
                            limit: lim.limit_for(*rise_m),
                        });
                    }
                    match envelope::flat_turn_radius(ac, ac.airspeed_mps) {
                        Ok(bound) if *radius_m < bound * (1.0 - RADIUS_REL_TOL) => {
                            v.push(Violation::RadiusBelowBound { segment: i, radius_m: *radius_m, bound_m: bound })
                        }
                        Ok(_) => {}
                        Err(reason) => v.push(Violation::NoTurnPossible { segment: i, reason }),
                    }
                }
                Segment::Line { start, end } if start.metric_distance(end) >= MIN_DIRECTED_M => {
                    let lim = SlopeLimits::of(ac);
                    let (run, rise) = ((end - start).xy().norm(), end.z - start.z);
                    if !lim.allows_rise(run, rise) {
                        let gradient = if run > 0.0 { rise.abs() / run } else { f64::INFINITY };
                        v.push(Violation::TooSteep {
                            segment: i,
                            rise_m: rise,
                            run_m: run,
                            gradient,
                            limit: lim.limit_for(rise),
                        });
                    }
                }
                Segment::Line { .. } => {}
            }
            continue;
        }
        if let Some(a) = s.as_arc() {
            match min_turn_radius(ac.airspeed_mps, ac.max_load_factor, plane_inclination(a.axis.into_inner())) {
                Ok(bound) if a.radius < bound * (1.0 - RADIUS_REL_TOL) => {
                    v.push(Violation::RadiusBelowBound { segment: i, radius_m: a.radius, bound_m: bound })
                }
                Ok(_) => {}
                Err(reason) => v.push(Violation::NoTurnPossible { segment: i, reason }),
            }
        }
    }
}

fn angle(a: Vec3, b: Vec3) -> f64 {
    a.cross(&b).norm().atan2(a.dot(&b))
}

/// Exact distance from `p` to a segment (for arcs: to the flown part of the circle).
pub fn distance_to_point(s: &Segment, p: Vec3) -> f64 {
    match s.as_arc() {
        None => point_segment_distance(p, s.start(), s.end()),
        Some(a) => arc_distance(&a, p),
    }
}

/// Horizontal distance from `p` to a segment whose arcs turn about the vertical (flat
/// paths): the line's or the arc's ground projection.
fn ground_distance_to_point(s: &Segment, p: Vec3) -> f64 {
    let flat = |v: Vec3| Vec3::new(v.x, v.y, 0.0);
    match s.as_arc() {
        None => point_segment_distance(flat(p), flat(s.start()), flat(s.end())),
        Some(a) => {
            let level = Arc { center: flat(a.center), start: flat(a.start), rise: 0.0, ..a };
            arc_distance(&level, flat(p))
        }
    }
}

/// Golden-section steps of a helix's distance to a point: the bracket of two chords
/// shrinks by 0.618 each, to below a micrometre.
const HELIX_DISTANCE_ITERATIONS: usize = 60;

fn arc_distance(a: &Arc, p: Vec3) -> f64 {
    if a.rise != 0.0 {
        // A helix: the nearest of its chords' points, then a golden-section search on the
        // exact distance over the turn angles of the chords either side of it (the
        // distance has one minimum along so short a piece).
        let pts = a.sample_chord(super::field::ARC_SAGITTA_M);
        let n = pts.len().max(2) - 1;
        let k = (0..pts.len()).min_by(|&i, &j| p.metric_distance(&pts[i]).total_cmp(&p.metric_distance(&pts[j])));
        let k = k.unwrap_or(0);
        let step = a.sweep / n as f64;
        let dist = |t: f64| p.metric_distance(&a.point_at_angle(t));
        let (mut lo, mut hi) = ((k as f64 - 1.0).max(0.0) * step, ((k + 1) as f64 * step).min(a.sweep));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..HELIX_DISTANCE_ITERATIONS {
            let (m1, m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if dist(m1) < dist(m2) { hi = m2 } else { lo = m1 }
        }
        return dist(0.5 * (lo + hi)).min(dist(0.0)).min(dist(a.sweep));
    }
    // A planar arc in closed form; one of no radius is its point.
    a.distance_to_point(p).unwrap_or_else(|| p.metric_distance(&a.start))
}

/// [`validate`] for a smoothed path against the UAV position and the target, at the
/// path's own airspeed, with the sensor claim at every waypoint that has a turn, inside
/// `bounds`.
pub fn validate_path(
    path: &super::smooth::SmoothedPath,
    uav: Vec3,
    target: Vec3,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
) -> Vec<Violation> {
    let flown = Aircraft { airspeed_mps: path.airspeed_mps, ..*aircraft };
    let sensor: Vec<Vec3> = path
        .turns
        .iter()
        .filter(|t| t.kind() != super::transitions::TransitionKind::Straight)
        .map(|t| t.corner.w2)
        .collect();
    let req = Requirements {
        start: uav,
        target,
        course: path.course,
        aircraft: &flown,
        obstacles,
        bounds,
        sensor_waypoints: &sensor,
    };
    validate(&path.segments, &req)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(segments: &[Segment]) -> Vec<Violation> {
        let a = Aircraft { guidance: crate::scenario::Guidance::Paper, ..Aircraft::default() };
        let obstacles = ObstacleIndex::new(Vec::new());
        let end = segments.last().expect("segments").end();
        validate(
            segments,
            &Requirements {
                start: Vec3::zeros(),
                target: end,
                course: Some(Vec3::x()),
                aircraft: &a,
                obstacles: &obstacles,
                bounds: &Bounds::UNBOUNDED,
                sensor_waypoints: &[],
            },
        )
    }

    #[test]
    fn a_line_too_short_to_have_a_direction_is_a_point_of_the_path() {
        // 5e-8 m sideways between two collinear lines: the rounding residue of two
        // transitions that meet exactly, not a turn.
        let a = Vec3::new(100.0, 0.0, 0.0);
        let b = a + Vec3::new(0.0, 5e-8, 0.0);
        let straight = [
            Segment::Line { start: Vec3::zeros(), end: a },
            Segment::Line { start: a, end: b },
            Segment::Line { start: b, end: b + Vec3::new(100.0, 0.0, 0.0) },
        ];
        assert!(check(&straight).is_empty(), "{:?}", check(&straight));
        // A real corner is still one, measured across the point.
        let corner = [straight[0], straight[1], Segment::Line { start: b, end: b + Vec3::new(0.0, 100.0, 0.0) }];
        let v = check(&corner);
        assert!(
            matches!(v.as_slice(), [Violation::Kink { joint: 0, next: 2, angle_rad }] if (angle_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9),
            "{v:?}"
        );
        assert!(v[0].to_string().contains("between segments 0 and 2"), "{}", v[0]);
    }
}
