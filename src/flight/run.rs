//! `fly`: wait for the UAVs, plan from live telemetry, upload and verify, start them at one
//! moment, follow them to the target, report arrivals.

use super::arrival::{ClosestApproach, Sample};
use super::live::{LiveError, LiveFix, live_scenario, predict};
use crate::cli::plan::{attach_missions, mission_inputs, plan_doc};
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::ids::SystemId;
use crate::link::Gcs;
use crate::mission::build::{MissionError, UavMission, build_missions};
use crate::plan::{PlanError, flyable_plan};
use crate::planfile::PlanDoc;
use crate::scenario::Scenario;
use crate::upload::Command;
use crate::vehicle::{UploadReport, VehicleHandle, VehicleState};
use futures::future::join_all as futures_join;
use std::time::Duration;
use tokio::time::Instant;

/// ArduPlane's AUTO custom mode.
const MODE_AUTO: u32 = 10;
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
/// An aircraft has passed the target once it is this much further than its closest approach.
const PASSED_MARGIN_M: f64 = 5.0;
/// Wall time over which the vehicles' clock rate (SITL speed-up) is measured.
const RATE_WINDOW: Duration = Duration::from_millis(600);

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
}

impl Default for FlyOptions {
    fn default() -> Self {
        FlyOptions {
            wait: Duration::from_secs(60),
            lead: Duration::from_secs(4),
            k: 5,
            late_after_s: 60.0,
            lead_in_s: 3.0,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    #[error("no heartbeat within {waited:?} from: {missing}")]
    Missing { missing: String, waited: Duration },
    #[error(transparent)]
    Live(#[from] LiveError),
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    Mission(#[from] MissionError),
    #[error("upload failed: {0}")]
    Upload(String),
    #[error("uploads took longer than the lead time {MAX_ATTEMPTS} times (last lead {0:?}); use a longer --lead")]
    TooSlow(Duration),
    #[error("start failed: {0}")]
    Start(String),
    #[error("did not arrive: {0}")]
    NotArrived(String),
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
}

/// Progress events for the caller to show.
#[derive(Debug, Clone)]
pub enum FlyEvent {
    Info(String),
    Uploaded(String, Result<UploadReport, String>),
    Progress(Vec<UavProgress>),
}

fn fix_of(s: &VehicleState) -> Option<LiveFix> {
    let p = s.valid_position()?;
    Some(LiveFix {
        lat_deg: p.lat_deg,
        lon_deg: p.lon_deg,
        alt_amsl_m: p.alt_amsl_m,
        vel_ned_mps: [p.vel_ned_m_s[0] as f64, p.vel_ned_m_s[1] as f64, p.vel_ned_m_s[2] as f64],
        heading_deg: p.heading_deg.map(f64::from),
    })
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

/// Fly `scenario` with the vehicles on `gcs`. `events` receives progress to display.
pub async fn fly(
    gcs: &Gcs,
    scenario: &Scenario,
    opts: &FlyOptions,
    mut events: impl FnMut(FlyEvent),
) -> Result<FlyReport, FlyError> {
    // 1. Every UAV's heartbeat.
    let found = futures_join(scenario.uavs.iter().map(|u| gcs.vehicle(u.sysid, opts.wait))).await;
    let mut handles = Vec::new();
    let mut missing = Vec::new();
    for (u, r) in scenario.uavs.iter().zip(found) {
        match r {
            Ok(h) => handles.push(h),
            Err(_) => missing.push(format!("{} (sysid {})", u.id, u.sysid)),
        }
    }
    if !missing.is_empty() {
        return Err(FlyError::Missing { missing: missing.join(", "), waited: opts.wait });
    }
    events(FlyEvent::Info(format!("{} UAVs heard", handles.len())));

    // 2. Telemetry rates and home; failures only cost precision.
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

    // 3. GPS fix, position and home, within the wait.
    let deadline = Instant::now() + opts.wait;
    let ready = futures_join(handles.iter().map(|h| async move {
        if !wait_until(h, deadline, |s| s.has_3d_fix() && s.valid_position().is_some()).await {
            return false;
        }
        if h.state().borrow().home.is_none() {
            let _ = h.command(Command::request_message(MSG_HOME_POSITION)).await;
            let _ = wait_until(h, Instant::now() + Duration::from_secs(3), |s| s.home.is_some()).await;
        }
        true
    }))
    .await;
    for (u, ok) in scenario.uavs.iter().zip(&ready) {
        if !ok {
            events(FlyEvent::Info(format!(
                "{}: no GPS 3D fix within {:?}; planning from the mission file's position",
                u.id, opts.wait
            )));
        }
    }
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

    // 4. Plan, build, upload; again with a longer lead if the uploads outlast it.
    let enu = EnuFrame::new(Geodetic::new(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt_m));
    let mut lead = opts.lead;
    let mut attempt = 0;
    let (doc, missions, uploads, start_boot) = loop {
        attempt += 1;
        let now = std::time::Instant::now();
        // Each vehicle starts when its own clock reaches its start time, so the prediction
        // (made on that clock) holds however the wall-to-vehicle rate drifts.
        let start_boot: Vec<f64> = handles
            .iter()
            .map(|h| vehicle_now(&h.state().borrow(), rate, now).unwrap_or(0.0) + rate * lead.as_secs_f64())
            .collect();
        let starts: Vec<_> = handles
            .iter()
            .zip(&ready)
            .zip(&start_boot)
            .map(|((h, ok), &t0)| {
                let s = h.state().borrow().clone();
                let fix = if *ok { fix_of(&s) } else { None }?;
                let sample_t = s.position.as_ref()?.time_boot_ms as f64 / 1e3;
                Some(predict(&enu, &fix, t0 + opts.lead_in_s - sample_t))
            })
            .collect();
        let live = live_scenario(scenario, &starts)?;
        let plan = flyable_plan(&live, opts.k)?;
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

    // 5. Arm now, so that the start itself is one command per vehicle.
    let armed = futures_join(handles.iter().map(|h| async move {
        if h.state().borrow().armed { Ok(()) } else { h.arm(true).await.map(|_| ()).map_err(|e| format!("arm: {e}")) }
    }))
    .await;
    let errors: Vec<String> = scenario
        .uavs
        .iter()
        .zip(&armed)
        .filter_map(|(u, r)| r.as_ref().err().map(|e| format!("{}: {e}", u.id)))
        .collect();
    if !errors.is_empty() {
        return Err(FlyError::Start(errors.join("; ")));
    }

    // 6. The common start: each vehicle when its clock reaches the planned start.
    let started = futures_join(handles.iter().zip(&start_boot).map(|(h, &t0)| async move {
        loop {
            let t = vehicle_now(&h.state().borrow(), rate, std::time::Instant::now()).unwrap_or(f64::INFINITY);
            if t >= t0 {
                break;
            }
            let wait = ((t0 - t) / rate).clamp(0.0005, 0.05);
            tokio::time::sleep(Duration::from_secs_f64(wait)).await;
        }
        start_one(h).await
    }))
    .await;
    let start_wall = std::time::Instant::now();
    let errors: Vec<String> = scenario
        .uavs
        .iter()
        .zip(&started)
        .filter_map(|(u, r)| r.as_ref().err().map(|e| format!("{}: {e}", u.id)))
        .collect();
    if !errors.is_empty() {
        return Err(FlyError::Start(errors.join("; ")));
    }
    events(FlyEvent::Info("all UAVs started".to_string()));

    // 7. Follow to the target.
    let planned = missions.first().map_or(0.0, |m| m.arrival_time_s);
    // Times are counted from the plan's start point, lead_in_s after the start command.
    let plan_start: Vec<f64> = start_boot.iter().map(|t| t + opts.lead_in_s).collect();
    let outcomes =
        follow(scenario, &enu, &handles, &missions, rate, &plan_start, start_wall, planned, opts, &mut events).await;
    let mut uavs = Vec::new();
    let mut late = Vec::new();
    for ((u, up), (arrival, closest)) in scenario.uavs.iter().zip(uploads).zip(outcomes) {
        if arrival.is_none() {
            late.push(u.id.clone());
        }
        uavs.push(UavOutcome {
            id: u.id.clone(),
            sysid: u.sysid.0,
            upload: Some(up),
            arrival_s: arrival,
            closest_m: closest,
            planned_arrival_s: planned,
        });
    }
    let times: Vec<f64> = uavs.iter().filter_map(|u| u.arrival_s).collect();
    let spread = (times.len() == uavs.len() && !times.is_empty())
        .then(|| times.iter().cloned().fold(f64::MIN, f64::max) - times.iter().cloned().fold(f64::MAX, f64::min));
    let report = FlyReport { plan: doc, uavs, planned_arrival_s: planned, spread_s: spread, clock_rate: rate };
    if !late.is_empty() {
        events(FlyEvent::Info(format!("not arrived: {}", late.join(", "))));
        return Err(FlyError::NotArrived(late.join(", ")));
    }
    Ok(report)
}

/// Start one aircraft on its new mission: in AUTO, ArduPlane ignores MISSION_START and
/// only a new current item restarts it; otherwise MISSION_START switches it to AUTO.
async fn start_one(h: &VehicleHandle) -> Result<(), String> {
    let mode = h.state().borrow().custom_mode;
    if mode == MODE_AUTO {
        h.set_current(1).await.map_err(|e| format!("set current item: {e}"))?;
    } else {
        h.command(Command::mission_start()).await.map_err(|e| format!("MISSION_START: {e}"))?;
        let in_auto = wait_until(h, Instant::now() + Duration::from_secs(3), |s| s.custom_mode == MODE_AUTO).await;
        if !in_auto {
            h.set_mode_auto().await.map_err(|e| format!("set mode AUTO: {e}"))?;
        }
    }
    Ok(())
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
) -> Vec<(Option<f64>, Option<f64>)> {
    let n = handles.len();
    let target = scenario.target;
    let target_seq: Vec<u16> = missions.iter().map(|m| (m.items.len().saturating_sub(2)) as u16).collect();
    let mut trackers: Vec<ClosestApproach> = (0..n).map(|_| ClosestApproach::new(target)).collect();
    let mut last_boot: Vec<u32> = vec![0; n];
    let mut done: Vec<Option<(Option<f64>, Option<f64>)>> = vec![None; n];
    let give_up_wall = Duration::from_secs_f64((planned + opts.late_after_s) / rate.max(1e-3));
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    let mut shown = std::time::Instant::now() - Duration::from_secs(10);
    while done.iter().any(Option::is_none) {
        tick.tick().await;
        let elapsed_wall = start_wall.elapsed();
        let mut progress = Vec::with_capacity(n);
        for i in 0..n {
            let s = handles[i].state().borrow().clone();
            if let Some(p) = s.valid_position()
                && p.time_boot_ms != last_boot[i]
            {
                last_boot[i] = p.time_boot_ms;
                let q = enu.to_enu(Geodetic::new(p.lat_deg, p.lon_deg, p.alt_amsl_m));
                trackers[i].push(Sample { t_s: p.time_boot_ms as f64 / 1e3, p: q });
            }
            let reached = s.last_reached.is_some_and(|r| r >= target_seq[i])
                || s.mission.as_ref().is_some_and(|m| m.current > target_seq[i]);
            if done[i].is_none() {
                if reached && trackers[i].passed(PASSED_MARGIN_M) {
                    let b = trackers[i].best().expect("samples were seen");
                    done[i] = Some((Some(b.t_s - start_vehicle[i]), Some(b.distance_m)));
                } else if elapsed_wall > give_up_wall {
                    done[i] = Some((None, trackers[i].best().map(|b| b.distance_m)));
                }
            }
            let now_v = vehicle_now(&s, rate, std::time::Instant::now()).unwrap_or(start_vehicle[i]);
            progress.push(UavProgress {
                id: scenario.uavs[i].id.clone(),
                current: s.mission.as_ref().map_or(0, |m| m.current),
                total: missions[i].items.len() as u16,
                distance_to_target_m: s
                    .valid_position()
                    .map(|p| enu.to_enu(Geodetic::new(p.lat_deg, p.lon_deg, p.alt_amsl_m)).metric_distance(&target))
                    .unwrap_or(f64::NAN),
                elapsed_s: now_v - start_vehicle[i],
                arrived_s: done[i].and_then(|d| d.0),
            });
        }
        if shown.elapsed() >= Duration::from_millis(200) || done.iter().all(Option::is_some) {
            shown = std::time::Instant::now();
            events(FlyEvent::Progress(progress));
        }
    }
    done.into_iter().map(|d| d.unwrap_or((None, None))).collect()
}
