//! Addressing and conversions between [`MissionItem`] and the MAVLink messages.

// The legacy MISSION_REQUEST / MISSION_ITEM / MISSION_SET_CURRENT are deprecated in the
// dialect but still part of the protocol as ArduPilot speaks it.
#![allow(deprecated)]

use super::error::MissionError;
use crate::ids::{ComponentId, SystemId};
use crate::mission::MissionItem;
use crate::mission::items::frame;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use num_traits::FromPrimitive;

/// Who talks to whom: our (GCS) ids and the vehicle's autopilot ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peer {
    pub gcs_system: SystemId,
    pub gcs_component: ComponentId,
    pub system: SystemId,
    /// The vehicle's autopilot component (target_component of mission messages; usually 1).
    pub component: ComponentId,
}

impl Peer {
    /// The frame comes from the vehicle's autopilot.
    pub fn is_from_vehicle(&self, h: &MavHeader) -> bool {
        h.system_id == self.system.0 as u32 && h.component_id == self.component.0
    }

    /// A message addressed to us (or broadcast).
    pub fn is_for_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.gcs_system.0)
            && (target_component == 0 || target_component == self.gcs_component.0)
    }
}

pub const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

/// The MISSION_ITEM_INT for `item`, sent as number `seq`.
pub fn item_int(peer: &Peer, seq: u16, item: &MissionItem) -> Result<MavMessage, MissionError> {
    let command = MavCmd::from_u16(item.command)
        .ok_or_else(|| MissionError::Unencodable { seq, what: format!("command {}", item.command) })?;
    let frame = MavFrame::from_u8(item.frame)
        .ok_or_else(|| MissionError::Unencodable { seq, what: format!("frame {}", item.frame) })?;
    Ok(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: item.param1,
        param2: item.param2,
        param3: item.param3,
        param4: item.param4,
        x: item.x,
        y: item.y,
        z: item.z,
        seq,
        command,
        target_system: peer.system.0,
        target_component: peer.component.0,
        frame,
        current: item.current,
        autocontinue: item.autocontinue,
        mission_type: MISSION,
    }))
}

pub fn from_item_int(d: &MISSION_ITEM_INT_DATA) -> MissionItem {
    MissionItem {
        seq: d.seq,
        frame: d.frame as u8,
        command: d.command as u16,
        current: d.current,
        autocontinue: d.autocontinue,
        param1: d.param1,
        param2: d.param2,
        param3: d.param3,
        param4: d.param4,
        x: d.x,
        y: d.y,
        z: d.z,
        planned_time_s: None,
    }
}

/// A float MISSION_ITEM (what ArduPilot answers to a legacy MISSION_REQUEST) as an item:
/// global frames carry degrees (-> x 1e7), local frames metres (-> x 1e4).
pub fn from_item_float(d: &MISSION_ITEM_DATA) -> MissionItem {
    let f = d.frame as u8;
    let scale = match frame::canonical(f) {
        frame::GLOBAL | frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_TERRAIN_ALT => 1e7,
        frame::MISSION => 1.0,
        _ => 1e4,
    };
    let conv = |v: f32| (v as f64 * scale).round() as i32;
    MissionItem {
        seq: d.seq,
        frame: f,
        command: d.command as u16,
        current: d.current,
        autocontinue: d.autocontinue,
        param1: d.param1,
        param2: d.param2,
        param3: d.param3,
        param4: d.param4,
        x: conv(d.x),
        y: conv(d.y),
        z: d.z,
        planned_time_s: None,
    }
}

pub fn count(peer: &Peer, count: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: peer.system.0,
        target_component: peer.component.0,
        mission_type: MISSION,
        opaque_id: 0,
    })
}

pub fn request_int(peer: &Peer, seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: peer.system.0,
        target_component: peer.component.0,
        mission_type: MISSION,
    })
}

pub fn request_list(peer: &Peer) -> MavMessage {
    MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: peer.system.0,
        target_component: peer.component.0,
        mission_type: MISSION,
    })
}

pub fn clear_all(peer: &Peer) -> MavMessage {
    MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: peer.system.0,
        target_component: peer.component.0,
        mission_type: MISSION,
    })
}

pub fn ack(peer: &Peer, result: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: peer.system.0,
        target_component: peer.component.0,
        mavtype: result,
        mission_type: MISSION,
        opaque_id: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn int_item_round_trip_and_float_conversion() {
        let peer = Peer {
            gcs_system: SystemId(255),
            gcs_component: ComponentId(190),
            system: SystemId(1),
            component: ComponentId(1),
        };
        let it = MissionItem {
            seq: 3,
            frame: frame::GLOBAL_RELATIVE_ALT_INT,
            command: 16,
            current: 0,
            autocontinue: 1,
            param1: 0.0,
            param2: 5.0,
            param3: 0.0,
            param4: f32::NAN,
            x: 223149000,
            y: 873105000,
            z: 120.0,
            planned_time_s: None,
        };
        let MavMessage::MISSION_ITEM_INT(d) = item_int(&peer, 3, &it).unwrap() else { panic!() };
        assert!(from_item_int(&d).same_on_vehicle(&it));
        let fl = MISSION_ITEM_DATA {
            x: 22.3149,
            y: 87.3105,
            z: 120.0,
            seq: 3,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            autocontinue: 1,
            param2: 5.0,
            param4: f32::NAN,
            ..MISSION_ITEM_DATA::DEFAULT
        };
        let back = from_item_float(&fl);
        assert!((back.x - it.x).abs() <= 100 && (back.y - it.y).abs() <= 100, "{back:?}");
        let bad = MissionItem { command: 65000, ..it };
        assert!(matches!(item_int(&peer, 3, &bad), Err(MissionError::Unencodable { .. })));
    }
}
