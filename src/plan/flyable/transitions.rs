//! The four waypoint transitions of spec Secs. 2-4 (simple, gamma1, gamma2, loop), their
//! closed-form lengths, and the selection rule of spec Sec. 6.
//!
//! Everything here is a function of one corner (the waypoint `w2`, the unit incoming and
//! outgoing directions `q1`, `q2`) and a radius. The radius is an argument, not derived
//! here, so the rendezvous stage can build a loop on a larger circle than the minimum
//! (its continuous length parameter once no gamma turn is left, see `rendezvous.rs`).

use crate::geometry::{Arc, DIRECTION_MIN_NORM, Unit, Vec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// `|q1 x q2|` below which a corner counts as collinear (straight on or a reversal).
/// Above it the turn plane normal `unit(q1 x q2)` is accurate to ~1e-9 rad; below it the
/// kink left by treating the corner as exactly straight/reversed is under 1e-7 rad,
/// well inside the G1 tolerance of [`crate::plan::flyable::validate`].
pub const COLLINEAR_SIN: f64 = 1e-7;

/// `|l1 + l2|` below which the loop's middle-circle direction is taken as its limit `q1`
/// (an exact reversal, spec Sec. 4.2).
const LOOP_AXIS_EPS: f64 = 1e-12;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TransitionKind {
    /// Collinear waypoints: pass straight through (spec Sec. 1.3).
    Straight,
    Simple,
    Gamma1,
    Gamma2,
    Loop,
}

impl TransitionKind {
    pub fn name(self) -> &'static str {
        match self {
            TransitionKind::Straight => "straight",
            TransitionKind::Simple => "simple",
            TransitionKind::Gamma1 => "gamma1",
            TransitionKind::Gamma2 => "gamma2",
            TransitionKind::Loop => "loop",
        }
    }
    pub fn is_gamma(self) -> bool {
        matches!(self, TransitionKind::Gamma1 | TransitionKind::Gamma2)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CornerShape {
    Turn,
    Straight,
    /// `q2 = -q1` (to [`COLLINEAR_SIN`]): only a loop can follow it (spec Sec. 4.2).
    Reversal,
}

/// The geometry of one corner, independent of the radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    pub w2: Vec3,
    pub q1: Vec3,
    pub q2: Vec3,
    /// Interior angle in `[0, pi]`: `pi` straight on, `0` a reversal.
    pub beta: f64,
    /// Unit normal of the turn plane; rotating `q1` by `pi - beta` about it gives `q2`.
    pub u: Vec3,
    pub shape: CornerShape,
}

/// The least-inclined plane containing `q` (spec Sec. 4.2): used when `q1, q2` span none.
fn least_inclined_normal(q: Vec3) -> Vec3 {
    let h = Vec3::z().cross(&q).try_normalize(DIRECTION_MIN_NORM).unwrap_or(Vec3::x());
    q.cross(&h).normalize()
}

impl Corner {
    /// `q1`, `q2` must be unit vectors.
    pub fn new(w2: Vec3, q1: Vec3, q2: Vec3) -> Corner {
        let c = q1.cross(&q2);
        let s = c.norm();
        let d = q1.dot(&q2);
        if s < COLLINEAR_SIN {
            let u = least_inclined_normal(q1);
            if d > 0.0 {
                Corner { w2, q1, q2: q1, beta: PI, u, shape: CornerShape::Straight }
            } else {
                Corner { w2, q1, q2: -q1, beta: 0.0, u, shape: CornerShape::Reversal }
            }
        } else {
            Corner { w2, q1, q2, beta: s.atan2(-d), u: c / s, shape: CornerShape::Turn }
        }
    }
    /// In-plane normal of segment 1 towards the inside of the turn.
    pub fn n1(&self) -> Vec3 {
        self.u.cross(&self.q1)
    }
    pub fn n2(&self) -> Vec3 {
        self.u.cross(&self.q2)
    }
}

/// `T = r / tan(beta/2)`: tangent length of the simple fillet (infinite for a reversal).
pub fn tangent_length(beta: f64, r: f64) -> f64 {
    if beta <= 0.0 { f64::INFINITY } else { r / (beta / 2.0).tan() }
}

/// `ds = r / sin(beta/2) - r`: closest approach of the simple fillet to the waypoint.
pub fn simple_distance(beta: f64, r: f64) -> f64 {
    if beta <= 0.0 { f64::INFINITY } else { (r / (beta / 2.0).sin() - r).max(0.0) }
}

/// `D1(dg) = sqrt(dg^2 + 2 r dg)`: the short tangent length of a gamma turn.
pub fn gamma_d1(r: f64, dg: f64) -> f64 {
    let dg = dg.max(0.0);
    (dg * dg + 2.0 * r * dg).sqrt()
}

/// `(d1, thg, d2)` of a gamma turn (spec Sec. 3.1, the form without `b1`); `dg` is
/// clamped into `[0, ds]`, the only range where the turn exists.
pub fn gamma_geometry(beta: f64, r: f64, dg: f64) -> (f64, f64, f64) {
    let dg = dg.clamp(0.0, simple_distance(beta, r));
    let d1 = gamma_d1(r, dg);
    let (sb, cb) = beta.sin_cos();
    let c = ((d1 * sb + r * (1.0 - cb)) / (2.0 * r)).clamp(-1.0, 1.0);
    let th = c.acos();
    let d2 = d1 * cb + r * sb + 2.0 * r * th.sin();
    (d1, th, d2)
}

/// `D2(dg)`: the long tangent length; `+inf` beyond `ds` where no gamma turn exists.
pub fn gamma_d2(beta: f64, r: f64, dg: f64) -> f64 {
    if dg > simple_distance(beta, r) { f64::INFINITY } else { gamma_geometry(beta, r, dg).2 }
}

pub fn delta_l_simple(beta: f64, r: f64) -> f64 {
    r * (PI - beta) - 2.0 * tangent_length(beta, r)
}

/// Length change of a gamma turn over the polyline; strictly decreasing in `dg`.
pub fn delta_l_gamma(beta: f64, r: f64, dg: f64) -> f64 {
    let (d1, th, d2) = gamma_geometry(beta, r, dg);
    r * (PI - beta + 2.0 * th) - d1 - d2
}

/// `psi`: the angle O1-O3-O2 of the loop.
fn loop_psi(beta: f64) -> f64 {
    2.0 * ((beta / 2.0).cos() / 2.0).asin()
}

pub fn delta_l_loop(beta: f64, r: f64, extra_loops: u32) -> f64 {
    r * (3.0 * PI + beta - 2.0 * loop_psi(beta)) + 2.0 * PI * r * extra_loops as f64
}

/// One built transition (spec "transition record").
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub kind: TransitionKind,
    /// Closest distance of the gamma turn (`ds` for simple, 0 for loop and straight).
    pub dg: f64,
    pub extra_loops: u32,
    pub radius: f64,
    /// Entry distance before `w2` on segment 1, exit distance after it on segment 2.
    pub e: f64,
    pub x: f64,
    /// Closest approach of the flown curve to `w2`.
    pub delta: f64,
    pub arcs: Vec<Arc>,
    /// Arc length `A` of the transition.
    pub length: f64,
}

