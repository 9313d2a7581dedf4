//! What the GCS knows about one vehicle, updated from its telemetry.
//!
//! Enum fields are kept as the numbers the vehicle sent, also when the dialect has no
//! name for them (see [`crate::link::codec::LENIENT`]). Telemetry outside physical range
//! ([`limits`]) is kept but marked invalid and counted in
//! [`VehicleState::invalid_samples`]: [`VehicleState::valid_position`], which `fly` plans
//! from, never returns it.

use crate::ids::{ComponentId, SystemId};
use crate::wire::{Identity, IdentityConflict, UnknownEnum};
use mavlink::dialects::common::*;
use mavlink::{MavHeader, MavlinkVersion};
use serde::Serialize;
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// Position samples kept per vehicle for motion prediction: at the 10 Hz `fly` asks for,
/// about 13 s of flight, more than half a loiter circle.
pub const TRACK_SAMPLES: usize = 128;

/// What telemetry values a vehicle can physically report; outside these a sample is
/// garbage (a broken sensor, a corrupt or spoofed frame).
pub mod limits {
    /// Fastest speed believed, m/s (over 500 km/h: far beyond the fixed-wing UAVs this
    /// service flies, and below what the GLOBAL_POSITION_INT velocity fields can carry).
    pub const MAX_SPEED_M_S: f64 = 150.0;
    /// Altitude range believed, metres AMSL (the Dead Sea shore is at -430 m; 20 km is above
    /// any such aircraft's ceiling).
    pub const MIN_ALT_AMSL_M: f64 = -1_000.0;
    pub const MAX_ALT_AMSL_M: f64 = 20_000.0;
    /// Height above home believed, metres.
    pub const MAX_ABS_REL_ALT_M: f64 = 20_000.0;
    /// GLOBAL_POSITION_INT.hdg above this (centidegrees) is garbage; `u16::MAX` is "unknown".
    pub const MAX_HEADING_CDEG: u16 = 36_000;
    /// GPS fix types of a 3D fix or better that the dialect knows (3D, DGPS, RTK float,
    /// RTK fixed, static, PPP); a newer number is not trusted as a fix.
    pub const FIX_3D: std::ops::RangeInclusive<u8> = 3..=8;

    pub fn lat_lon_ok(lat_deg: f64, lon_deg: f64) -> bool {
        (-90.0..=90.0).contains(&lat_deg) && (-180.0..=180.0).contains(&lon_deg)
    }

    pub fn alt_amsl_ok(m: f64) -> bool {
        (MIN_ALT_AMSL_M..=MAX_ALT_AMSL_M).contains(&m)
    }

    pub fn speed_ok(m_s: f64) -> bool {
        (0.0..=MAX_SPEED_M_S).contains(&m_s)
    }
}

/// Position and velocity from GLOBAL_POSITION_INT. Garbage (about 0,0) before a 3D GPS fix,
/// and possibly out of range ([`Position::valid`]): use [`VehicleState::valid_position`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Position {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_amsl_m: f64,
    pub rel_alt_m: f64,
    /// North, east, down velocity.
    pub vel_ned_m_s: [f32; 3],
    /// Heading, `None` if the vehicle does not know.
    pub heading_deg: Option<f32>,
    /// The vehicle's own clock; never compare across vehicles.
    pub time_boot_ms: u32,
    /// Every value within physical range ([`limits`]); an invalid sample is never planned
    /// from.
    pub valid: bool,
    /// When we received it (GCS clock).
    #[serde(skip)]
    pub received: Instant,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Battery {
    pub voltage_v: f32,
    /// `None` if not measured.
    pub current_a: Option<f32>,
    /// `None` if not estimated.
    pub remaining_pct: Option<u8>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Home {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_amsl_m: f64,
}

/// Where the autopilot is navigating to, from POSITION_TARGET_GLOBAL_INT: ArduPlane's
/// `next_WP_loc` (in LOITER the loiter point, set where the mode was entered; in AUTO the
/// current waypoint). ArduPlane sends none in MANUAL.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NavTarget {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// As sent (MAV_FRAME_GLOBAL: AMSL).
    pub alt_m: f64,
    /// The vehicle's own clock.
    pub time_boot_ms: u32,
    #[serde(skip)]
    pub received: Instant,
}

