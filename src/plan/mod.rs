//! Planning: waypoint graph (3D Voronoi), k-best paths, flyable smoothing, rendezvous.
//!
//! Pure: no I/O, no async. The only clock read is the timing of each stage for reports.
//!
//! One room per stage, bottom first; a room imports only the rooms below it (and
//! `geometry`, `scenario`, `ids`, `par`), never one above:
//!
//! 1. `apmodel`: the ArduPlane guidance model (how the autopilot flies a polyline);
//! 2. `flyable`: turn radius, envelope, transitions, the field's queries (obstacles and
//!    box), smoothing with its corner repair, validation;
//! 3. `graph`: the waypoint graph (Voronoi diagram via Delaunay);
//! 4. `search`: k-best and distinct paths, shortcuts, the flyable candidates;
//! 5. `rendezvous`: length and time matching;
//! 6. this file: the pipeline ([`waypoint_plan`], [`flyable_plan`], [`derate_turns`]),
//!    with `arrival`: each UAV's own arrival point (`assign`: which UAV takes which),
//!    and `approach`: its routes moved to end there, smoothed.

pub mod apmodel;
pub mod approach;
pub mod arrival;
pub mod assign;
pub mod flyable;
pub mod graph;
pub mod rendezvous;
pub mod search;

use crate::geometry::{ObstacleIndex, Vec3};
use crate::par;
use crate::scenario::Scenario;
use flyable::{envelope, validate};
use graph::{GraphError, WaypointGraph, build_graph, timed};
use rustc_hash::FxHashSet;
use search::kbest::{self, GraphPath, Rules, distance_to_go, distinct_paths};
use search::{bands, candidates, shortcut};

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Graph(#[from] GraphError),
    #[error(transparent)]
    Rendezvous(#[from] rendezvous::RendezvousError),
    #[error(transparent)]
    Arrival(#[from] arrival::ArrivalError),
    #[error("UAV {uav}: planned path fails validation: {}", joined(violations))]
    Invalid { uav: String, violations: Vec<validate::Violation> },
    #[error("UAV {uav}: no route's ground track has room for its height change within the climb limits: {profile}")]
    Climb { uav: String, profile: envelope::ProfileError },
    #[error(
        "UAV {uav}: no k-best route has room for its height change within the climb limits, and the {routes} routes with an altitude profile the band search found are none of them flyable when smoothed at the autopilot's turn radius (the last one {last})"
    )]
    BandRoutesUnflyable { uav: String, routes: usize, last: String },
    #[error(
        "UAV {uav}: the waypoint graph has no flyable path: every path's smoothing loses clearance or leaves the box at a corner (blocking obstacles {obstacles:?})"
    )]
    NoFlyablePath { uav: String, obstacles: Vec<usize> },
}

/// Violations as one message, `"; "` between them.
fn joined(violations: &[validate::Violation]) -> String {
    violations.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("; ")
}

/// The k-best waypoint paths of one UAV.
#[derive(Debug, Clone)]
pub struct UavPaths {
    pub id: String,
    /// The graph paths, in rank order.
    pub candidates: Vec<GraphPath>,
    /// Per candidate, its line-of-sight shortcut ([`shortcut::shortcut`]): the graph nodes
    /// kept, with the shortcut's polyline length. Smoothing and the rendezvous fly these.
    pub shortcuts: Vec<GraphPath>,
    /// Per candidate, its largest overlap as flown with a better one
    /// ([`search::flown::flown_overlap`]); at most the scenario's `[planner] max_overlap`.
    pub overlaps: Vec<f64>,
    /// Graph paths dropped because they fly the same path as a kept candidate
    /// ([`search::flown::same_flown_path`]).
    pub duplicates: usize,
    /// Per candidate, its route smoothed at each airspeed its flyability was checked at
    /// (what the rendezvous takes instead of smoothing it again: [`rendezvous::match_presmoothed`]).
    pub smoothed: Vec<Vec<flyable::fit::Smoothing>>,
    /// Per candidate, the waypoints smoothing flies: its shortcut's nodes, at the nodes'
    /// altitudes, or for a route of the band search ([`bands::band_route`]) or of the turn
    /// search ([`search::turns::turn_route`]) at altitudes within the gradients.
    pub routes: Vec<Vec<Vec3>>,
}

