//! Lengthening one path to exactly a given length, in the paper's order (see
//! [`super`]): lower gamma of gamma2 turns, revolutions on loops, gamma1 turns into loops,
//! then a continuous close (gamma of gamma1 and simple turns, a larger loop, a lateral
//! bump, a turn converted into a loop); for autopilot guidance, where the turns cannot
//! absorb it all, full circles at the start or the target first ([`with_circles`]). Every
//! change keeps to the field.

use crate::geometry::{ObstacleIndex, Vec3};
use crate::plan::flyable::helix::{circle_radius, with_circles};
use crate::plan::flyable::smooth::{SmoothedPath, Turn, check_line_gradients, corner_radius};
use crate::plan::flyable::transitions::{self, Bump, CornerShape, Transition, TransitionKind};
use crate::plan::flyable::turn_radius::{min_turn_radius, plane_inclination};
use crate::scenario::{Aircraft, Bounds};
use std::f64::consts::TAU;

/// Length error accepted as "exact", metres (the brief asks for 1 mm; this is 1 um).
pub const MATCH_TOL_M: f64 = 1e-6;
/// Slack when checking that a transition fits on its segment, metres.
const ROOM_TOL_M: f64 = 1e-9;
/// Bisection iterations on `dg` or airspeed: halves the bracket 100 times, far below
/// f64 resolution of any practical bracket.
pub(super) const BISECTION_ITERATIONS: usize = 100;
/// Lengthening stops once the deficit is below this (well inside [`MATCH_TOL_M`], so the
/// rounding of the final reassembly cannot push the error over it).
const DONE_TOL_M: f64 = 1e-8;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Phase {
    /// A: lower gamma of gamma2 turns.
    LowerGamma2,
    /// B: full revolutions on loops.
    AddRevolutions,
    /// C: gamma1 turns become loops.
    ConvertGamma1,
    /// D: continuous close of the remainder.
    Close,
    /// Full circles at the start or the target (autopilot guidance), where the turns
    /// cannot absorb what is left.
    Circles,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepAction {
    LowerGamma {
        from_dg: f64,
        to_dg: f64,
    },
    AddRevolutions {
        count: u32,
    },
    ConvertToLoop {
        from: TransitionKind,
    },
    EnlargeLoop {
        from_radius: f64,
        to_radius: f64,
    },
    /// Full circles added to the lead or last helix, or a level one at the start or the
    /// target (`turn` is `usize::MAX`).
    Circles {
        count: u32,
    },
    /// A lateral detour on original segment `segment` (`turn` is `usize::MAX`).
    Bump {
        segment: usize,
        alpha: f64,
        extra_loops: u32,
    },
}

/// One lengthening step, for the report and for tests of the paper's order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub phase: Phase,
    /// Index into the path's turns, and the waypoint of that turn.
    pub turn: usize,
    pub waypoint: usize,
    pub kind: TransitionKind,
    pub action: StepAction,
    pub gain_m: f64,
}

/// Why a path cannot be lengthened to its target.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LengthenError {
    #[error("path of {length_m:.3} m is longer than the target {target_m:.3} m")]
    TooLong { length_m: f64, target_m: f64 },
    #[error(
        "cannot lengthen {length_m:.3} m to {target_m:.3} m: the climbs' share of the length does not settle ({left_m:.3e} m left)"
    )]
    Unsettled { length_m: f64, target_m: f64, left_m: f64 },
    #[error("cannot lengthen {length_m:.3} m to {target_m:.3} m: {left_m:.4} m left with no turn able to absorb it")]
    NoRoom { length_m: f64, target_m: f64, left_m: f64 },
}

/// Steps on the ground-track target of a flat path (each one re-runs the lengthening); the
/// climbs' share of the length moves by a few percent of the change, so a handful are enough.
const FLAT_MATCH_ITERATIONS: usize = 30;