impl NavTarget {
    /// The target of a POSITION_TARGET_GLOBAL_INT, `None` when out of physical range.
    fn of(t: &POSITION_TARGET_GLOBAL_INT_DATA, now: Instant) -> Option<NavTarget> {
        let (lat_deg, lon_deg, alt_m) = (t.lat_int as f64 * 1e-7, t.lon_int as f64 * 1e-7, t.alt as f64);
        (limits::lat_lon_ok(lat_deg, lon_deg) && limits::alt_amsl_ok(alt_m)).then_some(NavTarget {
            lat_deg,
            lon_deg,
            alt_m,
            time_boot_ms: t.time_boot_ms,
            received: now,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MissionStatus {
    /// MISSION_CURRENT.seq.
    pub current: u16,
    /// Items on the vehicle (0 = not reported).
    pub total: u16,
    /// MISSION_STATE (0 unknown, 1 none, 2 not started, 3 active, 4 paused, 5 complete).
    pub state: u8,
    #[serde(skip)]
    pub received: Instant,
}

/// The state of one vehicle (one autopilot component), published on a `watch` channel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VehicleState {
    pub system: SystemId,
    pub component: ComponentId,
    /// The link it was heard on (its URL).
    pub link: String,
    /// MAV_TYPE (1 = fixed wing).
    pub mav_type: u8,
    /// MAV_AUTOPILOT (3 = ArduPilot, 12 = PX4).
    pub autopilot: u8,
    pub base_mode: u8,
    /// Autopilot-specific mode (ArduPlane: 10 = AUTO, 11 = RTL, 15 = GUIDED).
    pub custom_mode: u32,
    pub armed: bool,
    /// MAV_STATE.
    pub system_status: u8,
    /// Protocol version of the last frame received.
    pub mavlink2: bool,
    pub position: Option<Position>,
    pub airspeed_m_s: Option<f32>,
    pub groundspeed_m_s: Option<f32>,
    pub battery: Option<Battery>,
    pub mission: Option<MissionStatus>,
    /// Last MISSION_ITEM_REACHED seq and how many were received.
    pub last_reached: Option<u16>,
    pub reached_count: u32,
    /// GPS_RAW_INT fix type (3 = 3D fix).
    pub gps_fix_type: Option<u8>,
    pub satellites: Option<u8>,
    pub home: Option<Home>,
    pub nav_target: Option<NavTarget>,
    #[serde(skip)]
    pub last_heartbeat: Instant,
    /// Last frame of any kind (updated on every published change).
    #[serde(skip)]
    pub last_seen: Instant,
    /// The last STATUSTEXT (severity, text): why a command failed, PreArm messages, ...
    pub last_statustext: Option<(u8, String)>,
    /// No heartbeat for the stale period (5 heartbeats).
    pub stale: bool,
    pub heartbeats: u64,
    /// UDP: the address its frames are accepted from.
    pub address: Option<SocketAddr>,
    /// UDP: times it was followed to a new address after a silence.
    pub address_changes: u32,
    /// Its system id is also claimed from another address: uploads and commands are
    /// refused while this is set (see [`crate::link::ingress`]).
    pub identity_conflict: Option<IdentityConflict>,
    /// How long one of the two addresses must be silent to end a conflict.
    #[serde(skip)]
    pub conflict_silence: Duration,
    /// Telemetry samples outside physical range (NaN, latitude 214, heading 492, ...).
    pub invalid_samples: u64,
    /// The last [`TRACK_SAMPLES`] positions with a 3D fix, oldest first, one per vehicle
    /// time stamp: what a prediction of the aircraft's motion is fitted to.
    #[serde(skip)]
    pub track: VecDeque<Position>,
}

impl VehicleState {
    pub fn new(system: SystemId, component: ComponentId, link: String, now: Instant) -> Self {
        VehicleState {
            system,
            component,
            link,
            mav_type: 0,
            autopilot: 0,
            base_mode: 0,
            custom_mode: 0,
            armed: false,
            system_status: 0,
            mavlink2: true,
            position: None,
            airspeed_m_s: None,
            groundspeed_m_s: None,
            battery: None,
            mission: None,
            last_reached: None,
            reached_count: 0,
            gps_fix_type: None,
            satellites: None,
            home: None,
            nav_target: None,
            last_heartbeat: now,
            last_seen: now,
            last_statustext: None,
            stale: false,
            heartbeats: 0,
            address: None,
            address_changes: 0,
            identity_conflict: None,
            conflict_silence: Duration::ZERO,
            invalid_samples: 0,
            track: VecDeque::new(),
        }
    }

    /// Take over what the link knows about where the vehicle is heard.
    pub fn set_identity(&mut self, id: &Identity) {
        self.address = id.address;
        self.address_changes = id.address_changes;
        self.identity_conflict = id.conflict.clone();
        self.conflict_silence = id.conflict_silence;
    }

    pub fn is_ardupilot(&self) -> bool {
        self.autopilot == MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA as u8
    }

    pub fn has_3d_fix(&self) -> bool {
        self.gps_fix_type.is_some_and(|f| limits::FIX_3D.contains(&f))
    }

    /// Armed and flying: ArduPlane (and PX4) report MAV_STATE_ACTIVE only while the
    /// aircraft is in the air (`is_flying`), STANDBY on the ground, CRITICAL in a failsafe.
    pub fn airborne(&self) -> bool {
        self.armed && self.system_status == MavState::MAV_STATE_ACTIVE as u8
    }

    /// The error of anything sent while its system id is in conflict (refused meanwhile).
    pub fn conflict_error(&self) -> Option<crate::upload::MissionError> {
        let silence = self.conflict_silence;
        let c = self.identity_conflict.as_ref()?;
        Some(crate::upload::MissionError::IdentityConflict { kept: c.kept, rival: c.rival, silence })
    }

    /// What the vehicle lacks to be planned from, for error messages; `None` when ready. A
    /// system id in conflict first: which address is the vehicle is not known.
    pub fn not_ready(&self) -> Option<String> {
        if let Some(e) = self.conflict_error() {
            return Some(e.to_string());
        }
        if self.heartbeats == 0 {
            return Some("no heartbeat yet".into());
        }
        if !self.has_3d_fix() {
            return Some(format!(
                "no GPS 3D fix (fix type {})",
                self.gps_fix_type.map_or("unknown".into(), |f| f.to_string())
            ));
        }
        match &self.position {
            None => return Some("no GLOBAL_POSITION_INT yet".into()),
            Some(p) if !p.valid => return Some("its last position is out of physical range".into()),
            Some(_) => {}
        }
        if !self.airborne() {
            let status = match self.system_status {
                0 => "UNINIT",
                1 => "BOOT",
                2 => "CALIBRATING",
                3 => "STANDBY (on the ground)",
                4 => "ACTIVE",
                5 => "CRITICAL (failsafe)",
                6 => "EMERGENCY",
                7 => "POWEROFF",
                8 => "FLIGHT_TERMINATION",
                _ => "unknown",
            };
            return Some(format!(
                "not airborne (armed: {}, system status {status}, mode {})",
                if self.armed { "yes" } else { "no" },
                self.custom_mode
            ));
        }
        None
    }

    /// The position, only once the GPS has a 3D fix (before that it is about 0,0) and only
    /// if the last sample is within physical range.
    pub fn valid_position(&self) -> Option<&Position> {
        if self.has_3d_fix() { self.position.as_ref().filter(|p| p.valid) } else { None }
    }

    /// Time since the last heartbeat.
    pub fn heartbeat_age(&self, now: Instant) -> Duration {
        now.saturating_duration_since(self.last_heartbeat)
    }

    /// Apply one frame from this vehicle's system; `unknown` holds the enum values the
    /// dialect did not know (the frame's [`crate::link::codec::Frame::unknown`]). Returns
    /// true if anything published changed.
    pub fn update(
        &mut self,
        now: Instant,
        header: &MavHeader,
        version: MavlinkVersion,
        msg: &MavMessage,
        unknown: &[UnknownEnum],
    ) -> bool {
        let from_autopilot = header.component_id == self.component.0;
        self.mavlink2 = version == MavlinkVersion::V2;
        if !from_autopilot {
            return false;
        }
        let raw = |field: &str, known: u8| unknown.iter().find(|u| u.field == field).map_or(known, |u| u.value as u8);
        match msg {
            MavMessage::HEARTBEAT(h) => {
                self.mav_type = raw("type", h.mavtype as u8);
                self.autopilot = raw("autopilot", h.autopilot as u8);
                self.base_mode = h.base_mode.bits();
                self.custom_mode = h.custom_mode;
                self.armed = h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                self.system_status = raw("system_status", h.system_status as u8);
                self.last_heartbeat = now;
                self.stale = false;
                self.heartbeats += 1;
            }
            MavMessage::GLOBAL_POSITION_INT(p) => {
                let (lat_deg, lon_deg) = (p.lat as f64 * 1e-7, p.lon as f64 * 1e-7);
                let (alt_amsl_m, rel_alt_m) = (p.alt as f64 * 1e-3, p.relative_alt as f64 * 1e-3);
                let vel = [p.vx as f64 / 100.0, p.vy as f64 / 100.0, p.vz as f64 / 100.0];
                let valid = limits::lat_lon_ok(lat_deg, lon_deg)
                    && limits::alt_amsl_ok(alt_amsl_m)
                    && rel_alt_m.abs() <= limits::MAX_ABS_REL_ALT_M
                    && limits::speed_ok(vel.iter().map(|v| v * v).sum::<f64>().sqrt())
                    && (p.hdg == u16::MAX || p.hdg <= limits::MAX_HEADING_CDEG);
                if !valid {
                    self.invalid_samples += 1;
                }
                let pos = Position {
                    lat_deg,
                    lon_deg,
                    alt_amsl_m,
                    rel_alt_m,
                    vel_ned_m_s: vel.map(|v| v as f32),
                    heading_deg: (p.hdg != u16::MAX).then(|| p.hdg as f32 / 100.0),
                    time_boot_ms: p.time_boot_ms,
                    valid,
                    received: now,
                };
                // Only samples planned from go into the track the motion is predicted from.
                if self.has_3d_fix() && pos.valid {
                    // A reboot (time going back) starts a new track.
                    if self.track.back().is_some_and(|b| b.time_boot_ms > pos.time_boot_ms) {
                        self.track.clear();
                    }
                    if self.track.back().is_none_or(|b| b.time_boot_ms < pos.time_boot_ms) {
                        if self.track.len() == TRACK_SAMPLES {
                            self.track.pop_front();
                        }
                        self.track.push_back(pos);
                    }
                }
                self.position = Some(pos);
            }
            MavMessage::VFR_HUD(v) => {
                let ok = |x: f32| limits::speed_ok(x as f64).then_some(x);
                self.airspeed_m_s = ok(v.airspeed);
                self.groundspeed_m_s = ok(v.groundspeed);
                if self.airspeed_m_s.is_none() || self.groundspeed_m_s.is_none() {
                    self.invalid_samples += 1;
                }
            }
            MavMessage::SYS_STATUS(s) => {
                self.battery = Some(Battery {
                    voltage_v: s.voltage_battery as f32 / 1000.0,
                    current_a: (s.current_battery >= 0).then(|| s.current_battery as f32 / 100.0),
                    remaining_pct: (s.battery_remaining >= 0).then_some(s.battery_remaining as u8),
                })
            }
            MavMessage::MISSION_CURRENT(c) => {
                let state = raw("mission_state", c.mission_state as u8);
                self.mission = Some(MissionStatus { current: c.seq, total: c.total, state, received: now })
            }
            MavMessage::MISSION_ITEM_REACHED(r) => {
                self.last_reached = Some(r.seq);
                self.reached_count += 1;
            }
            MavMessage::GPS_RAW_INT(g) => {
                self.gps_fix_type = Some(raw("fix_type", g.fix_type as u8));
                self.satellites = (g.satellites_visible != u8::MAX).then_some(g.satellites_visible);
            }
            MavMessage::HOME_POSITION(h) => {
                let home = Home {
                    lat_deg: h.latitude as f64 * 1e-7,
                    lon_deg: h.longitude as f64 * 1e-7,
                    alt_amsl_m: h.altitude as f64 * 1e-3,
                };
                // Home is planned from (item 0): an out-of-range one keeps the last good one.
                if limits::lat_lon_ok(home.lat_deg, home.lon_deg) && limits::alt_amsl_ok(home.alt_amsl_m) {
                    self.home = Some(home);
                } else {
                    self.invalid_samples += 1;
                }
            }
            MavMessage::POSITION_TARGET_GLOBAL_INT(t) => match NavTarget::of(t, now) {
                Some(t) => self.nav_target = Some(t),
                None => self.invalid_samples += 1,
            },
            MavMessage::STATUSTEXT(t) => {
                let text = String::from_utf8_lossy(&t.text[..]).trim_end_matches('\0').to_string();
                self.last_statustext = Some((raw("severity", t.severity as u8), text));
            }
            _ => return false,
        }
        self.last_seen = now;
        true
    }
}

/// Something that happened to a vehicle, for subscribers that must not miss it (a
/// `watch` only keeps the latest state).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum VehicleEvent {
    /// MISSION_ITEM_REACHED.
    Reached {
        seq: u16,
        #[serde(skip)]
        at: Instant,
    },
    /// MISSION_CURRENT reported a different item than before.
    CurrentChanged {
        seq: u16,
        #[serde(skip)]
        at: Instant,
    },
    /// Mode or armed state changed (HEARTBEAT).
    ModeChanged {
        custom_mode: u32,
        armed: bool,
        #[serde(skip)]
        at: Instant,
    },
    /// STATUSTEXT (chunked texts are not reassembled).
    StatusText {
        severity: u8,
        text: String,
        #[serde(skip)]
        at: Instant,
    },
    /// No heartbeat for the stale period (`true`), or heartbeats again (`false`).
    Stale {
        stale: bool,
        #[serde(skip)]
        at: Instant,
    },
}

impl VehicleState {
    /// Apply a frame and return the events it causes (see [`VehicleState::update`]).
    pub fn update_with_events(
        &mut self,
        now: Instant,
        header: &MavHeader,
        version: MavlinkVersion,
        msg: &MavMessage,
        unknown: &[UnknownEnum],
        events: &mut Vec<VehicleEvent>,
    ) -> bool {
        let before = (self.custom_mode, self.armed, self.mission.map(|m| m.current), self.heartbeats, self.stale);
        let changed = self.update(now, header, version, msg, unknown);
        if !changed {
            return false;
        }
        match msg {
            MavMessage::MISSION_ITEM_REACHED(r) => events.push(VehicleEvent::Reached { seq: r.seq, at: now }),
            MavMessage::MISSION_CURRENT(c) if before.2 != Some(c.seq) => {
                events.push(VehicleEvent::CurrentChanged { seq: c.seq, at: now })
            }
            // The first heartbeat sets the mode; later ones report changes.
            MavMessage::HEARTBEAT(_) if before.3 > 0 && (before.0, before.1) != (self.custom_mode, self.armed) => {
                events.push(VehicleEvent::ModeChanged { custom_mode: self.custom_mode, armed: self.armed, at: now })
            }
            MavMessage::HEARTBEAT(_) if before.4 => events.push(VehicleEvent::Stale { stale: false, at: now }),
            MavMessage::STATUSTEXT(_) => {
                if let Some((severity, text)) = self.last_statustext.clone() {
                    events.push(VehicleEvent::StatusText { severity, text, at: now })
                }
            }
            _ => {}
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(comp: u8) -> MavHeader {
        MavHeader { system_id: 3, component_id: comp, sequence: 0 }
    }

    #[test]
    fn telemetry_updates_state_and_position_is_valid_only_with_a_3d_fix() {
        let t0 = Instant::now();
        let mut s = VehicleState::new(SystemId(3), ComponentId(1), "udpin:x".into(), t0);
        let mut ev = Vec::new();
        let v2 = MavlinkVersion::V2;
        let pos = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            lat: -353_632_620,
            lon: 1_491_652_370,
            alt: 584_000,
            relative_alt: 100_000,
            vx: 1000,
            hdg: u16::MAX,
            ..GLOBAL_POSITION_INT_DATA::DEFAULT
        });
        assert!(s.update_with_events(t0, &h(1), v2, &pos, &[], &mut ev));
        assert!(s.position.is_some() && s.valid_position().is_none(), "no fix yet");
        let gps = MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            satellites_visible: 9,
            ..GPS_RAW_INT_DATA::DEFAULT
        });
        s.update_with_events(t0, &h(1), v2, &gps, &[], &mut ev);
        let p = s.valid_position().unwrap();
        assert!((p.lat_deg + 35.363262).abs() < 1e-9 && (p.rel_alt_m - 100.0).abs() < 1e-9);
        assert_eq!(p.vel_ned_m_s[0], 10.0);
        assert_eq!(p.heading_deg, None);
        // Another component of the same system does not overwrite the autopilot's state.
        let other = MavMessage::VFR_HUD(VFR_HUD_DATA { airspeed: 99.0, ..VFR_HUD_DATA::DEFAULT });
        assert!(!s.update_with_events(t0, &h(154), v2, &other, &[], &mut ev));
        assert_eq!(s.airspeed_m_s, None);
        assert!(ev.is_empty());
    }

