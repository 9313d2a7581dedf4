//! Simultaneous rendezvous (spec Sec. 7): every UAV's flyable path is made to arrive at
//! the same time, exactly.
//!
//! **Reference.** At fixed airspeeds (mode `equal_length`) the common arrival time is
//! `T = max_m min_k L_mk / va_m`; with equal airspeeds that is the paper's reference
//! length `L_ref = max_m min_k L_mk` and every UAV gets length `L_ref`. Each UAV takes
//! its longest candidate not above the reference (the paper's rule) and is lengthened.
//!
//! **Exact matching.** The paper's lengthening order is kept, but no discrete step is
//! allowed to overshoot, and the remainder is closed on a continuous parameter:
//!
//! * A. lower `dg` of gamma2 turns, in path order (continuous; bisection on the last);
//! * B. add full revolutions to existing loops, only as many as fit in the deficit;
//! * C. if the path had no loop, convert gamma1 turns into loops (each only if its gain
//!   fits), then B on the new loop;
//! * D. close the rest continuously: lower `dg` of gamma1 turns, then of simple turns
//!   (a simple turn is the gamma turn with `gamma = 1`, spec Sec. 3.3), then enlarge the
//!   radius of a loop above its bound (a loop consumes no segment, and its length is
//!   linear in its radius, so this closes any remainder); if the path has no loop, a
//!   lateral S-bump on the longest free straight piece (`transitions::Bump`, an
//!   extension: its excess `4 r (alpha - sin alpha)` plus whole revolutions covers every
//!   deficit continuously); last, convert a turn (also a straight corner) into a loop
//!   whose gain fits, sized with revolutions and radius to close the gap exactly.
//!
//! Only when all of these fail (no room, or every option hits an obstacle) does a
//! candidate fail; then the next shorter candidate is tried, and if no candidate of a
//! UAV can reach the reference, the reference is raised (and the plan says so, with the
//! reason) to the next of: any UAV's candidate times, and for every failed candidate the
//! length its cheapest loop conversion reaches (from which loop radius and revolutions
//! reach every longer length). The levels are tried in increasing order, so the result
//! is the smallest such level every UAV reaches; a failed candidate's reachable set
//! between its length and that hint is not searched further.
//!
//! Every change is checked for room on its segments, for clearance and for staying inside
//! the flyable box; a change that fails is undone and the next option is tried. Paths are linear in their `DeltaL`s
//! (spec Sec. 5), so all targets are solved on closed forms.
//!
//! **Common time.** Each UAV may fly any airspeed in `[min, max]`. The turn radius scales
//! with `va^2`, so a path is re-smoothed at every airspeed considered. The earliest
//! common time is `T = max_m min_k L_mk(vmax) / vmax`; every other UAV slows down (the
//! largest airspeed whose smoothed path is not too long for `T`, found by bisection on
//! the airspeed) and the remaining length, if any, is closed as above.

use super::smooth::{
    SmoothError, SmoothedPath, Turn, check_bounds, check_clearance, check_line_gradients, corner_radius, smooth_path,
};
use super::transitions::{self, Bump, CornerShape, Transition, TransitionKind};
use super::turn_radius::{min_turn_radius, plane_inclination};
use super::validate::validate_path;
use crate::geometry::{ObstacleIndex, Vec3};
use crate::scenario::{Aircraft, Bounds, RendezvousMode};
use std::f64::consts::TAU;

/// Length error accepted as "exact", metres (the brief asks for 1 mm; this is 1 um).
pub const MATCH_TOL_M: f64 = 1e-6;
/// Slack when checking that a transition fits on its segment, metres.
const ROOM_TOL_M: f64 = 1e-9;
/// Bisection iterations on `dg` or airspeed: halves the bracket 100 times, far below
/// f64 resolution of any practical bracket.
const BISECTION_ITERATIONS: usize = 100;
/// Airspeed bisection stops when the bracket is this narrow (m/s).
const AIRSPEED_TOL_MPS: f64 = 1e-9;
/// Lengthening stops once the deficit is below this (well inside [`MATCH_TOL_M`], so the
/// rounding of the final reassembly cannot push the error over it).
const DONE_TOL_M: f64 = 1e-8;
/// A raised reference level must exceed the failed one by this relative margin, so a
/// level equal up to rounding is not retried forever.
const LEVEL_REL_EPS: f64 = 1e-12;