impl Transition {
    /// `DeltaL = A - e - x`: change of path length against the polyline.
    pub fn delta_l(&self) -> f64 {
        self.length - self.e - self.x
    }
    pub fn entry(&self, c: &Corner) -> Vec3 {
        c.w2 - c.q1 * self.e
    }
    pub fn exit(&self, c: &Corner) -> Vec3 {
        c.w2 + c.q2 * self.x
    }
}

/// `axis` is always a turn-plane normal (`Corner::u`, a bump's plane normal, or their
/// negation), unit by construction.
fn arc(center: Vec3, axis: Vec3, radius: f64, start: Vec3, sweep: f64) -> Arc {
    Arc { center, axis: Unit::new_unchecked(axis), radius, start, sweep, rise: 0.0 }
}

fn straight() -> Transition {
    Transition {
        kind: TransitionKind::Straight,
        dg: 0.0,
        extra_loops: 0,
        radius: 0.0,
        e: 0.0,
        x: 0.0,
        delta: 0.0,
        arcs: Vec::new(),
        length: 0.0,
    }
}

pub fn simple(c: &Corner, r: f64) -> Transition {
    let t = tangent_length(c.beta, r);
    let x0 = c.w2 - c.q1 * t;
    let o = x0 + c.n1() * r;
    let ds = simple_distance(c.beta, r);
    Transition {
        kind: TransitionKind::Simple,
        dg: ds,
        extra_loops: 0,
        radius: r,
        e: t,
        x: t,
        delta: ds,
        arcs: vec![arc(o, c.u, r, x0, PI - c.beta)],
        length: r * (PI - c.beta),
    }
}

