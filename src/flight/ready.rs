//! The stages of `fly` before planning: every UAV heard, its telemetry rates, airborne and
//! level with a GPS fix inside the box, its home, its autopilot's limits, the vehicles'
//! clock rate, every aircraft held in LOITER ([`super::hold`]), the planned airspeed flown,
//! and every loiter flown steadily inside the bounds.

use super::flow::{FlyError, FlyEvent, FlyOptions, PerUav, who};
use super::hold::{
    DEFAULT_LOITER_RAD_M, Hold, HoldError, LOITER_RAD_PARAM, LOITER_SETTLE_S, auto_loiter, check_reach, command_loiter,
    entry_reach_m, holds_position, mode_name, position_now, reported_point, settled,
};
use super::live::{MAX_LEVEL_VZ_MPS, Motion, track_of, vehicle_now, wait_until};
use crate::geometry::Vec3;
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::link::Gcs;
use crate::plandoc::doc::LimitDoc;
use crate::plandoc::limits::{self, AUTOPILOT_PARAMS, PX4_AIRSPEED_PARAMS};
use crate::scenario::{AltitudeFrame, Bounds, Scenario};
use crate::upload::Command;
use crate::vehicle::{Position, VehicleHandle, VehicleState};
use crate::wire::modes::ArduPlaneMode;
use futures::future::join_all;
use mavlink::MessageData as _;
use mavlink::dialects::common::{
    GLOBAL_POSITION_INT_DATA, HOME_POSITION_DATA, MISSION_CURRENT_DATA, MavAutopilot, POSITION_TARGET_GLOBAL_INT_DATA,
    VFR_HUD_DATA,
};
use std::time::Duration;
use tokio::time::Instant;

