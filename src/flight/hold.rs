//! Holding the aircraft while `fly` plans (the stages that do it are in [`super::ready`]).
//! Before the first plan from the live states every aircraft that is not already holding
//! position (ArduPlane LOITER; GUIDED, which loiters about its target; AUTO on a
//! NAV_LOITER_UNLIM, as ArduPlane's harness hands aircraft over) is put in LOITER,
//! acknowledged (COMMAND_ACK) and then shown in its heartbeat. ArduPlane then circles the
//! point where the mode was entered, at its altitude then, with radius `WP_LOITER_RAD`
//! (clockwise when positive). `fly` waits until each one circles steadily, checks that the
//! circle stays inside the mission bounds, and predicts every start (of every try) on that
//! circle: re-plans find the aircraft where they really are, inside the bounds, however long
//! planning takes.
//!
//! What ArduPlane 4.5.6 SITL does (measured, `WP_LOITER_RAD` 80 m of its `plane.parm`, 23 m/s,
//! 684 m AMSL): the loiter point it reports (POSITION_TARGET_GLOBAL_INT) is within a metre
//! of the position at the mode change; it flies out to 133 m from it, settles on the circle
//! after about 20 s, and circles it at 102-103 m (EAS2TAS² and L1 flying outside the
//! circle); in 6 m/s of wind the circle it flies is about 6 m downwind of the point, its
//! ground speed 17-30 m/s. A mode it does not have is refused with MAV_RESULT_FAILED.

use super::live::{FIT_WINDOW_S, Motion, TrackPoint, course_deg, vehicle_now, wait_until};
use crate::geometry::Vec3;
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::mission::items::cmd;
use crate::scenario::Bounds;
use crate::upload::{Command, MissionError as ExchangeError};
use crate::vehicle::{VehicleEvent, VehicleHandle, VehicleState};
use crate::wire::modes::ArduPlaneMode;
use std::time::Duration;
use tokio::time::Instant;

/// ArduPlane's LOITER custom mode.
pub const MODE_LOITER: u32 = ArduPlaneMode::Loiter.number();
/// The parameter of the loiter radius (negative: counter-clockwise).
pub const LOITER_RAD_PARAM: &str = "WP_LOITER_RAD";
/// `WP_LOITER_RAD` where the autopilot does not report it: ArduPlane's default (SITL's
/// `plane.parm` sets 80 m).
pub const DEFAULT_LOITER_RAD_M: f64 = 60.0;
/// How much wider than `WP_LOITER_RAD` ArduPlane flies its loiter (EAS2TAS² and the L1
/// law outside the circle; measured 80 m flown at 102-103 m, 1.28): the circle assumed
/// before it is flown. Once flown, the fitted circle counts.
pub const LOITER_FLOWN_FACTOR: f64 = 1.3;
/// How far beyond its circle an aircraft entering LOITER overshoots before it settles, as a
/// share of the flown radius (measured 133 m for a 103 m circle, 1.29).
pub const LOITER_CAPTURE_FACTOR: f64 = 1.35;
/// Turns of its circle an aircraft flies after the mode change before its circle is
/// trusted: the capture has ended, and the radius has stopped growing (from about 1.25
/// turns on ArduPlane SITL; earlier fits predict 40 s ahead up to 30 m off).
pub const LOITER_SETTLE_TURNS: f64 = 1.25;
/// Longest wait (vehicle seconds) for an aircraft in LOITER to circle steadily.
pub const LOITER_SETTLE_S: f64 = 120.0;
/// The circle flown is the loiter's when its centre is this close to the loiter point: a
/// share of the radius, at least `LOITER_CENTRE_TOL_M` (in 6 m/s of wind ArduPlane's circle
/// lies 6 m downwind of the point).
pub const LOITER_CENTRE_TOL_SHARE: f64 = 0.25;
pub const LOITER_CENTRE_TOL_M: f64 = 15.0;
/// A held aircraft circles steadily only when level: its height varies by at most this
/// over the fit window (ArduPlane holds a loiter's height within a metre or two). One
/// still climbing into its loiter (a take-off straight into NAV_LOITER_UNLIM) fits a circle
/// as well, but the start predicted from it would be metres below and, as the climb
/// changes the radius, tens of metres beside where the aircraft is.
pub const LOITER_LEVEL_TOL_M: f64 = 5.0;
/// Wall time for LOITER to show in the heartbeat once acknowledged.
pub const MODE_CONFIRM: Duration = Duration::from_secs(5);

