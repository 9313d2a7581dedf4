//! The sans-IO simulated vehicle: messages and time in, messages out. The vehicle side of
//! the mission protocol (ArduPilot-like by default: legacy MISSION_REQUEST, re-request after
//! 1 s, MAV_MISSION_INVALID_SEQUENCE for every out-of-sequence item, item 0 read back as
//! home, `_INT` frames read back as their non-INT twins), commands with COMMAND_ACK, and a
//! heartbeat with telemetry.

// The legacy MISSION_REQUEST / MISSION_ITEM / MISSION_SET_CURRENT are deprecated in the
// dialect but still part of the protocol as ArduPilot speaks it.
#![allow(deprecated)]

use super::SimConfig;
use crate::ids::{ComponentId, SystemId};
use crate::mission::MissionItem;
use crate::mission::items::frame;
use crate::upload::wire;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use std::collections::VecDeque;
use std::time::Instant;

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
            gcs: (SystemId::DEFAULT_GCS.0, ComponentId::MISSION_PLANNER.0),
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
            MavCmd::MAV_CMD_DO_SET_MODE => match &self.cfg.refuse_mode {
                Some((mode, text)) if *mode == c.param2 as u32 => {
                    let text = text.clone();
                    self.status_text(&text);
                    MavResult::MAV_RESULT_FAILED
                }
                _ => {
                    if !self.cfg.ignore_mode_changes {
                        self.custom_mode = c.param2 as u32;
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                }
            },
            MavCmd::MAV_CMD_MISSION_START | MavCmd::MAV_CMD_DO_CHANGE_SPEED | MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                if c.param1 as u32 == <HOME_POSITION_DATA as mavlink::MessageData>::ID {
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
