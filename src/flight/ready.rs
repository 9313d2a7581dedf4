//! The stages of `fly` before planning: every UAV heard, its telemetry rates, airborne and
//! level with a GPS fix inside the box, its home, its autopilot's limits, the vehicles'
//! clock rate, and the planned airspeed flown.

use super::flow::{FlyError, FlyEvent, FlyOptions, who};
use super::live::{MAX_LEVEL_VZ_MPS, TrackPoint, fix_of, track_point};
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::link::Gcs;
use crate::plandoc::doc::LimitDoc;
use crate::plandoc::limits::{self, AUTOPILOT_PARAMS};
use crate::scenario::{AltitudeFrame, Bounds, Scenario};
use crate::upload::Command;
use crate::vehicle::{Position, VehicleHandle, VehicleState};
use crate::wire::modes::ArduPlaneMode;
use futures::future::join_all;
use mavlink::MessageData as _;
use mavlink::dialects::common::{GLOBAL_POSITION_INT_DATA, HOME_POSITION_DATA, MISSION_CURRENT_DATA, VFR_HUD_DATA};
use std::time::Duration;
use tokio::time::Instant;

/// Telemetry we ask for while following a flight (ArduPilot streams 1 Hz by default).
const STREAMS: [(u32, Duration); 3] = [
    (GLOBAL_POSITION_INT_DATA::ID, Duration::from_millis(100)),
    (VFR_HUD_DATA::ID, Duration::from_millis(250)),
    (MISSION_CURRENT_DATA::ID, Duration::from_millis(500)),
];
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
/// How long an aircraft must have flown level before it is planned from, vehicle seconds.
const LEVEL_WINDOW_S: f64 = 5.0;

/// The vehicle's recent track in the mission frame.
pub(super) fn track_of(enu: &EnuFrame, s: &VehicleState) -> Vec<TrackPoint> {
    s.track.iter().map(|p| track_point(enu, &fix_of(p), p.time_boot_ms as f64 / 1e3)).collect()
}

/// Vehicle time (s since boot) now, from its latest position sample and the clock rate.
pub(super) fn vehicle_now(s: &VehicleState, rate: f64, at: std::time::Instant) -> Option<f64> {
    let p = s.position.as_ref()?;
    Some(p.time_boot_ms as f64 / 1e3 + rate * at.saturating_duration_since(p.received).as_secs_f64())
}