/// How one aircraft is held while `fly` plans.
#[derive(Debug, Clone, PartialEq)]
pub struct Hold {
    /// The loiter point (ENU): the autopilot's (POSITION_TARGET_GLOBAL_INT), else where the
    /// aircraft was when LOITER was acknowledged; for a loiter kept, the circle's centre until
    /// the autopilot reports one.
    pub point: Option<Vec3>,
    /// The loiter radius asked for (negative: counter-clockwise): `WP_LOITER_RAD` as the
    /// autopilot has it, or the radius of the NAV_LOITER_UNLIM an aircraft in AUTO flies.
    pub loiter_rad_m: f64,
    /// The mode before, when `fly` commanded LOITER; `None` when it kept the loiter it found.
    pub commanded_from: Option<u32>,
    /// Vehicle time (s) LOITER was acknowledged, when commanded.
    pub entered_s: Option<f64>,
    /// How far the loiter point may be from `point` for not being known better: the distance
    /// the aircraft flew while the LOITER command was on its way and acknowledged (the mode
    /// changed somewhere in that round trip; at a SITL speed-up it is the speed-up times
    /// longer on the vehicle's clock).
    pub point_slack_m: f64,
    /// The circle as flown (once settled, refreshed at every prediction).
    pub motion: Option<Motion>,
}

/// Why an aircraft could not be held.
#[derive(Debug, thiserror::Error)]
pub enum HoldError {
    #[error("LOITER (mode {MODE_LOITER}) refused: {error}{}", said(.statustext))]
    Refused { error: ExchangeError, statustext: Option<String> },
    #[error("LOITER (mode {MODE_LOITER}) not acknowledged: {0}")]
    Unacknowledged(ExchangeError),
    #[error("LOITER accepted, but the heartbeat still says mode {mode} ({}) after {waited:?}", mode_name(*.mode))]
    ModeNotShown { mode: u32, waited: Duration },
    #[error("no position to hold at")]
    NoPosition,
    #[error(
        "{what} about [{x:.0}, {y:.0}, {z:.0}] (ENU) reaches {reach_m:.0} m from it: {by_m:.0} m beyond the mission \
         bounds' {edge} edge ({axis} = {limit:.0}); bring it further inside the bounds before fly",
        x = centre.x, y = centre.y, z = centre.z
    )]
    OutOfBounds { what: String, centre: Vec3, reach_m: f64, edge: &'static str, axis: char, limit: f64, by_m: f64 },
    #[error("not circling steadily {waited_s:.0} s (vehicle time) after the hold began: {why}")]
    NotSettled { waited_s: f64, why: String },
}

fn said(t: &Option<String>) -> String {
    t.as_ref().map_or(String::new(), |t| format!(" (the autopilot said: {t:?})"))
}

pub fn mode_name(mode: u32) -> &'static str {
    ArduPlaneMode::from_number(mode).map_or("unknown", ArduPlaneMode::name)
}

/// Whether an aircraft in `mode` already holds position on a circle: LOITER, and GUIDED
/// (ArduPlane loiters about its guided target). AUTO does on a NAV_LOITER_UNLIM
/// ([`auto_loiter`]).
pub fn holds_position(mode: u32) -> bool {
    matches!(ArduPlaneMode::from_number(mode), Some(ArduPlaneMode::Loiter | ArduPlaneMode::Guided))
}

/// Where a horizontal circle of `reach_m` about `centre` leaves `bounds`, the farthest
/// first: (edge, axis, limit, by how much).
pub fn beyond_bounds(bounds: &Bounds, centre: Vec3, reach_m: f64) -> Option<(&'static str, char, f64, f64)> {
    [
        ("west", 'x', bounds.min.x, bounds.min.x - (centre.x - reach_m)),
        ("east", 'x', bounds.max.x, centre.x + reach_m - bounds.max.x),
        ("south", 'y', bounds.min.y, bounds.min.y - (centre.y - reach_m)),
        ("north", 'y', bounds.max.y, centre.y + reach_m - bounds.max.y),
    ]
    .into_iter()
    .filter(|e| e.3 > 0.0)
    .max_by(|a, b| a.3.total_cmp(&b.3))
}