/// Lengthen `path` to exactly `target_length` (see the module doc for the order), every
/// change keeping clearance from `obstacles` and staying inside `bounds`.
///
/// A flat path's closed forms are exact on its ground track, and its lines' climbs add
/// `sqrt(run^2 + rise^2) - run` each, which grows as the turns take run from the lines. So
/// the lengthening is solved on the ground track, for the ground length whose 3-D length
/// is `target_length` (Newton on that target: the 3-D length moves with it at a slope
/// within a few percent of 1).
pub fn lengthen(
    path: &SmoothedPath,
    target_length: f64,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
) -> Result<(SmoothedPath, Vec<Step>), LengthenError> {
    if !path.flat {
        return lengthen_to(path, target_length, target_length, aircraft, obstacles, bounds);
    }
    if path.length > target_length + MATCH_TOL_M {
        return Err(LengthenError::TooLong { length_m: path.length, target_m: target_length });
    }
    // F(ground) = 3-D length is increasing; F(closed form of `path`) = its length <= target.
    // Newton steps (slope ~1) until the root is bracketed, then regula falsi (Illinois).
    let mut lo = (path.closed_form_length(), path.length - target_length);
    if lo.1.abs() <= MATCH_TOL_M {
        return Ok((path.clone(), Vec::new()));
    }
    let mut hi: Option<(f64, f64)> = None;
    let mut ground = lo.0 - lo.1;
    let mut last_err = lo.1;
    let mut side = 0i8;
    for _ in 0..FLAT_MATCH_ITERATIONS {
        let (p, steps) = lengthen_to(path, ground, target_length, aircraft, obstacles, bounds)?;
        let f = p.length - target_length;
        if f.abs() <= MATCH_TOL_M {
            return Ok((p, steps));
        }
        last_err = -f;
        if f > 0.0 {
            hi = Some((ground, f));
            if side == 1 {
                lo.1 *= 0.5;
            }
            side = 1;
        } else {
            lo = (ground, f);
            if let (-1, Some(h)) = (side, hi.as_mut()) {
                h.1 *= 0.5;
            }
            side = -1;
        }
        ground = match hi {
            Some((gh, fh)) => lo.0 - lo.1 * (gh - lo.0) / (fh - lo.1),
            None => ground - f,
        };
    }
    Err(LengthenError::Unsettled { length_m: path.length, target_m: target_length, left_m: last_err })
}

/// The lengthening proper: `closed_target` on [`SmoothedPath::closed_form_length`] (the
/// ground track when flat), `target_length` for messages.
fn lengthen_to(
    path: &SmoothedPath,
    closed_target: f64,
    target_length: f64,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
) -> Result<(SmoothedPath, Vec<Step>), LengthenError> {
    let mut l =
        Lengthener { path: path.clone(), target: closed_target, aircraft, obstacles, bounds, steps: Vec::new() };
    if l.remaining() < -MATCH_TOL_M {
        return Err(LengthenError::TooLong { length_m: path.length, target_m: target_length });
    }
    l.run();
    let reached = if l.path.flat { l.path.closed_form_length() } else { l.path.length };
    let err = closed_target - reached;
    if err.abs() <= MATCH_TOL_M {
        return Ok((l.path, l.steps));
    }
    // More than the turns absorb (autopilot guidance): full circles at the start or the
    // target ([`with_circles`]), as few as leave the rest to the turns.
    // `m` circles of radius `r >= r0` give `2 pi m r`: at least `err` (what the turns left)
    // and at most all that is missing; the most circles that fit, on the smallest radius
    // that gives `err`, leave the turns the least to do.
    let missing = closed_target - path.closed_form_length();
    if let Some(r0) = circle_radius(path, aircraft).filter(|&r| path.flat && err > 0.0 && r > 0.0) {
        let turns = (missing / (TAU * r0)).floor().max(1.0) as u32;
        let radius = r0.max(err / (TAU * turns as f64));
        let per = TAU * radius;
        if let Some(circled) = with_circles(path, turns, radius, obstacles, aircraft.clearance_m, bounds) {
            let mut c =
                Lengthener { path: circled, target: closed_target, aircraft, obstacles, bounds, steps: Vec::new() };
            if c.remaining() >= -MATCH_TOL_M {
                let gain = turns as f64 * per;
                c.steps.push(Step {
                    phase: Phase::Circles,
                    turn: usize::MAX,
                    waypoint: 0,
                    kind: TransitionKind::Loop,
                    action: StepAction::Circles { count: turns },
                    gain_m: gain,
                });
                c.run();
                let left = closed_target - c.path.closed_form_length();
                if left.abs() <= MATCH_TOL_M {
                    return Ok((c.path, c.steps));
                }
            }
        }
    }
    Err(LengthenError::NoRoom { length_m: path.length, target_m: target_length, left_m: err })
}

