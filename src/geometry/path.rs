//! Path primitives: straight lines and circular arcs in 3D, and paths made of them.
//!
//! An arc is stored as (centre, unit axis, radius, start point, sweep) rather than as
//! three points because that is what the transition formulas produce directly, and it
//! makes arc length, point and tangent at an arc length exact closed forms. The sense of
//! rotation is the right-hand rule about `axis`, so a counter-turn is simply the negated
//! axis; no separate sign has to be carried around. Points along an arc are its start
//! radius rotated about the axis ([`Arc::rotation`]).
//!
//! An arc about a vertical axis may also `rise` (or sink, negative) linearly with its turn
//! angle: a helix, the climbing or descending circle a fixed-wing flies where its route
//! is too short for the height it must change. `rise` is 0 for every other arc.

use super::{DIRECTION_MIN_NORM, Rotation3, UnitVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// Largest sweep of one chord when sampling by chord tolerance, so that even a huge
/// tolerance never replaces a half circle by a single chord (which would lose its shape).
const MAX_CHORD_SWEEP_RAD: f64 = std::f64::consts::FRAC_PI_4;

/// A straight piece from `start` to `end`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Line {
    pub start: Vec3,
    pub end: Vec3,
}

impl Line {
    pub fn new(start: Vec3, end: Vec3) -> Self {
        Line { start, end }
    }
    pub fn length(&self) -> f64 {
        self.start.metric_distance(&self.end)
    }
    /// Direction of flight; `None` for a zero-length line (it has no direction).
    pub fn direction(&self) -> Option<Vec3> {
        (self.end - self.start).try_normalize(DIRECTION_MIN_NORM)
    }
    pub fn point_at(&self, s: f64) -> Vec3 {
        let l = self.length();
        if l <= 0.0 { self.start } else { self.start.lerp(&self.end, (s / l).clamp(0.0, 1.0)) }
    }
}

