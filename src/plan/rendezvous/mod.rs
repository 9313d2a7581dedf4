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
//!
//! The planner's rendezvous stage: this file picks each UAV's candidate and the common
//! arrival; `lengthen` makes one path exactly as long as asked (the order above); `orbit`
//! lengthens a route by circles of waypoints where its own turns have no room. Per-UAV
//! work runs on every core ([`crate::par`]). May import: `geometry`, `scenario`, `par` and
//! the lower rooms of `plan` (`flyable`, `search`, `graph`); never the pipeline above it.

pub mod lengthen;
pub mod orbit;

use crate::geometry::{ObstacleIndex, Vec3};
use crate::par;
use crate::plan::apmodel::eas2tas;
use crate::plan::flyable::envelope;
use crate::plan::flyable::field::Field;
use crate::plan::flyable::fit::{Smoothing, smooth_path};
use crate::plan::flyable::helix::circle_radius;
use crate::plan::flyable::smooth::{SmoothError, SmoothedPath, corner_radius};
use crate::plan::flyable::transitions;
use crate::plan::flyable::validate::validate_path;
use crate::scenario::{Aircraft, Bounds, RendezvousMode};
use lengthen::{BISECTION_ITERATIONS, LengthenError, MATCH_TOL_M, Step, lengthen};
use std::f64::consts::TAU;

/// Share above its minimum airspeed an autopilot's slowest planned airspeed keeps, so that
/// the missions' timing on the flight model has room to trim down (`mission::build`).
pub const TIMING_SPEED_RESERVE: f64 = 0.04;
/// The airspeed search of a common-time rendezvous stops when the bracket is this narrow
/// (m/s)...
const AIRSPEED_TOL_MPS: f64 = 1e-9;
/// ...or when the path at the faster end is at most this much shorter than the time asks
/// (metres): within [`MATCH_TOL_M`], so the lengthening has nothing left to do (a
/// lengthening of even a few centimetres reshapes a turn, and its mission has more items).
const SLOWDOWN_SLACK_M: f64 = 0.5 * MATCH_TOL_M;
/// Least share of the bracket a chord guess cuts off either end.
const SECANT_GUARD: f64 = 0.02;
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
    /// Waypoint paths in rank order (rank = index + 1), UAV position first, its arrival
    /// point last (what the final path is checked to end at).
    pub candidates: Vec<Vec<Vec3>>,
}

/// Per UAV, per candidate, its [`Smoothing`]s (any number; empty where none was kept): the
/// rendezvous takes one in place of smoothing the same waypoints again for the same course
/// and aircraft (smoothing is a pure function of them; all three are compared), and still
/// validates it.
pub type Presmoothed<'a> = [&'a [Vec<Smoothing>]];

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
    /// The earliest any common arrival can be: over the UAVs, the largest of each one's
    /// shortest flyable candidate's time at its maximum airspeed, over the ground (each
    /// segment at the true airspeed of its height where the origin is known,
    /// [`ground_time_s`]; else at `tas_factor` times the equivalent one).
    pub lower_bound_s: Option<f64>,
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

/// Plan a simultaneous arrival of all UAVs, each at the end of its candidates.
pub fn match_lengths(
    per_uav: &[UavCandidates],
    mode: RendezvousMode,
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
) -> Result<RendezvousPlan, RendezvousError> {
    match_lengths_over_ground(per_uav, mode, obstacles, bounds, None)
}

/// [`match_lengths`], with the lower bound timed over the ground at the true airspeed of
/// each height flown when `origin_alt_amsl_m` (the frame's origin above mean sea level)
/// is given: an autopilot holds equivalent airspeed, so a path low in the box is flown
/// slower over the ground than the ceiling's `tas_factor` says ([`ground_time_s`]).
pub fn match_lengths_over_ground(
    per_uav: &[UavCandidates],
    mode: RendezvousMode,
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
    origin_alt_amsl_m: Option<f64>,
) -> Result<RendezvousPlan, RendezvousError> {
    match_presmoothed(per_uav, &[], mode, obstacles, bounds, origin_alt_amsl_m)
}

