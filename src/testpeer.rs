//! An in-process simulated vehicle for tests and benchmarks: the vehicle side of the
//! mission protocol (ArduPilot-like by default: legacy MISSION_REQUEST, re-request after
//! 1 s, MAV_MISSION_INVALID_SEQUENCE for every out-of-sequence item, item 0 read back as
//! home, `_INT` frames read back as their non-INT twins), commands with COMMAND_ACK, and a
//! heartbeat with telemetry.
//!
//! Three layers, usable separately:
//! - [`SimVehicle`]: sans-IO core (messages and time in, messages out);
//! - [`SimNet`]: a deterministic virtual network joining one [`Machine`] and one
//!   [`SimVehicle`], with a per-message fate (drop, duplicate, delay) for unit tests;
//! - [`TestPeer`]: the core on a real UDP socket (like a SITL instance), with loss,
//!   duplication and delay knobs, for integration tests and benchmarks.

// The legacy MISSION_REQUEST / MISSION_ITEM / MISSION_SET_CURRENT are deprecated in the
// dialect but still part of the protocol as ArduPilot speaks it.
#![allow(deprecated)]

use crate::ids::{ComponentId, SystemId};
use crate::link::codec::{self, Decoded, Framer};
use crate::mission::MissionItem;
use crate::mission::items::frame;
use crate::upload::wire;
use crate::upload::{Machine, MissionError};
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use std::collections::{BTreeMap, VecDeque};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Behaviour of a simulated vehicle.
#[derive(Debug, Clone)]
pub struct SimConfig {
    pub system: SystemId,
    pub component: ComponentId,
    /// What the heartbeat says (ArduPilot or PX4).
    pub autopilot: MavAutopilot,
    /// Re-request the expected item after this long without it (ArduPilot 1 s, PX4 0.25 s).
    pub rerequest: Duration,
    /// Abort an upload after this long without an item (ArduPilot 8 s): OPERATION_CANCELLED.
    pub upload_timeout: Duration,
    /// Request items with the legacy MISSION_REQUEST (ArduPilot) instead of _INT.
    pub legacy_requests: bool,
    /// Answer out-of-sequence items with MAV_MISSION_INVALID_SEQUENCE (ArduPilot) or drop
    /// them silently (PX4).
    pub nack_out_of_sequence: bool,
    /// Read item 0 back as the home position (ArduPilot).
    pub home_as_item0: bool,
    /// Store every item received during an upload, whatever its seq, and finish when
    /// `count` items were stored (MAVSDK's MissionRawServer does this).
    pub append_every_item: bool,
    /// Answer an item that arrives after the upload completed with ACK(ACCEPTED) again
    /// (PX4) instead of MAV_MISSION_ERROR (ArduPilot: "not receiving").
    pub ack_again_when_idle: bool,
    /// Read `_INT` frames back as their non-INT twins (ArduPilot).
    pub readback_non_int_frames: bool,
    /// Read items back as ArduPlane stores them ([`crate::upload::ardupilot_plane_stored`]:
    /// param1/param4 of waypoints dropped, radii in whole metres, DO_* in frame 0, ...).
    pub ardupilot_storage: bool,
    /// Answer MISSION_COUNT with this error (e.g. NO_SPACE) instead of requesting.
    pub reject_count: Option<MavMissionResult>,
    /// Answer the item with this seq with this error.
    pub reject_item: Option<(u16, MavMissionResult)>,
    /// Stop answering anything after this many items were accepted in an upload.
    pub silent_after_items: Option<u16>,
    /// On download, alter the z of this item (a vehicle that stored something else).
    pub corrupt_readback: Option<u16>,
    /// Heartbeat and telemetry period; `None` = none.
    pub heartbeat: Option<Duration>,
    /// Send MAVLink 1 frames (receive side is always both).
    pub mavlink1: bool,
    pub home: (i32, i32, f32),
    /// Parameters answered to PARAM_REQUEST_READ by name (others get no answer, as on
    /// ArduPilot).
    pub params: Vec<(String, f32)>,
    /// MISSION_CURRENT only names NAV items: a set-current to a DO item makes the next NAV
    /// item current (ArduPlane). Otherwise the item set is reported as it is.
    pub current_is_nav_only: bool,
}