pub fn check_reach(bounds: &Bounds, what: String, centre: Vec3, reach_m: f64) -> Result<(), HoldError> {
    match beyond_bounds(bounds, centre, reach_m) {
        None => Ok(()),
        Some((edge, axis, limit, by_m)) => {
            Err(HoldError::OutOfBounds { what, centre, reach_m, edge, axis, limit, by_m })
        }
    }
}

/// The farthest an aircraft entering LOITER at `centre` goes from it: its circle as ArduPlane
/// flies it, and the overshoot before it settles.
pub fn entry_reach_m(loiter_rad_m: f64) -> f64 {
    loiter_rad_m.abs() * LOITER_FLOWN_FACTOR * LOITER_CAPTURE_FACTOR
}

/// Where the aircraft is now (ENU), its last position carried on at its velocity to its
/// clock's `now_s`.
pub fn position_now(enu: &EnuFrame, s: &VehicleState, now_s: f64) -> Option<Vec3> {
    let p = s.valid_position()?;
    let here = enu.to_enu(Geodetic::new(p.lat_deg, p.lon_deg, p.alt_amsl_m));
    let dt = (now_s - p.time_boot_ms as f64 / 1e3).max(0.0);
    Some(here + Vec3::new(p.vel_ned_m_s[1] as f64, p.vel_ned_m_s[0] as f64, 0.0) * dt)
}

/// The loiter point the autopilot reports (POSITION_TARGET_GLOBAL_INT), if it reported one
/// from `since_s` (its clock) on.
pub fn reported_point(enu: &EnuFrame, s: &VehicleState, since_s: Option<f64>) -> Option<Vec3> {
    let t = s.nav_target?;
    if since_s.is_some_and(|since| (t.time_boot_ms as f64) < since * 1e3) {
        return None;
    }
    Some(enu.to_enu(Geodetic::new(t.lat_deg, t.lon_deg, t.alt_m)))
}

/// The loiter an aircraft in AUTO is flying, if its current mission item is a
/// NAV_LOITER_UNLIM (it holds position until told otherwise; ArduPlane's harness hands its
/// aircraft over so): the item's point (ENU, at the aircraft's height) and radius (param3,
/// negative counter-clockwise; 0 or 1: `loiter_rad_m`). Read from the mission on the vehicle.
pub async fn auto_loiter(h: &VehicleHandle, enu: &EnuFrame, loiter_rad_m: f64) -> Option<(Vec3, f64)> {
    let (current, alt) = {
        let rx = h.state();
        let s = rx.borrow();
        if s.custom_mode != ArduPlaneMode::Auto.number() {
            return None;
        }
        (s.mission?.current, s.valid_position()?.alt_amsl_m)
    };
    let items = h.download().await.ok()?.items;
    let it = items.get(current as usize).filter(|it| it.command == cmd::NAV_LOITER_UNLIM)?;
    let point = enu.to_enu(Geodetic::new(it.x as f64 * 1e-7, it.y as f64 * 1e-7, alt));
    Some((point, if it.param3.abs() > 1.0 { it.param3 as f64 } else { loiter_rad_m }))
}

