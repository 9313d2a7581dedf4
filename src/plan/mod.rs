//! Planning: waypoint graph (3D Voronoi), k-best paths, flyable smoothing, rendezvous.
//!
//! Pure: no I/O, no async. The only clock read is the timing of each stage for reports.

pub mod autopilot_model;
pub mod envelope;
pub mod graph;
pub mod kbest;
pub mod rendezvous;
pub mod smooth;
pub mod transitions;
pub mod turn_radius;
pub mod validate;
pub mod voronoi;

use crate::geometry::{ObstacleIndex, Vec3};
use crate::scenario::Scenario;
use graph::{GraphError, WaypointGraph, build_graph, timed};
use kbest::{GraphPath, distance_to_go, k_shortest_paths};

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Graph(#[from] GraphError),
    #[error(transparent)]
    Rendezvous(#[from] rendezvous::RendezvousError),
    #[error("UAV {uav}: planned path fails validation: {violations}")]
    Invalid { uav: String, violations: String },
}

/// The k-best waypoint paths of one UAV.
#[derive(Debug, Clone)]
pub struct UavPaths {
    pub id: String,
    pub candidates: Vec<GraphPath>,
}

/// Wall time of each stage, milliseconds.
#[derive(Debug, Clone, Copy, Default)]
pub struct StageTimes {
    /// Inside Qhull alone (part of `graph_ms`).
    pub qhull_ms: f64,
    pub graph_ms: f64,
    pub kbest_ms: f64,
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

/// Graph construction and k-best paths for every UAV of `scenario`, with `k` paths each.
pub fn waypoint_plan(scenario: &Scenario, k: usize) -> Result<WaypointPlan, PlanError> {
    let obstacles = ObstacleIndex::new(scenario.obstacles.clone());
    let (graph, graph_ms) = timed(|| build_graph(scenario, &obstacles));
    let graph = graph?;
    let (uavs, kbest_ms) = timed(|| -> Result<Vec<UavPaths>, PlanError> {
        let dtg = distance_to_go(&graph, graph.target_node);
        // Autopilot UAVs search the graph without the edges too steep for them; UAVs with
        // the same limit share one such graph.
        let mut limited: Vec<(f64, WaypointGraph, kbest::DistanceToGo)> = Vec::new();
        scenario
            .uavs
            .iter()
            .zip(&graph.uav_nodes)
            .map(|(u, &node)| {
                let candidates = match edge_gradient_limit(&u.aircraft) {
                    None => k_shortest_paths(&graph, &dtg, node, graph.target_node, k),
                    Some(lim) => {
                        let i = match limited.iter().position(|l| l.0 == lim) {
                            Some(i) => i,
                            None => {
                                let g = graph.filtered(|a, b| {
                                    let d = b - a;
                                    d.z.abs() <= lim * d.xy().norm()
                                });
                                let dtg = distance_to_go(&g, g.target_node);
                                limited.push((lim, g, dtg));
                                limited.len() - 1
                            }
                        };
                        let (_, g, dtg) = &limited[i];
                        let c = k_shortest_paths(g, dtg, node, g.target_node, k);
                        if c.is_empty() {
                            return Err(GraphError::NoPathWithinClimb { uav: u.id.clone(), gradient: lim }.into());
                        }
                        c
                    }
                };
                if candidates.is_empty() {
                    return Err(GraphError::NoPath(u.id.clone()).into());
                }
                Ok(UavPaths { id: u.id.clone(), candidates })
            })
            .collect()
    });
    let uavs = uavs?;
    let times = StageTimes { qhull_ms: graph.qhull_ms, graph_ms, kbest_ms };
    Ok(WaypointPlan { graph, obstacles, uavs, times })
}

/// Share of the steepest gradient a line may have ([`envelope::SlopeLimits`]) that a graph
/// edge may have: the rest of its run is left to the turns at its ends, which are level.
pub const EDGE_GRADIENT_SHARE: f64 = 0.7;

/// The steepest gradient (either way: edges are undirected) a graph edge may have for an
/// autopilot UAV, `None` for the paper's model.
pub fn edge_gradient_limit(a: &crate::scenario::Aircraft) -> Option<f64> {
    envelope::is_flat(a).then(|| {
        let s = envelope::SlopeLimits::of(a);
        EDGE_GRADIENT_SHARE * s.climb.min(s.sink)
    })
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
    let tas = autopilot_model::planning_tas_factor(s.origin.alt_m, ceiling);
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
            candidates: paths.candidates.iter().map(|p| plan.waypoints(p)).collect(),
        })
        .collect()
}

/// [`waypoint_plan`], then smoothing and rendezvous in the scenario's mode. Every final
/// path is checked by [`validate::validate_path`] (including the scenario's bounds)
/// before it is returned.
pub fn flyable_plan(scenario: &Scenario, k: usize) -> Result<FlyablePlan, PlanError> {
    let derated = derate_turns(scenario);
    let scenario = &derated;
    let waypoints = waypoint_plan(scenario, k)?;
    let input = rendezvous_input(scenario, &waypoints);
    let (rv, rendezvous_ms) = timed(|| {
        rendezvous::match_lengths(&input, scenario.target, scenario.rendezvous, &waypoints.obstacles, &scenario.bounds)
    });
    let rv = rv?;
    for (u, spec) in rv.uavs.iter().zip(&scenario.uavs) {
        let v = validate::validate_path(
            &u.final_path,
            spec.position,
            scenario.target,
            &spec.aircraft,
            &waypoints.obstacles,
            &scenario.bounds,
        );
        if !v.is_empty() {
            let violations = v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join("; ");
            return Err(PlanError::Invalid { uav: u.id.clone(), violations });
        }
    }
    Ok(FlyablePlan { waypoints, rendezvous: rv, rendezvous_ms })
}
