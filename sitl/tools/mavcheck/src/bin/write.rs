// Writes, as hex lines, the frames a Rust mavlink 0.21 GCS sends (see tests/test_wire.py RUST_FRAMES).
use mavlink::dialects::common::*;
use mavlink::{write_v2_msg, MavHeader};

fn main() {
    let h = MavHeader { system_id: 255, component_id: 190, sequence: 9 };
    let msgs: Vec<MavMessage> = vec![
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            target_system: 1,
            target_component: 1,
            count: 5,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0x12345678,
        }),
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            target_system: 1,
            target_component: 0,
            count: 3,
            ..Default::default()
        }),
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: 0.0,
            param2: 4.0,
            param3: 0.0,
            param4: 0.0,
            x: -353600000,
            y: 1491600000,
            z: 0.0,
            seq: 1,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            current: 0,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }),
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 1,
            target_component: 1,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0xCAFEBABE,
        }),
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }),
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            target_system: 1,
            target_component: 1,
            seq: 2,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }),
        MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
        }),
        MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA { target_system: 1, target_component: 1, seq: 3 }),
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 1,
            command: MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            confirmation: 0,
            param1: 1.0,
            ..Default::default()
        }),
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            ..Default::default()
        }),
    ];
    for m in msgs {
        let mut buf = Vec::new();
        write_v2_msg(&mut buf, h, &m).unwrap();
        println!("{}", buf.iter().map(|b| format!("{:02x}", b)).collect::<String>());
    }
}