    #[test]
    fn events_for_reached_current_mode_statustext_and_fresh_again() {
        let t0 = Instant::now();
        let mut s = VehicleState::new(SystemId(3), ComponentId(1), "l".into(), t0);
        let mut ev = Vec::new();
        let v2 = MavlinkVersion::V2;
        let hb = |mode: u32, armed: bool| {
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: mode,
                mavtype: MavType::MAV_TYPE_FIXED_WING,
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode: base,
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            })
        };
        s.update_with_events(t0, &h(1), v2, &hb(5, false), &[], &mut ev);
        assert!(ev.is_empty(), "the first heartbeat sets the mode: {ev:?}");
        s.update_with_events(t0, &h(1), v2, &hb(10, true), &[], &mut ev);
        s.stale = true;
        s.update_with_events(t0, &h(1), v2, &hb(10, true), &[], &mut ev);
        let cur = MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA { seq: 2, ..MISSION_CURRENT_DATA::DEFAULT });
        s.update_with_events(t0, &h(1), v2, &cur, &[], &mut ev);
        s.update_with_events(t0, &h(1), v2, &cur, &[], &mut ev); // unchanged: no event
        let reached = MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq: 1 });
        s.update_with_events(t0, &h(1), v2, &reached, &[], &mut ev);
        let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: MavSeverity::MAV_SEVERITY_CRITICAL,
            text: "PreArm: GPS".into(),
            ..STATUSTEXT_DATA::DEFAULT
        });
        s.update_with_events(t0, &h(1), v2, &text, &[], &mut ev);
        let kinds: Vec<String> = ev
            .iter()
            .map(|e| match e {
                VehicleEvent::ModeChanged { custom_mode, armed, .. } => format!("mode {custom_mode} {armed}"),
                VehicleEvent::Stale { stale, .. } => format!("stale {stale}"),
                VehicleEvent::CurrentChanged { seq, .. } => format!("current {seq}"),
                VehicleEvent::Reached { seq, .. } => format!("reached {seq}"),
                VehicleEvent::StatusText { severity, text, .. } => format!("text {severity} {text}"),
            })
            .collect();
        assert_eq!(kinds, ["mode 10 true", "stale false", "current 2", "reached 1", "text 2 PreArm: GPS"]);
        assert!(s.armed && s.custom_mode == 10 && s.is_ardupilot() && !s.stale);
        assert_eq!(s.last_reached, Some(1));
    }

    #[test]
    fn out_of_range_telemetry_is_marked_invalid_and_never_a_valid_position() {
        let t0 = Instant::now();
        let mut s = VehicleState::new(SystemId(3), ComponentId(1), "l".into(), t0);
        let v2 = MavlinkVersion::V2;
        let mut ev = Vec::new();
        let gps = MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            ..GPS_RAW_INT_DATA::DEFAULT
        });
        s.update_with_events(t0, &h(1), v2, &gps, &[], &mut ev);
        let good = GLOBAL_POSITION_INT_DATA {
            lat: 223_149_000,
            lon: 873_105_000,
            alt: 250_000,
            relative_alt: 200_000,
            vx: 2000,
            hdg: 4500,
            ..GLOBAL_POSITION_INT_DATA::DEFAULT
        };
        s.update_with_events(t0, &h(1), v2, &MavMessage::GLOBAL_POSITION_INT(good.clone()), &[], &mut ev);
        assert!(s.valid_position().is_some());
        // What the issue saw on the wire: lat 214.75, heading 492, and friends.
        for bad in [
            GLOBAL_POSITION_INT_DATA { lat: 2_147_483_647, ..good.clone() },
            GLOBAL_POSITION_INT_DATA { lon: -1_800_000_001, ..good.clone() },
            GLOBAL_POSITION_INT_DATA { hdg: 49_200, ..good.clone() },
            GLOBAL_POSITION_INT_DATA { alt: 99_999_000, ..good.clone() },
            GLOBAL_POSITION_INT_DATA { relative_alt: -30_000_000, ..good.clone() },
            GLOBAL_POSITION_INT_DATA { vx: 30_000, vy: 30_000, ..good.clone() },
        ] {
            s.update_with_events(t0, &h(1), v2, &MavMessage::GLOBAL_POSITION_INT(bad.clone()), &[], &mut ev);
            assert!(s.valid_position().is_none(), "{bad:?}");
            assert!(s.position.is_some_and(|p| !p.valid));
        }
        assert_eq!(s.invalid_samples, 6);
        // Unknown heading (u16::MAX) is not garbage.
        let unknown_hdg = GLOBAL_POSITION_INT_DATA { hdg: u16::MAX, ..good.clone() };
        s.update_with_events(t0, &h(1), v2, &MavMessage::GLOBAL_POSITION_INT(unknown_hdg), &[], &mut ev);
        assert!(s.valid_position().is_some_and(|p| p.heading_deg.is_none()));
        // Speeds: NaN, infinite, 1e38, negative are not speeds.
        for v in [f32::NAN, f32::INFINITY, 1e38, -3.0] {
            let hud = MavMessage::VFR_HUD(VFR_HUD_DATA { airspeed: v, groundspeed: 21.0, ..VFR_HUD_DATA::DEFAULT });
            s.update_with_events(t0, &h(1), v2, &hud, &[], &mut ev);
            assert_eq!((s.airspeed_m_s, s.groundspeed_m_s), (None, Some(21.0)), "{v}");
        }
        // A home at latitude 200 keeps the last good home.
        let home = |lat| MavMessage::HOME_POSITION(HOME_POSITION_DATA { latitude: lat, ..HOME_POSITION_DATA::DEFAULT });
        s.update_with_events(t0, &h(1), v2, &home(100_000_000), &[], &mut ev);
        s.update_with_events(t0, &h(1), v2, &home(2_000_000_000), &[], &mut ev);
        assert!((s.home.unwrap().lat_deg - 10.0).abs() < 1e-9);
        assert_eq!(s.invalid_samples, 11);
    }

    #[test]
    fn the_navigation_target_is_kept_and_garbage_counted() {
        let t0 = Instant::now();
        let mut s = VehicleState::new(SystemId(3), ComponentId(1), "l".into(), t0);
        let mut ev = Vec::new();
        // ArduPlane in LOITER: its loiter point, MAV_FRAME_GLOBAL, altitude AMSL.
        let target = |lat: i32| {
            MavMessage::POSITION_TARGET_GLOBAL_INT(POSITION_TARGET_GLOBAL_INT_DATA {
                time_boot_ms: 70_844,
                lat_int: lat,
                lon_int: 1_491_700_000,
                alt: 683.9,
                ..POSITION_TARGET_GLOBAL_INT_DATA::DEFAULT
            })
        };
        assert!(s.update_with_events(t0, &h(1), MavlinkVersion::V2, &target(-353_600_000), &[], &mut ev));
        let t = s.nav_target.unwrap();
        assert!((t.lat_deg + 35.36).abs() < 1e-9 && (t.alt_m - 683.9).abs() < 1e-3 && t.time_boot_ms == 70_844);
        s.update_with_events(t0, &h(1), MavlinkVersion::V2, &target(2_000_000_000), &[], &mut ev);
        assert_eq!((s.nav_target, s.invalid_samples), (Some(t), 1), "latitude 200 keeps the last good target");
    }

    #[test]
    fn unknown_enum_values_are_kept_as_numbers_and_unknown_fixes_are_no_fix() {
        let t0 = Instant::now();
        let mut s = VehicleState::new(SystemId(3), ComponentId(1), "l".into(), t0);
        let v2 = MavlinkVersion::V2;
        let mut ev = Vec::new();
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::DEFAULT);
        let unknown = [UnknownEnum { field: "type", value: 99 }, UnknownEnum { field: "system_status", value: 255 }];
        s.update_with_events(t0, &h(1), v2, &hb, &unknown, &mut ev);
        assert_eq!((s.mav_type, s.system_status, s.heartbeats), (99, 255, 1));
        let gps = MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA::DEFAULT);
        s.update_with_events(t0, &h(1), v2, &gps, &[UnknownEnum { field: "fix_type", value: 12 }], &mut ev);
        assert_eq!(s.gps_fix_type, Some(12));
        assert!(!s.has_3d_fix(), "a fix type the dialect does not know is not trusted");
        let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA { text: "x".into(), ..STATUSTEXT_DATA::DEFAULT });
        s.update_with_events(t0, &h(1), v2, &text, &[UnknownEnum { field: "severity", value: 9 }], &mut ev);
        assert_eq!(s.last_statustext.as_ref().map(|t| t.0), Some(9));
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!((json["mav_type"].as_u64(), json["system_status"].as_u64()), (Some(99), Some(255)));
    }
}