/// Command LOITER and confirm it: COMMAND_ACK accepted, then the heartbeat shows it. Returns
/// where the aircraft was at the acknowledgement (ENU), the loiter point as ArduPlane sets
/// it, that moment on its clock, and how far it flew during the command's round trip
/// ([`Hold::point_slack_m`]).
pub async fn command_loiter(h: &VehicleHandle, enu: &EnuFrame, rate: f64) -> Result<(Vec3, f64, f64), HoldError> {
    let mut texts = h.events();
    let sent = std::time::Instant::now();
    if let Err(error) = h.command(Command::set_custom_mode(MODE_LOITER)).await {
        if !error.is_rejection() {
            return Err(HoldError::Unacknowledged(error));
        }
        let mut statustext = None;
        while let Ok(e) = texts.try_recv() {
            if let VehicleEvent::StatusText { text, .. } = e {
                statustext = Some(text);
            }
        }
        return Err(HoldError::Refused { error, statustext });
    }
    let round_trip_s = sent.elapsed().as_secs_f64();
    let (at, now_s, slack) = {
        let s = h.state().borrow().clone();
        let now_s = vehicle_now(&s, rate, std::time::Instant::now()).ok_or(HoldError::NoPosition)?;
        let speed = s.valid_position().map_or(0.0, |p| (p.vel_ned_m_s[0] as f64).hypot(p.vel_ned_m_s[1] as f64));
        (position_now(enu, &s, now_s).ok_or(HoldError::NoPosition)?, now_s, speed * rate * round_trip_s)
    };
    if !wait_until(h, Instant::now() + MODE_CONFIRM, |s| s.custom_mode == MODE_LOITER).await {
        let mode = h.state().borrow().custom_mode;
        return Err(HoldError::ModeNotShown { mode, waited: MODE_CONFIRM });
    }
    Ok((at, now_s, slack))
}

/// Whether the aircraft circles its loiter steadily by vehicle time `now_s`: the circle its
/// track fits, or why not yet.
pub fn settled(hold: &Hold, track: &[TrackPoint], now_s: f64) -> Result<Motion, String> {
    let m = Motion::fit(track).ok_or("no position yet")?;
    let Motion::Circling { center, radius, omega, airspeed, .. } = m else {
        return Err("its track fits no circle yet".into());
    };
    let last_s = track.last().map_or(now_s, |p| p.t_s);
    let (lo, hi) = track
        .iter()
        .filter(|p| p.t_s >= last_s - FIT_WINDOW_S)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.p.z), hi.max(p.p.z)));
    if hi - lo > LOITER_LEVEL_TOL_M {
        return Err(format!(
            "circling, but not level: {:.0} m of height change in the last {FIT_WINDOW_S:.0} s (at most {LOITER_LEVEL_TOL_M:.0})",
            hi - lo
        ));
    }
    if let Some(entered) = hold.entered_s {
        let period = std::f64::consts::TAU * radius / airspeed.max(1.0);
        let needed = (LOITER_SETTLE_TURNS * period).max(FIT_WINDOW_S);
        if now_s - entered < needed {
            return Err(format!("{:.0} s since LOITER, its circle is trusted after {needed:.0} s", now_s - entered));
        }
        if (omega < 0.0) != (hold.loiter_rad_m >= 0.0) {
            return Err(format!(
                "circling {}, but {LOITER_RAD_PARAM} {:.0} says {}",
                if omega < 0.0 { "clockwise" } else { "counter-clockwise" },
                hold.loiter_rad_m,
                if hold.loiter_rad_m >= 0.0 { "clockwise" } else { "counter-clockwise" }
            ));
        }
    }
    if let Some(p) = hold.point {
        let (d, tol) = (
            (center.x - p.x).hypot(center.y - p.y),
            (LOITER_CENTRE_TOL_SHARE * radius).max(LOITER_CENTRE_TOL_M) + hold.point_slack_m,
        );
        if d > tol {
            return Err(format!(
                "circling [{:.0}, {:.0}] ({radius:.0} m), {d:.0} m from its loiter point [{:.0}, {:.0}] (at most {tol:.0})",
                center.x, center.y, p.x, p.y
            ));
        }
    }
    Ok(m)
}