impl UavPaths {
    /// Only the candidates whose `keep` is true (with their shortcuts, overlaps, routes and
    /// smoothings).
    fn keep_where(&mut self, keep: &[bool]) {
        keep_where(&mut self.candidates, keep);
        keep_where(&mut self.shortcuts, keep);
        keep_where(&mut self.overlaps, keep);
        keep_where(&mut self.routes, keep);
        keep_where(&mut self.smoothed, keep);
    }

    /// The one candidate of a UAV the band or the turn search routed: its graph path as its
    /// own shortcut, smoothed at each airspeed checked, flying `waypoints`.
    fn one(
        u: &crate::scenario::UavSpec,
        path: GraphPath,
        smoothed: Vec<flyable::fit::Smoothing>,
        waypoints: Vec<Vec3>,
    ) -> Self {
        UavPaths {
            id: u.id.clone(),
            candidates: vec![path.clone()],
            shortcuts: vec![path],
            smoothed: vec![smoothed],
            overlaps: vec![0.0],
            duplicates: 0,
            routes: vec![waypoints],
        }
    }
}

/// Wall time of each stage, milliseconds.
#[derive(Debug, Clone, Copy, Default)]
pub struct StageTimes {
    /// Inside Qhull alone (part of `graph_ms`; 0 unless the Delaunay insertion met a
    /// degeneracy and Qhull was used instead).
    pub qhull_ms: f64,
    /// The Delaunay step (part of `graph_ms`).
    pub delaunay_ms: f64,
    pub graph_ms: f64,
    pub kbest_ms: f64,
    /// Line-of-sight shortcutting of every candidate (part of `kbest_ms`, which includes the
    /// flyability checks and searches of the repair).
    pub shortcut_ms: f64,
}

/// The waypoint stage of a plan: graph and candidate paths.
#[derive(Debug, Clone)]
pub struct WaypointPlan {
    pub graph: WaypointGraph,
    pub obstacles: ObstacleIndex,
    pub uavs: Vec<UavPaths>,
    pub times: StageTimes,
}

impl WaypointPlan {
    pub fn waypoints(&self, path: &GraphPath) -> Vec<Vec3> {
        path.nodes.iter().map(|&n| self.graph.nodes[n as usize]).collect()
    }
}

/// The line-of-sight shortcut of graph path `p` for aircraft `a`.
pub fn shortcut_path(
    graph: &WaypointGraph,
    obstacles: &ObstacleIndex,
    bounds: &crate::scenario::Bounds,
    a: &crate::scenario::Aircraft,
    p: &GraphPath,
) -> GraphPath {
    let w: Vec<Vec3> = p.nodes.iter().map(|&n| graph.nodes[n as usize]).collect();
    let keep = shortcut::shortcut(&w, obstacles, a.clearance_m, bounds, &envelope::ROUTE_SLOPES);
    let nodes: Vec<u32> = keep.iter().map(|&i| p.nodes[i]).collect();
    GraphPath { length: graph.path_metres(&nodes), nodes }
}

/// Band searches per UAV and clearance ([`BAND_WIDENINGS`]): the first, and repairs that
/// forbid the node of the route nearest to where its smoothing failed (an arc through an
/// obstacle, a pinch of the profile).
pub const BAND_REPAIR_ROUNDS: usize = 12;

