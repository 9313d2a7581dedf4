//! `fly`: wait for the UAVs, hold them in LOITER, plan from where they will be on their
//! loiter circles, upload and verify, start them at one moment, follow them to the target,
//! report arrivals. The stages are in [`super::ready`] (up to planning), [`super::hold`]
//! (the loiters), [`super::launch`] (plan, upload, start) and [`super::follow`]; this file
//! runs the stages in order.

use super::control::TimeEvent;
use super::flow::who;
pub use super::flow::{
    FlyError, FlyEvent, FlyOptions, FlyReport, FlyStage, PerUav, StartFailure, UavOutcome, UavProgress,
};
use super::follow::{Followed, SILENT_GIVE_UP_S, follow};
use super::launch::{Launch, plan_and_upload, start_all};
use super::ready::{
    find_vehicles, hold_all, measure_clock_rate, read_limits, request_streams, settle_airspeeds, settle_all, wait_ready,
};
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::link::Gcs;
use crate::scenario::Scenario;
use crate::vehicle::VehicleHandle;

/// Fly `scenario` with the vehicles on `gcs`. `events` receives progress to display.
///
/// Every wait has a deadline, and every failure names the aircraft and what was awaited.
pub async fn fly(
    gcs: &Gcs,
    scenario: &Scenario,
    opts: &FlyOptions,
    mut events: impl FnMut(FlyEvent),
) -> Result<FlyReport, FlyError> {
    events(FlyEvent::Stage(FlyStage::Waiting));
    let handles = find_vehicles(gcs, scenario, opts).await?;
    events(FlyEvent::Info(format!("{} UAVs heard", handles.len())));
    request_streams(&handles).await;
    let enu = EnuFrame::new(Geodetic::new(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt_m));
    wait_ready(&handles, scenario, &enu, opts).await?;
    let (limited, limit_docs) = read_limits(&handles, scenario, &mut events).await?;
    let scenario = &limited;
    let rate = measure_clock_rate(&handles, &mut events).await;
    // Held in LOITER from here until the start: every plan starts where they really are.
    events(FlyEvent::Stage(FlyStage::Planning));
    let mut holds = hold_all(scenario, &handles, &enu, rate, &mut events).await?;
    settle_airspeeds(scenario, &handles, rate, &mut events).await;
    settle_all(scenario, &handles, &enu, rate, &mut holds, opts.lead_in_s, &mut events).await?;
    let launch =
        plan_and_upload(gcs, scenario, &handles, &enu, &mut holds, &limit_docs, rate, opts, &mut events).await?;

    events(FlyEvent::Stage(FlyStage::Starting));
    if let Err(e) = start_all(scenario, &handles, &launch, rate, opts).await {
        let FlyError::Start(start) = e else { return Err(e) };
        // All or nothing: an aircraft whose start went through flies the new mission, and
        // one whose start failed may have started all the same (a lost ACK); none is left
        // flying it unfollowed.
        let uavs: Vec<(String, VehicleHandle)> =
            scenario.uavs.iter().map(|u| u.id.clone()).zip(handles.iter().cloned()).collect();
        let results = super::abort::abort_all(&uavs, opts.on_abort).await;
        let aborted = super::abort::summary(&uavs, &results, opts.on_abort);
        events(FlyEvent::Info(format!("start failed: every UAV commanded {}: {aborted}", opts.on_abort.name())));
        let planned = launch.missions.first().map_or(0.0, |m| m.arrival_time_s);
        let none = vec![Followed::default(); scenario.uavs.len()];
        let report = report(scenario, launch, none, planned, rate, planned, Vec::new(), opts);
        return Err(FlyError::StartAborted { start, mode: opts.on_abort.name(), aborted, report: Box::new(report) });
    }
    let start_wall = std::time::Instant::now();
    events(FlyEvent::Info("all UAVs started".to_string()));
    events(FlyEvent::Stage(FlyStage::Flying));

    // Stage 8: follow to the target. Times are counted from the plan's start point, lead_in_s
    // after the start command.
    let planned = launch.missions.first().map_or(0.0, |m| m.arrival_time_s);
    let plan_start: Vec<f64> = launch.start_boot.iter().map(|t| t + opts.lead_in_s).collect();
    let (outcomes, common, control_events) =
        follow(scenario, &enu, &handles, &launch.missions, rate, &plan_start, start_wall, planned, opts, &mut events)
            .await;
    let late = lateness(scenario, &handles, &launch, &outcomes, common.target_s, opts);
    let report = report(scenario, launch, outcomes, planned, rate, common.target_s, control_events, opts);
    if !late.is_empty() {
        events(FlyEvent::Info(format!("not arrived: {}", late.join("; "))));
        return Err(FlyError::NotArrived { late: late.join("; "), report: Box::new(report) });
    }
    Ok(report)
}

