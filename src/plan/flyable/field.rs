//! The field a path is flown in: the obstacles, kept clear of by the aircraft's clearance,
//! and the flyable box. Every question of a path (a segment, an arc, a leg, a graph edge)
//! against them is asked here, whichever stage asks it: the graph's edges and links, the
//! shortcut's legs, the smoothing and its corner repair, the rendezvous lengthening and
//! the validation.

use super::envelope::SlopeLimits;
use crate::geometry::{Arc, Obstacle, ObstacleIndex, Segment, Vec3};
use crate::scenario::Bounds;

/// How far a path may reach beyond a face of the flyable box, metres: waypoints on a face
/// (a UAV or the target placed there) and arcs whose extreme touches it are computed
/// with rounding error; 1 mm is far above that and far below anything that matters.
pub const BOUNDS_TOL_M: f64 = 1e-3;
/// Largest distance between an arc and the chords standing in for it in clearance
/// checks; chords are checked against `clearance + ARC_SAGITTA_M`, which makes the arc
/// check conservative (never passes an arc that is closer than the clearance).
pub const ARC_SAGITTA_M: f64 = 0.05;
/// Rounding slack of the bound that lets an arc's chords skip an obstacle, metres.
const ARC_BOUND_SLACK_M: f64 = 1e-6;
/// A leg is checked against the obstacles in pieces of at most this length: the obstacle
/// index looks up the bounding box of each query, and the box of a kilometres-long leg
/// would hold most of a dense field.
pub const CHECK_PIECE_M: f64 = 150.0;

/// What every path must keep to: the obstacles (with the aircraft's clearance) and the
/// flyable box.
#[derive(Clone, Copy)]
pub struct Field<'a> {
    pub obstacles: &'a ObstacleIndex,
    pub bounds: &'a Bounds,
}

/// Where a segment leaves the flyable box: the coordinate it reaches along `axis` beyond
/// the face at `limit_m` (the worst axis and side of the segment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundsExit {
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    pub reached_m: f64,
    pub limit_m: f64,
}

impl BoundsExit {
    /// How far beyond the face, metres (positive).
    pub fn excess_m(&self) -> f64 {
        (self.reached_m - self.limit_m).abs()
    }
    pub fn axis_name(&self) -> &'static str {
        ["x", "y", "z"][self.axis.min(2)]
    }
    /// `"min"` when below the lower face, `"max"` when above the upper one.
    pub fn face(&self) -> &'static str {
        if self.reached_m < self.limit_m { "min" } else { "max" }
    }
}

impl std::fmt::Display for BoundsExit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} reaches {:.3} m, beyond bounds.{} {} = {:.3} m by {:.3} m",
            self.axis_name(),
            self.reached_m,
            self.face(),
            self.axis_name(),
            self.limit_m,
            self.excess_m()
        )
    }
}

/// The worst exit of `seg` from `bounds` by more than `tol`, if any. Exact: the segment's
/// bounding box ([`Segment::bounding_box`]) is its extent along every axis.
pub fn bounds_exit(seg: &Segment, bounds: &Bounds, tol: f64) -> Option<BoundsExit> {
    let (lo, hi) = seg.bounding_box();
    let mut worst: Option<BoundsExit> = None;
    for axis in 0..3 {
        for (reached, limit, excess) in [
            (lo[axis], bounds.min[axis], bounds.min[axis] - lo[axis]),
            (hi[axis], bounds.max[axis], hi[axis] - bounds.max[axis]),
        ] {
            if excess > tol && worst.is_none_or(|w| excess > w.excess_m()) {
                worst = Some(BoundsExit { axis, reached_m: reached, limit_m: limit });
            }
        }
    }
    worst
}

/// Closest obstacle hit of one segment: `(obstacle, distance)` if nearer than `margin`.
pub fn segment_hit(seg: &Segment, obstacles: &ObstacleIndex, margin: f64) -> Option<(usize, f64)> {
    match seg.as_arc() {
        None => obstacles.segment_violation(seg.start(), seg.end(), margin),
        Some(a) => arc_hit(&a, obstacles, margin),
    }
}

