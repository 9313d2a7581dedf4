//! `fly`: wait for the UAVs, plan from live telemetry, upload and verify, start them at one
//! moment, follow them to the target, report arrivals. The stages are in [`super::ready`]
//! (up to planning), [`super::launch`] (plan, upload, start) and [`super::follow`]; this
//! file holds the flow's types and runs the stages in order.

use super::control::TimeEvent;
use super::follow::{Followed, SILENT_GIVE_UP_S, follow};
use super::launch::{Launch, StartFailure, plan_and_upload, start_all};
use super::live::LiveError;
use super::ready::{find_vehicles, measure_clock_rate, read_limits, request_streams, settle_airspeeds, wait_ready};
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::link::{Gcs, GcsError};
use crate::mission::build::MissionError;
use crate::plan::PlanError;
use crate::plandoc::doc::PlanDoc;
use crate::plandoc::limits::LimitsError;
use crate::scenario::Scenario;
use crate::vehicle::{UploadReport, VehicleHandle};
use std::sync::Arc;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct FlyOptions {
    /// How long to wait for every UAV's heartbeat and GPS fix.
    pub wait: Duration,
    /// Wall time from planning to the common start (doubled on each retry).
    pub lead: Duration,
    pub k: usize,
    /// Give up on a UAV this long (vehicle time) after its planned arrival.
    pub late_after_s: f64,
    /// Vehicle seconds of straight flight between the start command and the plan's start
    /// point (a waypoint): a start command that arrives late by less than this costs
    /// nothing, since the aircraft was flying that line anyway.
    pub lead_in_s: f64,
    /// In-flight airspeed control towards the common time (also needs the mission's
    /// `[control] enabled`).
    pub control: bool,
    /// Test aid: hold these UAVs' start commands back by this many vehicle seconds.
    pub start_delays: Vec<(String, f64)>,
}