/// Where a held aircraft starts at its clock's `t0_s`: on its loiter circle (fitted again
/// from its latest track if that still fits it, else as last fitted), and the straight
/// lead-in of `lead_in_s` along the tangent from there; the start point and its course.
pub fn start_on_loiter(
    hold: &mut Hold,
    track: &[TrackPoint],
    t0_s: f64,
    lead_in_s: f64,
) -> Option<(Vec3, Option<f64>)> {
    let fresh = Motion::fit(track).filter(|m| match (m, hold.motion) {
        (
            Motion::Circling { center: a, radius: ra, omega: wa, .. },
            Some(Motion::Circling { center: b, radius: rb, omega: wb, .. }),
        ) => {
            a.metric_distance(&b) <= (LOITER_CENTRE_TOL_SHARE * rb).max(LOITER_CENTRE_TOL_M)
                && (ra - rb).abs() <= LOITER_CENTRE_TOL_SHARE * rb
                && wa.signum() == wb.signum()
        }
        _ => false,
    });
    if let Some(m) = fresh {
        hold.motion = Some(m);
    }
    let (p, v) = hold.motion?.at(t0_s);
    Some((p + v * lead_in_s, course_deg(v, None)))
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::link::Gcs;
    use crate::testkit::{LinkKnobs, SimConfig, TestPeer};

    /// The simulated vehicle's home (where it reports itself) as the ENU origin.
    fn enu() -> EnuFrame {
        EnuFrame::new(Geodetic::new(-35.363262, 149.165237, 584.0))
    }

    pub(in crate::flight) async fn vehicle(cfg: SimConfig) -> (Gcs, TestPeer, VehicleHandle) {
        let (gcs, peer, h) = TestPeer::with_gcs(cfg, LinkKnobs::default(), Duration::from_secs(5)).await.unwrap();
        h.state().wait_for(|s| s.valid_position().is_some()).await.unwrap();
        (gcs, peer, h)
    }

    #[tokio::test(start_paused = true)]
    async fn loiter_is_commanded_acknowledged_and_confirmed_from_the_heartbeat() {
        let (_gcs, peer, h) = vehicle(SimConfig::ardupilot(1)).await;
        let (at, _, _) = command_loiter(&h, &enu(), 1.0).await.unwrap();
        assert_eq!(peer.with(|v| v.custom_mode()), MODE_LOITER);
        assert_eq!(h.state().borrow().custom_mode, MODE_LOITER, "shown in the heartbeat");
        // Where it was at the acknowledgement: home, carried on at its 1 m/s.
        assert!(at.x.hypot(at.y) < 3.0, "{at:?}");
    }

    #[tokio::test(start_paused = true)]
    async fn a_refused_loiter_is_named_with_what_the_autopilot_said() {
        let mut cfg = SimConfig::ardupilot(2);
        cfg.refuse_mode = Some((MODE_LOITER, "Mode change to LOITER failed: requires position".into()));
        let (_gcs, _peer, h) = vehicle(cfg).await;
        let e = command_loiter(&h, &enu(), 1.0).await.unwrap_err();
        let text = e.to_string();
        assert!(matches!(e, HoldError::Refused { .. }), "{text}");
        assert!(text.contains("LOITER (mode 12) refused") && text.contains("MAV_RESULT_FAILED"), "{text}");
        assert!(text.contains("the autopilot said: \"Mode change to LOITER failed: requires position\""), "{text}");
    }

    #[tokio::test(start_paused = true)]
    async fn an_accepted_loiter_the_heartbeat_never_shows_is_an_error() {
        let mut cfg = SimConfig::ardupilot(3);
        cfg.ignore_mode_changes = true;
        let (_gcs, _peer, h) = vehicle(cfg).await;
        let t0 = Instant::now();
        let e = command_loiter(&h, &enu(), 1.0).await.unwrap_err();
        assert!(matches!(e, HoldError::ModeNotShown { mode: 0, .. }), "{e}");
        assert!(e.to_string().contains("heartbeat still says mode 0 (MANUAL) after 5s"), "{e}");
        assert!(t0.elapsed() >= MODE_CONFIRM, "waited for the heartbeat");
    }

    #[tokio::test(start_paused = true)]
    async fn an_unanswered_loiter_command_is_not_acknowledged() {
        let (_gcs, peer, h) = vehicle(SimConfig::ardupilot(4)).await;
        peer.with(|v| v.set_silent(true));
        let e = command_loiter(&h, &enu(), 1.0).await.unwrap_err();
        assert!(matches!(e, HoldError::Unacknowledged(ExchangeError::Timeout { .. })), "{e}");
        assert!(e.to_string().starts_with("LOITER (mode 12) not acknowledged: command: no answer"), "{e}");
    }

    #[tokio::test(start_paused = true)]
    async fn an_aircraft_in_auto_on_a_loiter_unlim_keeps_its_loiter() {
        use crate::mission::MissionItem;
        let (_gcs, peer, h) = vehicle(SimConfig::ardupilot(5)).await;
        let g = enu().to_geodetic(Vec3::new(300.0, -200.0, 150.0));
        let (lat, lon) = ((g.lat * 1e7) as i32, (g.lon * 1e7) as i32);
        let mut loiter = MissionItem::nav_waypoint(2, 6, lat, lon, 150.0);
        (loiter.command, loiter.param3) = (cmd::NAV_LOITER_UNLIM, -100.0);
        let home = MissionItem::nav_waypoint(0, 0, lat, lon, 0.0);
        peer.with(|v| v.set_mission(vec![home, MissionItem::nav_waypoint(1, 6, lat, lon, 40.0), loiter]));
        h.set_current(2, 2).await.unwrap();
        assert_eq!(auto_loiter(&h, &enu(), 80.0).await, None, "not in AUTO");
        h.set_mode_auto().await.unwrap();
        h.state().wait_for(|s| s.custom_mode == ArduPlaneMode::Auto.number()).await.unwrap();
        let (p, r) = auto_loiter(&h, &enu(), 80.0).await.expect("a NAV_LOITER_UNLIM holds position");
        assert!(p.metric_distance(&Vec3::new(300.0, -200.0, 0.0)) < 0.5 && r == -100.0, "{p:?} {r}");
        h.set_current(1, 1).await.unwrap();
        h.state().wait_for(|s| s.mission.is_some_and(|m| m.current == 1)).await.unwrap();
        assert_eq!(auto_loiter(&h, &enu(), 80.0).await, None, "a waypoint does not hold position");
    }

    #[test]
    fn the_edge_a_circle_leaves_is_the_farthest_one() {
        let b = Bounds { min: Vec3::new(-500.0, -500.0, 60.0), max: Vec3::new(5500.0, 5500.0, 600.0) };
        assert_eq!(beyond_bounds(&b, Vec3::new(1000.0, 1000.0, 100.0), 140.0), None);
        assert_eq!(beyond_bounds(&b, Vec3::new(-400.0, 300.0, 100.0), 140.0), Some(("west", 'x', -500.0, 40.0)));
        assert_eq!(beyond_bounds(&b, Vec3::new(5450.0, 5400.0, 100.0), 140.0), Some(("east", 'x', 5500.0, 90.0)));
        assert!((entry_reach_m(-80.0) - 80.0 * 1.3 * 1.35).abs() < 1e-9);
        assert!(holds_position(MODE_LOITER) && holds_position(ArduPlaneMode::Guided.number()));
        assert!(!holds_position(ArduPlaneMode::Auto.number()) && !holds_position(ArduPlaneMode::Circle.number()));
    }

    /// A clockwise loiter of 103 m about (1000, 2000) at 23 m/s, 10 Hz, from 20 s to `until`.
    fn loiter_track(until: f64) -> Vec<TrackPoint> {
        let (c, r, v) = (Vec3::new(1000.0, 2000.0, 0.0), 103.0, 23.0);
        (0..)
            .map(|i| 20.0 + i as f64 * 0.1)
            .take_while(|t| *t <= until + 1e-9)
            .map(|t| {
                let a = 1.0 - v / r * t;
                TrackPoint {
                    t_s: t,
                    p: Vec3::new(c.x + r * a.cos(), c.y + r * a.sin(), 150.0),
                    v: Vec3::new(a.sin() * v, -a.cos() * v, 0.0),
                }
            })
            .collect()
    }

    fn commanded(point: Vec3, loiter_rad_m: f64) -> Hold {
        Hold {
            point: Some(point),
            loiter_rad_m,
            commanded_from: Some(5),
            entered_s: Some(0.0),
            point_slack_m: 0.0,
            motion: None,
        }
    }

    #[test]
    fn a_loiter_is_trusted_once_flown_steadily_about_its_point_in_its_direction() {
        let point = Vec3::new(1001.0, 2002.0, 150.0);
        let early = settled(&commanded(point, 80.0), &loiter_track(30.0), 30.0).unwrap_err();
        assert!(early.contains("30 s since LOITER, its circle is trusted after 35 s"), "{early}");
        assert!(settled(&commanded(point, 80.0), &loiter_track(40.0), 40.0).is_ok());
        let ccw = settled(&commanded(point, -80.0), &loiter_track(40.0), 40.0).unwrap_err();
        assert!(ccw.contains("circling clockwise, but WP_LOITER_RAD -80 says counter-clockwise"), "{ccw}");
        let far = settled(&commanded(Vec3::new(1060.0, 2000.0, 150.0), 80.0), &loiter_track(40.0), 40.0).unwrap_err();
        assert!(far.contains("60 m from its loiter point [1060, 2000] (at most 26)"), "{far}");
        // The distance flown while the command was answered widens the tolerance by as much.
        let late = Hold { point_slack_m: 40.0, ..commanded(Vec3::new(1060.0, 2000.0, 150.0), 80.0) };
        assert!(settled(&late, &loiter_track(40.0), 40.0).is_ok());
        let later = Hold { point_slack_m: 30.0, ..commanded(Vec3::new(1060.0, 2000.0, 150.0), 80.0) };
        assert!(settled(&later, &loiter_track(40.0), 40.0).unwrap_err().contains("(at most 56)"));
        // A loiter found (not commanded) is trusted as soon as it is flown steadily.
        let kept = Hold { commanded_from: None, entered_s: None, point: None, ..commanded(point, 80.0) };
        assert!(settled(&kept, &loiter_track(33.0), 33.0).is_ok());
        // The same circle flown while still climbing into it (2 m/s until 30 s): not settled
        // until level, however well it fits a circle.
        let climb = |until: f64| -> Vec<TrackPoint> {
            let z = |t: f64| 100.0 + 2.0 * t.min(30.0);
            loiter_track(until).into_iter().map(|p| TrackPoint { p: Vec3::new(p.p.x, p.p.y, z(p.t_s)), ..p }).collect()
        };
        let e = settled(&kept, &climb(33.0), 33.0).unwrap_err();
        assert!(e.contains("not level: 18 m of height change in the last 12 s (at most 5)"), "{e}");
        assert!(settled(&kept, &climb(43.0), 43.0).is_ok(), "level for the last 13 s");
    }

    #[test]
    fn the_start_is_predicted_on_the_loiter_circle_with_its_tangent_course() {
        let mut hold = commanded(Vec3::new(1000.0, 2000.0, 150.0), 80.0);
        hold.motion = Some(settled(&hold, &loiter_track(40.0), 40.0).unwrap());
        // The start command 40 s (vehicle time) on, at a 4 s lead at 10x; 3 s of lead-in.
        let (t0, lead_in) = (80.0, 3.0);
        let (start, course) = start_on_loiter(&mut hold, &loiter_track(40.0), t0, lead_in).unwrap();
        let truth = loiter_track(t0).pop().unwrap();
        let on_circle = start - truth.v * lead_in;
        assert!(
            on_circle.metric_distance(&truth.p) < 2.0,
            "on the circle where it will be: {on_circle:?} vs {:?}",
            truth.p
        );
        let c = Vec3::new(1000.0, 2000.0, 150.0);
        assert!((on_circle.metric_distance(&c) - 103.0).abs() < 1.0, "on the circle");
        let want = truth.v.x.atan2(truth.v.y).to_degrees().rem_euclid(360.0);
        let course = course.unwrap();
        let off = |a: f64, b: f64| ((a - b + 540.0).rem_euclid(360.0) - 180.0).abs();
        assert!(off(course, want) < 1.0, "tangent course {course} vs {want}");
        // Clockwise: the course is the bearing of the radius from the centre plus 90 degrees.
        let radial = (on_circle.x - c.x).atan2(on_circle.y - c.y).to_degrees();
        assert!(off(course, radial + 90.0) < 1.0, "clockwise tangent: course {course}, radius bearing {radial}");
        // A later track (the aircraft still loitering) refreshes the circle.
        let later = loiter_track(60.0);
        assert!(start_on_loiter(&mut hold, &later, 100.0, lead_in).is_some());
        assert!(matches!(hold.motion, Some(Motion::Circling { t_s, .. }) if (t_s - 60.0).abs() < 1e-6));
    }
}