/// Every arc point lies within its [`Arc::bounding_sphere`], so a sphere centre that keeps
/// `margin + radius` from every obstacle clears the whole arc; only arcs failing that
/// bound are checked chord by chord, against the obstacles near that sphere (its chords
/// lie inside it too: one index query per arc, not one per chord).
fn arc_hit(a: &Arc, obstacles: &ObstacleIndex, margin: f64) -> Option<(usize, f64)> {
    let (centre, radius) = a.bounding_sphere();
    let solids = obstacles.obstacles();
    let around = obstacles.near_point(centre, margin + ARC_SAGITTA_M + radius);
    if !around.iter().any(|&id| solids[id].distance_to_point(centre) < margin + radius) {
        return None;
    }
    // An obstacle whose exact distance from the arc (a lower bound of it, for a cylinder
    // beside a level arc) is at least the margin plus twice the sagitta cannot come within
    // the margin plus one sagitta of a chord (every chord point is within a sagitta of the
    // arc): its chords need not be checked.
    let level = a.axis.z.abs() > 1.0 - 1e-12;
    let may_hit = |id: &usize| {
        let bound = match solids[*id] {
            Obstacle::Sphere { center, radius } => a.distance_to_point(center).map(|d| d - radius),
            Obstacle::Cylinder { cx, cy, radius, .. } if level => {
                a.distance_to_point(Vec3::new(cx, cy, a.center.z)).map(|d| d - radius)
            }
            Obstacle::Cylinder { .. } => None,
        };
        bound.is_none_or(|b| b < margin + 2.0 * ARC_SAGITTA_M + ARC_BOUND_SLACK_M)
    };
    let near: Vec<usize> = around.into_iter().filter(may_hit).collect();
    if near.is_empty() {
        return None;
    }
    let pts = a.sample_chord(ARC_SAGITTA_M);
    pts.windows(2)
        .filter_map(|p| {
            // As `segment_violation` of the chord: the first obstacle (by index) too close.
            near.iter().find_map(|&id| {
                let d = solids[id].distance_to_segment(p[0], p[1]);
                (d < margin + ARC_SAGITTA_M).then_some((id, d))
            })
        })
        .map(|(id, d)| (id, (d - ARC_SAGITTA_M).max(0.0)))
        .min_by(|x, y| x.1.total_cmp(&y.1))
}

/// Whether every arc of `arcs` keeps `clearance` from the obstacles and stays inside
/// `bounds` (within [`BOUNDS_TOL_M`]).
pub fn arcs_clear(arcs: &[Arc], obstacles: &ObstacleIndex, clearance: f64, bounds: &Bounds) -> bool {
    arcs.iter().all(|a| {
        let seg = Segment::from(*a);
        segment_hit(&seg, obstacles, clearance).is_none() && bounds_exit(&seg, bounds, BOUNDS_TOL_M).is_none()
    })
}

/// Whether the straight line `a -> b` keeps `margin` from every obstacle (the waypoint
/// graph's edges, and the links of the UAVs and the target to it).
pub fn line_is_clear(obstacles: &ObstacleIndex, a: Vec3, b: Vec3, margin: f64) -> bool {
    obstacles.segment_is_clear(a, b, margin)
}

/// Whether the leg `a -> b` keeps `margin` from every obstacle, stays inside `bounds` and
/// is within `slopes` (checked in pieces of at most [`CHECK_PIECE_M`]).
pub fn leg_is_clear(
    a: Vec3,
    b: Vec3,
    obstacles: &ObstacleIndex,
    margin: f64,
    bounds: &Bounds,
    slopes: &SlopeLimits,
) -> bool {
    if !(bounds.contains(a) && bounds.contains(b) && slopes.allows(a, b)) {
        return false;
    }
    let len = a.metric_distance(&b);
    let pieces = (len / CHECK_PIECE_M).ceil().max(1.0) as usize;
    (0..pieces).all(|i| {
        let p = a.lerp(&b, i as f64 / pieces as f64);
        let q = a.lerp(&b, (i + 1) as f64 / pieces as f64);
        obstacles.segment_is_clear(p, q, margin)
    })
}

/// `"arc"`, `"helix"` or `"line"`: what a segment is, for messages.
pub fn piece_name(seg: &Segment) -> &'static str {
    match seg.as_arc() {
        Some(a) if a.rise != 0.0 => "helix",
        Some(_) => "arc",
        None => "line",
    }
}

/// The first segment of a path closer than its margin to an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleHit {
    /// Index of the segment in the path.
    pub segment: usize,
    /// [`piece_name`] of the segment.
    pub piece: &'static str,
    pub obstacle: usize,
    pub distance_m: f64,
}

/// The first segment of a path that leaves the flyable box by more than [`BOUNDS_TOL_M`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxExit {
    /// Index of the segment in the path.
    pub segment: usize,
    /// [`piece_name`] of the segment.
    pub piece: &'static str,
    pub exit: BoundsExit,
}

/// The first segment of `segments` closer than `margin` to an obstacle.
pub fn check_clearance(segments: &[Segment], obstacles: &ObstacleIndex, margin: f64) -> Result<(), ObstacleHit> {
    for (i, seg) in segments.iter().enumerate() {
        if let Some((obstacle, d)) = segment_hit(seg, obstacles, margin) {
            return Err(ObstacleHit { segment: i, piece: piece_name(seg), obstacle, distance_m: d });
        }
    }
    Ok(())
}

/// The first segment of `segments` that leaves `bounds` by more than [`BOUNDS_TOL_M`] (the
/// tolerance of [`super::validate::validate`]).
pub fn check_bounds(segments: &[Segment], bounds: &Bounds) -> Result<(), BoxExit> {
    for (i, seg) in segments.iter().enumerate() {
        if let Some(exit) = bounds_exit(seg, bounds, BOUNDS_TOL_M) {
            return Err(BoxExit { segment: i, piece: piece_name(seg), exit });
        }
    }
    Ok(())
}