/// The route of the band search ([`bands::band_route`]) for UAV `u` at graph node `node`, as
/// its one candidate, if it has one and it is flyable at every airspeed of `speeds`. Where
/// the smoothed route fails near a node of it, that node is forbidden and the search runs
/// again, at most [`BAND_REPAIR_ROUNDS`] searches per clearance of [`BAND_WIDENINGS`].
/// Where none of those routes is flyable (a dense field's nodes thread legs shorter than
/// the autopilot's turns), the route of the turn search ([`search::turns::turn_route`]),
/// which passes no graph node but its ends (its graph path is `[node, target]`).
fn band_candidate(
    graph: &WaypointGraph,
    obstacles: &ObstacleIndex,
    bounds: &crate::scenario::Bounds,
    u: &crate::scenario::UavSpec,
    node: u32,
    speeds: &[f64],
    to_go: &[f64],
) -> Result<UavPaths, BandFailure> {
    let a = &u.aircraft;
    let slopes = climb_weights(a).scaled(bands::BAND_GRADIENT_SHARE);
    // The widest turns are those at the fastest airspeed smoothed.
    let fastest = speeds.iter().copied().fold(a.airspeed_mps, f64::max);
    let widest = crate::scenario::Aircraft { airspeed_mps: fastest, ..*a };
    let turns = Some((widest, Some(u.course())));
    let mut failure = BandFailure { routes: 0, last: None };
    for widen in BAND_WIDENINGS {
        let clearance = a.clearance_m * (1.0 + widen);
        let field = bands::BandField { obstacles, bounds, clearance, slopes, turns };
        if let Some(paths) = band_candidate_at(graph, &field, u, node, speeds, to_go, &mut failure) {
            return Ok(paths);
        }
    }
    // The routes through the graph's nodes are too tight for the turns: a route of turns.
    let field = bands::BandField { obstacles, bounds, clearance: a.clearance_m, slopes, turns };
    let radius = envelope::flat_turn_radius(&widest, fastest).map_err(|e| BandFailure {
        routes: failure.routes,
        last: Some(format!("no turn radius at {fastest:.1} m/s: {e}")),
    })?;
    let (start, target) = (graph.nodes[node as usize], graph.nodes[graph.target_node as usize]);
    let Some(route) = search::turns::turn_route(&field, radius, start, u.course(), target) else {
        tracing::debug!(uav = %u.id, "no route of turns");
        return Err(failure);
    };
    failure.routes += 1;
    match band_route_fails_near(&route.waypoints, u, speeds, obstacles, bounds) {
        Ok(smoothed) => {
            let length = shortcut::polyline_length(&route.waypoints);
            let path = GraphPath { length, nodes: vec![node, graph.target_node] };
            Ok(UavPaths::one(u, path, smoothed, route.waypoints))
        }
        Err((_, why)) => {
            tracing::debug!(uav = %u.id, expanded = route.expanded, "route of turns not flyable: {why}");
            failure.last = Some(why);
            Err(failure)
        }
    }
}

/// The clearances the band search keeps, in turn: the aircraft's times one plus each of
/// these. Where no route kept at the aircraft's own clearance is flyable when smoothed (its
/// turns, wider than the corridors between the nodes, cut into obstacles), routes through
/// wider gaps (the smoothed path is still checked at the aircraft's own).
pub const BAND_WIDENINGS: [f64; 2] = [0.0, 1.0];

/// [`band_candidate`] with one band field: `None` when its repairs are used up, `failure`
/// counting on.
fn band_candidate_at(
    graph: &WaypointGraph,
    field: &bands::BandField,
    u: &crate::scenario::UavSpec,
    node: u32,
    speeds: &[f64],
    to_go: &[f64],
    failure: &mut BandFailure,
) -> Option<UavPaths> {
    let (obstacles, bounds) = (field.obstacles, field.bounds);
    let mut forbidden = FxHashSet::default();
    let mut legs = bands::BandLegs::default();
    for _ in 0..BAND_REPAIR_ROUNDS {
        let route = bands::band_route(graph, field, node, graph.target_node, &forbidden, &mut legs, to_go)?;
        failure.routes += 1;
        let near = match band_route_fails_near(&route.waypoints, u, speeds, obstacles, bounds) {
            Ok(smoothed) => {
                let path = GraphPath { length: graph.path_metres(&route.nodes), nodes: route.nodes };
                return Some(UavPaths::one(u, path, smoothed, route.waypoints));
            }
            Err((near, why)) => {
                tracing::debug!(uav = %u.id, route = failure.routes, clearance = field.clearance, "band route not flyable: {why}");
                failure.last = Some(why);
                near
            }
        };
        // The inner node of the route nearest the failure, on the ground.
        let d = |k: usize| (route.waypoints[k].xy() - near).norm();
        let nearest = (1..route.nodes.len().saturating_sub(1)).min_by(|&i, &j| d(i).total_cmp(&d(j)));
        if !nearest.is_some_and(|k| forbidden.insert(route.nodes[k])) {
            return None;
        }
    }
    None
}

/// Why the band search gave a UAV no candidate: how many routes with an altitude profile it
/// found, and why the last of them was not flyable when smoothed.
struct BandFailure {
    routes: usize,
    last: Option<String>,
}