/// Wait until `ok` holds of the vehicle's state, or `deadline`; whether it held.
pub(super) async fn wait_until(h: &VehicleHandle, deadline: Instant, ok: impl Fn(&VehicleState) -> bool) -> bool {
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

/// Stage 1: every UAV's heartbeat, within the wait.
pub(super) async fn find_vehicles(
    gcs: &Gcs,
    scenario: &Scenario,
    opts: &FlyOptions,
) -> Result<Vec<VehicleHandle>, FlyError> {
    let found = join_all(scenario.uavs.iter().map(|u| gcs.vehicle(u.sysid, opts.wait))).await;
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
    Ok(handles)
}

/// Stage 2: telemetry rates (ArduPilot streams about 1 Hz by default); failures only cost
/// precision.
pub(super) async fn request_streams(handles: &[VehicleHandle]) {
    for h in handles {
        for (id, every) in STREAMS {
            if let Err(e) = h.set_message_interval(id, every).await {
                tracing::warn!(system = %h.system, "message interval {id}: {e}");
            }
        }
    }
}

/// What a vehicle lacks to be planned from: airborne with a 3D fix
/// ([`VehicleState::not_ready`]), in level flight for [`LEVEL_WINDOW_S`] (the start is
/// predicted at its height, and an aircraft levelling off after its take-off is level
/// for an instant only), and inside the mission's box.
fn not_ready(s: &VehicleState, enu: &EnuFrame, bounds: &Bounds) -> Option<String> {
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

/// Stage 3: airborne, level, with a GPS fix inside the box, within the wait; then a home for
/// each (needed for relative altitudes).
pub(super) async fn wait_ready(
    handles: &[VehicleHandle],
    scenario: &Scenario,
    enu: &EnuFrame,
    opts: &FlyOptions,
) -> Result<(), FlyError> {
    let deadline = Instant::now() + opts.wait;
    let ready =
        join_all(handles.iter().map(|h| wait_until(h, deadline, |s| not_ready(s, enu, &scenario.bounds).is_none())))
            .await;
    let late: Vec<String> = ready
        .iter()
        .enumerate()
        .filter(|(_, ok)| !**ok)
        .map(|(i, _)| {
            let why = not_ready(&handles[i].state().borrow(), enu, &scenario.bounds);
            format!("{}: {}", who(scenario, i), why.unwrap_or_else(|| "no position yet".into()))
        })
        .collect();
    if !late.is_empty() {
        return Err(FlyError::NotReady { details: late.join("; "), waited: opts.wait });
    }
    // HOME_POSITION is sent once when home is set and on request: ask again every
    // HOME_ASK_EVERY (the answer, or the request, may be lost) until HOME_WAIT.
    let home_deadline = Instant::now() + HOME_WAIT;
    let homes = join_all(handles.iter().map(|h| async move {
        while h.state().borrow().home.is_none() && Instant::now() < home_deadline {
            if let Err(e) = h.command(Command::request_message(HOME_POSITION_DATA::ID)).await {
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
    Ok(())
}

/// Stage 4: the aircraft's own limits, the stricter of them and the file's: the scenario as
/// limited, and per UAV the record of every limit used.
pub(super) async fn read_limits(
    handles: &[VehicleHandle],
    scenario: &Scenario,
    events: &mut impl FnMut(FlyEvent),
) -> Result<(Scenario, Vec<Vec<LimitDoc>>), FlyError> {
    let params = join_all(handles.iter().map(|h| h.read_params(AUTOPILOT_PARAMS))).await;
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
        let (a, docs) = limits::apply(&u.id, &u.aircraft, &values)?;
        u.aircraft = a;
        limit_docs.push(docs);
    }
    Ok((limited, limit_docs))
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

/// The vehicles' clock rate (SITL speed-up; 1 for real aircraft): the median of theirs.
pub(super) async fn measure_clock_rate(handles: &[VehicleHandle], events: &mut impl FnMut(FlyEvent)) -> f64 {
    let mut rates: Vec<f64> = join_all(handles.iter().map(clock_rate)).await.into_iter().flatten().collect();
    let rate = if rates.is_empty() {
        1.0
    } else {
        rates.sort_by(f64::total_cmp);
        rates[rates.len() / 2]
    };
    if (rate - 1.0).abs() > 0.05 {
        events(FlyEvent::Info(format!("vehicle clocks run {rate:.2}x wall time (SITL speed-up)")));
    }
    rate
}

/// Stage 5: bring every aircraft that obeys DO_CHANGE_SPEED now (AUTO or GUIDED) to its planned
/// airspeed and wait, up to `SPEED_SETTLE_S` of vehicle time, until VFR_HUD shows it, so
/// that the motion the start is predicted from is the motion the aircraft starts with.
/// Best effort: the mission's own DO_CHANGE_SPEED sets it at the start point anyway.
pub(super) async fn settle_airspeeds(
    scenario: &Scenario,
    handles: &[VehicleHandle],
    rate: f64,
    events: &mut impl FnMut(FlyEvent),
) {
    let settle = Duration::from_secs_f64(SPEED_SETTLE_S / rate.max(1e-3));
    let results = join_all(handles.iter().zip(&scenario.uavs).map(|(h, u)| async move {
        let want = u.aircraft.airspeed_mps;
        let s = h.state().borrow().clone();
        let near = |s: &VehicleState| s.airspeed_m_s.is_some_and(|v| (v as f64 - want).abs() <= SPEED_TOLERANCE_MPS);
        if near(&s) {
            return None;
        }
        if !ArduPlaneMode::from_number(s.custom_mode).is_some_and(ArduPlaneMode::takes_speed_commands) {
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