pub fn gamma1(c: &Corner, r: f64, dg: f64) -> Transition {
    let dg = dg.clamp(0.0, simple_distance(c.beta, r));
    let (d1, th, d2) = gamma_geometry(c.beta, r, dg);
    let x0 = c.w2 - c.q1 * d1;
    let o1 = x0 + c.n1() * r;
    let o2 = c.w2 + c.q2 * d2 - c.n2() * r;
    let j = (o1 + o2) * 0.5;
    Transition {
        kind: TransitionKind::Gamma1,
        dg,
        extra_loops: 0,
        radius: r,
        e: d1,
        x: d2,
        delta: dg,
        arcs: vec![arc(o1, c.u, r, x0, PI - c.beta + th), arc(o2, -c.u, r, j, th)],
        length: r * (PI - c.beta + 2.0 * th),
    }
}

pub fn gamma2(c: &Corner, r: f64, dg: f64) -> Transition {
    let dg = dg.clamp(0.0, simple_distance(c.beta, r));
    let (d1, th, d2) = gamma_geometry(c.beta, r, dg);
    let o1 = c.w2 + c.q2 * d1 + c.n2() * r;
    let x0 = c.w2 - c.q1 * d2;
    let o2 = x0 - c.n1() * r;
    let j = (o1 + o2) * 0.5;
    Transition {
        kind: TransitionKind::Gamma2,
        dg,
        extra_loops: 0,
        radius: r,
        e: d2,
        x: d1,
        delta: dg,
        arcs: vec![arc(o2, -c.u, r, x0, th), arc(o1, c.u, r, j, PI - c.beta + th)],
        length: r * (PI - c.beta + 2.0 * th),
    }
}

/// Three mutually tangent circles through `w2` (spec Sec. 4), with `extra_loops` full
/// revolutions on the middle circle. Also defined for a reversal and for a straight
/// corner (`beta = pi`, length `4 pi r`), so any corner can become a loop.
pub fn loop_turn(c: &Corner, r: f64, extra_loops: u32) -> Transition {
    let l1 = -c.n2();
    let l2 = -c.n1();
    let o1 = c.w2 + l2 * r;
    let o2 = c.w2 + l1 * r;
    let d = (r * (c.beta / 2.0).cos()).clamp(0.0, r);
    let l3 = match (l1 + l2).try_normalize(DIRECTION_MIN_NORM) {
        Some(v) if (l1 + l2).norm() > LOOP_AXIS_EPS => v,
        _ => c.q1,
    };
    let d3 = (4.0 * r * r - d * d).max(0.0).sqrt() + (r * r - d * d).max(0.0).sqrt();
    let o3 = c.w2 + l3 * d3;
    let psi = loop_psi(c.beta);
    let side = 0.5 * (PI + c.beta - psi);
    let mid = 2.0 * PI - psi + 2.0 * PI * extra_loops as f64;
    Transition {
        kind: TransitionKind::Loop,
        dg: 0.0,
        extra_loops,
        radius: r,
        e: 0.0,
        x: 0.0,
        delta: 0.0,
        arcs: vec![
            arc(o1, -c.u, r, c.w2, side),
            arc(o3, c.u, r, (o1 + o3) * 0.5, mid),
            arc(o2, -c.u, r, (o3 + o2) * 0.5, side),
        ],
        length: delta_l_loop(c.beta, r, extra_loops),
    }
}