/// ArduPlane 4.5's values of the parameters `fly` reads, as in its SITL `plane.parm`.
pub fn arduplane_params() -> Vec<(String, f32)> {
    [
        ("AIRSPEED_CRUISE", 22.0),
        ("AIRSPEED_MIN", 10.0),
        ("AIRSPEED_MAX", 30.0),
        ("ROLL_LIMIT_DEG", 65.0),
        ("TECS_CLMB_MAX", 5.0),
        ("TECS_SINK_MAX", 5.0),
        ("NAVL1_PERIOD", 15.0),
        ("NAVL1_DAMPING", 0.75),
        ("WP_RADIUS", 50.0),
    ]
    .into_iter()
    .map(|(n, v)| (n.to_string(), v))
    .collect()
}

impl SimConfig {
    /// An ArduPlane-like vehicle with system id `sysid`.
    pub fn ardupilot(sysid: u8) -> Self {
        SimConfig {
            system: SystemId(sysid),
            component: ComponentId::AUTOPILOT,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            rerequest: Duration::from_secs(1),
            upload_timeout: Duration::from_secs(8),
            legacy_requests: true,
            nack_out_of_sequence: true,
            home_as_item0: true,
            ardupilot_storage: true,
            append_every_item: false,
            ack_again_when_idle: false,
            readback_non_int_frames: true,
            reject_count: None,
            reject_item: None,
            silent_after_items: None,
            corrupt_readback: None,
            heartbeat: Some(Duration::from_secs(1)),
            mavlink1: false,
            home: (-353632620, 1491652370, 584.0),
            params: arduplane_params(),
            current_is_nav_only: true,
        }
    }

    /// A vehicle like MAVSDK's MissionRawServer: MISSION_REQUEST_INT, 0.5 s re-request,
    /// every received item stored (duplicates corrupt the mission), exact read-back.
    pub fn mavsdk(sysid: u8) -> Self {
        SimConfig { rerequest: Duration::from_millis(500), append_every_item: true, ..Self::px4(sysid) }
    }

    /// A PX4-like vehicle: MISSION_REQUEST_INT, 250 ms re-request, out-of-sequence items
    /// silently dropped, items read back as sent.
    pub fn px4(sysid: u8) -> Self {
        SimConfig {
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            rerequest: Duration::from_millis(250),
            legacy_requests: false,
            nack_out_of_sequence: false,
            home_as_item0: false,
            ardupilot_storage: false,
            ack_again_when_idle: true,
            readback_non_int_frames: false,
            params: Vec::new(),
            current_is_nav_only: false,
            ..Self::ardupilot(sysid)
        }
    }
}

/// Counters of the simulated vehicle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimStats {
    pub items_accepted: u32,
    pub out_of_sequence: u32,
    pub rerequests: u32,
    pub uploads_completed: u32,
    pub commands: u32,
    /// Accepted set-currents: on ArduPlane each one restarts the mission from that item.
    pub set_current_accepted: u32,
    pub param_requests: u32,
}

#[derive(Debug)]
struct Receiving {
    count: u16,
    staged: Vec<MissionItem>,
    last_request: Instant,
    last_item: Instant,
}

/// The sans-IO simulated vehicle.
#[derive(Debug)]
pub struct SimVehicle {
    pub cfg: SimConfig,
    mission: Vec<MissionItem>,
    receiving: Option<Receiving>,
    gcs: (u8, u8),
    current: u16,
    armed: bool,
    custom_mode: u32,
    next_heartbeat: Option<Instant>,
    silent: bool,
    out: VecDeque<MavMessage>,
    pub stats: SimStats,
}

impl SimVehicle {
    pub fn new(cfg: SimConfig, now: Instant) -> Self {
        let next_heartbeat = cfg.heartbeat.map(|_| now);
        SimVehicle {
            cfg,
            mission: Vec::new(),
            receiving: None,
            gcs: (255, 190),
            current: 0,
            armed: false,
            custom_mode: 0,
            next_heartbeat,
            silent: false,
            out: VecDeque::new(),
            stats: SimStats::default(),
        }
    }

