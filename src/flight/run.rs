//! `fly`: wait for the UAVs, plan from live telemetry, upload and verify, start them at one
//! moment, follow them to the target, report arrivals.

use super::arrival::{ClosestApproach, Sample};
use super::control::{CommonTime, Decision, SpeedController, TimeEvent, WindEstimator};
use super::limits::{AUTOPILOT_PARAMS, LimitsError};
use super::live::{LiveError, LiveFix, MAX_LEVEL_VZ_MPS, Motion, TrackPoint, course_deg, live_scenario, track_point};
use super::progress::{PlannedPath, ProgressTracker};
use crate::cli::plan::{attach_missions, mission_inputs, plan_doc};
use crate::geometry::Vec3;
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::ids::SystemId;
use crate::link::Gcs;
use crate::mission::build::{MissionError, UavMission, build_missions};
use crate::mission::items::first_nav_item;
use crate::plan::{PlanError, flyable_plan};
use crate::planfile::PlanDoc;
use crate::scenario::{AltitudeFrame, Scenario};
use crate::upload::Command;
use crate::upload::command::ARDUPLANE_MODE_AUTO;
use crate::vehicle::{Position, UploadReport, VehicleHandle, VehicleState};
use futures::future::join_all as futures_join;
use std::time::Duration;
use tokio::time::Instant;

/// ArduPlane's AUTO and GUIDED custom modes (DO_CHANGE_SPEED is only obeyed in these).
const MODE_AUTO: u32 = ARDUPLANE_MODE_AUTO;
const MODE_GUIDED: u32 = 15;
/// GLOBAL_POSITION_INT, VFR_HUD, MISSION_CURRENT, HOME_POSITION message ids.
const MSG_GLOBAL_POSITION_INT: u32 = 33;
const MSG_VFR_HUD: u32 = 74;
const MSG_MISSION_CURRENT: u32 = 42;
const MSG_HOME_POSITION: u32 = 242;
/// Telemetry we ask for while following a flight (ArduPilot streams 1 Hz by default).
const POSITION_INTERVAL: Duration = Duration::from_millis(100);
/// The start must still be this far ahead once every upload verified; otherwise the plan
/// is made again with a longer lead.
const START_MARGIN: Duration = Duration::from_millis(300);
const MAX_ATTEMPTS: usize = 3;
/// Plans made again, each after the aircraft flew on ([`replan_wait_s`]), when none is
/// flyable from where they will be at the start.
const MAX_REPLANS: usize = 3;
/// How far the aircraft fly on before a failed plan is made again, in turn diameters: a
/// turn that could not keep its clearance has the obstacle behind it by then.
const REPLAN_TURN_DIAMETERS: f64 = 1.0;
/// An aircraft whose position has not come for this long (vehicle seconds at the measured
/// clock rate, at least `SILENT_GIVE_UP_MIN_WALL_S` of wall time) is given up on.
const SILENT_GIVE_UP_S: f64 = 60.0;
const SILENT_GIVE_UP_MIN_WALL_S: f64 = 10.0;
/// An aircraft has passed the target once it is this much further than its closest approach.
const PASSED_MARGIN_M: f64 = 5.0;
/// Wall time over which the vehicles' clock rate (SITL speed-up) is measured.
const RATE_WINDOW: Duration = Duration::from_millis(600);
/// Wall time to wait for HOME_POSITION, asking for it every `HOME_ASK_EVERY`.
const HOME_WAIT: Duration = Duration::from_secs(15);
const HOME_ASK_EVERY: Duration = Duration::from_millis(500);
/// Before planning, each aircraft is brought to its planned airspeed (so that the motion
/// the plan is predicted from is the motion it starts with) within this tolerance, waiting
/// at most `SPEED_SETTLE_S` vehicle seconds.
const SPEED_TOLERANCE_MPS: f64 = 1.0;
const SPEED_SETTLE_S: f64 = 20.0;
/// An aircraft whose earliest possible arrival is later than the common time by more than
/// this is reported (and, with `move_time`, the common time moves); seconds.
const CONTROL_TIME_TOL_S: f64 = 0.3;
/// How long an aircraft must have flown level before it is planned from, vehicle seconds.
const LEVEL_WINDOW_S: f64 = 5.0;
/// Wall time for a mode change to show in the heartbeat.
const MODE_CONFIRM: Duration = Duration::from_secs(5);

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
    Upload(String),
    #[error("uploads took longer than the lead time {MAX_ATTEMPTS} times (last lead {0:?}); use a longer --lead")]
    TooSlow(Duration),
    #[error("start failed: {0}")]
    Start(String),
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
/// daemon's flight status).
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
    Uploaded(String, Result<UploadReport, String>),
    Progress(Vec<UavProgress>),
    /// The flow entered a stage.
    Stage(FlyStage),
    /// The plan about to be uploaded (with its missions); again for each new plan.
    Planned(Box<PlanDoc>),
}

