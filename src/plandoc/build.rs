//! Building the plan document: the plan's stages as [`PlanDoc`] (`plan_doc`), each UAV's
//! mission attached (`attach_missions`), and the whole of it from a mission file's
//! scenario as `rendezvous plan --json` writes it and `POST /v1/plans` serves it
//! ([`plan_with_missions`]).

use super::doc::{
    AirspeedRangeDoc, ArrivalDoc, BumpDoc, CandidateDoc, EnvelopeDoc, PlanDoc, SCHEMA_VERSION, SeparationDoc,
    TransitionDoc, UavPlan,
};
use crate::geometry::frames::Geodetic;
use crate::mission::build::{MissionError, MissionInput, MissionMemo, UavMission, build_every_mission_again};
use crate::plan::FlyablePlan;
use crate::plan::flyable::smooth::SmoothedPath;
use crate::plan::flyable::transitions::TransitionKind;
use crate::scenario::{MAX_K, Scenario};

/// A candidate count outside `1..=MAX_K` (the `--k` flag, the API's `?k=`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("k must be within 1..={MAX_K}, got {0}")]
pub struct KError(pub usize);

/// Why a mission file has no plan document.
#[derive(Debug, thiserror::Error)]
pub enum PlanDocError {
    #[error(transparent)]
    Plan(#[from] crate::plan::PlanError),
    #[error(transparent)]
    Mission(#[from] MissionError),
    #[error(transparent)]
    Separation(#[from] super::apart::SeparationError),
}

impl PlanDocError {
    /// Whether the failure is the planner's own fault (its Voronoi/Delaunay engine failed
    /// on a field it accepted), not a property of the field: a server error, not a 422.
    pub fn is_internal(&self) -> bool {
        matches!(self, PlanDocError::Plan(crate::plan::PlanError::Graph(crate::plan::graph::GraphError::Voronoi(_))))
    }
}

/// A mission file planned: the plan's stages, its document and every UAV's mission.
#[derive(Debug, Clone)]
pub struct Planned {
    pub plan: FlyablePlan,
    pub doc: PlanDoc,
    pub missions: Vec<UavMission>,
}

/// Plan `scenario` with `k` candidates per UAV and build its document, as `rendezvous plan
/// --json` writes it and `POST /v1/plans` serves it.
pub fn plan_scenario(scenario: &Scenario, k: usize) -> Result<Planned, PlanDocError> {
    let mut plan = crate::plan::flyable_plan(scenario, k)?;
    let (doc, missions) = plan_with_missions(scenario, &mut plan)?;
    Ok(Planned { plan, doc, missions })
}

/// The JSON plan of `scenario` with every UAV's mission, as `plan --json` writes it (the
/// service's `POST /v1/plans` serves the same). A path whose mission the flight model
/// cannot time to the common arrival is lengthened first ([`timed_missions`]).
pub fn plan_with_missions(
    scenario: &Scenario,
    plan: &mut FlyablePlan,
) -> Result<(PlanDoc, Vec<UavMission>), PlanDocError> {
    let missions = super::apart::separated_missions(scenario, plan, &[], false)?;
    let mut doc = plan_doc(scenario, plan);
    attach_missions(&mut doc, &missions);
    Ok((doc, missions))
}

/// Rounds of lengthening a path whose mission the flight model cannot time.
pub const TIME_MATCH_ROUNDS: usize = 8;

/// The missions of `plan` with one common arrival on the flight model. Where a UAV's
/// mission arrives early even at its lowest airspeed, or its time jumps with the airspeed
/// (waypoint switching), its path is lengthened by what is missing
/// ([`MissionError::extra_length_m`], on the rendezvous' continuous lengthening) and the
/// missions are built again: time is matched, never refused for a speed range. A UAV the
/// flight model flies much later at its planned airspeed than the rendezvous' reference UAV
/// (its circles and turns flown wider than planned) would set everyone's arrival: it is
/// first planned again faster ([`speed_up`]), and that plan is kept where it arrives earlier.
pub fn timed_missions(
    scenario: &Scenario,
    plan: &mut FlyablePlan,
    homes: &[(String, Geodetic)],
    start_waypoint: bool,
) -> Result<Vec<UavMission>, MissionError> {
    let before = plan.clone();
    let mut sped = false;
    let faster = timed_missions_with(scenario, plan, homes, start_waypoint, Some(&mut sped));
    if !sped {
        return faster;
    }
    // The late UAV was planned again faster: that plan where it arrives earlier than the
    // plan as it was (every UAV matched to the late one's arrival), else the plan as it was.
    let mut plain = before;
    let as_was = timed_missions_with(scenario, &mut plain, homes, start_waypoint, None);
    let arrival = |m: &[UavMission]| m.first().map_or(f64::INFINITY, |m| m.arrival_time_s);
    match (faster, as_was) {
        (Ok(f), Ok(w)) if arrival(&f) <= arrival(&w) => Ok(f),
        (Ok(f), Err(_)) => Ok(f),
        (_, w) => {
            *plan = plain;
            w
        }
    }
}

/// A UAV whose flight-model arrival at its planned airspeed is later than the rendezvous'
/// reference UAV's by more than this share is planned again faster ([`speed_up`]) before
/// the others are matched to it.
pub const LATE_SHARE: f64 = 0.02;

/// [`timed_missions`]; `speed_up` set: a UAV much later than the reference on the flight model
/// at the first round is planned again faster ([`LATE_SHARE`]), and the flag says it was.
fn timed_missions_with(
    scenario: &Scenario,
    plan: &mut FlyablePlan,
    homes: &[(String, Geodetic)],
    start_waypoint: bool,
    mut sped: Option<&mut bool>,
) -> Result<Vec<UavMission>, MissionError> {
    let mut round = 0;
    // The UAVs a round did not lengthen are not flown again.
    let mut memo = MissionMemo::default();
    let mut lengthened = std::collections::BTreeSet::new();
    loop {
        let built = {
            let mut inputs = mission_inputs(scenario, plan, homes);
            for i in &mut inputs {
                i.start_waypoint = start_waypoint;
            }
            build_every_mission_again(scenario, &inputs, &mut memo)
        };
        if round == 0
            && let Some(flag) = sped.as_deref_mut()
            && !*flag
            && let Some((i, factor)) = late_uav(plan, &memo.nominal_arrivals())
            && speed_up(plan, i, factor)
        {
            *flag = true;
            continue;
        }
        let mut errors = match built {
            Ok(m) => return Ok(m),
            Err(e) => e.0,
        };
        let fixes: Vec<(usize, f64)> = errors.iter().filter_map(MissionError::extra_length_m).collect();
        if round == TIME_MATCH_ROUNDS || fixes.len() < errors.len() {
            return Err(errors.swap_remove(0));
        }
        // Every UAV that needs it, each by what it misses; one that cannot be lengthened
        // keeps its error. A UAV lengthened before and still early (its flight model flies
        // the added turns shorter than drawn) gets the least that closes its gap, not the
        // margin to its planned airspeed again; the least also where the margin finds no room.
        for (k, &(i, extra)) in fixes.iter().enumerate() {
            let least = errors[k].least_extra_length_m().map_or(extra, |(_, m)| m.min(extra));
            let first = if lengthened.contains(&i) { least } else { extra };
            let done = lengthen_for_time(plan, i, first)
                || (least < first && lengthen_for_time(plan, i, least))
                || errors[k].too_slow().is_some_and(|needed| orbit_for_time(plan, i, needed));
            if !done {
                return Err(errors.swap_remove(k));
            }
            lengthened.insert(i);
        }
        round += 1;
    }
}

/// Lengthen UAV `i`'s final path by `extra` metres (checked); false if it cannot be. The
/// lengthening starts again from the chosen route smoothed at the flown airspeed (one
/// lengthening of the whole deficit, not one stacked on another), else from the final path
/// as it stands; where neither has room (a dense field's turns and circles all cut into
/// obstacles), from the UAV's other candidate routes, best rank first, each smoothed at the
/// flown airspeed: the one lengthened is then the one flown.
fn lengthen_for_time(plan: &mut FlyablePlan, i: usize, extra: f64) -> bool {
    use crate::plan::rendezvous::lengthen::lengthen;
    let (Some(r), Some(spec)) = (plan.rendezvous.uavs.get(i), plan.planned.uavs.get(i)) else { return false };
    let a = crate::scenario::Aircraft { airspeed_mps: r.airspeed_mps, ..spec.aircraft };
    let obstacles = &plan.waypoints.obstacles;
    let bounds = &plan.planned.bounds;
    let want = r.final_path.length + extra;
    let routes = plan.waypoints.uavs.get(i).map_or(&[][..], |u| &u.routes[..]);
    let chosen = r.chosen_rank.saturating_sub(1);
    let valid = |p: &crate::plan::flyable::smooth::SmoothedPath| {
        crate::plan::flyable::validate::validate_path(p, spec.position, plan.arrival_point(i), &a, obstacles, bounds)
            .is_empty()
    };
    // (rank, smoothed length before lengthening, path, steps).
    let from_route = |k: usize| {
        let w = routes.get(k)?;
        let p = crate::plan::flyable::fit::smooth_path(w, r.final_path.course, &a, obstacles, bounds).ok()?;
        let (q, steps) = lengthen(&p, want, &a, obstacles, bounds).ok()?;
        valid(&q).then_some((k + 1, p.length, q, steps))
    };
    let found = from_route(chosen)
        .or_else(|| {
            let (q, steps) = lengthen(&r.final_path, want, &a, obstacles, bounds).ok()?;
            valid(&q).then_some((r.chosen_rank, r.initial_length_m, q, steps))
        })
        .or_else(|| (0..routes.len()).filter(|&k| k != chosen).find_map(from_route));
    let Some((rank, initial, p, steps)) = found else { return false };
    let r = &mut plan.rendezvous.uavs[i];
    (r.chosen_rank, r.initial_length_m, r.final_path, r.steps) = (rank, initial, p, steps);
    true
}

/// The UAV arriving last on the flight model at its planned airspeed (`arrivals`), if it is
/// not the rendezvous' reference UAV and arrives more than [`LATE_SHARE`] after it: its index
/// and how much later (the ratio of the two arrivals).
fn late_uav(plan: &FlyablePlan, arrivals: &[Option<f64>]) -> Option<(usize, f64)> {
    let reference = plan.rendezvous.reference_uav;
    let at_ref = arrivals.get(reference).copied().flatten()?;
    let (i, last) =
        arrivals.iter().enumerate().filter_map(|(i, a)| a.map(|a| (i, a))).max_by(|a, b| a.1.total_cmp(&b.1))?;
    (i != reference && at_ref > 0.0 && last > at_ref * (1.0 + LATE_SHARE)).then_some((i, last / at_ref))
}

/// UAV `i` planned again at `factor` times its airspeed (at most its highest): its chosen
/// route smoothed there and lengthened to its final path's length, so that its arrival comes
/// earlier by about that factor, or where that has no room, orbits along the route at an
/// airspeed that does ([`crate::plan::rendezvous::orbit::orbit_match`]); false where the
/// airspeed has no room or the path none.
fn speed_up(plan: &mut FlyablePlan, i: usize, factor: f64) -> bool {
    use crate::plan::flyable::{fit::smooth_path, validate::validate_path};
    use crate::plan::rendezvous::{lengthen::lengthen, orbit};
    let (Some(r), Some(spec)) = (plan.rendezvous.uavs.get(i), plan.planned.uavs.get(i)) else { return false };
    let rank = r.chosen_rank.saturating_sub(1);
    let Some(route) = plan.waypoints.uavs.get(i).and_then(|u| u.routes.get(rank)) else { return false };
    let top = spec.aircraft.max_airspeed_mps.max(spec.aircraft.airspeed_mps);
    let (v0, least) = (r.airspeed_mps, r.airspeed_mps * (1.0 + LATE_SHARE / 2.0));
    let fastest = (v0 * factor).min(top);
    if fastest <= least {
        return false;
    }
    let (obstacles, bounds, course) = (&plan.waypoints.obstacles, &plan.planned.bounds, r.final_path.course);
    let want = r.final_path.length;
    // The fastest of a few airspeeds down to a little above the planned one at which the
    // route lengthened to the final path's length has room (wider turns and circles may not).
    let at = |v: f64| {
        let a = crate::scenario::Aircraft { airspeed_mps: v, ..spec.aircraft };
        let valid =
            |p: &SmoothedPath| validate_path(p, spec.position, plan.arrival_point(i), &a, obstacles, bounds).is_empty();
        let p = smooth_path(route, course, &a, obstacles, bounds).ok().filter(|p| valid(p) && p.length <= want)?;
        let (q, steps) = lengthen(&p, want, &a, obstacles, bounds).ok().filter(|(q, _)| valid(q))?;
        Some((p.length, v, q, steps))
    };
    let found =
        (0..SPEED_UP_TRIES).map(|k| fastest - (fastest - least) * k as f64 / SPEED_UP_TRIES as f64).find_map(at);
    if let Some((initial, v, q, steps)) = found {
        let r = &mut plan.rendezvous.uavs[i];
        (r.initial_length_m, r.airspeed_mps, r.final_path, r.steps) = (initial, v, q, steps);
        return true;
    }
    // No room to lengthen it at those airspeeds: orbits along its route, at an airspeed from
    // its planned one up that arrives `factor` earlier on its path's time.
    let a = crate::scenario::Aircraft { airspeed_mps: fastest, ..spec.aircraft };
    let t = want / v0 / factor;
    let field = crate::plan::flyable::field::Field { obstacles, bounds };
    let Some((w, q)) = orbit::orbit_match(route, course, &a, t, v0, field) else { return false };
    let r = &mut plan.rendezvous.uavs[i];
    (r.initial_length_m, r.airspeed_mps, r.final_path, r.steps) = (q.length, q.airspeed_mps, q, Vec::new());
    plan.waypoints.uavs[i].routes[rank] = w;
    true
}

/// Airspeeds [`speed_up`] tries, from the one that would make up the whole delay down.
pub const SPEED_UP_TRIES: usize = 4;

/// Places along a route at which orbits are smoothed and checked, per number of orbits.
pub const MAX_ORBIT_TRIES: usize = 16;
/// Share of the airspeed range an orbit's path keeps from each end of it (the flight model's
/// time is not exactly length over airspeed).
pub const ORBIT_SPEED_RESERVE: f64 = 0.06;

/// Where UAV `i`'s routes have no room to be lengthened on their own turns nor by circles at
/// their ends (a dense field) and its final path needs `needed` m/s for the common time,
/// below its lowest airspeed: orbits at a place along its chosen route where the field has
/// room ([`crate::plan::rendezvous::orbit`]), as many as bring the airspeed the common
/// time needs nearest the middle of its range ([`ORBIT_SPEED_RESERVE`] inside it); the
/// path is planned at its highest airspeed (the trim only slows a UAV down, to the common
/// time) and the route with the orbits becomes its chosen route. False if no place has
/// room.
fn orbit_for_time(plan: &mut FlyablePlan, i: usize, needed: f64) -> bool {
    use crate::plan::flyable::{envelope::flat_turn_radius, fit::smooth_path, validate::validate_path};
    use crate::plan::rendezvous::orbit;
    let (Some(r), Some(spec)) = (plan.rendezvous.uavs.get(i), plan.planned.uavs.get(i)) else { return false };
    let rank = r.chosen_rank.saturating_sub(1);
    let Some(route) = plan.waypoints.uavs.get(i).and_then(|u| u.routes.get(rank)) else { return false };
    if needed <= 0.0 {
        return false;
    }
    // The common time, and the path planned at the highest airspeed (the widest turns,
    // which the orbits' places are sized for; the trim slows it down to the common time).
    let common_s = r.final_path.length / needed;
    let fastest = spec.aircraft.max_airspeed_mps.max(spec.aircraft.airspeed_mps);
    let a = crate::scenario::Aircraft { airspeed_mps: fastest, ..spec.aircraft };
    let (obstacles, bounds, course) = (&plan.waypoints.obstacles, &plan.planned.bounds, r.final_path.course);
    let Ok(widest) = flat_turn_radius(&a, fastest) else { return false };
    // Lengths whose airspeed for the common time is within the range, with a reserve.
    let lo = common_s * a.min_airspeed_mps * (1.0 + ORBIT_SPEED_RESERVE);
    let hi = common_s * fastest * (1.0 - ORBIT_SPEED_RESERVE);
    let aim = 0.5 * (lo + hi);
    let Ok(base) = smooth_path(route, course, &a, obstacles, bounds) else { return false };
    let per_orbit = std::f64::consts::TAU * widest * (1.0 + orbit::ORBIT_RADIUS_SLACK);
    let near = ((aim - base.length) / per_orbit).round().max(1.0) as u32;
    let valid =
        |p: &SmoothedPath| validate_path(p, spec.position, plan.arrival_point(i), &a, obstacles, bounds).is_empty();
    let mut best: Option<(f64, Vec<crate::geometry::Vec3>, SmoothedPath)> = None;
    for n in [near.saturating_sub(1), near, near + 1].into_iter().filter(|&n| n > 0) {
        let places = orbit::orbit_places(route, course, widest, n, obstacles, a.clearance_m, bounds);
        let stride = places.len().div_ceil(MAX_ORBIT_TRIES).max(1);
        let found = places.into_iter().step_by(stride).find_map(|place| {
            let w = orbit::with_orbits(route, place, widest, n);
            let p = smooth_path(&w, course, &a, obstacles, bounds).ok().filter(|p| valid(p))?;
            Some((w, p))
        });
        if let Some((w, p)) = found
            && (lo..=hi).contains(&p.length)
            && best.as_ref().is_none_or(|(d, _, _)| (p.length - aim).abs() < *d)
        {
            best = Some(((p.length - aim).abs(), w, p));
        }
    }
    let Some((_, w, p)) = best else { return false };
    let r = &mut plan.rendezvous.uavs[i];
    (r.initial_length_m, r.airspeed_mps, r.final_path, r.steps) = (p.length, fastest, p, Vec::new());
    plan.waypoints.uavs[i].routes[rank] = w;
    true
}

/// `k` if given (checked), else the mission file's `k`.
pub fn resolve_k(k: Option<usize>, scenario: &Scenario) -> Result<usize, KError> {
    match k {
        Some(k) if k == 0 || k > MAX_K => Err(KError(k)),
        Some(k) => Ok(k),
        None => Ok(scenario.k),
    }
}

/// What the mission builder needs of each UAV's final path; `homes` gives a live home
/// (HOME_POSITION) per UAV id where one is known.
pub fn mission_inputs<'a>(
    scenario: &'a Scenario,
    plan: &'a FlyablePlan,
    homes: &[(String, Geodetic)],
) -> Vec<MissionInput<'a>> {
    scenario
        .uavs
        .iter()
        .zip(&plan.rendezvous.uavs)
        .map(|(u, r)| MissionInput {
            id: &u.id,
            path: crate::geometry::Path::new(r.final_path.segments.clone()),
            airspeed_mps: r.airspeed_mps,
            min_airspeed_mps: u.aircraft.min_airspeed_mps,
            max_load_factor: u.aircraft.max_load_factor,
            acceptance_radius_m: u.aircraft.acceptance_radius_m,
            home: homes.iter().find(|(id, _)| *id == u.id).map(|(_, h)| *h),
            start_waypoint: false,
            aircraft: u.aircraft,
        })
        .collect()
}

/// Put the missions into the JSON plan.
pub fn attach_missions(doc: &mut PlanDoc, missions: &[UavMission]) {
    for (u, m) in doc.uavs.iter_mut().zip(missions) {
        u.mission_items = m.items.clone();
        u.mission_airspeed_mps = Some(m.airspeed_mps);
        u.mission_length_m = Some(m.polyline_length_m);
    }
    if let Some(m) = missions.first() {
        doc.arrival_time_s = Some(m.arrival_time_s);
        doc.arrival_over_lower_bound = doc.lower_bound_s.filter(|lb| *lb > 0.0).map(|lb| m.arrival_time_s / lb);
    }
    use crate::mission::separation::{Track, closest_approach};
    let tracks: Vec<Track> =
        missions.iter().map(|m| Track { points: &m.polyline, times_s: &m.vertex_times_s }).collect();
    doc.separation = closest_approach(&tracks).map(|c| SeparationDoc {
        min_m: c.distance_m,
        uavs: [doc.uavs[c.a].id.clone(), doc.uavs[c.b].id.clone()],
        time_s: c.time_s,
        vertical_m: c.vertical_m,
        separated: None,
    });
    doc.warnings.retain(|w| !w.starts_with(COLLISION_WARNING));
    let apart = doc.arrival.as_ref().map(|a| crate::scenario::ArrivalSettings {
        separation_m: a.separation_m,
        vertical_separation_m: a.vertical_separation_m,
        ..Default::default()
    });
    let conflict = apart.map(|settings| super::apart::worst_conflict(&settings, missions));
    if let (Some(s), Some(conflict)) = (doc.separation.as_mut(), conflict) {
        s.separated = Some(conflict.is_none());
    }
    let point = doc.arrival.as_ref().is_none_or(|a| a.geometry == crate::scenario::ArrivalGeometry::Point);
    if let Some(s) = doc.separation.as_ref().filter(|s| point && s.min_m < COLLISION_WARNING_M) {
        doc.warnings.push(format!(
            "{COLLISION_WARNING}: {} and {} are planned {:.1} m apart ({:.1} m in height) at {:.1} s after the start{}, less than {COLLISION_WARNING_M} m: every UAV is planned to the one target point at the one arrival time",
            s.uavs[0],
            s.uavs[1],
            s.min_m,
            s.vertical_m,
            s.time_s,
            if doc.arrival_time_s.is_some_and(|t| (t - s.time_s).abs() < 1.0) { ", at the arrival" } else { "" },
        ));
    }
}

/// The plan's arrival geometry as the document shows it.
fn arrival_doc(scenario: &Scenario, a: &crate::plan::arrival::Arrivals) -> ArrivalDoc {
    let ring = a.ring_radius_m.is_some();
    ArrivalDoc {
        geometry: a.geometry,
        course: ring.then_some(a.course),
        ring_radius_m: a.ring_radius_m,
        ring_levels_m: a.ring_levels_m.clone(),
        separation_m: scenario.arrival.separation_m,
        vertical_separation_m: scenario.arrival.vertical_separation_m,
        points: a.slots.iter().map(|s| s.point).collect(),
        courses_deg: if ring {
            a.slots.iter().filter_map(|s| s.course()).map(|c| c.x.atan2(c.y).to_degrees().rem_euclid(360.0)).collect()
        } else {
            Vec::new()
        },
    }
}

/// How the warning on a plan whose aircraft come close starts.
pub const COLLISION_WARNING: &str = "aircraft planned too close";
/// Below this smallest planned separation a plan carries [`COLLISION_WARNING`], metres
/// (issue 20's default `separation_m`).
pub const COLLISION_WARNING_M: f64 = 60.0;

/// The envelope UAV `id` was planned in (the planning scenario's, with its true airspeed).
fn envelope_doc(planning: &Scenario, id: &str, airspeed_mps: f64) -> EnvelopeDoc {
    use crate::plan::flyable::envelope::{SlopeLimits, flat_turn_radius, is_flat};
    let a = planning.uav(id).map(|u| u.aircraft).unwrap_or_default();
    let flat = is_flat(&a);
    let slopes = SlopeLimits::at_airspeed(&a, airspeed_mps);
    EnvelopeDoc {
        guidance: a.guidance,
        turn_radius_m: if flat { flat_turn_radius(&a, airspeed_mps).ok() } else { None },
        climb_gradient: flat.then_some(slopes.climb),
        sink_gradient: flat.then_some(slopes.sink),
        tas_factor: a.tas_factor,
    }
}

pub fn plan_doc(scenario: &Scenario, full: &FlyablePlan) -> PlanDoc {
    let derated = &full.planned;
    let plan = &full.waypoints;
    let rv = &full.rendezvous;
    let uavs = scenario
        .uavs
        .iter()
        .zip(&plan.uavs)
        .zip(&rv.uavs)
        .map(|((u, paths), r)| UavPlan {
            id: u.id.clone(),
            sysid: u.sysid.0,
            candidates: paths
                .candidates
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let smoothed = r.smoothed.get(i);
                    let ok = smoothed.and_then(|s| s.as_ref().ok());
                    let short = paths.shortcuts.get(i).unwrap_or(p);
                    CandidateDoc {
                        rank: i + 1,
                        waypoints: plan.waypoints(short),
                        nodes: p.nodes.iter().map(|&n| n as usize).collect(),
                        polyline_length_m: p.length,
                        shortcut_waypoints: paths.routes.get(i).cloned().unwrap_or_else(|| plan.waypoints(short)),
                        shortcut_length_m: Some(short.length),
                        overlap: paths.overlaps.get(i).copied(),
                        smoothed_length_m: ok.map(|s| s.length),
                        rejected: smoothed.and_then(|s| s.as_ref().err()).map(|e| e.to_string()),
                        transitions: ok.map(transition_docs).unwrap_or_default(),
                        segments: ok.map(|s| s.segments.clone()).unwrap_or_default(),
                    }
                })
                .collect(),
            distinct_candidates: Some(paths.candidates.len()),
            duplicates_dropped: Some(paths.duplicates),
            chosen_rank: Some(r.chosen_rank),
            initial_length_m: Some(r.initial_length_m),
            final_length_m: Some(r.final_length_m()),
            airspeed_mps: Some(r.airspeed_mps),
            segments: r.final_path.segments.clone(),
            transitions: transition_docs(&r.final_path),
            bumps: r
                .final_path
                .bumps
                .iter()
                .map(|b| BumpDoc {
                    segment: b.segment,
                    alpha_rad: b.alpha,
                    extra_loops: b.extra_loops,
                    radius_m: b.radius,
                })
                .collect(),
            helices: helix_docs(&r.final_path),
            mission_items: Vec::new(),
            mission_airspeed_mps: None,
            mission_length_m: None,
            limits: super::limits::from_file(&u.aircraft, u.airspeed_range),
            envelope: Some(envelope_doc(derated, &u.id, r.airspeed_mps)),
            airspeed_range: Some(AirspeedRangeDoc {
                min_mps: u.aircraft.min_airspeed_mps,
                max_mps: u.aircraft.max_airspeed_mps,
                source: u.airspeed_range,
            }),
        })
        .collect();
    let t = plan.times;
    PlanDoc {
        schema: SCHEMA_VERSION,
        mission: scenario.name.clone(),
        origin: scenario.origin,
        bounds: scenario.bounds,
        target: scenario.target,
        obstacles: scenario.obstacles.clone(),
        uavs,
        reference_length_m: Some(rv.reference_length_m),
        arrival_time_s: Some(rv.arrival_time_s),
        rendezvous_mode: Some(rv.mode),
        other_mode_arrival_time_s: rv.other_mode_arrival_time_s,
        lower_bound_s: rv.lower_bound_s,
        arrival_over_lower_bound: rv.lower_bound_s.filter(|lb| *lb > 0.0).map(|lb| rv.arrival_time_s / lb),
        reference_raised: rv
            .raised
            .as_ref()
            .map(|r| format!("raised from {:.3} s to {:.3} s: {}", r.from_time_s, r.to_time_s, r.reason)),
        timings_ms: [
            ("graph".to_string(), t.graph_ms),
            ("delaunay".to_string(), t.delaunay_ms),
            ("qhull".to_string(), t.qhull_ms),
            ("kbest".to_string(), t.kbest_ms),
            ("shortcut".to_string(), t.shortcut_ms),
            ("smooth_rendezvous".to_string(), full.rendezvous_ms),
        ]
        .into_iter()
        .collect(),
        graph: Some(plan.graph.stats.clone()),
        warnings: super::steep::steep_paper_paths(full),
        separation: None,
        arrival: Some(arrival_doc(scenario, &full.arrivals)),
    }
}