/// Where, on the ground, the band route is not flyable at one of `speeds` (the obstacle an
/// arc passes too close to, the pinch of the profile, else the route's middle) and why, or
/// the route smoothed at each of them when it is flyable at all of them.
pub(crate) fn band_route_fails_near(
    waypoints: &[Vec3],
    u: &crate::scenario::UavSpec,
    speeds: &[f64],
    obstacles: &ObstacleIndex,
    bounds: &crate::scenario::Bounds,
) -> Result<Vec<flyable::fit::Smoothing>, (nalgebra::Vector2<f64>, String)> {
    use flyable::smooth::SmoothError;
    let middle = waypoints[waypoints.len() / 2].xy();
    let (start, target) = (waypoints[0], waypoints[waypoints.len() - 1]);
    let course = Some(u.course());
    let mut out = Vec::with_capacity(speeds.len());
    for &v in speeds {
        let at = crate::scenario::Aircraft { airspeed_mps: v, ..u.aircraft };
        let why = |e: &dyn std::fmt::Display| format!("at {v:.1} m/s: {e}");
        match flyable::fit::smooth_path(waypoints, course, &at, obstacles, bounds) {
            Ok(path) => {
                let violations = validate::validate_path(&path, start, target, &at, obstacles, bounds);
                if !violations.is_empty() {
                    return Err((middle, why(&joined(&violations))));
                }
                out.push(flyable::fit::Smoothing { waypoints: waypoints.to_vec(), course, aircraft: at, path });
            }
            Err(e) => {
                let near = match &e {
                    SmoothError::Clearance { obstacle, .. } => {
                        obstacles.obstacles().get(*obstacle).map_or(middle, |o| o.center().xy())
                    }
                    SmoothError::Profile(p) => p.ground_point().unwrap_or(middle),
                    _ => middle,
                };
                return Err((near, why(&e)));
            }
        }
    }
    Ok(out)
}

/// The airspeeds a candidate must be flyable at: the nominal, and the fastest where the
/// rendezvous may fly it faster (a common time).
pub(crate) fn check_speeds(scenario: &Scenario, a: &crate::scenario::Aircraft) -> Vec<f64> {
    let mut speeds = vec![a.airspeed_mps];
    if scenario.rendezvous == crate::scenario::RendezvousMode::CommonTime && a.max_airspeed_mps != a.airspeed_mps {
        speeds.push(a.max_airspeed_mps);
    }
    speeds
}

/// The gradients a UAV's route search charges for: its climb and sink limits at its
/// maximum airspeed (the strictest it flies), for autopilot guidance; none for the paper's.
pub fn climb_weights(a: &crate::scenario::Aircraft) -> envelope::SlopeLimits {
    envelope::SlopeLimits::at_airspeed(a, a.max_airspeed_mps.max(a.airspeed_mps))
}

/// Graph construction and k-best paths for every UAV of `scenario`, with `k` paths each:
/// distinct ([`kbest::distinct_paths`]), within each UAV's climb limits, shortcut
/// ([`shortcut`]) and flyable ([`candidates::flyable_candidates`], with turns derated as
/// [`flyable_plan`] derates them).
pub fn waypoint_plan(scenario: &Scenario, k: usize) -> Result<WaypointPlan, PlanError> {
    waypoint_plan_derated(&derate_turns(scenario), k)
}