/// The k-best waypoint paths of one UAV and what it can fly.
#[derive(Debug, Clone, PartialEq)]
pub struct UavCandidates {
    pub id: String,
    pub position: Vec3,
    /// Current course (unit ENU); the first turn starts from it.
    pub course: Option<Vec3>,
    pub aircraft: Aircraft,
    /// Waypoint paths in rank order (rank = index + 1), UAV position first, target last.
    pub candidates: Vec<Vec<Vec3>>,
}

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

#[derive(Debug, Clone, PartialEq)]
pub struct UavRendezvous {
    pub id: String,
    /// Every candidate smoothed at the nominal airspeed (the paper's Table 5); rejected
    /// ones carry the reason.
    pub smoothed: Vec<Result<SmoothedPath, SmoothError>>,
    /// 1-based rank of the candidate flown.
    pub chosen_rank: usize,
    /// Its smoothed length at the flown airspeed, before lengthening.
    pub initial_length_m: f64,
    pub final_path: SmoothedPath,
    pub airspeed_mps: f64,
    pub steps: Vec<Step>,
}

impl UavRendezvous {
    pub fn final_length_m(&self) -> f64 {
        self.final_path.length
    }
    pub fn arrival_time_s(&self) -> f64 {
        self.final_path.length / self.airspeed_mps
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct RaisedReference {
    pub from_time_s: f64,
    pub to_time_s: f64,
    /// Why the original reference was not reachable.
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RendezvousPlan {
    pub mode: RendezvousMode,
    /// Index of the UAV whose shortest path set the reference.
    pub reference_uav: usize,
    /// The reference UAV's final path length.
    pub reference_length_m: f64,
    pub arrival_time_s: f64,
    /// Common arrival time of the other mode, when it is feasible (the report shows both).
    pub other_mode_arrival_time_s: Option<f64>,
    pub raised: Option<RaisedReference>,
    pub uavs: Vec<UavRendezvous>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RendezvousError {
    #[error("no UAVs to plan")]
    NoUavs,
    #[error("UAV {uav}: inconsistent aircraft limits: {reason}")]
    InconsistentLimits { uav: String, reason: String },
    #[error("UAV {uav}: no flyable candidate path ({})", reasons.join("; "))]
    NoFlyableCandidate { uav: String, reasons: Vec<String> },
    #[error("no feasible rendezvous: UAV {uav} cannot arrive at {time_s:.3} s or any later candidate time ({})", reasons.join("; "))]
    Infeasible { uav: String, time_s: f64, reasons: Vec<String> },
}

/// Plan a simultaneous arrival of all UAVs at `target`.
pub fn match_lengths(
    per_uav: &[UavCandidates],
    target: Vec3,
    mode: RendezvousMode,
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
) -> Result<RendezvousPlan, RendezvousError> {
    let field = Field { obstacles, bounds };
    let mut plan = match_mode(per_uav, target, mode, field)?;
    let other = match mode {
        RendezvousMode::EqualLength => RendezvousMode::CommonTime,
        RendezvousMode::CommonTime => RendezvousMode::EqualLength,
    };
    plan.other_mode_arrival_time_s = match_mode(per_uav, target, other, field).ok().map(|p| p.arrival_time_s);
    Ok(plan)
}

fn check_limits(u: &UavCandidates) -> Result<(), RendezvousError> {
    let a = &u.aircraft;
    let bad = |reason: String| Err(RendezvousError::InconsistentLimits { uav: u.id.clone(), reason });
    if !(a.min_airspeed_mps.is_finite() && a.max_airspeed_mps.is_finite() && a.min_airspeed_mps > 0.0) {
        return bad(format!(
            "airspeed range [{}, {}] must be positive and finite",
            a.min_airspeed_mps, a.max_airspeed_mps
        ));
    }
    if a.min_airspeed_mps > a.max_airspeed_mps {
        return bad(format!("min_airspeed_mps {} exceeds max_airspeed_mps {}", a.min_airspeed_mps, a.max_airspeed_mps));
    }
    if a.airspeed_mps < a.min_airspeed_mps || a.airspeed_mps > a.max_airspeed_mps {
        return bad(format!(
            "airspeed_mps {} is outside [{}, {}]",
            a.airspeed_mps, a.min_airspeed_mps, a.max_airspeed_mps
        ));
    }
    if a.max_load_factor.is_nan() || a.max_load_factor <= 1.0 {
        return bad(format!("max_load_factor {} must exceed 1", a.max_load_factor));
    }
    Ok(())
}

/// What every path must keep to: the obstacles (with the aircraft's clearance) and the
/// flyable box.
#[derive(Clone, Copy)]
struct Field<'a> {
    obstacles: &'a ObstacleIndex,
    bounds: &'a Bounds,
}

/// Smooth one candidate and run [`validate_path`] on it: every path handed out is checked.
fn smooth_checked(
    u: &UavCandidates,
    waypoints: &[Vec3],
    aircraft: &Aircraft,
    target: Vec3,
    field: Field,
) -> Result<SmoothedPath, SmoothError> {
    let p = smooth_path(waypoints, u.course, aircraft, field.obstacles, field.bounds)?;
    let v = validate_path(&p, u.position, target, aircraft, field.obstacles, field.bounds);
    if v.is_empty() {
        Ok(p)
    } else {
        Err(SmoothError::Invalid(v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("; ")))
    }
}

fn at_speed(a: &Aircraft, v: f64) -> Aircraft {
    Aircraft { airspeed_mps: v, ..*a }
}

/// The airspeed a UAV's candidate is timed at to find the reference: nominal for fixed
/// speeds, the maximum when speeds may vary (the earliest arrival).
fn reference_speed(a: &Aircraft, mode: RendezvousMode) -> f64 {
    match mode {
        RendezvousMode::EqualLength => a.airspeed_mps,
        RendezvousMode::CommonTime => a.max_airspeed_mps,
    }
}

fn match_mode(
    per_uav: &[UavCandidates],
    target: Vec3,
    mode: RendezvousMode,
    field: Field,
) -> Result<RendezvousPlan, RendezvousError> {
    if per_uav.is_empty() {
        return Err(RendezvousError::NoUavs);
    }
    per_uav.iter().try_for_each(check_limits)?;
    let work = per_uav.iter().map(|u| u.candidates.iter().map(|w| w.len()).sum::<usize>()).sum::<usize>() * 50;
    let nominal: Vec<Vec<Result<SmoothedPath, SmoothError>>> = super::par::par_map(per_uav, work, |u| {
        u.candidates.iter().map(|w| smooth_checked(u, w, &u.aircraft, target, field)).collect()
    });
    // Candidate times at the reference speed (re-smoothed there when it differs).
    let mut times: Vec<Vec<Option<(f64, SmoothedPath)>>> = Vec::with_capacity(per_uav.len());
    for (u, nom) in per_uav.iter().zip(&nominal) {
        let v = reference_speed(&u.aircraft, mode);
        let row: Vec<Option<(f64, SmoothedPath)>> = if v == u.aircraft.airspeed_mps {
            nom.iter().map(|r| r.as_ref().ok().map(|p| (p.length / v, p.clone()))).collect()
        } else {
            u.candidates
                .iter()
                .map(|w| smooth_checked(u, w, &at_speed(&u.aircraft, v), target, field).ok().map(|p| (p.length / v, p)))
                .collect()
        };
        if row.iter().all(Option::is_none) {
            let mut reasons: Vec<String> = nom
                .iter()
                .enumerate()
                .filter_map(|(i, r)| r.as_ref().err().map(|e| format!("rank {}: {e}", i + 1)))
                .collect();
            if reasons.is_empty() {
                reasons.push("no candidates".into());
            }
            return Err(RendezvousError::NoFlyableCandidate { uav: u.id.clone(), reasons });
        }
        times.push(row);
    }
    let best: Vec<f64> =
        times.iter().map(|row| row.iter().flatten().map(|c| c.0).fold(f64::INFINITY, f64::min)).collect();
    let reference_uav = (0..best.len()).max_by(|&a, &b| best[a].total_cmp(&best[b])).unwrap_or(0);
    let t0 = best[reference_uav];
    // Reference times to try: the original one, then every later candidate time.
    let mut levels: Vec<f64> = times.iter().flatten().flatten().map(|c| c.0).filter(|&t| t > t0).collect();
    let mut first_failure: Option<(String, Vec<String>)> = None;
    let mut next = Some(t0);
    while let Some(t) = next {
        let mut out = Vec::with_capacity(per_uav.len());
        let mut failed = None;
        for (i, u) in per_uav.iter().enumerate() {
            match assign(u, &times[i], t, mode, target, field) {
                Ok((rank, initial, path, steps)) => out.push(UavRendezvous {
                    id: u.id.clone(),
                    smoothed: nominal[i].clone(),
                    chosen_rank: rank,
                    initial_length_m: initial,
                    airspeed_mps: path.airspeed_mps,
                    final_path: path,
                    steps,
                }),
                Err((reasons, hints)) => {
                    levels.extend(hints);
                    failed = Some((u.id.clone(), reasons));
                    break;
                }
            }
        }
        match failed {
            None => {
                let raised = first_failure.map(|(uav, reasons)| RaisedReference {
                    from_time_s: t0,
                    to_time_s: t,
                    reason: format!("UAV {uav} cannot arrive at {t0:.3} s: {}", reasons.join("; ")),
                });
                let arrival = out.iter().map(UavRendezvous::arrival_time_s).fold(0.0, f64::max);
                return Ok(RendezvousPlan {
                    mode,
                    reference_uav,
                    reference_length_m: out[reference_uav].final_length_m(),
                    arrival_time_s: arrival,
                    other_mode_arrival_time_s: None,
                    raised,
                    uavs: out,
                });
            }
            Some(f) => {
                first_failure.get_or_insert(f);
            }
        }
        next = levels.iter().copied().filter(|&l| l > t * (1.0 + LEVEL_REL_EPS)).min_by(f64::total_cmp);
    }
    let (uav, reasons) = first_failure.unwrap_or_default();
    Err(RendezvousError::Infeasible { uav, time_s: t0, reasons })
}

type Assignment = (usize, f64, SmoothedPath, Vec<Step>);

/// Pick a candidate of one UAV and make it arrive at exactly `t`: the longest candidate
/// not arriving later than `t` first (the paper's rule), then the next shorter ones.
fn assign(
    u: &UavCandidates,
    row: &[Option<(f64, SmoothedPath)>],
    t: f64,
    mode: RendezvousMode,
    target: Vec3,
    field: Field,
) -> Result<Assignment, (Vec<String>, Vec<f64>)> {
    let tol = MATCH_TOL_M / reference_speed(&u.aircraft, mode);
    let mut order: Vec<(usize, f64, &SmoothedPath)> = row
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.as_ref().map(|c| (i, c.0, &c.1)))
        .filter(|c| c.1 <= t + tol)
        .collect();
    order.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut reasons = Vec::new();
    let mut hints = Vec::new();
    for (i, _, path) in order {
        if let Some(gain) = min_loop_gain(path, &u.aircraft) {
            hints.push((path.length + gain) / path.airspeed_mps);
        }
        let attempt = match mode {
            RendezvousMode::EqualLength => {
                let want = t * u.aircraft.airspeed_mps;
                lengthen(path, want, &u.aircraft, field.obstacles, field.bounds).map(|(p, s)| (path.length, p, s))
            }
            RendezvousMode::CommonTime => slow_down(u, &u.candidates[i], path, t, field),
        };
        match attempt {
            Ok((initial, p, steps)) => {
                let v = validate_path(&p, u.position, target, &u.aircraft, field.obstacles, field.bounds);
                if v.is_empty() {
                    return Ok((i + 1, initial, p, steps));
                }
                let list: Vec<String> = v.iter().map(|x| x.to_string()).collect();
                reasons.push(format!("rank {}: final path invalid: {}", i + 1, list.join(", ")));
            }
            Err(e) => reasons.push(format!("rank {}: {e}", i + 1)),
        }
    }
    if reasons.is_empty() {
        reasons.push(format!("every flyable candidate arrives after {t:.3} s"));
    }
    Err((reasons, hints))
}

/// The smallest gain of turning one corner of `path` into a loop at its bound radius:
/// from there on, loop radius and revolutions reach every longer length, so
/// `length + gain` is a reference the path can reach even when smaller deficits fail
/// (e.g. a straight path with no room for a bump). A hint for raising the reference.
fn min_loop_gain(path: &SmoothedPath, aircraft: &Aircraft) -> Option<f64> {
    path.turns
        .iter()
        .filter_map(|t| {
            let (r, _) = corner_radius(&t.corner, path.airspeed_mps, aircraft, t.waypoint).ok()?;
            Some(transitions::delta_l_loop(t.corner.beta, r, 0) - t.transition.delta_l())
        })
        .filter(|g| *g > 0.0)
        .min_by(f64::total_cmp)
}

/// Common time: the slowest airspeed need not be taken; the UAV flies the largest
/// slowdown that its re-smoothed path allows, `g(v) = t v - L(v) >= 0`, then closes
/// `g(v)` by lengthening. `at_vmax` is the candidate smoothed at the maximum airspeed.
fn slow_down(
    u: &UavCandidates,
    waypoints: &[Vec3],
    at_vmax: &SmoothedPath,
    t: f64,
    field: Field,
) -> Result<(f64, SmoothedPath, Vec<Step>), String> {
    let a = &u.aircraft;
    let smooth_at = |v: f64| smooth_path(waypoints, u.course, &at_speed(a, v), field.obstacles, field.bounds).ok();
    let g = |p: &SmoothedPath| t * p.airspeed_mps - p.length;
    let mut hi = (a.max_airspeed_mps, at_vmax.clone());
    let low = smooth_at(a.min_airspeed_mps);
    let chosen = match low {
        Some(p) if g(&p) >= 0.0 => p,
        _ => {
            let mut lo = a.min_airspeed_mps;
            for _ in 0..BISECTION_ITERATIONS {
                if hi.0 - lo <= AIRSPEED_TOL_MPS {
                    break;
                }
                let mid = 0.5 * (lo + hi.0);
                match smooth_at(mid) {
                    Some(p) if g(&p) >= 0.0 => hi = (mid, p),
                    _ => lo = mid,
                }
            }
            hi.1
        }
    };
    let want = t * chosen.airspeed_mps;
    let flown = at_speed(a, chosen.airspeed_mps);
    lengthen(&chosen, want, &flown, field.obstacles, field.bounds).map(|(p, s)| (chosen.length, p, s))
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
) -> Result<(SmoothedPath, Vec<Step>), String> {
    if !path.flat {
        return lengthen_to(path, target_length, target_length, aircraft, obstacles, bounds);
    }
    if path.length > target_length + MATCH_TOL_M {
        return Err(format!("path of {:.3} m is longer than the target {target_length:.3} m", path.length));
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
    Err(format!(
        "cannot lengthen {:.3} m to {target_length:.3} m: the climbs' share of the length does not settle ({last_err:.3e} m left)",
        path.length
    ))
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
) -> Result<(SmoothedPath, Vec<Step>), String> {
    let mut l =
        Lengthener { path: path.clone(), target: closed_target, aircraft, obstacles, bounds, steps: Vec::new() };
    if l.remaining() < -MATCH_TOL_M {
        return Err(format!("path of {:.3} m is longer than the target {target_length:.3} m", path.length));
    }
    l.run();
    let reached = if l.path.flat { l.path.closed_form_length() } else { l.path.length };
    let err = closed_target - reached;
    if err.abs() > MATCH_TOL_M {
        return Err(format!(
            "cannot lengthen {:.3} m to {target_length:.3} m: {err:.4} m left with no turn able to absorb it",
            path.length
        ));
    }
    Ok((l.path, l.steps))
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
            && check_clearance(&self.path, self.obstacles, self.aircraft.clearance_m).is_ok()
            && check_bounds(&self.path, self.bounds).is_ok()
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
            let w0 = self.path.waypoints[i];
            let q = (self.path.waypoints[i + 1] - w0).normalize();
            // Flat: a bump is a level manoeuvre on the envelope's turn radius, at the
            // altitude the segment's line has there; the line keeps one gradient on both
            // sides of it, so it needs its climb's run besides the bump's span.
            let flat = self.path.flat;
            let (q, climb) = if flat {
                let h = Vec3::new(q.x, q.y, 0.0);
                let Some(h) = h.try_normalize(crate::geometry::DIRECTION_MIN_NORM) else {
                    continue;
                };
                (h, self.path.climb_run(i))
            } else {
                (q, 0.0)
            };
            let u = if flat { Vec3::z() } else { transitions::lateral_normal(q) };
            let radius = if self.path.flat {
                super::envelope::flat_turn_radius(self.aircraft, self.path.airspeed_mps)
            } else {
                min_turn_radius(self.path.airspeed_mps, self.aircraft.max_load_factor, plane_inclination(u))
            };
            let Ok(r) = radius else {
                continue;
            };
            let rem = self.remaining();
            let per_rev = TAU * r;
            let m_max = (rem / per_rev).floor().max(0.0) as u32;
            for m in [m_max, m_max.saturating_sub(1)] {
                let want = rem - per_rev * m as f64;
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
                if span > b - a - climb {
                    continue;
                }
                let along = 0.5 * (a + b) - 0.5 * span;
                let start = if flat {
                    let dz = self.path.waypoints[i + 1].z - w0.z;
                    let share = if b - a > span { (along - a) / (b - a - span) } else { 0.5 };
                    let p = w0 + q * along;
                    Vec3::new(p.x, p.y, w0.z + dz * share)
                } else {
                    w0 + q * along
                };
                for axis in [u, -u] {
                    let bump = Bump { segment: i, start, q, axis, radius: r, alpha, extra_loops: m };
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

#[cfg(test)]
mod tests {
    use super::*;

    fn aircraft() -> Aircraft {
        Aircraft {
            airspeed_mps: 20.0,
            min_airspeed_mps: 15.0,
            max_airspeed_mps: 25.0,
            max_load_factor: 2.0,
            sensor_range_m: 30.0,
            clearance_m: 5.0,
            acceptance_radius_m: 5.0,
            guidance: crate::scenario::Guidance::Paper,
            ..Aircraft::default()
        }
    }

    #[test]
    fn lengthening_is_exact() {
        let w = [Vec3::zeros(), Vec3::new(300.0, 0.0, 0.0), Vec3::new(300.0, 300.0, 20.0), Vec3::new(0.0, 400.0, 0.0)];
        let obstacles = ObstacleIndex::new(Vec::new());
        let b = Bounds::UNBOUNDED;
        let p = smooth_path(&w, Some(Vec3::y()), &aircraft(), &obstacles, &b).unwrap();
        for extra in [0.0, 0.5, 3.0, 17.0, 123.4, 1000.0] {
            let (q, _steps) = lengthen(&p, p.length + extra, &aircraft(), &obstacles, &b).unwrap();
            assert!((q.length - p.length - extra).abs() < 1e-6, "{extra}: {}", q.length - p.length);
            assert!(validate_path(&q, w[0], w[3], &aircraft(), &obstacles, &b).is_empty());
        }
    }
}

#[cfg(test)]
mod flat_tests {
    use super::*;
    use crate::geometry::Segment;
    use crate::plan::envelope::{SlopeLimits, flat_turn_radius};
    use crate::plan::validate::Violation;
    use crate::plan::validate::validate;

    fn autopilot() -> Aircraft {
        Aircraft {
            airspeed_mps: 20.0,
            min_airspeed_mps: 16.0,
            max_airspeed_mps: 24.0,
            sensor_range_m: 200.0,
            clearance_m: 10.0,
            tas_factor: 1.04,
            ..Aircraft::default()
        }
    }

    /// A climbing, turning path: long legs so that the L1-sized turns fit.
    fn climbing() -> [Vec3; 5] {
        [
            Vec3::new(0.0, 0.0, 100.0),
            Vec3::new(1500.0, 0.0, 160.0),
            Vec3::new(1800.0, 1400.0, 240.0),
            Vec3::new(400.0, 2200.0, 200.0),
            Vec3::new(600.0, 3600.0, 300.0),
        ]
    }

    #[test]
    fn flat_turns_are_level_on_the_envelope_radius_and_lines_within_the_gradients() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let w = climbing();
        let p = smooth_path(&w, Some(Vec3::x()), &a, &obstacles, &Bounds::UNBOUNDED).unwrap();
        assert!(p.flat);
        let r = flat_turn_radius(&a, 20.0).unwrap();
        let lim = SlopeLimits::of(&a);
        let mut arcs = 0;
        for s in &p.segments {
            match s {
                Segment::Arc { axis, radius_m, .. } => {
                    arcs += 1;
                    assert!((axis.z.abs() - 1.0).abs() < 1e-12, "inclined arc {s:?}");
                    assert!((radius_m - r).abs() < 1e-9, "{radius_m} vs {r}");
                }
                Segment::Line { start, end } => {
                    assert!(lim.allows_rise((end - start).xy().norm(), end.z - start.z), "{start:?} {end:?}")
                }
            }
        }
        assert!(arcs >= 3);
        // Every turn sits at its waypoint's altitude.
        for t in &p.turns {
            for arc in &t.transition.arcs {
                assert!((arc.center.z - t.corner.w2.z).abs() < 1e-9);
            }
        }
        assert!(validate_path(&p, w[0], w[4], &a, &obstacles, &Bounds::UNBOUNDED).is_empty());
        // Ground track: the closed form is exact on it; the climbs make the path longer.
        assert!((p.closed_form_length() - p.ground_length()).abs() < 1e-6);
        assert!(p.length > p.ground_length());
    }

    #[test]
    fn flat_lengthening_is_exact_in_three_dimensions() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let w = climbing();
        let b = Bounds::UNBOUNDED;
        let p = smooth_path(&w, Some(Vec3::x()), &a, &obstacles, &b).unwrap();
        for extra in [0.0, 0.3, 7.0, 55.5, 400.0, 2500.0] {
            let (q, steps) = lengthen(&p, p.length + extra, &a, &obstacles, &b).unwrap();
            assert!((q.length - p.length - extra).abs() < MATCH_TOL_M, "{extra}: {}", q.length - p.length - extra);
            let v = validate_path(&q, w[0], w[4], &a, &obstacles, &b);
            assert!(v.is_empty(), "{extra}: {v:?} after {steps:?}");
        }
    }

    #[test]
    fn a_climb_steeper_than_the_autopilot_flies_is_refused_with_its_numbers() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let w = [Vec3::new(0.0, 0.0, 100.0), Vec3::new(500.0, 0.0, 300.0), Vec3::new(3000.0, 0.0, 300.0)];
        match smooth_path(&w, None, &a, &obstacles, &Bounds::UNBOUNDED) {
            Err(SmoothError::TooSteep { segment: 0, rise_m, run_m, limit, .. }) => {
                assert!((rise_m - 200.0).abs() < 1e-9 && (run_m - 500.0).abs() < 1e-9);
                assert!(limit < 0.4 && limit > 0.1, "{limit}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn validate_checks_the_autopilot_envelope() {
        let a = autopilot();
        let obstacles = ObstacleIndex::new(Vec::new());
        let b = Bounds::UNBOUNDED;
        let w = climbing();
        let mut p = smooth_path(&w, Some(Vec3::x()), &a, &obstacles, &b).unwrap();
        // The same corners smoothed in inclined planes: not level, and too tight.
        let paper = Aircraft { guidance: crate::scenario::Guidance::Paper, ..a };
        let inclined = smooth_path(&w, Some(Vec3::x()), &paper, &obstacles, &b).unwrap();
        let v = validate(
            &inclined.segments,
            &crate::plan::validate::Requirements {
                start: w[0],
                target: w[4],
                course: Some(Vec3::x()),
                aircraft: &a,
                obstacles: &obstacles,
                bounds: &b,
                sensor_waypoints: &[],
            },
        );
        assert!(v.iter().any(|x| matches!(x, Violation::NotLevel { .. })), "{v:?}");
        assert!(v.iter().any(|x| matches!(x, Violation::RadiusBelowBound { .. })), "{v:?}");
        // A line made steeper than the limit.
        let i = p.segments.iter().position(|s| matches!(s, Segment::Line { .. })).unwrap();
        if let Segment::Line { end, .. } = &mut p.segments[i] {
            end.z += 500.0;
        }
        let v = validate_path(&p, w[0], w[4], &a, &obstacles, &b);
        assert!(v.iter().any(|x| matches!(x, Violation::TooSteep { .. })), "{v:?}");
    }
}
