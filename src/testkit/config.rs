//! How a simulated vehicle behaves: [`SimConfig`], with ArduPilot-, PX4- and MAVSDK-like
//! presets.

use crate::ids::{ComponentId, SystemId};
use mavlink::dialects::common::{MavAutopilot, MavMissionResult};
use std::time::Duration;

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
    /// Refuse a change to this custom mode with MAV_RESULT_FAILED, after this STATUSTEXT
    /// (as ArduPlane does for a mode it does not have: "No such mode 9").
    pub refuse_mode: Option<(u32, String)>,
    /// Acknowledge mode changes as ACCEPTED but keep the mode (the heartbeat never shows it).
    pub ignore_mode_changes: bool,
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
            refuse_mode: None,
            ignore_mode_changes: false,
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