struct Lengthener<'a> {
    path: SmoothedPath,
    target: f64,
    aircraft: &'a Aircraft,
    obstacles: &'a ObstacleIndex,
    bounds: &'a Bounds,
    steps: Vec<Step>,
}

impl Lengthener<'_> {
    fn remaining(&self) -> f64 {
        self.target - self.path.closed_form_length()
    }
    fn done(&self) -> bool {
        self.remaining() <= DONE_TOL_M
    }
    /// Reassemble the path and check it against the field: clearance, and inside the box.
    fn reassembled_and_fits(&mut self) -> bool {
        self.path.reassemble().is_ok()
            && check_line_gradients(&self.path).is_ok()
            && self.path.check_field(self.obstacles, self.aircraft.clearance_m, self.bounds).is_ok()
    }

    fn run(&mut self) {
        let n = self.path.turns.len();
        let had_loops = self.path.turns.iter().any(|t| t.kind() == TransitionKind::Loop);
        // A. gamma2 turns, path order.
        for k in 0..n {
            if self.done() {
                return;
            }
            if self.path.turns[k].kind() == TransitionKind::Gamma2 {
                self.lower_gamma(k, TransitionKind::Gamma2, Phase::LowerGamma2);
            }
        }
        // B. revolutions on the loops there are.
        for k in 0..n {
            if self.path.turns[k].kind() == TransitionKind::Loop {
                self.add_revolutions(k, Phase::AddRevolutions);
            }
        }
        // C. no loops: gamma1 turns become loops, each only if its gain fits.
        if !had_loops {
            for k in 0..n {
                if self.done() {
                    return;
                }
                let t = &self.path.turns[k];
                if t.kind() == TransitionKind::Gamma1 {
                    let gain = transitions::delta_l_loop(t.corner.beta, t.min_radius, 0) - t.transition.delta_l();
                    if gain <= self.remaining() && self.convert_to_loop(k, 0, 1.0, Phase::ConvertGamma1) {
                        self.add_revolutions(k, Phase::ConvertGamma1);
                    }
                }
            }
        }
        // D. continuous close.
        for k in 0..n {
            if self.done() {
                return;
            }
            if self.path.turns[k].kind() == TransitionKind::Gamma1 {
                self.lower_gamma(k, TransitionKind::Gamma1, Phase::Close);
            }
        }
        for k in 0..n {
            if self.done() {
                return;
            }
            if self.path.turns[k].kind() == TransitionKind::Simple {
                // A simple turn is gamma at gamma = 1; as gamma2 if it fits, else gamma1.
                if !self.lower_gamma(k, TransitionKind::Gamma2, Phase::Close) {
                    self.lower_gamma(k, TransitionKind::Gamma1, Phase::Close);
                }
            }
        }
        for k in 0..n {
            if self.done() {
                return;
            }
            if self.path.turns[k].kind() == TransitionKind::Loop {
                self.enlarge_loop(k);
            }
        }
        if self.add_bump() {
            return;
        }
        for k in 0..n {
            if self.done() {
                return;
            }
            let t = &self.path.turns[k];
            if t.kind() == TransitionKind::Loop {
                continue;
            }
            // The loop's radius bound: a straight corner has no radius yet.
            let Ok((r, theta)) = corner_radius(&t.corner, self.path.airspeed_mps, self.aircraft, t.waypoint) else {
                continue;
            };
            let want = t.transition.delta_l() + self.remaining();
            let base = transitions::delta_l_loop(t.corner.beta, r, 0);
            if base > want {
                continue;
            }
            let per_rev = TAU * r;
            let mut m = ((want - base) / per_rev).floor().max(0.0) as u32;
            while m > 0 && transitions::delta_l_loop(t.corner.beta, r, m) > want {
                m -= 1;
            }
            let scale = want / transitions::delta_l_loop(t.corner.beta, r, m);
            self.path.turns[k].min_radius = r;
            self.path.turns[k].inclination = theta;
            if self.convert_to_loop(k, m, scale, Phase::Close) {
                return;
            }
        }
    }

    /// Replace turn `k`'s transition if it fits on its segments, keeps clearance and stays
    /// inside the box.
    fn try_replace(&mut self, k: usize, tr: Transition, case: &'static str) -> bool {
        let (before, after) = self.path.room(k);
        if tr.e > before + ROOM_TOL_M || tr.x > after + ROOM_TOL_M {
            return false;
        }
        let old = std::mem::replace(&mut self.path.turns[k].transition, tr);
        let old_case = std::mem::replace(&mut self.path.turns[k].case, case);
        let ok = self.reassembled_and_fits();
        if !ok {
            self.path.turns[k].transition = old;
            self.path.turns[k].case = old_case;
            self.path.reassemble().expect("the previous turns were valid");
        }
        ok
    }

    fn step(&mut self, phase: Phase, k: usize, kind: TransitionKind, action: StepAction, gain_m: f64) {
        let waypoint = self.path.turns[k].waypoint;
        self.steps.push(Step { phase, turn: k, waypoint, kind, action, gain_m });
    }

    /// Lower `dg` of turn `k` (flown as `as_kind`) as far as needed and as its segment
    /// allows; returns whether anything changed.
    fn lower_gamma(&mut self, k: usize, as_kind: TransitionKind, phase: Phase) -> bool {
        let t: &Turn = &self.path.turns[k];
        if t.corner.shape != CornerShape::Turn {
            return false;
        }
        let (beta, r, dg0) = (t.corner.beta, t.transition.radius, t.transition.dg);
        let (before, after) = self.path.room(k);
        let room = if as_kind == TransitionKind::Gamma2 { before } else { after };
        if transitions::gamma_d2(beta, r, dg0) > room + ROOM_TOL_M {
            return false;
        }
        let lo = lowest_feasible_dg(beta, r, dg0, room + ROOM_TOL_M);
        let l0 = transitions::delta_l_gamma(beta, r, dg0);
        let want = l0 + self.remaining();
        let dg = if transitions::delta_l_gamma(beta, r, lo) <= want {
            lo
        } else {
            let (mut a, mut b) = (lo, dg0); // delta_l(a) > want >= delta_l(b)
            for _ in 0..BISECTION_ITERATIONS {
                let m = 0.5 * (a + b);
                if transitions::delta_l_gamma(beta, r, m) > want { a = m } else { b = m }
            }
            b
        };
        if dg >= dg0 && t.kind() == as_kind {
            return false;
        }
        let from_kind = t.kind();
        let corner = t.corner;
        let tr = transitions::build(&corner, as_kind, r, dg, 0);
        let gain = tr.delta_l() - self.path.turns[k].transition.delta_l();
        if self.try_replace(k, tr, "rendezvous: lower gamma") {
            self.step(phase, k, from_kind, StepAction::LowerGamma { from_dg: dg0, to_dg: dg }, gain);
            true
        } else {
            false
        }
    }

    fn add_revolutions(&mut self, k: usize, phase: Phase) {
        let t = &self.path.turns[k];
        let per_rev = TAU * t.transition.radius;
        let rem = self.remaining();
        if per_rev <= 0.0 || rem < per_rev {
            return;
        }
        let mut n = (rem / per_rev).floor() as u32;
        while n > 0 && n as f64 * per_rev > rem {
            n -= 1;
        }
        if n == 0 {
            return;
        }
        let (corner, r, m) = (t.corner, t.transition.radius, t.transition.extra_loops);
        let tr = transitions::loop_turn(&corner, r, m + n);
        let gain = tr.delta_l() - t.transition.delta_l();
        if self.try_replace(k, tr, "rendezvous: extra loops") {
            self.step(phase, k, TransitionKind::Loop, StepAction::AddRevolutions { count: n }, gain);
        }
    }

    /// Turn `k` becomes a loop on `scale` times its minimum radius with `m` revolutions.
    fn convert_to_loop(&mut self, k: usize, m: u32, scale: f64, phase: Phase) -> bool {
        let t = &self.path.turns[k];
        let (corner, from) = (t.corner, t.kind());
        let r = t.min_radius * scale.max(1.0);
        let tr = transitions::loop_turn(&corner, r, m);
        let gain = tr.delta_l() - t.transition.delta_l();
        if self.try_replace(k, tr, "rendezvous: loop") {
            self.step(phase, k, from, StepAction::ConvertToLoop { from }, gain);
            true
        } else {
            false
        }
    }

    /// Close the remainder with a lateral bump on the longest free straight piece (either
    /// side, then the next piece); revolutions on its middle arc take whole `2 pi r`s.
    fn add_bump(&mut self) -> bool {
        if self.done() {
            return false;
        }
        let mut pieces: Vec<(usize, f64, f64)> = (0..self.path.waypoints.len() - 1)
            .map(|i| {
                let (a, b) = self.path.free_interval(i);
                (i, a, b)
            })
            .filter(|p| p.2 > p.1)
            .collect();
        pieces.sort_by(|a, b| (b.2 - b.1).total_cmp(&(a.2 - a.1)));
        for (i, a, b) in pieces {
            // A piece with a bump already (an earlier lengthening): that bump grows, one
            // bump per piece.
            let old = self.path.bumps.iter().position(|x| x.segment == i);
            let want = self.remaining() + old.map_or(0.0, |j| self.path.bumps[j].excess());
            let removed = old.map(|j| self.path.bumps.remove(j));
            if removed.is_some() {
                self.path.reassemble().expect("the path was valid with the bump");
            }
            if self.place_bump(i, a, b, want) {
                return true;
            }
            if let Some(x) = removed {
                self.path.bumps.push(x);
                self.path.reassemble().expect("the path was valid with the bump");
            }
        }
        false
    }

    /// A bump of excess `want` in the middle of the free piece `a..b` of segment `i` (no
    /// other bump on it), if one fits and keeps the clearance and the box.
    fn place_bump(&mut self, i: usize, a: f64, b: f64, want_total: f64) -> bool {
        let w0 = self.path.waypoints[i];
        let q = (self.path.waypoints[i + 1] - w0).normalize();
        // Flat: a bump is a manoeuvre on the envelope's turn radius about the vertical, its
        // arcs climbing at the gradient of the line it sits on, which the bump's excess
        // lowers: the segment's height change over its line's run and the excess
        // (`Bump::gradient`), so the bump takes no run from the climb.
        let flat = self.path.flat;
        let q = if flat {
            let h = Vec3::new(q.x, q.y, 0.0);
            let Some(h) = h.try_normalize(crate::geometry::DIRECTION_MIN_NORM) else {
                return false;
            };
            h
        } else {
            q
        };
        let u = if flat { Vec3::z() } else { transitions::lateral_normal(q) };
        let radius = if self.path.flat {
            crate::plan::flyable::envelope::flat_turn_radius(self.aircraft, self.path.airspeed_mps)
        } else {
            min_turn_radius(self.path.airspeed_mps, self.aircraft.max_load_factor, plane_inclination(u))
        };
        let Ok(r) = radius else {
            return false;
        };
        let per_rev = TAU * r;
        let m_max = (want_total / per_rev).floor().max(0.0) as u32;
        for m in [m_max, m_max.saturating_sub(1)] {
            let want = want_total - per_rev * m as f64;
            if want < 0.0 || want > transitions::bump_excess(r, std::f64::consts::PI) {
                continue;
            }
            let (mut lo, mut hi) = (0.0, std::f64::consts::PI);
            for _ in 0..BISECTION_ITERATIONS {
                let mid = 0.5 * (lo + hi);
                if transitions::bump_excess(r, mid) < want { lo = mid } else { hi = mid }
            }
            let alpha = 0.5 * (lo + hi);
            let span = 4.0 * r * alpha.sin();
            if span > b - a {
                continue;
            }
            let along = 0.5 * (a + b) - 0.5 * span;
            let excess = transitions::bump_excess(r, alpha) + per_rev * m as f64;
            let z0 = if flat { self.path.line_start_z(i) } else { w0.z };
            let gradient = if flat { (self.path.waypoints[i + 1].z - z0) / (b - a + excess) } else { 0.0 };
            let start = if flat {
                let p = w0 + q * along;
                Vec3::new(p.x, p.y, z0 + gradient * (along - a))
            } else {
                w0 + q * along
            };
            for axis in [u, -u] {
                let bump = Bump { segment: i, start, q, axis, radius: r, alpha, extra_loops: m, gradient };
                self.path.bumps.push(bump);
                if self.reassembled_and_fits() {
                    self.steps.push(Step {
                        phase: Phase::Close,
                        turn: usize::MAX,
                        waypoint: i,
                        kind: TransitionKind::Straight,
                        action: StepAction::Bump { segment: i, alpha, extra_loops: m },
                        gain_m: bump.excess(),
                    });
                    return true;
                }
                self.path.bumps.pop();
                self.path.reassemble().expect("the path was valid before the bump");
            }
        }
        false
    }

    /// A loop's length is linear in its radius: scale it to absorb the remainder.
    fn enlarge_loop(&mut self, k: usize) {
        let t = &self.path.turns[k];
        let (corner, r0, m) = (t.corner, t.transition.radius, t.transition.extra_loops);
        let l0 = t.transition.delta_l();
        if l0 <= 0.0 {
            return;
        }
        let r = r0 * (l0 + self.remaining()) / l0;
        let tr = transitions::loop_turn(&corner, r, m);
        let gain = tr.delta_l() - l0;
        if self.try_replace(k, tr, "rendezvous: larger loop") {
            self.step(
                Phase::Close,
                k,
                TransitionKind::Loop,
                StepAction::EnlargeLoop { from_radius: r0, to_radius: r },
                gain,
            );
        }
    }
}

