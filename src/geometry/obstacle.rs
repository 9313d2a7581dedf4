//! Obstacles (spheres and vertical cylinders) and a spatial index for clearance queries.
//!
//! Clearance is the Euclidean distance from a point or segment to the obstacle *solid*
//! (zero inside). Distance to a convex solid is a convex function of the position, and
//! so of the parameter along a segment; that is why the cylinder case can be minimised
//! by a golden-section search instead of a case analysis, and stays exact.

use super::Vec3;
use rstar::{AABB, RTree, RTreeObject};
use serde::{Deserialize, Serialize};

/// An obstacle solid in local ENU metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Obstacle {
    Sphere {
        center: Vec3,
        radius: f64,
    },
    /// A vertical cylinder from `base_z` up to `top_z`, axis through `(cx, cy)`.
    Cylinder {
        cx: f64,
        cy: f64,
        radius: f64,
        base_z: f64,
        top_z: f64,
    },
}

/// Golden-section iterations: the bracket shrinks by 0.618 each, so 80 reach 1e-17 of the
/// segment, below f64 resolution for any field of practical size.
const GOLDEN_ITERATIONS: usize = 80;

impl Obstacle {
    pub fn radius(&self) -> f64 {
        match *self {
            Obstacle::Sphere { radius, .. } | Obstacle::Cylinder { radius, .. } => radius,
        }
    }

    /// A representative centre (the Voronoi site of this obstacle).
    pub fn center(&self) -> Vec3 {
        match *self {
            Obstacle::Sphere { center, .. } => center,
            Obstacle::Cylinder { cx, cy, base_z, top_z, .. } => Vec3::new(cx, cy, 0.5 * (base_z + top_z)),
        }
    }

    /// Axis-aligned bounding box of the solid.
    pub fn aabb(&self) -> (Vec3, Vec3) {
        match *self {
            Obstacle::Sphere { center, radius } => {
                let r = Vec3::new(radius, radius, radius);
                (center - r, center + r)
            }
            Obstacle::Cylinder { cx, cy, radius, base_z, top_z } => {
                (Vec3::new(cx - radius, cy - radius, base_z), Vec3::new(cx + radius, cy + radius, top_z))
            }
        }
    }

    /// Distance from `p` to the solid; 0 inside.
    pub fn distance_to_point(&self, p: Vec3) -> f64 {
        match *self {
            Obstacle::Sphere { center, radius } => (p.metric_distance(&center) - radius).max(0.0),
            Obstacle::Cylinder { cx, cy, radius, base_z, top_z } => {
                let radial = ((p.x - cx).hypot(p.y - cy) - radius).max(0.0);
                let vertical = if p.z < base_z {
                    base_z - p.z
                } else if p.z > top_z {
                    p.z - top_z
                } else {
                    0.0
                };
                radial.hypot(vertical)
            }
        }
    }

    /// Signed distance: negative inside (depth of penetration), for reporting how deep a
    /// UAV or target sits inside an obstacle.
    pub fn signed_distance(&self, p: Vec3) -> f64 {
        match *self {
            Obstacle::Sphere { center, radius } => p.metric_distance(&center) - radius,
            Obstacle::Cylinder { cx, cy, radius, base_z, top_z } => {
                let d = self.distance_to_point(p);
                if d > 0.0 {
                    d
                } else {
                    let radial = radius - (p.x - cx).hypot(p.y - cy);
                    -(radial.min(p.z - base_z).min(top_z - p.z))
                }
            }
        }
    }

    /// The altitudes at horizontal position `(x, y)` closer than `margin` to the solid: the
    /// vertical chord through the solid grown by `margin`, as `(low, high)`; `None` when the
    /// vertical line there keeps `margin` from it. Exact for both kinds: a sphere's grown
    /// solid is a sphere of radius `radius + margin`; a cylinder's is the cylinder grown by
    /// `margin` sideways with rounded rims (within `margin` of the rim circle).
    pub fn forbidden_span(&self, x: f64, y: f64, margin: f64) -> Option<(f64, f64)> {
        match *self {
            Obstacle::Sphere { center, radius } => {
                let d2 = (x - center.x).powi(2) + (y - center.y).powi(2);
                let r = radius + margin;
                (d2 < r * r).then(|| {
                    let h = (r * r - d2).sqrt();
                    (center.z - h, center.z + h)
                })
            }
            Obstacle::Cylinder { cx, cy, radius, base_z, top_z } => {
                let d = (x - cx).hypot(y - cy);
                if d <= radius {
                    Some((base_z - margin, top_z + margin))
                } else if d < radius + margin {
                    let h = (margin * margin - (d - radius).powi(2)).max(0.0).sqrt();
                    Some((base_z - h, top_z + h))
                } else {
                    None
                }
            }
        }
    }