/// [`waypoint_plan`] for a scenario whose turns are already derated ([`derate_turns`]).
fn waypoint_plan_derated(scenario: &Scenario, k: usize) -> Result<WaypointPlan, PlanError> {
    let obstacles = ObstacleIndex::new(scenario.obstacles.clone());
    let (graph, graph_ms) = timed(|| build_graph(scenario, &obstacles));
    let graph = graph?;
    let shortcut_total = std::sync::Mutex::new(0.0);
    let (uavs, kbest_ms) = timed(|| -> Result<Vec<UavPaths>, PlanError> {
        // Routes are searched with the climb in the weights ([`climb_weights`]): one
        // weighted graph and one exact distance to go per distinct pair of gradients
        // (usually one for all).
        // (A paper aircraft's class searches the graph itself: no weighted copy.)
        let mut per_limits: Vec<(envelope::SlopeLimits, Option<WaypointGraph>, kbest::DistanceToGo)> = Vec::new();
        for u in &scenario.uavs {
            let slopes = climb_weights(&u.aircraft);
            if !per_limits.iter().any(|(l, _, _)| *l == slopes) {
                let g = slopes.is_limited().then(|| graph.with_climb_cost(slopes));
                let d = distance_to_go(g.as_ref().unwrap_or(&graph), graph.target_node);
                per_limits.push((slopes, g, d));
            }
        }
        // The band search's heuristic, for all UAVs (same target), if one needs it.
        let ground_to_go = std::sync::OnceLock::new();
        let jobs: Vec<(&crate::scenario::UavSpec, u32)> =
            scenario.uavs.iter().zip(graph.uav_nodes.iter().copied()).collect();
        let search = |&(u, node): &(&crate::scenario::UavSpec, u32)| {
            let a = &u.aircraft;
            let slopes = climb_weights(a);
            let allowed = |_: u32, _: u32| true;
            let (_, weighted, dtg) = per_limits.iter().find(|(l, _, _)| *l == slopes).expect("computed above");
            let weighted = weighted.as_ref().unwrap_or(&graph);
            let short = |p: &GraphPath| {
                let (s, ms) = timed(|| shortcut_path(&graph, &obstacles, &scenario.bounds, a, p));
                *shortcut_total.lock().expect("not poisoned") += ms;
                s
            };
            let speeds = check_speeds(scenario, a);
            let f = candidates::flyable_candidates(
                weighted,
                dtg,
                node,
                k,
                scenario.planner.max_overlap,
                &allowed,
                &short,
                Some(u.course()),
                a,
                &speeds,
                &obstacles,
                &scenario.bounds,
            );
            let mut f = f;
            let mut band = None;
            if f.candidates.is_empty() && envelope::is_flat(a) {
                let to_go = ground_to_go.get_or_init(|| bands::ground_to_go(&graph, graph.target_node));
                match band_candidate(&graph, &obstacles, &scenario.bounds, u, node, &speeds, to_go) {
                    Ok(b) => return Ok(b),
                    Err(failure) => band = Some(failure),
                }
            }
            if f.candidates.is_empty() {
                if let Some(BandFailure { routes, last: Some(last) }) = band {
                    return Err(PlanError::BandRoutesUnflyable { uav: u.id.clone(), routes, last });
                }
                if let Some(source) = f.climb.take() {
                    return Err(PlanError::Climb { uav: u.id.clone(), profile: source });
                }
                let none = FxHashSet::default();
                let rules = Rules { allowed: &allowed, forbidden: &none, penalty: None };
                if !f.blocking.is_empty()
                    || !distinct_paths(weighted, dtg, node, graph.target_node, 1, 1.0, &rules).is_empty()
                {
                    return Err(PlanError::NoFlyablePath { uav: u.id.clone(), obstacles: f.blocking });
                }
                return Err(GraphError::NoPath(u.id.clone()).into());
            }
            let routes =
                f.shortcuts.iter().map(|p| p.nodes.iter().map(|&n| graph.nodes[n as usize]).collect()).collect();
            let candidates = f
                .candidates
                .into_iter()
                .map(|p| GraphPath { length: graph.path_metres(&p.nodes), nodes: p.nodes })
                .collect();
            let (shortcuts, smoothed, overlaps, duplicates) = (f.shortcuts, f.smoothed, f.overlaps, f.duplicates);
            Ok(UavPaths { id: u.id.clone(), candidates, shortcuts, smoothed, overlaps, duplicates, routes })
        };
        par::par_map(&jobs, jobs.len() * graph.len(), |job| {
            let (r, ms) = timed(|| search(job));
            tracing::debug!(uav = %job.0.id, ms, "candidates searched");
            r
        })
        .into_iter()
        .collect()
    });
    let uavs = uavs?;
    let times = StageTimes {
        qhull_ms: graph.qhull_ms,
        delaunay_ms: graph.delaunay_ms,
        graph_ms,
        kbest_ms,
        shortcut_ms: *shortcut_total.lock().expect("not poisoned"),
    };
    Ok(WaypointPlan { graph, obstacles, uavs, times })
}

/// Share of each aircraft's load-factor excess over 1 g that the plan's turns use. A turn
/// flown exactly at the bound leaves the autopilot no authority to correct a tracking error
/// (it drifts outward and arrives late); this margin keeps about a tenth of the turn rate
/// in hand. Every turn radius is then above the bound of the aircraft's real load factor.
pub const PLANNING_LOAD_FACTOR_SHARE: f64 = 0.9;