    pub fn header(&self) -> MavHeader {
        MavHeader { system_id: self.cfg.system.0 as u32, component_id: self.cfg.component.0, sequence: 0 }
    }

    /// The stored mission (as uploaded; item 0 is what was sent, not home).
    pub fn mission(&self) -> &[MissionItem] {
        &self.mission
    }

    pub fn set_mission(&mut self, items: Vec<MissionItem>) {
        self.mission = items;
    }

    pub fn current(&self) -> u16 {
        self.current
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    pub fn custom_mode(&self) -> u32 {
        self.custom_mode
    }

    /// Stop (or resume) answering and sending anything, heartbeats included.
    pub fn set_silent(&mut self, silent: bool) {
        self.silent = silent;
    }

    pub fn poll_transmit(&mut self) -> Option<MavMessage> {
        self.out.pop_front()
    }

    /// The next time [`SimVehicle::tick`] has something to do.
    pub fn next_deadline(&self) -> Option<Instant> {
        let r = self
            .receiving
            .as_ref()
            .map(|r| (r.last_request + self.cfg.rerequest).min(r.last_item + self.cfg.upload_timeout));
        match (r, self.next_heartbeat) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    fn request(&mut self, seq: u16) {
        let (ts, tc) = self.gcs;
        let mission_type = wire::MISSION;
        self.out.push_back(if self.cfg.legacy_requests {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: ts,
                target_component: tc,
                mission_type,
            })
        } else {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: ts,
                target_component: tc,
                mission_type,
            })
        });
    }

    fn ack(&mut self, result: MavMissionResult) {
        let (ts, tc) = self.gcs;
        self.out.push_back(MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: ts,
            target_component: tc,
            mavtype: result,
            mission_type: wire::MISSION,
            opaque_id: 0,
        }));
    }

    fn mission_current(&self) -> MavMessage {
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.current,
            total: self.mission.len().saturating_sub(1) as u16,
            mission_state: if self.mission.is_empty() {
                MissionState::MISSION_STATE_NO_MISSION
            } else {
                MissionState::MISSION_STATE_NOT_STARTED
            },
            ..MISSION_CURRENT_DATA::DEFAULT
        })
    }

    fn readback(&self, seq: u16) -> MissionItem {
        let mut it = self.mission[seq as usize];
        it.seq = seq;
        if seq == 0 && self.cfg.home_as_item0 {
            let (lat, lon, alt) = self.cfg.home;
            it = MissionItem {
                seq: 0,
                frame: frame::GLOBAL,
                command: 16,
                current: 0,
                autocontinue: 1,
                param1: 0.0,
                param2: 0.0,
                param3: 0.0,
                param4: 0.0,
                x: lat,
                y: lon,
                z: alt,
                planned_time_s: None,
            };
        }
        if self.cfg.ardupilot_storage && !(seq == 0 && self.cfg.home_as_item0) {
            it = crate::upload::ardupilot_plane_stored(&it);
            it.seq = seq;
        }
        if self.cfg.readback_non_int_frames {
            it.frame = frame::canonical(it.frame);
        }
        if self.cfg.corrupt_readback == Some(seq) {
            it.z += 1.0;
        }
        it.current = (seq == self.current) as u8;
        it
    }

    fn send_item(&mut self, seq: u16, int: bool) {
        let (ts, tc) = self.gcs;
        let gcs = wire::Peer {
            gcs_system: self.cfg.system,
            gcs_component: self.cfg.component,
            system: SystemId(ts),
            component: ComponentId(tc),
        };
        let it = self.readback(seq);
        let msg = match wire::item_int(&gcs, seq, &it) {
            Ok(MavMessage::MISSION_ITEM_INT(d)) if !int => MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                param1: d.param1,
                param2: d.param2,
                param3: d.param3,
                param4: d.param4,
                x: d.x as f32 / 1e7,
                y: d.y as f32 / 1e7,
                z: d.z,
                seq,
                command: d.command,
                target_system: ts,
                target_component: tc,
                frame: d.frame,
                current: d.current,
                autocontinue: d.autocontinue,
                mission_type: d.mission_type,
            }),
            Ok(m) => m,
            Err(_) => return,
        };
        self.out.push_back(msg);
    }

    fn command_ack(&mut self, command: MavCmd, result: MavResult) {
        let (ts, tc) = self.gcs;
        self.out.push_back(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            target_system: ts,
            target_component: tc,
            ..COMMAND_ACK_DATA::DEFAULT
        }));
    }

    fn on_item(&mut self, now: Instant, item: MissionItem) {
        let Some(r) = self.receiving.as_mut() else {
            // Not receiving: PX4 repeats the ACK for a repeat of the last item; ArduPilot
            // answers any item with MAV_MISSION_ERROR.
            if !self.cfg.ack_again_when_idle {
                self.ack(MavMissionResult::MAV_MISSION_ERROR);
            } else if !self.mission.is_empty() && item.seq as usize == self.mission.len() - 1 {
                self.ack(MavMissionResult::MAV_MISSION_ACCEPTED);
            }
            return;
        };
        if item.seq as usize != r.staged.len() && !self.cfg.append_every_item {
            self.stats.out_of_sequence += 1;
            if self.cfg.nack_out_of_sequence {
                self.ack(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
            }
            return;
        }
        if let Some((seq, res)) = self.cfg.reject_item
            && seq == item.seq
        {
            self.receiving = None;
            self.ack(res);
            return;
        }
        r.staged.push(item);
        r.last_item = now;
        self.stats.items_accepted += 1;
        if self.cfg.silent_after_items.is_some_and(|n| self.stats.items_accepted >= n as u32) {
            self.silent = true;
            return;
        }
        if r.staged.len() == r.count as usize {
            let r = self.receiving.take().expect("receiving");
            self.mission = r.staged;
            self.stats.uploads_completed += 1;
            self.ack(MavMissionResult::MAV_MISSION_ACCEPTED);
        } else {
            let next = r.staged.len() as u16;
            r.last_request = now;
            self.request(next);
        }
    }

    pub fn handle(&mut self, now: Instant, header: &MavHeader, msg: &MavMessage) {
        if self.silent {
            return;
        }
        use mavlink::Message;
        if let Some(t) = msg.target_system_id()
            && t != 0
            && t != self.cfg.system.0
        {
            return;
        }
        if matches!(msg, MavMessage::HEARTBEAT(_)) {
            return;
        }
        self.gcs = (header.system_id as u8, header.component_id);
        match msg {
            MavMessage::MISSION_COUNT(c) => {
                if let Some(res) = self.cfg.reject_count {
                    self.ack(res);
                } else if c.count == 0 {
                    self.mission.clear();
                    self.receiving = None;
                    self.ack(MavMissionResult::MAV_MISSION_ACCEPTED);
                } else {
                    self.receiving =
                        Some(Receiving { count: c.count, staged: Vec::new(), last_request: now, last_item: now });
                    self.request(0);
                }
            }
            MavMessage::MISSION_ITEM_INT(d) => self.on_item(now, wire::from_item_int(d)),
            MavMessage::MISSION_ITEM(d) => self.on_item(now, wire::from_item_float(d)),
            MavMessage::MISSION_REQUEST_LIST(_) => {
                let (ts, tc) = self.gcs;
                self.out.push_back(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: self.mission.len() as u16,
                    target_system: ts,
                    target_component: tc,
                    mission_type: wire::MISSION,
                    opaque_id: 0,
                }));
            }
            MavMessage::MISSION_REQUEST_INT(r) => self.on_download_request(r.seq, true),
            MavMessage::MISSION_REQUEST(r) => self.on_download_request(r.seq, false),
            MavMessage::MISSION_CLEAR_ALL(_) => {
                self.mission.clear();
                self.current = 0;
                self.ack(MavMissionResult::MAV_MISSION_ACCEPTED);
            }
            MavMessage::MISSION_SET_CURRENT(s) if self.set_current(s.seq) => {
                self.out.push_back(self.mission_current());
            }
            MavMessage::COMMAND_LONG(c) => self.on_command(c),
            MavMessage::PARAM_REQUEST_READ(r) => {
                self.stats.param_requests += 1;
                let name = crate::upload::param::param_name(&r.param_id[..]);
                let count = self.cfg.params.len() as u16;
                let found = self
                    .cfg
                    .params
                    .iter()
                    .enumerate()
                    .find(|(i, (n, _))| if r.param_index >= 0 { *i == r.param_index as usize } else { *n == name });
                if let Some((i, (n, v))) = found {
                    self.out.push_back(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                        param_value: *v,
                        param_count: count,
                        param_index: i as u16,
                        param_id: n.as_str().into(),
                        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                    }));
                }
            }
            _ => {}
        }
    }

    fn on_download_request(&mut self, seq: u16, int: bool) {
        if (seq as usize) < self.mission.len() {
            self.send_item(seq, int);
        } else {
            let (ts, tc) = self.gcs;
            self.out.push_back(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: self.mission.len() as u16,
                target_system: ts,
                target_component: tc,
                mission_type: wire::MISSION,
                opaque_id: 0,
            }));
            self.ack(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
        }
    }

    fn on_command(&mut self, c: &COMMAND_LONG_DATA) {
        self.stats.commands += 1;
        let result = match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                self.armed = c.param1 == 1.0;
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                self.custom_mode = c.param2 as u32;
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_MISSION_START | MavCmd::MAV_CMD_DO_CHANGE_SPEED | MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                if c.param1 as u32 == 242 {
                    self.out.push_back(self.home_position());
                }
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
                if self.set_current(c.param1 as u16) {
                    self.command_ack(c.command, MavResult::MAV_RESULT_ACCEPTED);
                    self.out.push_back(self.mission_current());
                    return;
                }
                self.status_text("Mission item out of range");
                MavResult::MAV_RESULT_DENIED
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        self.command_ack(c.command, result);
    }

    /// Make item `seq` current as ArduPlane does (with `current_is_nav_only`): a DO item
    /// is run and the first NAV item at or after it becomes current. False if out of range.
    fn set_current(&mut self, seq: u16) -> bool {
        if (seq as usize) >= self.mission.len() {
            return false;
        }
        let mut cur = seq.max(1);
        if self.cfg.current_is_nav_only {
            while (cur as usize) < self.mission.len()
                && !crate::mission::items::cmd::is_nav(self.mission[cur as usize].command)
            {
                cur += 1;
            }
            if cur as usize >= self.mission.len() {
                return false;
            }
        } else {
            cur = seq;
        }
        self.current = cur;
        self.stats.set_current_accepted += 1;
        true
    }

    fn status_text(&mut self, text: &str) {
        self.out.push_back(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: MavSeverity::MAV_SEVERITY_WARNING,
            text: text.into(),
            ..STATUSTEXT_DATA::DEFAULT
        }));
    }

    /// Report an item as reached (MISSION_ITEM_REACHED), as if the aircraft had flown it.
    pub fn reach(&mut self, seq: u16) {
        self.out.push_back(MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq }));
    }

    fn home_position(&self) -> MavMessage {
        let (lat, lon, alt) = self.cfg.home;
        MavMessage::HOME_POSITION(HOME_POSITION_DATA {
            latitude: lat,
            longitude: lon,
            altitude: (alt * 1000.0) as i32,
            ..HOME_POSITION_DATA::DEFAULT
        })
    }

    /// Periodic work: re-requests, upload timeout, heartbeat and telemetry.
    pub fn tick(&mut self, now: Instant) {
        if self.silent {
            if let Some(t) = self.next_heartbeat.as_mut() {
                *t = now + self.cfg.heartbeat.unwrap_or_default();
            }
            if let Some(r) = self.receiving.as_mut() {
                r.last_request = now;
                r.last_item = now;
            }
            return;
        }
        if let Some(r) = self.receiving.as_mut() {
            if now >= r.last_item + self.cfg.upload_timeout {
                self.receiving = None;
                self.ack(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED);
            } else if now >= r.last_request + self.cfg.rerequest {
                r.last_request = now;
                let next = r.staged.len() as u16;
                self.stats.rerequests += 1;
                self.request(next);
            }
        }
        if let (Some(t), Some(period)) = (self.next_heartbeat, self.cfg.heartbeat)
            && now >= t
        {
            self.next_heartbeat = Some(now + period);
            self.telemetry();
        }
    }

    fn telemetry(&mut self) {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        self.out.push_back(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.custom_mode,
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: self.cfg.autopilot,
            base_mode: base,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        }));
        let (lat, lon, alt) = self.cfg.home;
        self.out.push_back(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            lat,
            lon,
            alt: (alt * 1000.0) as i32,
            vx: 100,
            ..GLOBAL_POSITION_INT_DATA::DEFAULT
        }));
        self.out.push_back(MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            lat,
            lon,
            satellites_visible: 10,
            ..GPS_RAW_INT_DATA::DEFAULT
        }));
        self.out.push_back(MavMessage::VFR_HUD(VFR_HUD_DATA {
            airspeed: 22.0,
            groundspeed: 21.0,
            ..VFR_HUD_DATA::DEFAULT
        }));
        self.out.push_back(MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            voltage_battery: 12600,
            current_battery: 350,
            battery_remaining: 87,
            ..SYS_STATUS_DATA::DEFAULT
        }));
        self.out.push_back(self.mission_current());
        self.out.push_back(self.home_position());
    }
}