    /// Minimum distance from the segment `a..b` to the solid.
    pub fn distance_to_segment(&self, a: Vec3, b: Vec3) -> f64 {
        match *self {
            Obstacle::Sphere { center, radius } => (point_segment_distance(center, a, b) - radius).max(0.0),
            Obstacle::Cylinder { .. } => {
                let f = |t: f64| self.distance_to_point(a.lerp(&b, t));
                golden_min(f, 0.0, 1.0)
            }
        }
    }
}

/// Distance from point `p` to segment `a..b`.
pub fn point_segment_distance(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    if l2 <= 0.0 {
        return p.metric_distance(&a);
    }
    let t = ((p - a).dot(&ab) / l2).clamp(0.0, 1.0);
    p.metric_distance(&(a + ab * t))
}

/// Minimum of a convex function on `[lo, hi]` (value, including both ends).
fn golden_min(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let ends = f(lo).min(f(hi));
    let mut x1 = hi - phi * (hi - lo);
    let mut x2 = lo + phi * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..GOLDEN_ITERATIONS {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - phi * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + phi * (hi - lo);
            f2 = f(x2);
        }
        if f1 == 0.0 || f2 == 0.0 {
            return 0.0;
        }
    }
    ends.min(f1).min(f2)
}

#[derive(Debug, Clone)]
struct Indexed {
    id: usize,
    env: AABB<[f64; 3]>,
}

impl RTreeObject for Indexed {
    type Envelope = AABB<[f64; 3]>;
    fn envelope(&self) -> Self::Envelope {
        self.env
    }
}

/// Segments longer than this are looked up in the obstacle index piece by piece, metres.
pub const QUERY_PIECE_M: f64 = 200.0;

/// How far beyond a ground segment's stretch an obstacle still counts as standing over it,
/// metres (rounding of the stretch's ends).
pub const GROUND_LEG_TOL_M: f64 = 1e-6;

/// The obstacles a ground segment passes under or beside within a margin: per obstacle, the
/// stretch of the segment (ground distance from its start) over which the vertical line
/// meets the obstacle grown by that margin. Made by [`ObstacleIndex::ground_leg`]; the
/// vertical spans themselves are [`Obstacle::forbidden_span`]'s.
#[derive(Debug, Clone)]
pub struct GroundLeg {
    over: Vec<(usize, f64, f64)>,
}

impl GroundLeg {
    /// The obstacles over the point at ground distance `d` from the segment's start.
    pub fn at(&self, d: f64) -> impl Iterator<Item = usize> + '_ {
        self.over
            .iter()
            .filter(move |&&(_, lo, hi)| d >= lo - GROUND_LEG_TOL_M && d <= hi + GROUND_LEG_TOL_M)
            .map(|&(id, _, _)| id)
    }

    /// Every obstacle over some point of the segment.
    #[cfg(test)]
    fn all(&self) -> impl Iterator<Item = usize> + '_ {
        self.over.iter().map(|&(id, _, _)| id)
    }
}

/// R-tree over obstacle bounding boxes: a clearance query only looks at obstacles whose
/// box, grown by the margin, meets the query's box, instead of at all of them.
#[derive(Debug, Clone)]
pub struct ObstacleIndex {
    obstacles: Vec<Obstacle>,
    tree: RTree<Indexed>,
}