impl Default for FlyOptions {
    fn default() -> Self {
        FlyOptions {
            wait: Duration::from_secs(60),
            lead: Duration::from_secs(4),
            k: 5,
            late_after_s: 60.0,
            lead_in_s: 3.0,
            control: true,
            start_delays: Vec::new(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    #[error("no heartbeat within {waited:?} from: {missing}")]
    Missing { missing: String, waited: Duration },
    #[error("not ready to plan from within {waited:?}: {details}")]
    NotReady { details: String, waited: Duration },
    #[error(transparent)]
    Limits(#[from] LimitsError),
    #[error(transparent)]
    Live(#[from] LiveError),
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    Mission(#[from] MissionError),
    #[error("no flyable plan from the live states ({starts}), {replans} more tries as the aircraft flew on: {source}")]
    LivePlan { starts: String, replans: usize, source: Box<FlyError> },
    #[error("upload failed: {0}")]
    Upload(PerUav<Arc<GcsError>>),
    #[error("uploads took longer than the lead time {attempts} times (last lead {0:?}); use a longer --lead", attempts = super::launch::MAX_ATTEMPTS)]
    TooSlow(Duration),
    #[error("start failed: {0}")]
    Start(PerUav<StartFailure>),
    /// The flight happened: the report (plan, arrivals of the others) is kept.
    #[error("did not arrive: {late}")]
    NotArrived { late: String, report: Box<FlyReport> },
    #[error(
        "{uav}: no HOME_POSITION within {waited:?}: relative altitudes need it (altitude_frame = \"amsl\" flies without)"
    )]
    NoHome { uav: String, waited: Duration },
}

impl FlyError {
    /// The flight's report, where it got as far as flying (some aircraft did not arrive).
    pub fn report(&self) -> Option<&FlyReport> {
        match self {
            FlyError::NotArrived { report, .. } => Some(report),
            _ => None,
        }
    }
}

/// What happened to one UAV.
#[derive(Debug, Clone, serde::Serialize)]
pub struct UavOutcome {
    pub id: String,
    pub sysid: u8,
    pub upload: Option<UploadReport>,
    /// Seconds after the common start, on the vehicle's clock.
    pub arrival_s: Option<f64>,
    pub closest_m: Option<f64>,
    pub planned_arrival_s: f64,
    /// Airspeeds commanded in flight and accepted: (seconds after the start, m/s).
    pub commanded_airspeeds: Vec<(f64, f64)>,
    /// Speed commands the aircraft refused or never acknowledged.
    pub refused_commands: u32,
    /// The last wind estimate, east and north, m/s (the direction it blows to).
    pub wind_mps: Option<[f64; 2]>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct FlyReport {
    pub plan: PlanDoc,
    pub uavs: Vec<UavOutcome>,
    pub planned_arrival_s: f64,
    /// Latest minus earliest arrival, seconds.
    pub spread_s: Option<f64>,
    /// Vehicle seconds per wall second (1 for real aircraft).
    pub clock_rate: f64,
    /// Whether arrival control ran, and the common time it steered to (the planned one
    /// unless it had to move).
    pub control: bool,
    pub target_arrival_s: f64,
    /// Infeasibilities found in flight and what was done about them.
    pub control_events: Vec<TimeEvent>,
}

/// One line of progress per UAV, for the CLI's display.
#[derive(Debug, Clone, PartialEq)]
pub struct UavProgress {
    pub id: String,
    pub current: u16,
    pub total: u16,
    pub distance_to_target_m: f64,
    pub elapsed_s: f64,
    pub arrived_s: Option<f64>,
    /// Predicted arrival at the airspeed in force (seconds after the start on the
    /// vehicle's clock; `None` until a prediction is made).
    pub predicted_arrival_s: Option<f64>,
    /// The common time steered to.
    pub target_arrival_s: f64,
    pub commanded_airspeed_mps: f64,
    /// Wind estimate, east and north, m/s.
    pub wind_mps: [f64; 2],
}

/// The stages of the flow, in order, for callers that track where a flight is (the
/// service's flight status).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlyStage {
    /// Waiting for every UAV's heartbeat, telemetry and GPS fix.
    Waiting,
    /// Planning from the live states (again after uploads that outlasted the lead).
    Planning,
    /// Uploading and verifying every mission.
    Uploading,
    /// Arming and the common start.
    Starting,
    /// Every UAV started; following them to the target.
    Flying,
}

/// Progress events for the caller to show.
#[derive(Debug, Clone)]
pub enum FlyEvent {
    Info(String),
    Uploaded(String, Result<UploadReport, Arc<GcsError>>),
    Progress(Vec<UavProgress>),
    /// The flow entered a stage.
    Stage(FlyStage),
    /// The plan about to be uploaded (with its missions); again for each new plan.
    Planned(Box<PlanDoc>),
}

/// The aircraft a failure concerns, each with its own error: `"uav1: ...; uav2: ..."`.
#[derive(Debug)]
pub struct PerUav<E>(pub Vec<(String, E)>);

impl<E: std::fmt::Display> std::fmt::Display for PerUav<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, (uav, e)) in self.0.iter().enumerate() {
            if i > 0 {
                write!(f, "; ")?;
            }
            write!(f, "{uav}: {e}")?;
        }
        Ok(())
    }
}

/// Each UAV's "name (sysid N)" for messages.
pub(super) fn who(scenario: &Scenario, i: usize) -> String {
    let u = &scenario.uavs[i];
    format!("{} (sysid {})", u.id, u.sysid)
}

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
    settle_airspeeds(scenario, &handles, rate, &mut events).await;
    let launch = plan_and_upload(gcs, scenario, &handles, &enu, &limit_docs, rate, opts, &mut events).await?;

    events(FlyEvent::Stage(FlyStage::Starting));
    start_all(scenario, &handles, &launch, rate, opts).await?;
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
        late.push(if o.silent {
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
    }
}

#[cfg(test)]
mod tests {
    use super::super::follow::controlled;
    use super::super::launch::{describe_starts, plan_live, replan_wait_s, replannable};
    use super::*;
    use crate::geometry::Vec3;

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
        // One wait later (at its 14 m/s ground speed) it has flown past.
        let flown = replan_wait_s(&s) * 14.0;
        assert!(flown > 150.0, "waits {flown:.0} m of flight");
        plan_live(&s, &uav2_on_course(850.0 + flown), s.k).expect("flyable once past");
        let told = describe_starts(&s, &uav2_on_course(850.0));
        assert!(
            told.contains("uav2 at [2808.5, 624.0, 250.0] course 14.2°") && told.contains("uav1 from the file"),
            "{told}"
        );
    }

    #[test]
    fn only_start_dependent_failures_are_planned_again() {
        let bad = FlyError::Plan(PlanError::Graph(crate::plan::graph::GraphError::Voronoi(
            crate::plan::graph::voronoi::VoronoiError::TooFewSites(2),
        )));
        assert!(!replannable(&bad));
        assert!(!replannable(&FlyError::TooSlow(Duration::from_secs(1))));
        let out = FlyError::Live(LiveError::OutOfBounds { uav: "u".into(), at: Vec3::new(0.0, 0.0, 0.0) });
        assert!(!replannable(&out), "the box does not come to the aircraft");
        let close = FlyError::Live(LiveError::TooClose { uav: "u".into(), obstacle: 3, distance_m: 4.0 });
        assert!(replannable(&close));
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