/// Why each aircraft that did not arrive did not.
fn lateness(
    scenario: &Scenario,
    handles: &[VehicleHandle],
    launch: &Launch,
    outcomes: &[Followed],
    common_s: f64,
    opts: &FlyOptions,
) -> Vec<String> {
    let mut late = Vec::new();
    for (i, o) in outcomes.iter().enumerate().filter(|(_, o)| o.arrival_s.is_none()) {
        let s = handles[i].state().borrow().clone();
        let closest = o.closest_m.map_or("none".to_string(), |d| format!("{d:.0} m"));
        let item = s.mission.map_or(0, |m| m.current);
        let items = launch.missions[i].items.len();
        late.push(if let Some((other, d)) = &o.held {
            format!(
                "{}: held in LOITER after coming {d:.1} m from {other}, below min_separation_m {:.0} m (on_conflict = \"loiter\"; closest approach to its arrival point {closest}, at item {item} of {items})",
                who(scenario, i),
                scenario.arrival.min_separation_m,
            )
        } else if o.silent {
            format!(
                "{}: no position for {SILENT_GIVE_UP_S:.0} s (vehicle time) before it passed the target (closest approach {closest}, at item {item} of {items})",
                who(scenario, i),
            )
        } else {
            format!(
                "{}: not past the target {:.0} s (vehicle time) after the common time {common_s:.1} s (closest approach {closest}, at item {item} of {items})",
                who(scenario, i),
                opts.late_after_s,
            )
        });
    }
    late
}

/// The flight's report.
#[allow(clippy::too_many_arguments)]
fn report(
    scenario: &Scenario,
    launch: Launch,
    outcomes: Vec<Followed>,
    planned: f64,
    rate: f64,
    target_arrival_s: f64,
    control_events: Vec<TimeEvent>,
    opts: &FlyOptions,
) -> FlyReport {
    let separation = measured_separation(scenario, &outcomes);
    let uavs: Vec<UavOutcome> = scenario
        .uavs
        .iter()
        .zip(launch.uploads)
        .zip(outcomes)
        .map(|((u, up), o)| UavOutcome {
            id: u.id.clone(),
            sysid: u.sysid.0,
            upload: Some(up),
            arrival_s: o.arrival_s,
            closest_m: o.closest_m,
            planned_arrival_s: planned,
            commanded_airspeeds: o.commands,
            refused_commands: o.refused,
            wind_mps: o.wind,
        })
        .collect();
    let times: Vec<f64> = uavs.iter().filter_map(|u| u.arrival_s).collect();
    let spread = (times.len() == uavs.len() && !times.is_empty())
        .then(|| times.iter().cloned().fold(f64::MIN, f64::max) - times.iter().cloned().fold(f64::MAX, f64::min));
    FlyReport {
        plan: launch.doc,
        uavs,
        planned_arrival_s: planned,
        spread_s: spread,
        clock_rate: rate,
        control: scenario.control.enabled && opts.control,
        target_arrival_s,
        control_events,
        separation,
    }
}

/// The flight's smallest separation from the followed tracks ([`crate::mission::separation`]).
fn measured_separation(scenario: &Scenario, outcomes: &[Followed]) -> Option<crate::plandoc::doc::SeparationDoc> {
    use crate::mission::separation::{Track, closest_approach};
    let split: Vec<(Vec<crate::geometry::Vec3>, Vec<f64>)> = outcomes
        .iter()
        .map(|o| (o.track.iter().map(|s| s.1).collect(), o.track.iter().map(|s| s.0).collect()))
        .collect();
    let tracks: Vec<Track> = split.iter().map(|(p, t)| Track { points: p, times_s: t }).collect();
    closest_approach(&tracks).map(|c| crate::plandoc::doc::SeparationDoc {
        min_m: c.distance_m,
        uavs: [scenario.uavs[c.a].id.clone(), scenario.uavs[c.b].id.clone()],
        time_s: c.time_s,
        vertical_m: c.vertical_m,
        separated: None,
    })
}