/// A circular arc turning from `start` about `axis` (through `center`) by `sweep` radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Arc {
    pub center: Vec3,
    /// Rotation axis; the vehicle turns by the right-hand rule about it.
    pub axis: UnitVec3,
    pub radius: f64,
    pub start: Vec3,
    /// Sweep angle in radians, `>= 0`; may exceed `2*pi` (extra full turns).
    pub sweep: f64,
    /// Height gained over the whole sweep, metres (negative: lost), linear in the turn
    /// angle; only for an arc about a vertical axis (a helix), 0 for every other.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rise: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Arc {
    /// The arc through `start` about `center`; the radius is `|start - center|`.
    pub fn new(center: Vec3, axis: UnitVec3, start: Vec3, sweep: f64) -> Self {
        Arc { center, axis, radius: start.metric_distance(&center), start, sweep, rise: 0.0 }
    }
    /// The helix through `start` about the vertical through `center` (`ccw`: turning left,
    /// counter-clockwise seen from above), `sweep` radians, gaining `rise` metres.
    pub fn helix(center: Vec3, ccw: bool, start: Vec3, sweep: f64, rise: f64) -> Self {
        let axis = if ccw { Vec3::z_axis() } else { -Vec3::z_axis() };
        let center = Vec3::new(center.x, center.y, start.z);
        Arc { center, axis, radius: start.metric_distance(&center), start, sweep, rise }
    }
    /// Length of the horizontal projection of a helix's turn, `radius * sweep` (the arc's
    /// length when it does not rise).
    pub fn turn_length(&self) -> f64 {
        self.radius * self.sweep
    }
    pub fn length(&self) -> f64 {
        if self.rise == 0.0 { self.radius * self.sweep } else { (self.radius * self.sweep).hypot(self.rise) }
    }
    /// Rise over turn length (0 for a level arc).
    pub fn gradient(&self) -> f64 {
        let run = self.turn_length();
        if self.rise == 0.0 || run <= 0.0 { 0.0 } else { self.rise / run }
    }
    /// Height gained at turn angle `t`.
    fn rise_at(&self, t: f64) -> Vec3 {
        if self.rise == 0.0 || self.sweep <= 0.0 {
            Vec3::zeros()
        } else {
            Vec3::new(0.0, 0.0, self.rise * t / self.sweep)
        }
    }
    fn frame(&self) -> (Vec3, Vec3) {
        let e1 = self.start - self.center;
        (e1, self.axis.cross(&e1))
    }
    /// The rotation about the arc's axis that carries its point at angle `t0` to the one at
    /// `t0 + t`, for every `t0`.
    pub fn rotation(&self, t: f64) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&self.axis, t)
    }
    /// Point at turn angle `t` (radians from the start): the start radius rotated by `t`,
    /// written out in the arc's own frame (one sine and cosine, no rotation matrix: this is
    /// the hot path of every clearance and length computation).
    pub fn point_at_angle(&self, t: f64) -> Vec3 {
        let (e1, e2) = self.frame();
        let (s, c) = t.sin_cos();
        let p = self.center + e1 * c + e2 * s;
        if self.rise == 0.0 { p } else { p + self.rise_at(t) }
    }
    /// Unit tangent (direction of flight) at turn angle `t`.
    pub fn tangent_at_angle(&self, t: f64) -> Vec3 {
        let (e1, e2) = self.frame();
        let (s, c) = t.sin_cos();
        if self.rise == 0.0 {
            (e2 * c - e1 * s) / self.radius
        } else {
            // d/dt of the point: the turn's r (e2 cos t - e1 sin t) / r and rise / sweep up.
            let v = (e2 * c - e1 * s) + Vec3::new(0.0, 0.0, self.rise / self.sweep.max(f64::MIN_POSITIVE));
            v.normalize()
        }
    }
    pub fn point_at(&self, s: f64) -> Vec3 {
        self.point_at_angle(self.angle_of(s))
    }
    pub fn tangent_at(&self, s: f64) -> Vec3 {
        self.tangent_at_angle(self.angle_of(s))
    }
    fn angle_of(&self, s: f64) -> f64 {
        if self.radius <= 0.0 {
            0.0
        } else if self.rise == 0.0 {
            (s / self.radius).clamp(0.0, self.sweep)
        } else {
            (s / self.length() * self.sweep).clamp(0.0, self.sweep)
        }
    }
    pub fn end(&self) -> Vec3 {
        self.point_at_angle(self.sweep)
    }
    /// Distance from `p` to the arc, exact, for an arc without rise (`None` for a helix):
    /// the circle's nearest point lies in the direction of `p`'s projection on the arc's
    /// plane, and where that direction is outside the sweep the nearest point is an end.
    pub fn distance_to_point(&self, p: Vec3) -> Option<f64> {
        if self.rise != 0.0 || self.radius <= 0.0 {
            return None;
        }
        let (e1, e2) = self.frame();
        let d = p - self.center;
        let h = d.dot(&self.axis);
        let (x, y) = (d.dot(&e1) / self.radius, d.dot(&e2) / self.radius);
        let angle = y.atan2(x).rem_euclid(TAU);
        if self.sweep >= TAU || angle <= self.sweep {
            Some(h.hypot(x.hypot(y) - self.radius))
        } else {
            Some(p.metric_distance(&self.start).min(p.metric_distance(&self.end())))
        }
    }
    /// Angle step whose chord deviates from the arc by at most `tol` (the sagitta).
    pub fn chord_step(&self, tol: f64) -> f64 {
        if self.radius <= 0.0 || tol >= self.radius {
            return MAX_CHORD_SWEEP_RAD;
        }
        (2.0 * (1.0 - tol / self.radius).acos()).clamp(f64::MIN_POSITIVE, MAX_CHORD_SWEEP_RAD)
    }
    /// Smallest and largest coordinate along axis `i` (0 = x, 1 = y, 2 = z) of the flown
    /// part of the arc, in closed form: the coordinate is `c + A cos t + B sin t =
    /// c + R cos(t - phi)` with `(A, B)` the `i`-th components of the in-plane basis, so
    /// its extremes are at `t = phi` and `t = phi + pi` when those lie in `[0, sweep]`,
    /// and at the arc's ends otherwise.
    pub fn axis_range(&self, i: usize) -> (f64, f64) {
        if self.rise != 0.0 && i == 2 {
            // A helix (vertical axis): its height is linear in the angle.
            let z0 = self.start.z;
            return (z0.min(z0 + self.rise), z0.max(z0 + self.rise));
        }
        let (e1, e2) = self.frame();
        let (a, b) = (e1[i], e2[i]);
        let c = self.center[i];
        let amp = a.hypot(b);
        if self.sweep >= TAU {
            return (c - amp, c + amp);
        }
        let (p0, p1) = (c + a, c + a * self.sweep.cos() + b * self.sweep.sin());
        let (mut lo, mut hi) = (p0.min(p1), p0.max(p1));
        let phi = b.atan2(a).rem_euclid(TAU);
        if phi <= self.sweep {
            hi = hi.max(c + amp);
        }
        if (phi + PI).rem_euclid(TAU) <= self.sweep {
            lo = lo.min(c - amp);
        }
        (lo, hi)
    }
    /// Axis-aligned bounding box `(min, max)` of the flown part of the arc (exact, see
    /// [`Arc::axis_range`]).
    pub fn bounding_box(&self) -> (Vec3, Vec3) {
        let [x, y, z] = [0, 1, 2].map(|i| self.axis_range(i));
        (Vec3::new(x.0, y.0, z.0), Vec3::new(x.1, y.1, z.1))
    }
    /// A sphere holding every point of the arc: about the centre (at mid-height for a
    /// helix), `(centre, radius)`.
    pub fn bounding_sphere(&self) -> (Vec3, f64) {
        let half = 0.5 * self.rise;
        (self.center + Vec3::new(0.0, 0.0, half), self.radius.hypot(half))
    }
    /// Points from start to end (both included) whose chords stay within `tol` of the arc
    /// (a helix's chords deviate from it only horizontally, by the same sagitta).
    pub fn sample_chord(&self, tol: f64) -> Vec<Vec3> {
        let n = ((self.sweep / self.chord_step(tol)).ceil() as usize).max(1);
        // One rotation applied n times: the rounding it accumulates is ~n ulp of the radius,
        // far below any tolerance here; the end is set exactly.
        let step = self.rotation(self.sweep / n as f64);
        let mut r = self.start - self.center;
        let mut out = Vec::with_capacity(n + 1);
        out.push(self.start);
        for k in 1..n {
            r = step * r;
            let p = self.center + r;
            out.push(if self.rise == 0.0 { p } else { p + self.rise_at(self.sweep * k as f64 / n as f64) });
        }
        out.push(self.end());
        out
    }
}