/// [`match_lengths_over_ground`] with the candidates an earlier stage already smoothed
/// (`pre`, per UAV; [`Smoothing`]). Every candidate is smoothed at its nominal airspeed
/// once for both modes (the plan's, and the other one whose arrival is reported).
pub fn match_presmoothed(
    per_uav: &[UavCandidates],
    pre: &Presmoothed,
    mode: RendezvousMode,
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
    origin_alt_amsl_m: Option<f64>,
) -> Result<RendezvousPlan, RendezvousError> {
    let field = Field { obstacles, bounds };
    if per_uav.is_empty() {
        return Err(RendezvousError::NoUavs);
    }
    per_uav.iter().try_for_each(check_limits)?;
    let smoothed = Smoothed { pre, nominal: nominal_paths(per_uav, pre, field) };
    let mut plan = match_mode(per_uav, &smoothed, mode, field, origin_alt_amsl_m)?;
    let other = match mode {
        RendezvousMode::EqualLength => RendezvousMode::CommonTime,
        RendezvousMode::CommonTime => RendezvousMode::EqualLength,
    };
    let other_plan = match_mode(per_uav, &smoothed, other, field, origin_alt_amsl_m).ok();
    plan.other_mode_arrival_time_s = other_plan.as_ref().map(|p| p.arrival_time_s);
    if plan.lower_bound_s.is_none() {
        plan.lower_bound_s = other_plan.and_then(|p| p.lower_bound_s);
    }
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

/// Smooth one candidate and run [`validate_path`] on it: every path handed out is checked.
/// Where the waypoint stage smoothed it already (`pre`, this candidate's), that path.
fn smooth_checked(
    u: &UavCandidates,
    waypoints: &[Vec3],
    pre: Option<&Vec<Smoothing>>,
    aircraft: &Aircraft,
    field: Field,
) -> Result<SmoothedPath, SmoothError> {
    let known = pre.and_then(|all| {
        all.iter().find(|s| s.course == u.course && s.aircraft == *aircraft && s.waypoints == waypoints)
    });
    let p = match known {
        Some(s) => s.path.clone(),
        None => smooth_path(waypoints, u.course, aircraft, field.obstacles, field.bounds)?,
    };
    let target = *waypoints.last().expect("a candidate has an end");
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

/// The candidates as the rendezvous has them smoothed: what the waypoint stage gave
/// (`pre`), and every candidate at its nominal airspeed.
struct Smoothed<'a> {
    pre: &'a Presmoothed<'a>,
    nominal: Vec<Vec<Result<SmoothedPath, SmoothError>>>,
}

/// Rough effort of smoothing every candidate, for [`par::par_map`].
fn smoothing_work(per_uav: &[UavCandidates]) -> usize {
    per_uav.iter().map(|u| u.candidates.iter().map(|w| w.len()).sum::<usize>()).sum::<usize>() * 50
}

/// Every candidate smoothed (and validated) at its UAV's nominal airspeed, on every core.
fn nominal_paths(
    per_uav: &[UavCandidates],
    pre: &Presmoothed,
    field: Field,
) -> Vec<Vec<Result<SmoothedPath, SmoothError>>> {
    let jobs: Vec<(usize, &UavCandidates)> = per_uav.iter().enumerate().collect();
    par::par_map(&jobs, smoothing_work(per_uav), |&(i, u)| {
        let known = |k: usize| pre.get(i).and_then(|c| c.get(k));
        u.candidates.iter().enumerate().map(|(k, w)| smooth_checked(u, w, known(k), &u.aircraft, field)).collect()
    })
}

/// Per UAV, its candidates' times at the reference speed with their paths (re-smoothed
/// there when it differs from the nominal), on every core.
fn reference_rows(
    per_uav: &[UavCandidates],
    smoothed: &Smoothed,
    mode: RendezvousMode,
    field: Field,
) -> Vec<Vec<Option<(f64, SmoothedPath)>>> {
    let jobs: Vec<(usize, &UavCandidates)> = per_uav.iter().enumerate().collect();
    par::par_map(&jobs, smoothing_work(per_uav), |&(i, u)| {
        let v = reference_speed(&u.aircraft, mode);
        if v == u.aircraft.airspeed_mps {
            smoothed.nominal[i].iter().map(|r| r.as_ref().ok().map(|p| (p.length / v, p.clone()))).collect()
        } else {
            let known = |k: usize| smoothed.pre.get(i).and_then(|c| c.get(k));
            u.candidates
                .iter()
                .enumerate()
                .map(|(k, w)| {
                    let fast = smooth_checked(u, w, known(k), &at_speed(&u.aircraft, v), field)
                        .ok()
                        .map(|p| (p.length / v, p));
                    // Autopilot turns grow with the airspeed: where the widest ones do not
                    // fit the route's legs (a loop in a dense field) the nominal airspeed may
                    // arrive first; the candidate is timed at whichever does.
                    let nominal = smoothed.nominal[i][k].as_ref().ok().filter(|_| envelope::is_flat(&u.aircraft));
                    match (fast, nominal.map(|p| (p.length / p.airspeed_mps, p.clone()))) {
                        (Some(f), Some(n)) if n.0 < f.0 => Some(n),
                        (f, n) => f.or(n),
                    }
                })
                .collect()
        }
    })
}

fn match_mode(
    per_uav: &[UavCandidates],
    smoothed: &Smoothed,
    mode: RendezvousMode,
    field: Field,
    origin_alt_amsl_m: Option<f64>,
) -> Result<RendezvousPlan, RendezvousError> {
    let work = smoothing_work(per_uav);
    let nominal = &smoothed.nominal;
    let rows = reference_rows(per_uav, smoothed, mode, field);
    let mut times: Vec<Vec<Option<(f64, SmoothedPath)>>> = Vec::with_capacity(per_uav.len());
    for ((u, nom), row) in per_uav.iter().zip(nominal).zip(rows) {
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
    // The same over the ground: an autopilot holds equivalent airspeed and flies faster
    // over the ground up high, as the flight model that times the missions: at the true
    // airspeed of each height flown where the origin is known, else at `tas_factor`.
    let lower_bound = (mode == RendezvousMode::CommonTime).then(|| {
        times
            .iter()
            .zip(per_uav)
            .map(|(row, u)| {
                // Each candidate at the airspeed it arrives first at ([`reference_rows`]).
                row.iter()
                    .flatten()
                    .map(|(t, p)| match origin_alt_amsl_m.filter(|_| envelope::is_flat(&u.aircraft)) {
                        Some(origin) => ground_time_s(p, p.airspeed_mps, origin),
                        None => t / u.aircraft.tas_factor.max(f64::MIN_POSITIVE),
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max)
    });
    // Reference times to try: the original one, then every later candidate time.
    let mut levels: Vec<f64> = times.iter().flatten().flatten().map(|c| c.0).filter(|&t| t > t0).collect();
    let mut first_failure: Option<(String, Vec<String>)> = None;
    let mut next = Some(t0);
    while let Some(t) = next {
        let mut out = Vec::with_capacity(per_uav.len());
        let mut failed = None;
        // Every UAV's assignment at once (they are independent); taken in UAV order up to
        // the first that fails, as one after the other would.
        let indices: Vec<usize> = (0..per_uav.len()).collect();
        let assigned = par::par_map(&indices, work, |&i| assign(&per_uav[i], &times[i], t, mode, field));
        for (i, (u, result)) in per_uav.iter().zip(assigned).enumerate() {
            match result {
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
                    lower_bound_s: lower_bound,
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

/// Time to fly `path` at equivalent airspeed `eas_mps` over the ground in still air: each
/// segment at the true airspeed of its mean height above an origin `origin_alt_amsl_m`
/// above mean sea level ([`eas2tas`], as the flight model converts).
pub fn ground_time_s(path: &SmoothedPath, eas_mps: f64, origin_alt_amsl_m: f64) -> f64 {
    path.segments
        .iter()
        .map(|seg| {
            let z = 0.5 * (seg.start().z + seg.end().z);
            seg.length() / (eas_mps * eas2tas(origin_alt_amsl_m + z)).max(f64::MIN_POSITIVE)
        })
        .sum()
}

type Assignment = (usize, f64, SmoothedPath, Vec<Step>);

/// Pick a candidate of one UAV and make it arrive at exactly `t`: the longest candidate
/// not arriving later than `t` first (the paper's rule), then the next shorter ones.
fn assign(
    u: &UavCandidates,
    row: &[Option<(f64, SmoothedPath)>],
    t: f64,
    mode: RendezvousMode,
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
        // One full circle at the start or the target, from where its radius and the turns
        // reach every longer length (autopilot guidance).
        if let Some(r) = circle_radius(path, &u.aircraft).filter(|_| path.flat) {
            hints.push((path.length + TAU * r) / path.airspeed_mps);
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
                let target = *u.candidates[i].last().expect("a candidate has an end");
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
/// `g(v)` by lengthening. `at_vmax` is the candidate smoothed at the airspeed it arrives
/// first at ([`reference_rows`]: the maximum, or for autopilot turns that do not fit the
/// route at the maximum, the nominal one).
fn slow_down(
    u: &UavCandidates,
    waypoints: &[Vec3],
    at_vmax: &SmoothedPath,
    t: f64,
    field: Field,
) -> Result<(f64, SmoothedPath, Vec<Step>), LengthenError> {
    let a = &u.aircraft;
    let smooth_at = |v: f64| smooth_path(waypoints, u.course, &at_speed(a, v), field.obstacles, field.bounds).ok();
    let g = |p: &SmoothedPath| t * p.airspeed_mps - p.length;
    let mut hi = (at_vmax.airspeed_mps, at_vmax.clone());
    // Autopilot guidance keeps a share of the range above its minimum for the missions'
    // timing on the flight model (which trims the speed down a little, never up).
    let reserve = if crate::plan::flyable::envelope::is_flat(a) { TIMING_SPEED_RESERVE } else { 0.0 };
    let vmin = (a.min_airspeed_mps * (1.0 + reserve)).min(a.max_airspeed_mps);
    let low = smooth_at(vmin);
    let chosen = match low {
        Some(p) if g(&p) >= 0.0 => p,
        low => {
            // The slowest airspeed whose path still fits in `t` (`g >= 0`), to within
            // `SLOWDOWN_SLACK_M` of slack. `g` is nearly linear in the airspeed (the path
            // grows slowly with the turn radii), so the guesses are on the chord (the
            // Illinois regula falsi, aiming at half the slack): 4-10 smoothings on the
            // 50/5000 fields where halving the bracket to 1e-9 m/s took 33. Where a
            // smoothing fails there is no chord and the bracket is halved (33 again); a
            // guess cuts at least `SECANT_GUARD` of the bracket off either end.
            let aim = 0.5 * SLOWDOWN_SLACK_M;
            let mut g_hi = g(&hi.1);
            // The chord's end values (`g - aim`), the one kept twice in a row halved.
            let mut f_hi = g_hi - aim;
            let mut lo = (vmin, low.as_ref().map(|p| g(p) - aim));
            let mut kept_lo = false;
            let mut kept_hi = false;
            for _ in 0..BISECTION_ITERATIONS {
                let width = hi.0 - lo.0;
                if width <= AIRSPEED_TOL_MPS || g_hi <= SLOWDOWN_SLACK_M {
                    break;
                }
                let mid = match lo.1 {
                    Some(f_lo) if f_hi > f_lo => {
                        let x = lo.0 + width * (-f_lo) / (f_hi - f_lo);
                        x.clamp(lo.0 + width * SECANT_GUARD, hi.0 - width * SECANT_GUARD)
                    }
                    _ => lo.0 + 0.5 * width,
                };
                match smooth_at(mid) {
                    Some(p) if g(&p) >= 0.0 => {
                        g_hi = g(&p);
                        f_hi = g_hi - aim;
                        hi = (mid, p);
                        if kept_lo {
                            lo.1 = lo.1.map(|f| 0.5 * f);
                        }
                        (kept_lo, kept_hi) = (true, false);
                    }
                    p => {
                        lo = (mid, p.as_ref().map(|p| g(p) - aim));
                        if kept_hi {
                            f_hi *= 0.5;
                        }
                        (kept_lo, kept_hi) = (false, true);
                    }
                }
            }
            hi.1
        }
    };
    let at = |p: &SmoothedPath| {
        let flown = at_speed(a, p.airspeed_mps);
        lengthen(p, t * p.airspeed_mps, &flown, field.obstacles, field.bounds).map(|(q, s)| (p.length, q, s))
    };
    let first = at(&chosen);
    if first.is_ok() || !crate::plan::flyable::envelope::is_flat(a) {
        return first;
    }
    // The turns absorb up to some length and a circle at least its own, `2 pi R`: a gap
    // between them at this speed. Faster, the same time is more length to lose, past the
    // gap: the slowest of a few speeds up to the maximum that then matches.
    let v0 = chosen.airspeed_mps;
    let faster = (1..=FASTER_TRIES)
        .map(|k| v0 + (a.max_airspeed_mps - v0) * k as f64 / FASTER_TRIES as f64)
        .filter_map(smooth_at)
        .filter(|p| g(p) >= 0.0)
        .find_map(|p| at(&p).ok());
    if let Some(f) = faster {
        return Ok(f);
    }
    // No room on the turns nor at the ends at any of those speeds: orbits along the route.
    match orbit::orbit_match(waypoints, u.course, a, t, vmin, field) {
        Some((_, p)) => Ok((p.length, p, Vec::new())),
        None => first,
    }
}

/// Speeds tried above the slowest when a path cannot be lengthened at it (see
/// [`slow_down`]).
const FASTER_TRIES: usize = 8;

#[cfg(test)]
mod tests;