/// `scenario` with every UAV's load factor derated by [`PLANNING_LOAD_FACTOR_SHARE`], and
/// for autopilot guidance its turns and gradients sized for the true airspeed at the
/// mission's ceiling (the highest, so the widest turns; the autopilot holds EAS).
pub fn derate_turns(scenario: &Scenario) -> Scenario {
    let mut s = scenario.clone();
    let ceiling = if s.bounds.max.z.is_finite() {
        s.bounds.max.z
    } else {
        s.uavs.iter().map(|u| u.position.z).fold(s.target.z, f64::max)
    };
    let tas = apmodel::planning_tas_factor(s.origin.alt_m, ceiling);
    for u in &mut s.uavs {
        let eta = u.aircraft.max_load_factor;
        u.aircraft.max_load_factor = 1.0 + PLANNING_LOAD_FACTOR_SHARE * (eta - 1.0);
        if envelope::is_flat(&u.aircraft) {
            u.aircraft.tas_factor = tas;
        }
    }
    s
}

/// The whole plan: waypoint stage, then every candidate smoothed and the rendezvous.
#[derive(Debug, Clone)]
pub struct FlyablePlan {
    pub waypoints: WaypointPlan,
    pub rendezvous: rendezvous::RendezvousPlan,
    /// Smoothing plus length matching, milliseconds.
    pub rendezvous_ms: f64,
    /// The scenario the plan was made in: the one given, with its turns derated once
    /// ([`derate_turns`]). What the plan's envelope is read from, so nothing derates again.
    pub planned: Scenario,
    /// Where each UAV arrives ([`arrival`]): what every final path ends at.
    pub arrivals: arrival::Arrivals,
    /// The waypoint stage's candidates before they were moved to the arrivals (what
    /// [`replan_arrivals`] assigns again from).
    pub before_arrival: Vec<UavPaths>,
    /// Per UAV, per candidate flown, its index among [`FlyablePlan::before_arrival`]'s.
    pub candidate_origin: Vec<Vec<usize>>,
}

impl FlyablePlan {
    /// Where UAV `i` arrives: its final path's end.
    pub fn arrival_point(&self, i: usize) -> Vec3 {
        self.arrivals.slots.get(i).map_or(self.planned.target, |s| s.point)
    }
}

/// The candidates of every UAV as the rendezvous stage takes them.
pub fn rendezvous_input(scenario: &Scenario, plan: &WaypointPlan) -> Vec<rendezvous::UavCandidates> {
    scenario
        .uavs
        .iter()
        .zip(&plan.uavs)
        .map(|(u, paths)| rendezvous::UavCandidates {
            id: u.id.clone(),
            position: u.position,
            course: Some(u.course()),
            aircraft: u.aircraft,
            candidates: paths.routes.clone(),
        })
        .collect()
}

/// [`waypoint_plan`], then smoothing and rendezvous in the scenario's mode. Every final
/// path is checked by [`validate::validate_path`] (including the scenario's bounds)
/// before it is returned, with the derated scenario it was planned in
/// ([`FlyablePlan::planned`]).
pub fn flyable_plan(scenario: &Scenario, k: usize) -> Result<FlyablePlan, PlanError> {
    let derated = derate_turns(scenario);
    let waypoints = waypoint_plan_derated(&derated, k)?;
    finish_plan(derated, waypoints, &arrival::Constraints::default())
}

/// `plan` made again from the same waypoint stage under `constraints` (no UAV of an
/// [`arrival::Avoid`] at its point, no dropped candidate flown): what a conflict between two
/// aircraft is resolved with (`plandoc::apart`).
pub fn replan_arrivals(plan: &FlyablePlan, constraints: &arrival::Constraints) -> Result<FlyablePlan, PlanError> {
    let mut waypoints = plan.waypoints.clone();
    waypoints.uavs = plan.before_arrival.clone();
    finish_plan(plan.planned.clone(), waypoints, constraints)
}

/// Times the arrivals are assigned again, each without the point of the UAV none of whose
/// routes moved there could be flown, before a plan is given up.
pub const ARRIVAL_RETRIES: usize = 8;