/// What a position sample says of a vehicle's position and course.
pub fn fix_of(p: &Position) -> LiveFix {
    LiveFix {
        lat_deg: p.lat_deg,
        lon_deg: p.lon_deg,
        alt_amsl_m: p.alt_amsl_m,
        vel_ned_mps: [p.vel_ned_m_s[0] as f64, p.vel_ned_m_s[1] as f64, p.vel_ned_m_s[2] as f64],
        heading_deg: p.heading_deg.map(f64::from),
    }
}

/// The vehicle's recent track in the mission frame.
fn track_of(enu: &EnuFrame, s: &VehicleState) -> Vec<TrackPoint> {
    s.track.iter().map(|p| track_point(enu, &fix_of(p), p.time_boot_ms as f64 / 1e3)).collect()
}

/// Vehicle time (s since boot) now, from its latest position sample and the clock rate.
fn vehicle_now(s: &VehicleState, rate: f64, at: std::time::Instant) -> Option<f64> {
    let p = s.position.as_ref()?;
    Some(p.time_boot_ms as f64 / 1e3 + rate * at.saturating_duration_since(p.received).as_secs_f64())
}

async fn wait_until(h: &VehicleHandle, deadline: Instant, ok: impl Fn(&VehicleState) -> bool) -> bool {
    let mut rx = h.state();
    loop {
        if ok(&rx.borrow_and_update()) {
            return true;
        }
        match tokio::time::timeout_at(deadline, rx.changed()).await {
            Ok(Ok(())) => continue,
            _ => return ok(&rx.borrow()),
        }
    }
}

/// Vehicle seconds per wall second, from two position samples `RATE_WINDOW` apart.
async fn clock_rate(h: &VehicleHandle) -> Option<f64> {
    let first = h.state().borrow().position?;
    tokio::time::sleep(RATE_WINDOW).await;
    let second = h.state().borrow().position?;
    let wall = second.received.saturating_duration_since(first.received).as_secs_f64();
    let boot = (second.time_boot_ms as f64 - first.time_boot_ms as f64) / 1e3;
    (wall > 0.2 && boot > 0.0).then(|| boot / wall)
}

/// What a vehicle lacks to be planned from: airborne with a 3D fix
/// ([`VehicleState::not_ready`]), in level flight for [`LEVEL_WINDOW_S`] (the start is
/// predicted at its height, and an aircraft levelling off after its take-off is level
/// for an instant only), and inside the mission's box.
fn not_ready(s: &VehicleState, enu: &EnuFrame, bounds: &crate::scenario::Bounds) -> Option<String> {
    if let Some(why) = s.not_ready() {
        return Some(why);
    }
    let Some(last) = s.track.back() else {
        return Some("no position with a GPS fix yet".into());
    };
    let window: Vec<&Position> = s
        .track
        .iter()
        .filter(|p| last.time_boot_ms.saturating_sub(p.time_boot_ms) as f64 <= LEVEL_WINDOW_S * 1e3)
        .collect();
    if let Some(p) = window.iter().find(|p| (p.vel_ned_m_s[2] as f64).abs() > MAX_LEVEL_VZ_MPS) {
        let vz = -p.vel_ned_m_s[2] as f64;
        return Some(format!(
            "not in level flight ({} at {:.1} m/s)",
            if vz > 0.0 { "climbing" } else { "descending" },
            vz.abs()
        ));
    }
    let span = (last.time_boot_ms - window[0].time_boot_ms) as f64 / 1e3;
    if span < 0.9 * LEVEL_WINDOW_S {
        return Some(format!("level for {span:.1} s only (needs {LEVEL_WINDOW_S} s)"));
    }
    let q = enu.to_enu(Geodetic::new(last.lat_deg, last.lon_deg, last.alt_amsl_m));
    if !bounds.contains(q) {
        return Some(format!(
            "outside the mission bounds at [{:.0}, {:.0}, {:.0}] (ENU, box {:?} .. {:?})",
            q.x,
            q.y,
            q.z,
            <[f64; 3]>::from(bounds.min),
            <[f64; 3]>::from(bounds.max)
        ));
    }
    None
}

/// The scenario from the aircraft's predicted starts, and its plan.
fn plan_live(
    scenario: &Scenario,
    starts: &[Option<(Vec3, Option<f64>)>],
    k: usize,
) -> Result<(Scenario, crate::plan::FlyablePlan), FlyError> {
    let live = live_scenario(scenario, starts)?;
    let plan = flyable_plan(&live, k)?;
    Ok((live, plan))
}

/// Whether a failed plan from the live states may succeed once the aircraft flew on: what
/// depends on where they are (clearance of the first turns, reachability, a feasible common
/// time), not on the file (its limits, Qhull).
fn replannable(e: &FlyError) -> bool {
    use crate::plan::rendezvous::RendezvousError as R;
    match e {
        FlyError::Live(LiveError::TooClose { .. }) => true,
        FlyError::Plan(p) => match p {
            PlanError::Graph(g) => !matches!(g, crate::plan::graph::GraphError::Voronoi(_)),
            PlanError::Rendezvous(r) => matches!(r, R::NoFlyableCandidate { .. } | R::Infeasible { .. }),
            PlanError::Invalid { .. } | PlanError::ClimbLimit { .. } | PlanError::NoFlyablePath { .. } => true,
        },
        _ => false,
    }
}