/// One piece of a flyable path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Segment {
    Line {
        start: Vec3,
        end: Vec3,
    },
    Arc {
        center: Vec3,
        axis: UnitVec3,
        radius_m: f64,
        start: Vec3,
        sweep_rad: f64,
        /// [`Arc::rise`]: 0 (and not written) except for a helix.
        #[serde(default, skip_serializing_if = "is_zero")]
        rise_m: f64,
    },
}

impl From<Line> for Segment {
    fn from(l: Line) -> Self {
        Segment::Line { start: l.start, end: l.end }
    }
}

impl From<Arc> for Segment {
    fn from(a: Arc) -> Self {
        Segment::Arc {
            center: a.center,
            axis: a.axis,
            radius_m: a.radius,
            start: a.start,
            sweep_rad: a.sweep,
            rise_m: a.rise,
        }
    }
}

impl Segment {
    pub fn as_arc(&self) -> Option<Arc> {
        match *self {
            Segment::Arc { center, axis, radius_m, start, sweep_rad, rise_m } => {
                Some(Arc { center, axis, radius: radius_m, start, sweep: sweep_rad, rise: rise_m })
            }
            Segment::Line { .. } => None,
        }
    }
    pub fn as_line(&self) -> Option<Line> {
        match *self {
            Segment::Line { start, end } => Some(Line { start, end }),
            Segment::Arc { .. } => None,
        }
    }
    pub fn length(&self) -> f64 {
        match self {
            Segment::Line { start, end } => start.metric_distance(end),
            Segment::Arc { .. } => self.as_arc().map_or(0.0, |a| a.length()),
        }
    }
    pub fn start(&self) -> Vec3 {
        match *self {
            Segment::Line { start, .. } | Segment::Arc { start, .. } => start,
        }
    }
    pub fn end(&self) -> Vec3 {
        match self {
            Segment::Line { end, .. } => *end,
            Segment::Arc { .. } => self.as_arc().map(|a| a.end()).unwrap_or_default(),
        }
    }
    pub fn point_at(&self, s: f64) -> Vec3 {
        match self {
            Segment::Line { start, end } => Line::new(*start, *end).point_at(s),
            Segment::Arc { .. } => self.as_arc().map(|a| a.point_at(s)).unwrap_or_default(),
        }
    }
    /// Unit tangent at arc length `s`; `None` only for a zero-length line.
    pub fn tangent_at(&self, s: f64) -> Option<Vec3> {
        match self {
            Segment::Line { start, end } => Line::new(*start, *end).direction(),
            Segment::Arc { .. } => self.as_arc().map(|a| a.tangent_at(s)),
        }
    }
    /// Axis-aligned bounding box `(min, max)` of the segment: exact for lines (their
    /// ends) and for arcs ([`Arc::bounding_box`]).
    pub fn bounding_box(&self) -> (Vec3, Vec3) {
        match *self {
            Segment::Line { start, end } => (start.inf(&end), start.sup(&end)),
            Segment::Arc { .. } => self.as_arc().map(|a| a.bounding_box()).unwrap_or_default(),
        }
    }
    pub fn start_tangent(&self) -> Option<Vec3> {
        self.tangent_at(0.0)
    }
    pub fn end_tangent(&self) -> Option<Vec3> {
        self.tangent_at(self.length())
    }
}