/// The JSON record of every turn of `path` (collinear corners, which fly straight on,
/// are left out).
pub fn transition_docs(path: &SmoothedPath) -> Vec<TransitionDoc> {
    path.turns
        .iter()
        .filter(|t| t.kind() != TransitionKind::Straight)
        .map(|t| TransitionDoc {
            kind: t.kind(),
            waypoint: t.waypoint,
            gamma: t.gamma(),
            extra_loops: t.transition.extra_loops,
            radius_m: t.transition.radius,
            plane_inclination_deg: t.inclination.to_degrees(),
        })
        .collect()
}

/// The helices of a flown path, for the plan document.
fn helix_docs(path: &crate::plan::flyable::smooth::SmoothedPath) -> Vec<super::doc::HelixDoc> {
    let doc = |at: &str, h: &crate::geometry::Arc| super::doc::HelixDoc {
        at: at.to_string(),
        center: h.center,
        radius_m: h.radius,
        turns: h.sweep / std::f64::consts::TAU,
        direction: if h.axis.z > 0.0 { "left" } else { "right" }.to_string(),
        rise_m: h.rise,
        gradient: h.gradient(),
    };
    path.lead_helix.iter().map(|h| doc("start", h)).chain(path.last_helix.iter().map(|h| doc("target", h))).collect()
}