/// Direction of a message on a [`SimNet`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dir {
    ToVehicle,
    ToGcs,
}

/// What happens to one message on a [`SimNet`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fate {
    Deliver,
    Drop,
    Duplicate,
    /// Deliver this much later than normal (reorders it behind later messages).
    Delay(Duration),
}

type FateFn = Box<dyn FnMut(Dir, u64, &MavMessage) -> Fate>;

/// A deterministic virtual network between one protocol [`Machine`] (the GCS side) and one
/// [`SimVehicle`], on a virtual clock. `fate(direction, index, message)` decides each
/// message's fate; `index` counts the messages sent in that direction from 0.
pub struct SimNet {
    pub now: Instant,
    pub latency: Duration,
    fate: FateFn,
    inflight: BTreeMap<(Instant, u64), (Dir, MavMessage)>,
    serial: u64,
    sent: [u64; 2],
    /// Messages delivered, per direction.
    pub delivered: [u64; 2],
}

impl SimNet {
    pub fn new(latency: Duration) -> Self {
        SimNet {
            now: Instant::now(),
            latency,
            fate: Box::new(|_, _, _| Fate::Deliver),
            inflight: BTreeMap::new(),
            serial: 0,
            sent: [0; 2],
            delivered: [0; 2],
        }
    }