/// The stages after the waypoint stage, in the derated scenario `derated`: the arrivals,
/// the rendezvous, and every final path validated. Where a UAV's routes moved to its
/// arrival point have no flyable smoothing (a rewritten route's new corners are smoothed
/// into an obstacle, its point cannot be reached in time), its point is taken from it
/// ([`arrival::Avoid`]) and the arrivals assigned again, [`ARRIVAL_RETRIES`] times at most.
fn finish_plan(
    derated: Scenario,
    waypoints: WaypointPlan,
    constraints: &arrival::Constraints,
) -> Result<FlyablePlan, PlanError> {
    let mut constraints = constraints.clone();
    let mut retries = 0;
    loop {
        let failed = match finish_once(&derated, waypoints.clone(), &constraints) {
            Ok(plan) => return Ok(plan),
            Err(failed) => *failed,
        };
        match failed {
            (e, Some(avoid)) if retries < ARRIVAL_RETRIES => {
                tracing::debug!(uav = avoid.uav, error = %e, "arrival point taken from a UAV that cannot fly to it");
                constraints.avoid.push(avoid);
                retries += 1;
            }
            (e, _) => return Err(e),
        }
    }
}

/// The UAV a rendezvous or validation error names, with its arrival point, where the
/// arrivals are not one point (assigning them again may help).
fn failed_arrival(scenario: &Scenario, arrivals: &arrival::Arrivals, e: &PlanError) -> Option<arrival::Avoid> {
    use rendezvous::RendezvousError as R;
    let id = match e {
        PlanError::Rendezvous(R::NoFlyableCandidate { uav, .. } | R::Infeasible { uav, .. })
        | PlanError::Invalid { uav, .. } => uav,
        _ => return None,
    };
    let i = scenario.uavs.iter().position(|u| &u.id == id)?;
    (!arrivals.is_point()).then(|| arrival::Avoid { uav: i, point: arrivals.slots[i].point })
}

/// A stage's error, with the arrival to avoid next where assigning again may help.
pub(crate) type Failed = Box<(PlanError, Option<arrival::Avoid>)>;

/// [`finish_plan`] under `constraints` once: the error with the arrival to avoid next.
fn finish_once(
    derated: &Scenario,
    mut waypoints: WaypointPlan,
    constraints: &arrival::Constraints,
) -> Result<FlyablePlan, Failed> {
    let scenario = derated;
    let before_arrival = waypoints.uavs.clone();
    let mut candidate_origin: Vec<Vec<usize>> = waypoints.uavs.iter().map(|u| (0..u.routes.len()).collect()).collect();
    for (i, u) in waypoints.uavs.iter_mut().enumerate() {
        let keep: Vec<bool> = (0..u.routes.len()).map(|k| !constraints.dropped.contains(&(i, k))).collect();
        if keep.iter().any(|&k| k) {
            u.keep_where(&keep);
            keep_where(&mut candidate_origin[i], &keep);
        }
    }
    let arrivals = approach::arrive_apart(scenario, &mut waypoints, constraints, &mut candidate_origin)?;
    let failed = |e: PlanError| {
        let avoid = failed_arrival(scenario, &arrivals, &e);
        Box::new((e, avoid))
    };
    let input = rendezvous_input(scenario, &waypoints);
    let pre: Vec<&[Vec<flyable::fit::Smoothing>]> = waypoints.uavs.iter().map(|u| u.smoothed.as_slice()).collect();
    let (rv, rendezvous_ms) = timed(|| {
        rendezvous::match_presmoothed(
            &input,
            &pre,
            scenario.rendezvous,
            &waypoints.obstacles,
            &scenario.bounds,
            Some(scenario.origin.alt_m),
        )
    });
    let rv = rv.map_err(|e| failed(e.into()))?;
    for ((u, spec), slot) in rv.uavs.iter().zip(&scenario.uavs).zip(&arrivals.slots) {
        let v = validate::validate_path(
            &u.final_path,
            spec.position,
            slot.point,
            &spec.aircraft,
            &waypoints.obstacles,
            &scenario.bounds,
        );
        if !v.is_empty() {
            return Err(failed(PlanError::Invalid { uav: u.id.clone(), violations: v }));
        }
    }
    Ok(FlyablePlan {
        waypoints,
        rendezvous: rv,
        rendezvous_ms,
        planned: derated.clone(),
        arrivals,
        before_arrival,
        candidate_origin,
    })
}

/// `v` without the items whose `keep` is false.
pub(crate) fn keep_where<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut flags = keep.iter();
    v.retain(|_| flags.next().copied().unwrap_or(true));
}