/// The lowest `dg` reachable from `dg0` by lowering it continuously while the long
/// tangent `D2(dg)` stays within `room`. `D2` is concave in `d1 = D1(dg)` (a linear term
/// plus `sqrt(1 - c^2)` of an affine `c`), so the feasible `d1` form at most two
/// intervals; this finds the lower end of the one containing the current value.
fn lowest_feasible_dg(beta: f64, r: f64, dg0: f64, room: f64) -> f64 {
    let dg_of = |d1: f64| (d1 * d1 + r * r).sqrt() - r;
    let f = |d1: f64| transitions::gamma_d2(beta, r, dg_of(d1).min(dg0));
    let d1_0 = transitions::gamma_d1(r, dg0);
    // Golden-section maximum of the concave f on [0, d1_0].
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (0.0, d1_0);
    for _ in 0..BISECTION_ITERATIONS {
        let x1 = b - phi * (b - a);
        let x2 = a + phi * (b - a);
        if f(x1) < f(x2) { a = x1 } else { b = x2 }
    }
    let peak = 0.5 * (a + b);
    if f(peak) <= room && f(0.0) <= room {
        return 0.0;
    }
    // f decreases on [peak, d1_0]: bisect for the crossing, keeping the feasible side.
    let (mut lo, mut hi) = (peak, d1_0);
    for _ in 0..BISECTION_ITERATIONS {
        let m = 0.5 * (lo + hi);
        if f(m) <= room { hi = m } else { lo = m }
    }
    dg_of(hi).min(dg0)
}