/// Telemetry we ask for while following a flight (ArduPilot streams 1 Hz by default), and
/// the autopilot's navigation target (its loiter point while `fly` holds it).
const STREAMS: [(u32, Duration); 4] = [
    (GLOBAL_POSITION_INT_DATA::ID, Duration::from_millis(100)),
    (VFR_HUD_DATA::ID, Duration::from_millis(250)),
    (MISSION_CURRENT_DATA::ID, Duration::from_millis(500)),
    (POSITION_TARGET_GLOBAL_INT_DATA::ID, Duration::from_millis(500)),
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
/// limited, and per UAV the record of every limit used. A UAV whose file writes no airspeed
/// range plans in its autopilot's (`AIRSPEED_MIN..AIRSPEED_MAX`; PX4 `FW_AIRSPD_*`), or in
/// the default band when the autopilot does not report one; an info line per UAV says
/// which.
pub(super) async fn read_limits(
    handles: &[VehicleHandle],
    scenario: &Scenario,
    events: &mut impl FnMut(FlyEvent),
) -> Result<(Scenario, Vec<Vec<LimitDoc>>), FlyError> {
    let params = join_all(handles.iter().map(|h| async move {
        let px4 = h.state().borrow().autopilot == MavAutopilot::MAV_AUTOPILOT_PX4 as u8;
        let names: Vec<&str> =
            AUTOPILOT_PARAMS.iter().chain(if px4 { PX4_AIRSPEED_PARAMS } else { &[] }).copied().collect();
        h.read_params(&names).await
    }))
    .await;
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
        let l = limits::apply(&u.id, &u.aircraft, u.airspeed_range, &values)?;
        events(FlyEvent::Info(l.range_note));
        u.aircraft = l.aircraft;
        u.airspeed_range = l.airspeed_range;
        limit_docs.push(l.docs);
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

/// Each aircraft's `WP_LOITER_RAD`, or ArduPlane's default where it is not reported.
async fn loiter_radii(scenario: &Scenario, handles: &[VehicleHandle], events: &mut impl FnMut(FlyEvent)) -> Vec<f64> {
    let read = join_all(handles.iter().map(|h| h.read_params(&[LOITER_RAD_PARAM]))).await;
    let mut radii = Vec::with_capacity(read.len());
    for (u, r) in scenario.uavs.iter().zip(read) {
        let v = r.ok().and_then(|r| r.values.get(LOITER_RAD_PARAM).copied()).map(f64::from);
        if v.is_none_or(|v| v.abs() <= 1.0) {
            events(FlyEvent::Info(format!(
                "{}: {LOITER_RAD_PARAM} not reported (or 0); assuming ArduPlane's default {DEFAULT_LOITER_RAD_M} m",
                u.id
            )));
        }
        radii.push(v.filter(|v| v.abs() > 1.0).unwrap_or(DEFAULT_LOITER_RAD_M));
    }
    radii
}

/// Put every aircraft that is not already holding position in LOITER. First, for each one
/// to be commanded, the circle it would fly here (with the overshoot of its entry) is
/// checked against the mission bounds: an aircraft too close to an edge is named and no
/// mode is changed. The loiters are then flown; [`settle_all`] waits for them.
pub(super) async fn hold_all(
    scenario: &Scenario,
    handles: &[VehicleHandle],
    enu: &EnuFrame,
    rate: f64,
    events: &mut impl FnMut(FlyEvent),
) -> Result<Vec<Hold>, FlyError> {
    let radii = loiter_radii(scenario, handles, events).await;
    let in_auto = join_all(handles.iter().zip(&radii).map(|(h, &r)| auto_loiter(h, enu, r))).await;
    let mut holds = Vec::with_capacity(handles.len());
    let mut errors = Vec::new();
    for (i, ((h, &r), auto)) in handles.iter().zip(&radii).zip(in_auto).enumerate() {
        let s = h.state().borrow().clone();
        let mode = s.custom_mode;
        if holds_position(mode) || auto.is_some() {
            let point = reported_point(enu, &s, None).or(auto.map(|a| a.0));
            let loiter_rad_m = auto.map_or(r, |a| a.1);
            holds.push(Hold {
                point,
                loiter_rad_m,
                commanded_from: None,
                entered_s: None,
                point_slack_m: 0.0,
                motion: None,
            });
            continue;
        }
        let here = vehicle_now(&s, rate, std::time::Instant::now()).and_then(|t| position_now(enu, &s, t));
        let Some(here) = here else {
            errors.push((who(scenario, i), HoldError::NoPosition));
            continue;
        };
        let what = format!("a loiter entered here ({LOITER_RAD_PARAM} {r:.0} m, with the overshoot of its entry)");
        if let Err(e) = check_reach(&scenario.bounds, what, here, entry_reach_m(r)) {
            errors.push((who(scenario, i), e));
        }
        holds.push(Hold {
            point: None,
            loiter_rad_m: r,
            commanded_from: Some(mode),
            entered_s: None,
            point_slack_m: 0.0,
            motion: None,
        });
    }
    if !errors.is_empty() {
        return Err(FlyError::Hold(PerUav(errors)));
    }
    let commanded = join_all(handles.iter().zip(&holds).map(|(h, hold)| async move {
        match hold.commanded_from {
            Some(_) => Some(command_loiter(h, enu, rate).await),
            None => None,
        }
    }))
    .await;
    for (i, (hold, r)) in holds.iter_mut().zip(commanded).enumerate() {
        let id = &scenario.uavs[i].id;
        match (r, hold.commanded_from) {
            (Some(Ok((at, t, slack))), Some(from)) => {
                (hold.point, hold.entered_s, hold.point_slack_m) = (Some(at), Some(t), slack);
                events(FlyEvent::Info(format!(
                    "{id}: LOITER (was {}) at [{:.0}, {:.0}, {:.0}]: holding there while planning",
                    mode_name(from),
                    at.x,
                    at.y,
                    at.z
                )));
            }
            (Some(Err(e)), _) => errors.push((who(scenario, i), e)),
            _ => events(FlyEvent::Info(format!(
                "{id}: already holding in {}; kept",
                mode_name(handles[i].state().borrow().custom_mode)
            ))),
        }
    }
    if errors.is_empty() { Ok(holds) } else { Err(FlyError::Hold(PerUav(errors))) }
}

/// How much longer than [`LOITER_SETTLE_S`] at the clock rate the wall clock may run while
/// a held aircraft's own clock has not yet counted it (a simulator behind on a loaded machine).
const SETTLE_WALL_SLACK: f64 = 4.0;

/// Wait until every held aircraft circles steadily (at most [`LOITER_SETTLE_S`] of its own
/// vehicle time), then check that its circle, and the straight lead-in of `lead_in_s` from any point
/// of it, stay inside the mission bounds.
pub(super) async fn settle_all(
    scenario: &Scenario,
    handles: &[VehicleHandle],
    enu: &EnuFrame,
    rate: f64,
    holds: &mut [Hold],
    lead_in_s: f64,
    events: &mut impl FnMut(FlyEvent),
) -> Result<(), FlyError> {
    // The wait is counted on each vehicle's clock (a simulator slowed by a loaded machine
    // runs behind the wall clock); the wall deadline only ends a wait on a stalled clock.
    let deadline = Instant::now() + Duration::from_secs_f64(SETTLE_WALL_SLACK * LOITER_SETTLE_S / rate.max(1e-3));
    let settled_all = join_all(handles.iter().zip(holds.iter()).map(|(h, hold)| async move {
        let now = |s: &VehicleState| vehicle_now(s, rate, std::time::Instant::now());
        let began_s = now(&h.state().borrow()).or(hold.entered_s).unwrap_or(0.0);
        let check = |s: &VehicleState| {
            let now_s = now(s).unwrap_or(0.0);
            let mut hold = hold.clone();
            hold.point = hold.point.or_else(|| reported_point(enu, s, hold.entered_s));
            settled(&hold, &track_of(enu, s), now_s)
        };
        let waited = |s: &VehicleState| now(s).is_some_and(|t| t - began_s >= LOITER_SETTLE_S);
        wait_until(h, deadline, |s| check(s).is_ok() || waited(s)).await;
        let s = h.state().borrow().clone();
        let waited_s = now(&s).map_or(0.0, |t| t - began_s);
        (check(&s), reported_point(enu, &s, hold.entered_s), waited_s)
    }))
    .await;
    let mut errors = Vec::new();
    for (i, ((r, reported, waited_s), hold)) in settled_all.into_iter().zip(holds.iter_mut()).enumerate() {
        let m = match r {
            Ok(m) => m,
            Err(why) => {
                errors.push((who(scenario, i), HoldError::NotSettled { waited_s, why }));
                continue;
            }
        };
        let Motion::Circling { center, radius, omega, airspeed, wind, z, .. } = m else { unreachable!() };
        hold.point = reported.or(hold.point).or(Some(Vec3::new(center.x, center.y, z)));
        hold.motion = Some(m);
        let centre = Vec3::new(center.x, center.y, z);
        let reach = radius.hypot(airspeed * lead_in_s);
        let what = format!("its loiter circle ({radius:.0} m) with the {lead_in_s:.0} s lead-in from it");
        if let Err(e) = check_reach(&scenario.bounds, what, centre, reach) {
            errors.push((who(scenario, i), e));
            continue;
        }
        let p = hold.point.unwrap_or(centre);
        events(FlyEvent::Info(format!(
            "{}: circling its loiter point [{:.0}, {:.0}, {:.0}] at {radius:.0} m ({:.0} m asked for), {}, \
             {airspeed:.1} m/s through a wind of {:+.1}/{:+.1} m/s (east/north)",
            scenario.uavs[i].id,
            p.x,
            p.y,
            p.z,
            hold.loiter_rad_m,
            if omega < 0.0 { "clockwise" } else { "counter-clockwise" },
            wind[0],
            wind[1]
        )));
    }
    if errors.is_empty() { Ok(()) } else { Err(FlyError::Hold(PerUav(errors))) }
}

#[cfg(test)]
mod tests {
    use super::super::hold::tests::vehicle;
    use super::*;
    use crate::testkit::SimConfig;

    #[tokio::test(start_paused = true)]
    async fn a_loiter_too_close_to_the_edge_is_named_before_any_mode_changes() {
        let mut s =
            Scenario::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("missions/paper-3uav.toml")).unwrap();
        s.uavs.truncate(1);
        let enu = EnuFrame::new(Geodetic::new(s.origin.lat, s.origin.lon, s.origin.alt_m));
        // 60 m inside the west edge (x = -500): a loiter of 80 m flown at 104 m, with the
        // overshoot of its entry, reaches 140 m.
        let g = enu.to_geodetic(Vec3::new(-440.0, 300.0, 150.0));
        let mut cfg = SimConfig::ardupilot(s.uavs[0].sysid.0);
        cfg.home = ((g.lat * 1e7) as i32, (g.lon * 1e7) as i32, g.alt as f32);
        cfg.params.push((LOITER_RAD_PARAM.to_string(), 80.0));
        let (_gcs, peer, h) = vehicle(cfg).await;
        let mut told = Vec::new();
        let e = hold_all(&s, &[h], &enu, 1.0, &mut |e| told.push(e)).await.unwrap_err();
        let text = e.to_string();
        assert!(text.starts_with("holding the aircraft in LOITER before planning failed: uav1 (sysid 1): a loiter entered here (WP_LOITER_RAD 80 m"), "{text}");
        assert!(text.contains("reaches 140 m from it: 80 m beyond the mission bounds' west edge (x = -500)"), "{text}");
        assert_eq!(peer.with(|v| (v.stats.commands, v.custom_mode())), (0, 0), "no mode was changed");
    }

    /// paper-3uav with no airspeed range in `[aircraft]` and uav3's own range written.
    fn ranges_scenario() -> Scenario {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("missions/paper-3uav.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let text: String = text.lines().filter(|l| !l.contains("_airspeed_mps")).map(|l| format!("{l}\n")).collect();
        let text = text.replace("id = \"uav3\"\n", "id = \"uav3\"\nmin_airspeed_mps = 18.0\nmax_airspeed_mps = 23.0\n");
        Scenario::parse(&text, "ranges.toml").unwrap()
    }

    #[tokio::test(start_paused = true)]
    async fn the_autopilots_airspeed_range_is_planned_only_where_the_file_writes_none() {
        use crate::scenario::AirspeedRangeSource::{Autopilot, Default, File};
        let s = ranges_scenario();
        let sources: Vec<_> = s.uavs.iter().map(|u| u.airspeed_range).collect();
        assert_eq!(sources, [Default, Default, File]);
        // uav1 and uav3 answer ArduPlane's plane.parm (AIRSPEED_MIN 10, AIRSPEED_MAX 30);
        // uav2 never answers for its airspeed range.
        let (_g1, _p1, h1) = vehicle(SimConfig::ardupilot(1)).await;
        let mut silent = SimConfig::ardupilot(2);
        silent.params.retain(|(n, _)| !n.starts_with("AIRSPEED_M"));
        let (_g2, _p2, h2) = vehicle(silent).await;
        let (_g3, _p3, h3) = vehicle(SimConfig::ardupilot(3)).await;
        let mut told = Vec::new();
        let (limited, docs) = read_limits(&[h1, h2, h3], &s, &mut |e| told.push(e)).await.unwrap();
        let ranges: Vec<_> = limited
            .uavs
            .iter()
            .map(|u| (u.aircraft.min_airspeed_mps, u.aircraft.max_airspeed_mps, u.airspeed_range))
            .collect();
        assert_eq!(ranges, [(10.0, 30.0, Autopilot), (16.0, 24.0, Default), (18.0, 23.0, File)]);
        let lines: Vec<String> = told
            .iter()
            .filter_map(|e| match e {
                FlyEvent::Info(t) => Some(t.clone()),
                _ => None,
            })
            .collect();
        let has = |want: &str| lines.iter().any(|l| l.contains(want));
        assert!(
            has("uav1: airspeed range 10.0..30.0 m/s from the autopilot (AIRSPEED_MIN, AIRSPEED_MAX)"),
            "{lines:#?}"
        );
        assert!(has("uav2: autopilot did not report AIRSPEED_MIN, AIRSPEED_MAX"), "{lines:#?}");
        assert!(
            has(
                "uav2: airspeed range 16.0..24.0 m/s, the default band (cruise +-20%): no range in the mission file and the autopilot did not report AIRSPEED_MIN/AIRSPEED_MAX"
            ),
            "{lines:#?}"
        );
        assert!(has("uav3: airspeed range 18.0..23.0 m/s from the mission file"), "{lines:#?}");
        assert_eq!(docs[0][1].source, "autopilot AIRSPEED_MIN (no range in the mission file)");
        assert!(docs[1][1].source.starts_with("default band"), "{:?}", docs[1][1]);
        assert_eq!(docs[2][1].source, "mission file");
    }
}