    pub fn with_fate(mut self, f: impl FnMut(Dir, u64, &MavMessage) -> Fate + 'static) -> Self {
        self.fate = Box::new(f);
        self
    }

    fn send(&mut self, dir: Dir, msg: MavMessage) {
        let i = dir as usize;
        let idx = self.sent[i];
        self.sent[i] += 1;
        let at = self.now + self.latency;
        let put = |net: &mut SimNet, t: Instant, m: MavMessage| {
            net.serial += 1;
            net.inflight.insert((t, net.serial), (dir, m));
        };
        match (self.fate)(dir, idx, &msg) {
            Fate::Deliver => put(self, at, msg),
            Fate::Drop => {}
            Fate::Duplicate => {
                put(self, at, msg.clone());
                put(self, at + Duration::from_micros(1), msg);
            }
            Fate::Delay(d) => put(self, at + d, msg),
        }
    }

    fn flush<M: Machine>(&mut self, m: &mut M, v: &mut SimVehicle) {
        while let Some(msg) = m.poll_transmit() {
            self.send(Dir::ToVehicle, msg);
        }
        while let Some(msg) = v.poll_transmit() {
            self.send(Dir::ToGcs, msg);
        }
    }

    /// Run `m` against `v` until it has a result. Panics if nothing is left to happen or
    /// the virtual time exceeds `limit` (a machine that never finishes is a bug).
    pub fn run<M: Machine>(
        &mut self,
        m: &mut M,
        v: &mut SimVehicle,
        limit: Duration,
    ) -> Result<M::Output, MissionError> {
        let start = self.now;
        let gcs = MavHeader { system_id: 255, component_id: 190, sequence: 0 };
        m.start(self.now);
        loop {
            self.flush(m, v);
            if let Some(r) = m.take_result() {
                return r;
            }
            let next = [m.poll_timeout(), v.next_deadline(), self.inflight.keys().next().map(|k| k.0)]
                .into_iter()
                .flatten()
                .min()
                .expect("simulation deadlock: nothing in flight and no timer armed");
            assert!(next - start <= limit, "simulation ran past {limit:?} without a result");
            self.now = self.now.max(next);
            while let Some(entry) = self.inflight.first_entry() {
                if entry.key().0 > self.now {
                    break;
                }
                let (dir, msg) = entry.remove();
                self.delivered[dir as usize] += 1;
                match dir {
                    Dir::ToVehicle => v.handle(self.now, &gcs, &msg),
                    Dir::ToGcs => m.handle_message(self.now, &v.header(), &msg),
                }
                self.flush(m, v);
            }
            if m.poll_timeout().is_some_and(|t| t <= self.now) {
                m.handle_timeout(self.now);
            }
            if v.next_deadline().is_some_and(|t| t <= self.now) {
                v.tick(self.now);
            }
        }
    }
}