/// Vehicle seconds the aircraft fly on before a failed plan is made again: the slowest
/// to fly [`REPLAN_TURN_DIAMETERS`] of its flat turn (at least 5 s).
fn replan_wait_s(scenario: &Scenario) -> f64 {
    scenario
        .uavs
        .iter()
        .filter_map(|u| {
            let v = u.aircraft.airspeed_mps;
            let r = crate::plan::flyable::envelope::flat_turn_radius(&u.aircraft, v).ok()?;
            Some(REPLAN_TURN_DIAMETERS * 2.0 * r / v)
        })
        .fold(5.0, f64::max)
}

/// Where each aircraft was predicted to start, for messages: "uav1 at [x, y, z] course c°".
fn describe_starts(scenario: &Scenario, starts: &[Option<(Vec3, Option<f64>)>]) -> String {
    scenario
        .uavs
        .iter()
        .zip(starts)
        .map(|(u, s)| match s {
            Some((p, c)) => format!(
                "{} at [{:.1}, {:.1}, {:.1}] course {}",
                u.id,
                p.x,
                p.y,
                p.z,
                c.map_or("unknown".to_string(), |c| format!("{c:.1}°"))
            ),
            None => format!("{} from the file", u.id),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Each UAV's "name (sysid N)" for messages.
fn who(scenario: &Scenario, i: usize) -> String {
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
    // 1. Every UAV's heartbeat.
    let found = futures_join(scenario.uavs.iter().map(|u| gcs.vehicle(u.sysid, opts.wait))).await;
    let mut handles = Vec::new();
    let mut missing = Vec::new();
    for (i, r) in found.into_iter().enumerate() {
        match r {
            Ok(h) => handles.push(h),
            Err(_) => missing.push(who(scenario, i)),
        }
    }
    if !missing.is_empty() {
        return Err(FlyError::Missing { missing: missing.join(", "), waited: opts.wait });
    }
    events(FlyEvent::Info(format!("{} UAVs heard", handles.len())));

    // 2. Telemetry rates (ArduPilot streams about 1 Hz by default); failures only cost
    // precision.
    for h in &handles {
        for (id, every) in [
            (MSG_GLOBAL_POSITION_INT, POSITION_INTERVAL),
            (MSG_VFR_HUD, Duration::from_millis(250)),
            (MSG_MISSION_CURRENT, Duration::from_millis(500)),
        ] {
            if let Err(e) = h.set_message_interval(id, every).await {
                tracing::warn!(system = %h.system, "message interval {id}: {e}");
            }
        }
    }

    // 3. Airborne with a GPS fix and a home, within the wait.
    let deadline = Instant::now() + opts.wait;
    let enu = EnuFrame::new(Geodetic::new(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt_m));
    let ready = futures_join(
        handles.iter().map(|h| wait_until(h, deadline, |s| not_ready(s, &enu, &scenario.bounds).is_none())),
    )
    .await;
    let not_ready: Vec<String> = ready
        .iter()
        .enumerate()
        .filter(|(_, ok)| !**ok)
        .map(|(i, _)| {
            let why = not_ready(&handles[i].state().borrow(), &enu, &scenario.bounds);
            format!("{}: {}", who(scenario, i), why.unwrap_or_else(|| "no position yet".into()))
        })
        .collect();
    if !not_ready.is_empty() {
        return Err(FlyError::NotReady { details: not_ready.join("; "), waited: opts.wait });
    }
    // HOME_POSITION is sent once when home is set and on request: ask again every
    // HOME_ASK_EVERY (the answer, or the request, may be lost) until HOME_WAIT.
    let home_deadline = Instant::now() + HOME_WAIT;
    let homes = futures_join(handles.iter().map(|h| async move {
        while h.state().borrow().home.is_none() && Instant::now() < home_deadline {
            if let Err(e) = h.command(Command::request_message(MSG_HOME_POSITION)).await {
                tracing::warn!(system = %h.system, "asking for HOME_POSITION: {e}");
            }
            let next = (Instant::now() + HOME_ASK_EVERY).min(home_deadline);
            wait_until(h, next, |s| s.home.is_some()).await;
        }
        h.state().borrow().home.is_some()
    }))
    .await;
    if scenario.altitude_frame == AltitudeFrame::Relative
        && let Some(i) = homes.iter().position(|ok| !ok)
    {
        return Err(FlyError::NoHome { uav: who(scenario, i), waited: HOME_WAIT });
    }

    // 4. The aircraft's own limits, the stricter of them and the file's.
    let params = futures_join(handles.iter().map(|h| h.read_params(AUTOPILOT_PARAMS))).await;
    let mut limited = scenario.clone();
    let mut limit_docs = Vec::with_capacity(handles.len());
    for (i, r) in params.into_iter().enumerate() {
        let values = match r {
            Ok(rep) => {
                if !rep.missing.is_empty() {
                    events(FlyEvent::Info(format!(
                        "{}: autopilot did not report {} (the mission file's limits apply)",
                        scenario.uavs[i].id,
                        rep.missing.join(", ")
                    )));
                }
                rep.values
            }
            Err(e) => {
                events(FlyEvent::Info(format!(
                    "{}: reading parameters failed ({e}); the mission file's limits apply",
                    scenario.uavs[i].id
                )));
                Default::default()
            }
        };
        let u = &mut limited.uavs[i];
        let (a, docs) = super::limits::apply(&u.id, &u.aircraft, &values)?;
        u.aircraft = a;
        limit_docs.push(docs);
    }
    let scenario = &limited;

    let rates: Vec<f64> = futures_join(handles.iter().map(clock_rate)).await.into_iter().flatten().collect();
    let rate = if rates.is_empty() {
        1.0
    } else {
        let mut r = rates;
        r.sort_by(f64::total_cmp);
        r[r.len() / 2]
    };
    if (rate - 1.0).abs() > 0.05 {
        events(FlyEvent::Info(format!("vehicle clocks run {rate:.2}x wall time (SITL speed-up)")));
    }

    // 5. Fly the planned airspeed before planning, so the motion the start is predicted
    // from is the motion the aircraft starts with.
    settle_airspeeds(scenario, &handles, rate, &mut events).await;

    // 6. Plan, build, upload; again with a longer lead if the uploads outlast it.
    let mut lead = opts.lead;
    let mut attempt = 0;
    let mut replans = 0;
    let (doc, missions, uploads, start_boot) = loop {
        attempt += 1;
        events(FlyEvent::Stage(FlyStage::Planning));
        let now = std::time::Instant::now();
        // Each vehicle starts when its own clock reaches its start time, so the prediction
        // (made on that clock) holds however the wall-to-vehicle rate drifts.
        let start_boot: Vec<f64> = handles
            .iter()
            .map(|h| vehicle_now(&h.state().borrow(), rate, now).unwrap_or(0.0) + rate * lead.as_secs_f64())
            .collect();
        let mut starts = Vec::with_capacity(handles.len());
        for (i, (h, &t0)) in handles.iter().zip(&start_boot).enumerate() {
            let s = h.state().borrow().clone();
            let Some(motion) = Motion::fit(&track_of(&enu, &s)) else {
                starts.push(None);
                continue;
            };
            // At the start command the aircraft is where its motion takes it; from there it
            // flies straight to the start waypoint, `lead_in_s` ahead on its course.
            let (p0, v0) = motion.at(t0);
            let course = course_deg(v0, s.position.and_then(|p| p.heading_deg).map(f64::from));
            if attempt == 1 {
                let how = match motion {
                    Motion::Straight { .. } => "flying straight".to_string(),
                    Motion::Circling { radius, omega, .. } => format!(
                        "circling ({:.0} m radius, {})",
                        radius,
                        if omega > 0.0 { "counter-clockwise" } else { "clockwise" }
                    ),
                };
                events(FlyEvent::Info(format!("{}: {how}", scenario.uavs[i].id)));
            }
            starts.push(Some((p0 + v0 * opts.lead_in_s, course)));
        }
        // Where an aircraft will be at the start decides what is flyable: heading past an
        // obstacle, no smoothed turn may keep its clearance. That passes as it flies on, so
        // a failed plan is made again a little later, as an operator would.
        let (live, plan) = match plan_live(scenario, &starts, opts.k) {
            Ok(x) => x,
            Err(e) if replans < MAX_REPLANS && replannable(&e) => {
                replans += 1;
                let wait_s = replan_wait_s(scenario);
                events(FlyEvent::Info(format!(
                    "no flyable plan from the live states ({}): {e}; planning again {wait_s:.0} s (vehicle time) later",
                    describe_starts(scenario, &starts)
                )));
                tokio::time::sleep(Duration::from_secs_f64(wait_s / rate)).await;
                attempt -= 1;
                continue;
            }
            Err(e) => {
                return Err(FlyError::LivePlan {
                    starts: describe_starts(scenario, &starts),
                    replans,
                    source: Box::new(e),
                });
            }
        };
        let homes: Vec<(String, Geodetic)> = live
            .uavs
            .iter()
            .zip(&handles)
            .filter_map(|(u, h)| {
                h.state()
                    .borrow()
                    .home
                    .as_ref()
                    .map(|hm| (u.id.clone(), Geodetic::new(hm.lat_deg, hm.lon_deg, hm.alt_amsl_m)))
            })
            .collect();
        let mut inputs = mission_inputs(&live, &plan, &homes);
        for i in &mut inputs {
            i.start_waypoint = true;
        }
        let missions = build_missions(&live, &inputs)?;
        let mut doc = plan_doc(&live, &plan);
        attach_missions(&mut doc, &missions);
        for (u, docs) in doc.uavs.iter_mut().zip(&limit_docs) {
            u.limits = docs.clone();
        }
        events(FlyEvent::Planned(Box::new(doc.clone())));
        events(FlyEvent::Stage(FlyStage::Uploading));
        events(FlyEvent::Info(format!(
            "planned from live states: arrival {:.1} s after the start; uploading",
            missions.first().map_or(0.0, |m| m.arrival_time_s)
        )));
        let jobs: Vec<(SystemId, Vec<_>)> =
            live.uavs.iter().zip(&missions).map(|(u, m)| (u.sysid, m.items.clone())).collect();
        let results = gcs.upload_all(jobs, opts.wait).await;
        let mut failed = Vec::new();
        let mut uploads = Vec::new();
        for (u, (_, r)) in live.uavs.iter().zip(results) {
            match r {
                Ok(rep) => {
                    events(FlyEvent::Uploaded(u.id.clone(), Ok(rep.clone())));
                    uploads.push(rep);
                }
                Err(e) => {
                    events(FlyEvent::Uploaded(u.id.clone(), Err(e.to_string())));
                    failed.push(format!("{}: {e}", u.id));
                }
            }
        }
        if !failed.is_empty() {
            return Err(FlyError::Upload(failed.join("; ")));
        }
        let now = std::time::Instant::now();
        let in_time = handles.iter().zip(&start_boot).all(|(h, &t0)| {
            vehicle_now(&h.state().borrow(), rate, now).is_none_or(|t| t + rate * START_MARGIN.as_secs_f64() <= t0)
        });
        if in_time {
            break (doc, missions, uploads, start_boot);
        }
        if attempt >= MAX_ATTEMPTS {
            return Err(FlyError::TooSlow(lead));
        }
        lead *= 2;
        events(FlyEvent::Info(format!("uploads outlasted the lead; planning again with a {lead:?} lead")));
    };

    events(FlyEvent::Stage(FlyStage::Starting));
    // 7. The common start: each vehicle when its clock reaches the planned start, on its
    // first NAV item (the start waypoint).
    let firsts: Vec<u16> = missions.iter().map(|m| first_nav_item(&m.items).unwrap_or(1)).collect();
    let delays: Vec<f64> = scenario
        .uavs
        .iter()
        .map(|u| opts.start_delays.iter().filter(|(id, _)| *id == u.id).map(|(_, d)| *d).sum())
        .collect();
    let started = futures_join(handles.iter().zip(&start_boot).zip(&firsts).zip(&delays).map(
        |(((h, &t0), &first), &delay)| async move {
            let t0 = t0 + delay;
            // Out of AUTO, the index can be set ahead of time (it only moves the mission's
            // resume point); the mode change is the start.
            let in_auto = h.state().borrow().custom_mode == MODE_AUTO;
            if !in_auto {
                h.set_current(first, first).await.map_err(|e| format!("set current item {first}: {e}"))?;
            }
            loop {
                let t = vehicle_now(&h.state().borrow(), rate, std::time::Instant::now()).unwrap_or(f64::INFINITY);
                if t >= t0 {
                    break;
                }
                let wait = ((t0 - t) / rate).clamp(0.0005, 0.05);
                tokio::time::sleep(Duration::from_secs_f64(wait)).await;
            }
            start_one(h, first, in_auto).await
        },
    ))
    .await;
    let start_wall = std::time::Instant::now();
    let errors: Vec<String> = started
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.as_ref().err().map(|e| format!("{}: {e}", who(scenario, i))))
        .collect();
    if !errors.is_empty() {
        return Err(FlyError::Start(errors.join("; ")));
    }
    events(FlyEvent::Info("all UAVs started".to_string()));
    events(FlyEvent::Stage(FlyStage::Flying));

    // 8. Follow to the target.
    let planned = missions.first().map_or(0.0, |m| m.arrival_time_s);
    // Times are counted from the plan's start point, lead_in_s after the start command.
    let plan_start: Vec<f64> = start_boot.iter().map(|t| t + opts.lead_in_s).collect();
    let (outcomes, common, control_events) =
        follow(scenario, &enu, &handles, &missions, rate, &plan_start, start_wall, planned, opts, &mut events).await;
    let mut uavs = Vec::new();
    let mut late = Vec::new();
    for (i, ((u, up), o)) in scenario.uavs.iter().zip(uploads).zip(outcomes).enumerate() {
        let (arrival, closest) = (o.arrival_s, o.closest_m);
        if arrival.is_none() {
            let s = handles[i].state().borrow().clone();
            let closest = closest.map_or("none".to_string(), |d| format!("{d:.0} m"));
            let item = s.mission.map_or(0, |m| m.current);
            late.push(if o.silent {
                format!(
                    "{}: no position for {SILENT_GIVE_UP_S:.0} s (vehicle time) before it passed the target (closest approach {closest}, at item {item} of {})",
                    who(scenario, i),
                    missions[i].items.len()
                )
            } else {
                format!(
                    "{}: not past the target {:.0} s (vehicle time) after the common time {:.1} s (closest approach {closest}, at item {item} of {})",
                    who(scenario, i),
                    opts.late_after_s,
                    common.target_s,
                    missions[i].items.len()
                )
            });
        }
        uavs.push(UavOutcome {
            id: u.id.clone(),
            sysid: u.sysid.0,
            upload: Some(up),
            arrival_s: arrival,
            closest_m: closest,
            planned_arrival_s: planned,
            commanded_airspeeds: o.commands,
            refused_commands: o.refused,
            wind_mps: o.wind,
        });
    }
    let times: Vec<f64> = uavs.iter().filter_map(|u| u.arrival_s).collect();
    let spread = (times.len() == uavs.len() && !times.is_empty())
        .then(|| times.iter().cloned().fold(f64::MIN, f64::max) - times.iter().cloned().fold(f64::MAX, f64::min));
    let report = FlyReport {
        plan: doc,
        uavs,
        planned_arrival_s: planned,
        spread_s: spread,
        clock_rate: rate,
        control: scenario.control.enabled && opts.control,
        target_arrival_s: common.target_s,
        control_events,
    };
    if !late.is_empty() {
        events(FlyEvent::Info(format!("not arrived: {}", late.join("; "))));
        return Err(FlyError::NotArrived { late: late.join("; "), report: Box::new(report) });
    }
    Ok(report)
}

/// Bring every aircraft that obeys DO_CHANGE_SPEED now (AUTO or GUIDED) to its planned
/// airspeed and wait, up to `SPEED_SETTLE_S` of vehicle time, until VFR_HUD shows it.
/// Best effort: the mission's own DO_CHANGE_SPEED sets it at the start point anyway.
async fn settle_airspeeds(
    scenario: &Scenario,
    handles: &[VehicleHandle],
    rate: f64,
    events: &mut impl FnMut(FlyEvent),
) {
    let settle = Duration::from_secs_f64(SPEED_SETTLE_S / rate.max(1e-3));
    let results = futures_join(handles.iter().zip(&scenario.uavs).map(|(h, u)| async move {
        let want = u.aircraft.airspeed_mps;
        let s = h.state().borrow().clone();
        let near = |s: &VehicleState| s.airspeed_m_s.is_some_and(|v| (v as f64 - want).abs() <= SPEED_TOLERANCE_MPS);
        if near(&s) {
            return None;
        }
        if s.custom_mode != MODE_AUTO && s.custom_mode != MODE_GUIDED {
            return Some(format!("{}: not in AUTO or GUIDED, its airspeed is set at the start point", u.id));
        }
        if let Err(e) = h.command(Command::change_speed(0, want as f32)).await {
            return Some(format!("{}: DO_CHANGE_SPEED {want:.1} m/s: {e}", u.id));
        }
        if !wait_until(h, Instant::now() + settle, near).await {
            let now = h.state().borrow().airspeed_m_s;
            return Some(format!(
                "{}: airspeed {} m/s, not yet {want:.1} m/s after {SPEED_SETTLE_S} s",
                u.id,
                now.map_or("unknown".to_string(), |v| format!("{v:.1}"))
            ));
        }
        None
    }))
    .await;
    for r in results.into_iter().flatten() {
        events(FlyEvent::Info(r));
    }
}

/// Start one aircraft on its new mission at its first NAV item `first`. In AUTO,
/// ArduPlane ignores MISSION_START and only a new current item restarts the mission (sent
/// once: an accepted one is never repeated, each restarts the mission). Out of AUTO the
/// item was set beforehand and the switch to AUTO resumes there.
async fn start_one(h: &VehicleHandle, first: u16, in_auto: bool) -> Result<(), String> {
    if in_auto {
        h.set_current(first, first).await.map_err(|e| format!("set current item {first}: {e}"))?;
        return Ok(());
    }
    h.set_mode_auto().await.map_err(|e| format!("set mode AUTO: {e}"))?;
    let deadline = Instant::now() + MODE_CONFIRM;
    if !wait_until(h, deadline, |s| s.custom_mode == MODE_AUTO).await {
        let mode = h.state().borrow().custom_mode;
        return Err(format!(
            "mode change to AUTO accepted, but the heartbeat still says mode {mode} after {MODE_CONFIRM:?}"
        ));
    }
    // The item was confirmed as `first` before the switch; from there the mission only
    // moves on (at speed-up, past several items before a report arrives).
    if !wait_until(h, deadline, |s| s.mission.is_some_and(|m| m.current >= first)).await {
        let cur = h.state().borrow().mission.map(|m| m.current);
        return Err(format!(
            "in AUTO, but MISSION_CURRENT says {} instead of item {first} after {MODE_CONFIRM:?}",
            cur.map_or("nothing".to_string(), |c| c.to_string())
        ));
    }
    Ok(())
}

/// Which polyline vertex each mission item flies to: the k-th NAV_WAYPOINT after home is
/// polyline vertex k; the item after the target (loiter or RTL) is past the end.
fn vertex_of_seq(m: &UavMission) -> Vec<Option<usize>> {
    let mut k = 0;
    m.items
        .iter()
        .map(|it| {
            if it.seq == 0 || !crate::mission::items::cmd::is_nav(it.command) {
                None
            } else if it.command == crate::mission::items::cmd::NAV_WAYPOINT && k < m.polyline.len() {
                k += 1;
                Some(k - 1)
            } else {
                Some(m.polyline.len())
            }
        })
        .collect()
}

/// Whether an aircraft flying to polyline vertex `to_vertex` (of `vertices`) is under
/// speed control: from the start point (vertex 0) on, through the last leg, until it flies
/// past the target. The last leg is often most of the flight (a path with few corners),
/// so it is controlled too; the controller itself stops `stop_before_s` before the common
/// time, where a small error would need a large speed change.
fn controlled(to_vertex: Option<usize>, vertices: usize) -> bool {
    to_vertex.is_some_and(|v| v >= 1 && v < vertices)
}

/// What `follow` found for one aircraft.
#[derive(Debug, Clone, Default)]
struct Followed {
    arrival_s: Option<f64>,
    closest_m: Option<f64>,
    commands: Vec<(f64, f64)>,
    wind: Option<[f64; 2]>,
    refused: u32,
    /// Given up on because its position stopped coming, not because it was late.
    silent: bool,
}

/// Per-aircraft state of the follow loop.
struct Follower {
    approach: ClosestApproach,
    progress: ProgressTracker,
    wind: WindEstimator,
    control: SpeedController,
    vertex_of_seq: Vec<Option<usize>>,
    last_boot: u32,
    /// Plan time of the latest sample.
    t_s: f64,
    decision: Option<Decision>,
    pending: bool,
    done: Option<(Option<f64>, Option<f64>)>,
    refused: u32,
    /// When its latest position sample came (wall clock).
    heard_wall: std::time::Instant,
    silent: bool,
}

#[allow(clippy::too_many_arguments)]
async fn follow(
    scenario: &Scenario,
    enu: &EnuFrame,
    handles: &[VehicleHandle],
    missions: &[UavMission],
    rate: f64,
    start_vehicle: &[f64],
    start_wall: std::time::Instant,
    planned: f64,
    opts: &FlyOptions,
    events: &mut impl FnMut(FlyEvent),
) -> (Vec<Followed>, CommonTime, Vec<TimeEvent>) {
    use futures::stream::{FuturesUnordered, StreamExt};
    let n = handles.len();
    let target = scenario.target;
    let settings = scenario.control;
    let control_on = settings.enabled && opts.control;
    let target_seq: Vec<u16> = missions.iter().map(|m| (m.items.len().saturating_sub(2)) as u16).collect();
    let mut f: Vec<Follower> = missions
        .iter()
        .zip(&scenario.uavs)
        .map(|(m, u)| Follower {
            approach: ClosestApproach::new(target),
            progress: ProgressTracker::new(PlannedPath::with_legs(
                m.polyline.clone(),
                &m.leg_flown_m,
                scenario.origin.alt_m,
            )),
            wind: WindEstimator::default(),
            control: SpeedController::new(
                settings,
                u.aircraft.min_airspeed_mps,
                u.aircraft.max_airspeed_mps,
                m.airspeed_mps,
            ),
            vertex_of_seq: vertex_of_seq(m),
            last_boot: 0,
            t_s: 0.0,
            decision: None,
            pending: false,
            done: None,
            refused: 0,
            heard_wall: start_wall,
            silent: false,
        })
        .collect();
    let mut common = CommonTime::new(planned, settings.on_infeasible);
    let mut time_events = Vec::new();
    // Lateness is judged on each vehicle's own clock: a simulator that falls behind its
    // nominal speed-up (a loaded machine) is not late. Only silence is judged on the wall.
    let silent_after = Duration::from_secs_f64((SILENT_GIVE_UP_S / rate.max(1e-3)).max(SILENT_GIVE_UP_MIN_WALL_S));
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    let mut shown = std::time::Instant::now() - Duration::from_secs(10);
    type CommandDone = (usize, f64, f64, Result<crate::upload::CommandReport, crate::upload::MissionError>);
    let mut commands: FuturesUnordered<std::pin::Pin<Box<dyn std::future::Future<Output = CommandDone> + Send>>> =
        FuturesUnordered::new();
    while f.iter().any(|x| x.done.is_none()) {
        tokio::select! {
            _ = tick.tick() => {}
            Some((i, v, t, r)) = commands.next() => {
                let x: &mut Follower = &mut f[i];
                x.pending = false;
                match r {
                    Ok(_) => {
                        x.control.accepted(t, v);
                        tracing::info!(uav = %scenario.uavs[i].id, "airspeed {v:.2} m/s accepted at t+{t:.1} s");
                    }
                    Err(e) => {
                        x.control.failed(t);
                        x.refused += 1;
                        events(FlyEvent::Info(format!("{}: DO_CHANGE_SPEED {v:.2} m/s failed: {e}", scenario.uavs[i].id)));
                    }
                }
                continue;
            }
        }
        let mut windows: Vec<(usize, f64, f64)> = Vec::new();
        for i in 0..n {
            let s = handles[i].state().borrow().clone();
            let x = &mut f[i];
            let to_vertex = s.mission.as_ref().and_then(|m| x.vertex_of_seq.get(m.current as usize).copied().flatten());
            if let Some(p) = s.valid_position()
                && p.time_boot_ms != x.last_boot
            {
                x.last_boot = p.time_boot_ms;
                x.heard_wall = std::time::Instant::now();
                let t_boot = p.time_boot_ms as f64 / 1e3;
                let q = enu.to_enu(Geodetic::new(p.lat_deg, p.lon_deg, p.alt_amsl_m));
                x.approach.push(Sample { t_s: t_boot, p: q });
                x.progress.update(q, to_vertex);
                x.t_s = t_boot - start_vehicle[i];
                let ground = Vec3::new(p.vel_ned_m_s[1] as f64, p.vel_ned_m_s[0] as f64, -p.vel_ned_m_s[2] as f64);
                if let (Some(hdg), Some(eas)) = (p.heading_deg, s.airspeed_m_s) {
                    x.wind.sample(t_boot, ground, hdg as f64, eas as f64, p.alt_amsl_m);
                }
                let active = control_on && controlled(to_vertex, missions[i].polyline.len());
                let d = x.control.decide(
                    x.t_s,
                    x.progress.s(),
                    x.progress.path(),
                    x.wind.wind(t_boot),
                    common.target_s,
                    active,
                );
                if active {
                    windows.push((i, d.earliest_s, d.latest_s));
                }
                if let Some(v) = d.command.filter(|_| !x.pending && x.done.is_none()) {
                    x.pending = true;
                    let h = handles[i].clone();
                    let t = x.t_s;
                    commands
                        .push(Box::pin(async move { (i, v, t, h.command(Command::change_speed(0, v as f32)).await) }));
                }
                x.decision = Some(d);
            }
            let reached = s.last_reached.is_some_and(|r| r >= target_seq[i])
                || s.mission.as_ref().is_some_and(|m| m.current > target_seq[i]);
            if x.done.is_none() {
                if reached && x.approach.passed(PASSED_MARGIN_M) {
                    let b = x.approach.best().expect("samples were seen");
                    x.done = Some((Some(b.t_s - start_vehicle[i]), Some(b.distance_m)));
                } else if x.t_s > common.target_s + opts.late_after_s {
                    x.done = Some((None, x.approach.best().map(|b| b.distance_m)));
                } else if x.heard_wall.elapsed() > silent_after {
                    x.silent = true;
                    x.done = Some((None, x.approach.best().map(|b| b.distance_m)));
                }
            }
        }
        if control_on {
            let ids: Vec<(&str, f64, f64)> =
                windows.iter().map(|&(i, e, l)| (scenario.uavs[i].id.as_str(), e, l)).collect();
            let at = f.iter().map(|x| x.t_s).fold(0.0, f64::max);
            // Within stop_before_s of the common time no command is sent any more: a move
            // then would change nothing but the report.
            let open = common.target_s - at > settings.stop_before_s;
            if open && let Some(ev) = common.update(at, &ids, CONTROL_TIME_TOL_S) {
                events(FlyEvent::Info(ev.message.clone()));
                tracing::warn!("{}", ev.message);
                time_events.push(ev);
            }
        }
        if shown.elapsed() >= Duration::from_millis(200) || f.iter().all(|x| x.done.is_some()) {
            shown = std::time::Instant::now();
            let rows = (0..n)
                .map(|i| {
                    let s = handles[i].state().borrow().clone();
                    let x = &f[i];
                    let now_v = vehicle_now(&s, rate, std::time::Instant::now()).unwrap_or(start_vehicle[i]);
                    let w = x.wind.wind(now_v);
                    UavProgress {
                        id: scenario.uavs[i].id.clone(),
                        current: s.mission.as_ref().map_or(0, |m| m.current),
                        total: missions[i].items.len() as u16,
                        distance_to_target_m: s
                            .valid_position()
                            .map(|p| {
                                enu.to_enu(Geodetic::new(p.lat_deg, p.lon_deg, p.alt_amsl_m)).metric_distance(&target)
                            })
                            .unwrap_or(f64::NAN),
                        elapsed_s: now_v - start_vehicle[i],
                        arrived_s: x.done.and_then(|d| d.0),
                        predicted_arrival_s: x.decision.map(|d| d.predicted_arrival_s),
                        target_arrival_s: common.target_s,
                        commanded_airspeed_mps: x.control.commanded(),
                        wind_mps: [w.x, w.y],
                    }
                })
                .collect();
            events(FlyEvent::Progress(rows));
        }
    }
    let out = f
        .into_iter()
        .map(|x| {
            let (arrival_s, closest_m) = x.done.unwrap_or((None, None));
            let w = x.wind.wind(f64::INFINITY);
            Followed {
                arrival_s,
                closest_m,
                commands: x.control.history.clone(),
                wind: Some([w.x, w.y]),
                refused: x.refused,
                silent: x.silent,
            }
        })
        .collect();
    (out, common, time_events)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!(!replannable(&FlyError::Upload("x".into())));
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