/// Build a transition of the given kind. A straight corner only takes `Straight` or
/// `Loop`; a reversal only `Loop` (anything else becomes a loop there).
pub fn build(c: &Corner, kind: TransitionKind, r: f64, dg: f64, extra_loops: u32) -> Transition {
    match (c.shape, kind) {
        (_, TransitionKind::Loop) | (CornerShape::Reversal, _) => loop_turn(c, r, extra_loops),
        (CornerShape::Straight, _) | (_, TransitionKind::Straight) => straight(),
        (_, TransitionKind::Simple) => simple(c, r),
        (_, TransitionKind::Gamma1) => gamma1(c, r, dg),
        (_, TransitionKind::Gamma2) => gamma2(c, r, dg),
    }
}

/// A lateral S-shaped detour on a straight piece **(X)** (not in the paper): turn by
/// `alpha`, counter-turn by `2 alpha` (plus `extra_loops` full revolutions), turn back by
/// `alpha`, rejoining the same line `4 r sin(alpha)` further on. Its excess length
/// `4 r (alpha - sin alpha) + 2 pi r m` is continuous and increasing in `alpha` on
/// `[0, pi]` and covers `[0, 4 pi r]` before revolutions, so with revolutions it absorbs
/// any deficit exactly; the rendezvous stage uses it only when no turn can.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bump {
    /// Index of the original segment (waypoint `segment` to `segment + 1`) it sits on.
    pub segment: usize,
    pub start: Vec3,
    /// Unit direction of the segment.
    pub q: Vec3,
    /// Unit normal of the bump's plane; the first arc turns about it.
    pub axis: Vec3,
    pub radius: f64,
    pub alpha: f64,
    pub extra_loops: u32,
    /// Height gained per metre of turn (flat paths, vertical `axis`: the arcs are helices
    /// climbing at the gradient of the line they sit on, so a bump on a climbing line
    /// lowers that line's gradient instead of taking its run); 0 for a level bump.
    pub gradient: f64,
}

impl Bump {
    /// Length of segment the bump replaces.
    pub fn span(&self) -> f64 {
        4.0 * self.radius * self.alpha.sin().max(0.0)
    }
    pub fn excess(&self) -> f64 {
        bump_excess(self.radius, self.alpha) + TAU_F * self.radius * self.extra_loops as f64
    }
    /// Length of the arcs' turns (their ground length when flat).
    pub fn turn_length(&self) -> f64 {
        self.radius * (4.0 * self.alpha + TAU_F * self.extra_loops as f64)
    }
    /// Height gained over the bump.
    pub fn rise(&self) -> f64 {
        self.gradient * self.turn_length()
    }
    pub fn end(&self) -> Vec3 {
        self.start + self.q * self.span() + Vec3::new(0.0, 0.0, self.rise())
    }
    pub fn arcs(&self) -> [Arc; 3] {
        let r = self.radius;
        let n = self.axis.cross(&self.q);
        let sweeps = [self.alpha, 2.0 * self.alpha + TAU_F * self.extra_loops as f64, self.alpha];
        let make = |center: Vec3, axis: Vec3, start: Vec3, sweep: f64| {
            if self.gradient == 0.0 {
                arc(center, axis, r, start, sweep)
            } else {
                Arc::helix(center, axis.z > 0.0, start, sweep, self.gradient * r * sweep)
            }
        };
        let c1 = self.start + n * r;
        let a1 = make(c1, self.axis, self.start, sweeps[0]);
        let p1 = a1.end();
        let c2 = p1 * 2.0 - c1;
        let a2 = make(c2, -self.axis, p1, sweeps[1]);
        let p2 = a2.end();
        // (A helix takes its centre's height from its start: only the ground matters.)
        let c3 = p2 * 2.0 - c2;
        [a1, a2, make(c3, self.axis, p2, sweeps[2])]
    }
}