/// Loss, duplication and delay applied by a [`TestPeer`] to what it sends and receives.
#[derive(Debug, Clone)]
pub struct LinkKnobs {
    /// Probability of dropping each datagram, in each direction.
    pub loss: f64,
    /// Probability of sending a datagram twice.
    pub duplicate: f64,
    /// Extra delay of everything the peer sends.
    pub delay: Duration,
    pub seed: u64,
    /// Sign what the peer sends with this key (it does not check incoming signatures).
    pub sign_with: Option<crate::link::SigningKey>,
}

impl Default for LinkKnobs {
    fn default() -> Self {
        LinkKnobs { loss: 0.0, duplicate: 0.0, delay: Duration::ZERO, seed: 1, sign_with: None }
    }
}

impl LinkKnobs {
    pub fn lossy(loss: f64, seed: u64) -> Self {
        LinkKnobs { loss, seed, ..Self::default() }
    }
}

/// A small deterministic PRNG (xorshift64*), so the peer needs no `rand`.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.max(1))
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        (x.wrapping_mul(0x2545F4914F6CDD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A [`SimVehicle`] on a UDP socket, sending to the GCS like a SITL instance does (its own
/// source port; the GCS answers there). The task stops when the `TestPeer` is dropped.
pub struct TestPeer {
    sim: Arc<Mutex<SimVehicle>>,
    task: tokio::task::JoinHandle<()>,
    pub local_addr: SocketAddr,
}

impl TestPeer {
    /// Bind 127.0.0.1:0 and talk to the GCS listening at `gcs` (like SITL's UDP client).
    pub async fn spawn(cfg: SimConfig, knobs: LinkKnobs, gcs: SocketAddr) -> std::io::Result<TestPeer> {
        let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
        Self::from_socket(sock, Some(gcs), cfg, knobs)
    }

    /// Bind 127.0.0.1:0 and wait for a GCS to talk first (for `udpout` GCS links); answers
    /// whoever sent last.
    pub async fn spawn_server(cfg: SimConfig, knobs: LinkKnobs) -> std::io::Result<TestPeer> {
        let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
        Self::from_socket(sock, None, cfg, knobs)
    }

    /// Run on a bound socket, sending to `gcs` (or, if `None`, to the last sender).
    pub fn from_socket(
        sock: tokio::net::UdpSocket,
        gcs: Option<SocketAddr>,
        cfg: SimConfig,
        knobs: LinkKnobs,
    ) -> std::io::Result<TestPeer> {
        let local_addr = sock.local_addr()?;
        let now = tokio::time::Instant::now().into_std();
        let sim = Arc::new(Mutex::new(SimVehicle::new(cfg, now)));
        let task = tokio::spawn(run_peer(sock, gcs, sim.clone(), knobs));
        Ok(TestPeer { sim, task, local_addr })
    }

    /// Inspect or change the simulated vehicle.
    pub fn with<R>(&self, f: impl FnOnce(&mut SimVehicle) -> R) -> R {
        f(&mut self.sim.lock().expect("sim lock"))
    }

    pub fn stats(&self) -> SimStats {
        self.with(|s| s.stats)
    }

    /// Stop the peer and wait until its socket is closed.
    pub async fn shutdown(mut self) {
        self.task.abort();
        let _ = (&mut self.task).await;
    }
}

impl Drop for TestPeer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn run_peer(
    sock: tokio::net::UdpSocket,
    mut remote: Option<SocketAddr>,
    sim: Arc<Mutex<SimVehicle>>,
    knobs: LinkKnobs,
) {
    use tokio::time::Instant as TInstant;
    let mut rng = Rng::new(knobs.seed);
    let mut framer = Framer::new();
    let mut buf = vec![0u8; 4096];
    let mut enc = Vec::with_capacity(300);
    let mut delayed: BTreeMap<(TInstant, u64), Vec<u8>> = BTreeMap::new();
    let mut serial = 0u64;
    let mut seq = 0u8;
    let signing = knobs.sign_with.clone().map(|k| crate::link::Signing::new(k, 0, false));
    loop {
        // Everything the vehicle wants to say, through the lossy link.
        let mut outgoing = Vec::new();
        let next_tick = {
            let mut s = sim.lock().expect("sim lock");
            let mut header = s.header();
            while let Some(m) = s.poll_transmit() {
                header.sequence = seq;
                seq = seq.wrapping_add(1);
                if s.cfg.mavlink1 {
                    codec::encode_v1(header, &m, &mut enc);
                } else {
                    codec::encode_v2(header, &m, signing.as_ref(), &mut enc);
                }
                outgoing.push(enc.clone());
            }
            s.next_deadline()
        };
        let now = TInstant::now();
        let Some(to) = remote else {
            outgoing.clear();
            // Nobody to talk to yet: wait for the first datagram.
            if let Ok((n, from)) = sock.recv_from(&mut buf).await {
                remote = Some(from);
                let now = TInstant::now().into_std();
                let mut s = sim.lock().expect("sim lock");
                framer.decode_datagram(&buf[..n], None, |d| {
                    if let Decoded::Frame(f) = d {
                        s.handle(now, &f.header, &f.msg);
                    }
                });
            }
            continue;
        };
        for bytes in outgoing {
            if rng.next_f64() < knobs.loss {
                continue;
            }
            let copies = if rng.next_f64() < knobs.duplicate { 2 } else { 1 };
            for _ in 0..copies {
                if knobs.delay.is_zero() {
                    let _ = sock.send_to(&bytes, to).await;
                } else {
                    serial += 1;
                    delayed.insert((now + knobs.delay, serial), bytes.clone());
                }
            }
        }
        while let Some(e) = delayed.first_entry() {
            if e.key().0 > now {
                break;
            }
            let _ = sock.send_to(&e.remove(), to).await;
        }
        let wake = [next_tick.map(TInstant::from_std), delayed.keys().next().map(|k| k.0)].into_iter().flatten().min();
        let sleep = async {
            match wake {
                Some(t) => tokio::time::sleep_until(t).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            r = sock.recv_from(&mut buf) => {
                let Ok((n, from)) = r else { continue };
                remote = Some(from);
                if rng.next_f64() < knobs.loss {
                    continue;
                }
                let now = TInstant::now().into_std();
                let mut s = sim.lock().expect("sim lock");
                framer.decode_datagram(&buf[..n], None, |d| {
                    if let Decoded::Frame(f) = d {
                        s.handle(now, &f.header, &f.msg);
                    }
                });
            }
            _ = sleep => {
                sim.lock().expect("sim lock").tick(TInstant::now().into_std());
            }
        }
    }
}