impl ObstacleIndex {
    pub fn new(obstacles: Vec<Obstacle>) -> Self {
        let items = obstacles
            .iter()
            .enumerate()
            .map(|(id, o)| {
                let (lo, hi) = o.aabb();
                Indexed { id, env: AABB::from_corners(lo.into(), hi.into()) }
            })
            .collect();
        ObstacleIndex { obstacles, tree: RTree::bulk_load(items) }
    }

    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Obstacles whose box meets the box of `a` and `b` grown by `margin`. The box is written
    /// out per component: this runs once per clearance query, the planner's hottest path.
    fn candidates(&self, a: Vec3, b: Vec3, margin: f64) -> impl Iterator<Item = usize> + '_ {
        let lo = [a.x.min(b.x) - margin, a.y.min(b.y) - margin, a.z.min(b.z) - margin];
        let hi = [a.x.max(b.x) + margin, a.y.max(b.y) + margin, a.z.max(b.z) + margin];
        let env = AABB::from_corners(lo, hi);
        self.tree.locate_in_envelope_intersecting(&env).map(|i| i.id)
    }

    /// Obstacles near segment `a..b` (within `margin` of the box of some piece of it), each
    /// once. A segment longer than [`QUERY_PIECE_M`] is looked up piece by piece: the box of
    /// a kilometres-long diagonal leg holds most of a dense field, the boxes of its pieces
    /// only the obstacles along it.
    fn segment_candidates(&self, a: Vec3, b: Vec3, margin: f64) -> Vec<usize> {
        let len = a.metric_distance(&b);
        if len <= QUERY_PIECE_M {
            return self.candidates(a, b, margin).collect();
        }
        let pieces = (len / QUERY_PIECE_M).ceil() as usize;
        let mut ids: Vec<usize> = Vec::new();
        for i in 0..pieces {
            let p = a.lerp(&b, i as f64 / pieces as f64);
            let q = a.lerp(&b, (i + 1) as f64 / pieces as f64);
            ids.extend(self.candidates(p, q, margin));
        }
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// The first obstacle (by index) closer than `margin` to segment `a..b`, with that
    /// distance; `None` if the segment keeps at least `margin` from every obstacle.
    pub fn segment_violation(&self, a: Vec3, b: Vec3, margin: f64) -> Option<(usize, f64)> {
        self.segment_candidates(a, b, margin)
            .into_iter()
            .filter_map(|id| {
                let d = self.obstacles[id].distance_to_segment(a, b);
                (d < margin).then_some((id, d))
            })
            .min_by_key(|&(id, _)| id)
    }

    pub fn segment_is_clear(&self, a: Vec3, b: Vec3, margin: f64) -> bool {
        self.segment_candidates(a, b, margin)
            .into_iter()
            .all(|id| self.obstacles[id].distance_to_segment(a, b) >= margin)
    }

    /// Obstacles whose box, grown by `margin`, meets the vertical prism over the ground
    /// rectangle `(x0, y0)..(x1, y1)` (every altitude).
    pub fn ground_rect(&self, x0: f64, y0: f64, x1: f64, y1: f64, margin: f64) -> impl Iterator<Item = usize> + '_ {
        let env = AABB::from_corners([x0 - margin, y0 - margin, -1e12], [x1 + margin, y1 + margin, 1e12]);
        self.tree.locate_in_envelope_intersecting(&env).map(|i| i.id)
    }

    /// The obstacles standing over the ground segment `a..b` (the vertical prism over it),
    /// grown by `margin` sideways, each with the stretch of the segment it stands over
    /// ([`GroundLeg`]). Looked up piece by piece, like [`Self::segment_violation`]'s
    /// queries: the box of a long diagonal leg holds most of a dense field.
    pub fn ground_leg(&self, a: Vec3, b: Vec3, margin: f64) -> GroundLeg {
        let (ax, ay) = (a.x, a.y);
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len = dx.hypot(dy);
        let (ux, uy) = if len > 0.0 { (dx / len, dy / len) } else { (0.0, 0.0) };
        let pieces = (len / QUERY_PIECE_M).ceil().max(1.0) as usize;
        let mut ids: Vec<usize> = Vec::new();
        for i in 0..pieces {
            let (t0, t1) = (i as f64 / pieces as f64, (i + 1) as f64 / pieces as f64);
            let (x0, y0, x1, y1) = (ax + dx * t0, ay + dy * t0, ax + dx * t1, ay + dy * t1);
            ids.extend(self.ground_rect(x0.min(x1), y0.min(y1), x0.max(x1), y0.max(y1), margin));
        }
        ids.sort_unstable();
        ids.dedup();
        let over = ids
            .into_iter()
            .filter_map(|id| {
                let o = &self.obstacles[id];
                let c = o.center();
                let reach = o.radius() + margin;
                let (px, py) = (c.x - ax, c.y - ay);
                let t = px * ux + py * uy;
                let h = (px * uy - py * ux).abs();
                if len == 0.0 {
                    return (px.hypot(py) < reach).then_some((id, 0.0, 0.0));
                }
                (h < reach).then(|| {
                    let half = (reach * reach - h * h).sqrt();
                    (id, t - half, t + half)
                })
            })
            .filter(|&(_, lo, hi)| hi >= -GROUND_LEG_TOL_M && lo <= len + GROUND_LEG_TOL_M)
            .collect();
        GroundLeg { over }
    }

    /// Every obstacle closer than `margin` to point `p`, by index.
    pub fn near_point(&self, p: Vec3, margin: f64) -> Vec<usize> {
        let mut ids: Vec<usize> =
            self.candidates(p, p, margin).filter(|&id| self.obstacles[id].distance_to_point(p) < margin).collect();
        ids.sort_unstable();
        ids
    }

    /// The first obstacle closer than `margin` to point `p`, with that distance.
    pub fn point_violation(&self, p: Vec3, margin: f64) -> Option<(usize, f64)> {
        self.candidates(p, p, margin)
            .filter_map(|id| {
                let d = self.obstacles[id].distance_to_point(p);
                (d < margin).then_some((id, d))
            })
            .min_by_key(|&(id, _)| id)
    }

    /// Smallest distance from the segment to any obstacle within `search` of it
    /// (`f64::INFINITY` when none is that close).
    pub fn segment_clearance(&self, a: Vec3, b: Vec3, search: f64) -> f64 {
        self.segment_candidates(a, b, search)
            .into_iter()
            .map(|id| self.obstacles[id].distance_to_segment(a, b))
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_segment(o: &Obstacle, a: Vec3, b: Vec3) -> f64 {
        (0..=20000).map(|i| o.distance_to_point(a.lerp(&b, i as f64 / 20000.0))).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn cylinder_segment_distance_matches_dense_sampling() {
        let c = Obstacle::Cylinder { cx: 0.0, cy: 0.0, radius: 10.0, base_z: 0.0, top_z: 50.0 };
        let cases = [
            (Vec3::new(-30.0, 20.0, 25.0), Vec3::new(30.0, 20.0, 25.0)),
            (Vec3::new(-30.0, 0.0, 70.0), Vec3::new(30.0, 5.0, 60.0)),
            (Vec3::new(-30.0, 15.0, 80.0), Vec3::new(30.0, 12.0, 55.0)),
            (Vec3::new(-30.0, 0.0, 25.0), Vec3::new(30.0, 0.0, 25.0)),
        ];
        for (a, b) in cases {
            let exact = c.distance_to_segment(a, b);
            let brute = brute_segment(&c, a, b);
            assert!((exact - brute).abs() < 1e-3, "{exact} vs {brute}");
        }
    }

    #[test]
    fn index_finds_the_blocking_obstacle() {
        let idx = ObstacleIndex::new(vec![
            Obstacle::Sphere { center: Vec3::new(100.0, 0.0, 0.0), radius: 5.0 },
            Obstacle::Sphere { center: Vec3::new(0.0, 0.0, 0.0), radius: 5.0 },
        ]);
        let v = idx.segment_violation(Vec3::new(-50.0, 3.0, 0.0), Vec3::new(50.0, 3.0, 0.0), 1.0);
        assert_eq!(v.map(|x| x.0), Some(1));
        assert!(idx.segment_is_clear(Vec3::new(-50.0, 20.0, 0.0), Vec3::new(150.0, 20.0, 0.0), 10.0));
        assert!(!idx.segment_is_clear(Vec3::new(-50.0, 20.0, 0.0), Vec3::new(150.0, 20.0, 0.0), 16.0));
    }

    #[test]
    fn forbidden_spans_are_where_points_come_within_the_margin() {
        let obstacles = [
            Obstacle::Sphere { center: Vec3::new(10.0, -5.0, 200.0), radius: 30.0 },
            Obstacle::Cylinder { cx: 0.0, cy: 0.0, radius: 20.0, base_z: 0.0, top_z: 120.0 },
        ];
        let margin = 12.0;
        for o in obstacles {
            for i in 0..60 {
                let (x, y) = (-60.0 + 2.1 * i as f64, 1.3 * i as f64 - 40.0);
                let span = o.forbidden_span(x, y, margin);
                for k in 0..400 {
                    let z = -20.0 + k as f64;
                    let near = o.distance_to_point(Vec3::new(x, y, z)) < margin;
                    let inside = span.is_some_and(|(lo, hi)| z > lo + 1e-9 && z < hi - 1e-9);
                    let edge = span.is_some_and(|(lo, hi)| (z - lo).abs() < 1e-6 || (z - hi).abs() < 1e-6);
                    assert!(near == inside || edge, "{o:?} at ({x}, {y}, {z}): near {near}, span {span:?}");
                }
            }
        }
    }

    #[test]
    fn signed_distance_inside_cylinder_is_negative() {
        let c = Obstacle::Cylinder { cx: 0.0, cy: 0.0, radius: 10.0, base_z: 0.0, top_z: 50.0 };
        assert!((c.signed_distance(Vec3::new(0.0, 0.0, 45.0)) + 5.0).abs() < 1e-12);
        assert!((c.signed_distance(Vec3::new(0.0, 20.0, 25.0)) - 10.0).abs() < 1e-12);
    }

    #[test]
    fn a_ground_leg_names_every_obstacle_over_each_point_of_it() {
        // A seeded scatter of spheres and cylinders; a long diagonal leg through it.
        let mut rng = fastrand::Rng::with_seed(7);
        let mut rnd = || rng.f64();
        let obstacles: Vec<Obstacle> = (0..400)
            .map(|i| {
                let (x, y, r) = (rnd() * 2000.0, rnd() * 2000.0, 5.0 + rnd() * 60.0);
                if i % 2 == 0 {
                    Obstacle::Sphere { center: Vec3::new(x, y, rnd() * 300.0), radius: r }
                } else {
                    Obstacle::Cylinder { cx: x, cy: y, radius: r, base_z: 0.0, top_z: rnd() * 250.0 }
                }
            })
            .collect();
        let index = ObstacleIndex::new(obstacles.clone());
        let (a, b, margin) = (Vec3::new(30.0, 1900.0, 100.0), Vec3::new(1950.0, 80.0, 140.0), 25.0);
        let leg = index.ground_leg(a, b, margin);
        let len = (b - a).xy().norm();
        let mut seen = 0;
        for k in 0..=2000 {
            let d = len * k as f64 / 2000.0;
            let p = a.lerp(&b, k as f64 / 2000.0);
            let mut listed: Vec<usize> =
                leg.at(d).filter(|&id| obstacles[id].forbidden_span(p.x, p.y, margin).is_some()).collect();
            let mut brute: Vec<usize> =
                (0..obstacles.len()).filter(|&id| obstacles[id].forbidden_span(p.x, p.y, margin).is_some()).collect();
            listed.sort_unstable();
            brute.sort_unstable();
            assert_eq!(listed, brute, "at {d:.1} m along the leg");
            seen += brute.len();
        }
        assert!(seen > 100, "the leg passes over obstacles ({seen} sample hits)");
        // Only obstacles the leg passes within the margin of are listed at all.
        assert!(leg.all().count() < 120, "{} listed", leg.all().count());
        assert!(leg.all().all(|id| {
            let c = obstacles[id].center();
            crate::geometry::obstacle::point_segment_distance(
                Vec3::new(c.x, c.y, 0.0),
                Vec3::new(a.x, a.y, 0.0),
                Vec3::new(b.x, b.y, 0.0),
            ) < obstacles[id].radius() + margin
        }));
    }
}