/// A sequence of segments flown one after another.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Path {
    pub segments: Vec<Segment>,
}

impl Path {
    pub fn new(segments: Vec<Segment>) -> Self {
        Path { segments }
    }
    pub fn length(&self) -> f64 {
        self.segments.iter().map(Segment::length).sum()
    }
    /// The segment holding arc length `s` (clamped to the path) and the offset into it.
    fn locate(&self, s: f64) -> Option<(&Segment, f64)> {
        let mut rest = s.max(0.0);
        let last = self.segments.len().checked_sub(1)?;
        for (i, seg) in self.segments.iter().enumerate() {
            let l = seg.length();
            if rest <= l || i == last {
                return Some((seg, rest.min(l)));
            }
            rest -= l;
        }
        None
    }
    pub fn point_at(&self, s: f64) -> Option<Vec3> {
        self.locate(s).map(|(seg, o)| seg.point_at(o))
    }
    pub fn tangent_at(&self, s: f64) -> Option<Vec3> {
        self.locate(s).and_then(|(seg, o)| seg.tangent_at(o))
    }
    pub fn start(&self) -> Option<Vec3> {
        self.segments.first().map(Segment::start)
    }
    pub fn end(&self) -> Option<Vec3> {
        self.segments.last().map(Segment::end)
    }
    /// Points every `spacing` metres of arc length, first and last point included.
    pub fn sample(&self, spacing: f64) -> Vec<Vec3> {
        let total = self.length();
        if self.segments.is_empty() {
            return Vec::new();
        }
        let spacing = if spacing > 0.0 && spacing.is_finite() { spacing } else { total.max(1.0) };
        let n = ((total / spacing).ceil() as usize).max(1);
        (0..=n).filter_map(|i| self.point_at(total * i as f64 / n as f64)).collect()
    }
    /// Points such that every chord stays within `tol` of the path: line ends, and arcs
    /// split by [`Arc::sample_chord`]. Consecutive duplicates are not emitted.
    pub fn sample_chord(&self, tol: f64) -> Vec<Vec3> {
        let mut out: Vec<Vec3> = Vec::new();
        let push = |p: Vec3, out: &mut Vec<Vec3>| {
            if out.last().is_none_or(|q| q.metric_distance(&p) > 0.0) {
                out.push(p);
            }
        };
        for seg in &self.segments {
            match seg.as_arc() {
                Some(a) => a.sample_chord(tol).into_iter().for_each(|p| push(p, &mut out)),
                None => {
                    push(seg.start(), &mut out);
                    push(seg.end(), &mut out);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quarter() -> Arc {
        Arc::new(Vec3::new(9.0, 1.0, 0.0), Vec3::z_axis(), Vec3::new(9.0, 0.0, 0.0), PI / 2.0)
    }

    #[test]
    fn arc_point_and_tangent() {
        let a = quarter();
        assert!((a.length() - PI / 2.0).abs() < 1e-15);
        assert!(a.end().metric_distance(&Vec3::new(10.0, 1.0, 0.0)) < 1e-12);
        assert!(a.tangent_at(0.0).metric_distance(&Vec3::x()) < 1e-12);
        assert!(a.tangent_at(a.length()).metric_distance(&Vec3::y()) < 1e-12);
    }

    #[test]
    fn arc_bounding_box_is_exact() {
        // Quarter circle from (9, 0) to (10, 1) about (9, 1): its ends are its extremes.
        let (lo, hi) = quarter().bounding_box();
        assert!(
            lo.metric_distance(&Vec3::new(9.0, 0.0, 0.0)) < 1e-12
                && hi.metric_distance(&Vec3::new(10.0, 1.0, 0.0)) < 1e-12
        );
        // Half circle in a vertical plane, starting level and going over the top.
        let a = Arc::new(Vec3::new(0.0, 0.0, 10.0), Vec3::y_axis(), Vec3::new(-5.0, 0.0, 10.0), PI);
        let (lo, hi) = a.bounding_box();
        assert!(lo.metric_distance(&Vec3::new(-5.0, 0.0, 10.0)) < 1e-12, "{lo:?}");
        assert!(hi.metric_distance(&Vec3::new(5.0, 0.0, 15.0)) < 1e-12, "{hi:?}");
        // Past a full turn: the whole circle.
        let a = Arc { sweep: 7.0, ..a };
        let (lo, hi) = a.bounding_box();
        assert!(
            lo.metric_distance(&Vec3::new(-5.0, 0.0, 5.0)) < 1e-12
                && hi.metric_distance(&Vec3::new(5.0, 0.0, 15.0)) < 1e-12
        );
    }

    #[test]
    fn chord_sampling_respects_tolerance() {
        let a = Arc::new(Vec3::zeros(), Vec3::z_axis(), Vec3::new(100.0, 0.0, 0.0), 3.0 * PI);
        let pts = a.sample_chord(0.5);
        for w in pts.windows(2) {
            let mid = (w[0] + w[1]) * 0.5;
            assert!(100.0 - mid.norm() <= 0.5 + 1e-9);
        }
        assert!(
            pts.first().unwrap().metric_distance(&a.start) < 1e-12
                && pts.last().unwrap().metric_distance(&a.end()) < 1e-9
        );
    }

    #[test]
    fn path_locates_arc_length() {
        let a = quarter();
        let p = Path::new(vec![Line::new(Vec3::zeros(), a.start).into(), a.into()]);
        assert!((p.length() - (9.0 + PI / 2.0)).abs() < 1e-12);
        assert!(p.point_at(4.5).unwrap().metric_distance(&Vec3::new(4.5, 0.0, 0.0)) < 1e-12);
        assert!(p.point_at(1e9).unwrap().metric_distance(&Vec3::new(10.0, 1.0, 0.0)) < 1e-9);
        let s = p.sample(1.0);
        assert_eq!(s.len(), 12);
    }

    #[test]
    fn an_arcs_distance_to_a_point_is_the_nearest_of_its_points() {
        let tilted = UnitVec3::new_normalize(Vec3::new(0.3, -0.2, 1.0));
        let arcs = [
            Arc::new(Vec3::new(0.0, 0.0, 100.0), Vec3::z_axis(), Vec3::new(80.0, 0.0, 100.0), 2.0),
            Arc::new(Vec3::new(10.0, 5.0, 50.0), -Vec3::z_axis(), Vec3::new(10.0, 65.0, 50.0), 4.5),
            Arc::new(Vec3::new(0.0, 0.0, 0.0), Vec3::z_axis(), Vec3::new(0.0, 40.0, 0.0), 7.0),
            Arc::new(Vec3::zeros(), tilted, Vec3::new(50.0, 0.0, -15.0), 3.0),
        ];
        for a in &arcs {
            let pts: Vec<Vec3> = (0..=20000).map(|k| a.point_at_angle(a.sweep * k as f64 / 20000.0)).collect();
            for p in [
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(120.0, 30.0, 110.0),
                Vec3::new(-90.0, -10.0, 95.0),
                Vec3::new(5.0, -70.0, 20.0),
                Vec3::new(40.0, 40.0, 300.0),
            ] {
                let brute = pts.iter().map(|q| q.metric_distance(&p)).fold(f64::INFINITY, f64::min);
                let d = a.distance_to_point(p).expect("a planar arc");
                assert!(d <= brute + 1e-9 && brute - d < 0.05, "{p:?}: {d} vs sampled {brute}");
            }
        }
        let helix = Arc::helix(Vec3::zeros(), true, Vec3::new(50.0, 0.0, 0.0), 6.0, 30.0);
        assert_eq!(helix.distance_to_point(Vec3::zeros()), None);
    }
}