const TAU_F: f64 = 2.0 * PI;

/// `4 r (alpha - sin alpha)`: excess of a bump without revolutions.
pub fn bump_excess(r: f64, alpha: f64) -> f64 {
    4.0 * r * (alpha - alpha.sin())
}

/// The least-inclined plane normal containing direction `q` (also the bump's plane).
pub fn lateral_normal(q: Vec3) -> Vec3 {
    least_inclined_normal(q)
}

/// The choice of spec Sec. 6 step 7, with the sub-case that made it (e.g. `"7a-iii"`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    pub kind: TransitionKind,
    pub dg: f64,
    pub case: &'static str,
}

/// Spec Sec. 6 step 7 for a turn of interior angle `beta` and radius `r`, with `d12` of
/// segment 1 left after the previous turn and `d23` of segment 2. The order of tests and
/// the tie-breaks are the paper's; 7(a)iii uses the corrected test `d12 >= D2(dsensor)`.
pub fn select(beta: f64, r: f64, d12: f64, d23: f64, dsensor: f64) -> Selection {
    let pick = |kind, dg, case| Selection { kind, dg, case };
    if beta <= 0.0 {
        return pick(TransitionKind::Loop, 0.0, "reversal");
    }
    let t = tangent_length(beta, r);
    let ds = simple_distance(beta, r);
    let d1 = |dg: f64| gamma_d1(r, dg);
    let d2 = |dg: f64| gamma_d2(beta, r, dg);
    if d12 >= t && d23 >= t {
        if ds <= dsensor {
            pick(TransitionKind::Simple, ds, "7a-i")
        } else if d23 >= d2(dsensor) {
            pick(TransitionKind::Gamma1, dsensor, "7a-ii")
        } else if d12 >= d2(dsensor) {
            pick(TransitionKind::Gamma2, dsensor, "7a-iii")
        } else {
            pick(TransitionKind::Loop, 0.0, "7a-iv")
        }
    } else if d12 < t && d23 > t {
        let dg_b = ((d12 * d12 + r * r).sqrt() - r).max(0.0);
        if d12 >= d1(dsensor) && d23 >= d2(dsensor) {
            pick(TransitionKind::Gamma1, dsensor, "7b-i")
        } else if d12 < d1(dsensor) && d23 >= d2(dg_b) {
            pick(TransitionKind::Gamma1, dg_b, "7b-ii")
        } else {
            pick(TransitionKind::Loop, 0.0, "7b-iii")
        }
    } else if d12 > t && d23 < t {
        let dg_c = ((d23 * d23 + r * r).sqrt() - r).max(0.0);
        if d12 >= d2(dsensor) && d23 >= d1(dsensor) {
            pick(TransitionKind::Gamma2, dsensor, "7c-i")
        } else if d12 >= d2(dg_c) && d23 < d1(dsensor) {
            pick(TransitionKind::Gamma2, dg_c, "7c-ii")
        } else {
            pick(TransitionKind::Loop, 0.0, "7c-iii")
        }
    } else {
        pick(TransitionKind::Loop, 0.0, "7d")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn right_angle() -> Corner {
        Corner::new(Vec3::new(10.0, 0.0, 0.0), Vec3::x(), Vec3::y())
    }

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 2e-6, "{a} vs {b}");
    }

    fn close_v(a: Vec3, b: [f64; 3]) {
        assert!(a.metric_distance(&Vec3::from(b)) < 2e-6, "{a:?} vs {b:?}");
    }

    /// Spec Sec. 10 table: the 90-degree level left turn with r = 1.
    #[test]
    fn spec_test_vectors() {
        let c = right_angle();
        close(c.beta, PI / 2.0);
        close(simple_distance(c.beta, 1.0), 0.414214);
        let s = simple(&c, 1.0);
        close(s.e, 1.0);
        close(s.length, PI / 2.0); // spec table: 1.570796
        close(s.delta_l(), -0.429204);
        close_v(s.arcs[0].center, [9.0, 1.0, 0.0]);

        let g = gamma1(&c, 1.0, 0.2);
        close(g.e, 0.663325);
        close(g.x, 2.110563);
        close(g.length, 2.748199);
        close(g.delta_l(), -0.025689);
        close_v(g.arcs[0].center, [9.336675, 1.0, 0.0]);
        close_v(g.arcs[1].center, [11.0, 2.110563, 0.0]);
        close(g.arcs[0].sweep, 2.159498);
        close(g.arcs[1].sweep, 0.588701);

        let g = gamma2(&c, 1.0, 0.2);
        close(g.e, 2.110563);
        close(g.x, 0.663325);
        close_v(g.arcs[0].center, [7.889437, -1.0, 0.0]);
        close_v(g.arcs[1].center, [9.0, 0.663325, 0.0]);
        close(g.arcs[0].sweep, 0.588701);
        close(g.arcs[1].sweep, 2.159498);

        let g = gamma1(&c, 1.0, 0.0);
        close(g.e, 0.0);
        close(g.x, 2.732051);
        close(g.length, 3.665191);
        close(g.delta_l(), 0.933141);
        close_v(g.arcs[1].center, [11.0, 2.732051, 0.0]);

        let l = loop_turn(&c, 1.0, 0);
        close(l.length, 9.550106);
        close_v(l.arcs[0].center, [10.0, -1.0, 0.0]);
        close_v(l.arcs[1].center, [11.822876, -1.822876, 0.0]);
        close_v(l.arcs[2].center, [11.0, 0.0, 0.0]);
        close(l.arcs[0].sweep, 1.994827);
        close(l.arcs[1].sweep, 5.560451);
        close(l.arcs[2].sweep, 1.994827);
        assert!(
            l.arcs[0].axis.metric_distance(&-Vec3::z()) < 1e-12 && l.arcs[1].axis.metric_distance(&Vec3::z()) < 1e-12
        );
    }

    #[test]
    fn reversal_loop_is_seven_thirds_pi_r() {
        let c = Corner::new(Vec3::zeros(), Vec3::x(), -Vec3::x());
        assert_eq!(c.shape, CornerShape::Reversal);
        let l = loop_turn(&c, 2.0, 0);
        close(l.length, 7.0 * PI * 2.0 / 3.0);
        let end = l.arcs[2].end();
        assert!(end.norm() < 1e-12);
        assert!(l.arcs[2].tangent_at_angle(l.arcs[2].sweep).metric_distance(&-Vec3::x()) < 1e-12);
        assert_eq!(select(0.0, 1.0, 5.0, 5.0, 1.0).kind, TransitionKind::Loop);
    }

    #[test]
    fn straight_corner_loop_is_four_pi_r() {
        let c = Corner::new(Vec3::zeros(), Vec3::x(), Vec3::x());
        assert_eq!(c.shape, CornerShape::Straight);
        let l = loop_turn(&c, 1.0, 0);
        close(l.length, 4.0 * PI);
        assert!(l.arcs[2].end().norm() < 1e-12);
        assert_eq!(build(&c, TransitionKind::Simple, 1.0, 0.0, 0).kind, TransitionKind::Straight);
    }

    #[test]
    fn first_turn_with_no_segment_one_is_gamma1_through_w2_or_loop() {
        let s = select(PI / 2.0, 1.0, 0.0, 10.0, 5.0);
        assert_eq!((s.kind, s.dg, s.case), (TransitionKind::Gamma1, 0.0, "7b-ii"));
        assert_eq!(select(PI / 2.0, 1.0, 0.0, 2.0, 5.0).kind, TransitionKind::Loop);
    }
}