#[cfg(test)]
mod tests {
    use super::super::follow::controlled;
    use super::super::launch::{describe_starts, plan_live, replan_wait_s, replannable};
    use super::*;
    use crate::flight::hold::Hold;
    use crate::flight::live::{LiveError, Motion};
    use crate::geometry::Vec3;
    use crate::plan::PlanError;
    use std::time::Duration;

    fn paper() -> Scenario {
        Scenario::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("missions/paper-3uav.toml")).unwrap()
    }

    /// uav2 of the paper mission as the stubs fly it in 6 m/s of wind from the north: on
    /// its course it passes obstacle 24 at 14 m, inside its clearance.
    fn uav2_on_course(distance_m: f64) -> Vec<Option<(Vec3, Option<f64>)>> {
        let c = 14.2f64.to_radians();
        let p = Vec3::new(2600.0 + distance_m * c.sin(), -200.0 + distance_m * c.cos(), 250.0);
        vec![None, Some((p, Some(14.2))), None]
    }

    #[test]
    fn a_plan_that_fails_where_an_aircraft_passes_an_obstacle_is_made_again_later() {
        let s = paper();
        let Err(e) = plan_live(&s, &uav2_on_course(850.0), s.k) else { panic!("no flyable path beside obstacle 24") };
        assert!(replannable(&e), "{e}");
        assert!(e.to_string().contains("uav2"), "{e}");
        // Started elsewhere, on another course (a third of a loiter turn on), it plans.
        plan_live(&s, &uav2_on_course(1050.0), s.k).expect("flyable once past");
        let told = describe_starts(&s, &uav2_on_course(850.0));
        assert!(
            told.contains("uav2 at [2808.5, 624.0, 250.0] course 14.2°") && told.contains("uav1 from the file"),
            "{told}"
        );
    }

    #[test]
    fn a_failed_plan_is_made_again_a_third_of_the_slowest_loiter_turn_later() {
        let hold = |radius: f64, airspeed: f64| Hold {
            point: None,
            loiter_rad_m: 80.0,
            commanded_from: Some(5),
            entered_s: Some(0.0),
            point_slack_m: 0.0,
            motion: Some(Motion::Circling {
                center: Vec3::new(0.0, 0.0, 0.0),
                radius,
                omega: -airspeed / radius,
                phase: 0.0,
                t_s: 0.0,
                z: 100.0,
                airspeed,
                wind: [0.0, 0.0],
            }),
        };
        let third = std::f64::consts::TAU * 103.0 / 23.0 / 3.0;
        assert!((replan_wait_s(&[hold(60.0, 22.0), hold(103.0, 23.0)]) - third).abs() < 1e-9);
        assert_eq!(replan_wait_s(&[]), 2.0, "at least 2 s");
    }

    #[test]
    fn only_start_dependent_failures_are_planned_again() {
        let bad = FlyError::Plan(PlanError::Graph(crate::plan::graph::GraphError::Voronoi(
            crate::plan::graph::voronoi::VoronoiError::TooFewSites(2),
        )));
        assert!(!replannable(&bad));
        assert!(!replannable(&FlyError::TooSlow { attempts: 3, lead: Duration::from_secs(1) }));
        let out = FlyError::Live(LiveError::OutOfBounds { uav: "u".into(), at: Vec3::new(0.0, 0.0, 0.0) });
        assert!(!replannable(&out), "the box does not come to the aircraft");
        let close = FlyError::Live(LiveError::TooClose { uav: "u".into(), obstacle: 3, distance_m: 4.0 });
        assert!(replannable(&close));
        assert!(replannable(&FlyError::FailedByRequest(1)));
        let held = FlyError::Hold(PerUav(vec![("u".into(), crate::flight::hold::HoldError::NoPosition)]));
        assert!(!replannable(&held), "a hold that failed is not planned from");
    }

    #[test]
    fn control_runs_from_the_start_point_through_the_last_leg() {
        // A polyline of 4 vertices: 0 is the start point, 3 the target.
        assert!(!controlled(None, 4));
        assert!(!controlled(Some(0), 4), "flying to the start point");
        assert!(controlled(Some(1), 4));
        assert!(controlled(Some(3), 4), "the last leg, to the target");
        assert!(!controlled(Some(4), 4), "past the target (loiter or RTL)");
    }
}
