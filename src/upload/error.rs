//! Typed errors of the mission protocol and of commands.

use crate::mission::MissionItem;
use mavlink::dialects::common::{MavMissionResult, MavResult};
use std::time::Duration;

/// Which exchange an error happened in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Upload,
    Download,
    Clear,
    Verify,
    Command,
    SetCurrent,
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Stage::Upload => "upload",
            Stage::Download => "download",
            Stage::Clear => "clear",
            Stage::Verify => "read-back check",
            Stage::Command => "command",
            Stage::SetCurrent => "set current item",
        })
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error("{stage}: vehicle answered {name} ({code}): {meaning}", name = mission_result_name(*.result),
        code = *.result as u32, meaning = mission_result_meaning(*.result))]
    Rejected { stage: Stage, result: MavMissionResult },
    #[error("{stage}: no answer {waiting_for} ({retries} retries, {elapsed:.1?} without progress)")]
    Timeout { stage: Stage, waiting_for: String, retries: u32, elapsed: Duration },
    #[error("{stage}: vehicle has {got} items, {sent} were uploaded")]
    CountMismatch { stage: Stage, sent: usize, got: usize },
    #[error("read-back check: item {seq} differs: uploaded {sent:?}, vehicle has {got:?}")]
    Mismatch { seq: u16, sent: Box<MissionItem>, got: Box<MissionItem> },
    #[error("item {seq}: {what} cannot be sent (not in the MAVLink common dialect)")]
    Unencodable { seq: u16, what: String },
    #[error("a mission holds at most 65535 items, got {0}")]
    TooManyItems(usize),
    #[error("command {command}: vehicle answered {result:?}")]
    CommandRejected { command: u16, result: MavResult },
    #[error("{stage}: {message}")]
    Protocol { stage: Stage, message: String },
    #[error("vehicle task stopped (link closed or shut down)")]
    Closed,
    /// The mission does not pass [`crate::mission::check::check_items`]: nothing was sent.
    #[error("mission not sent, it does not pass the checks: {0}")]
    Invalid(crate::mission::check::CheckError),
    /// Its system id is claimed from two addresses: nothing is sent until one is silent.
    #[error(
        "identity conflict: its system id is heard from {kept} and from {rival} (a spoofer, or two vehicles with one \
         system id); uploads and commands are refused until one of them has been silent for {silence:?}"
    )]
    IdentityConflict { kept: std::net::SocketAddr, rival: std::net::SocketAddr, silence: Duration },
}

impl MissionError {
    /// True for errors that come from the vehicle refusing (as opposed to silence).
    pub fn is_rejection(&self) -> bool {
        matches!(self, MissionError::Rejected { .. } | MissionError::CommandRejected { .. })
    }
}

/// The MAV_MISSION_RESULT name.
pub fn mission_result_name(r: MavMissionResult) -> &'static str {
    use MavMissionResult::*;
    match r {
        MAV_MISSION_ACCEPTED => "MAV_MISSION_ACCEPTED",
        MAV_MISSION_ERROR => "MAV_MISSION_ERROR",
        MAV_MISSION_UNSUPPORTED_FRAME => "MAV_MISSION_UNSUPPORTED_FRAME",
        MAV_MISSION_UNSUPPORTED => "MAV_MISSION_UNSUPPORTED",
        MAV_MISSION_NO_SPACE => "MAV_MISSION_NO_SPACE",
        MAV_MISSION_INVALID => "MAV_MISSION_INVALID",
        MAV_MISSION_INVALID_PARAM1 => "MAV_MISSION_INVALID_PARAM1",
        MAV_MISSION_INVALID_PARAM2 => "MAV_MISSION_INVALID_PARAM2",
        MAV_MISSION_INVALID_PARAM3 => "MAV_MISSION_INVALID_PARAM3",
        MAV_MISSION_INVALID_PARAM4 => "MAV_MISSION_INVALID_PARAM4",
        MAV_MISSION_INVALID_PARAM5_X => "MAV_MISSION_INVALID_PARAM5_X",
        MAV_MISSION_INVALID_PARAM6_Y => "MAV_MISSION_INVALID_PARAM6_Y",
        MAV_MISSION_INVALID_PARAM7 => "MAV_MISSION_INVALID_PARAM7",
        MAV_MISSION_INVALID_SEQUENCE => "MAV_MISSION_INVALID_SEQUENCE",
        MAV_MISSION_DENIED => "MAV_MISSION_DENIED",
        MAV_MISSION_OPERATION_CANCELLED => "MAV_MISSION_OPERATION_CANCELLED",
    }
}

/// What a MAV_MISSION_RESULT means to an operator.
pub fn mission_result_meaning(r: MavMissionResult) -> &'static str {
    use MavMissionResult::*;
    match r {
        MAV_MISSION_ACCEPTED => "mission accepted",
        MAV_MISSION_ERROR => "generic error, or the vehicle is not accepting mission commands now",
        MAV_MISSION_UNSUPPORTED_FRAME => "a coordinate frame is not supported by the autopilot",
        MAV_MISSION_UNSUPPORTED => "a command is not supported by the autopilot",
        MAV_MISSION_NO_SPACE => "the mission has more items than the vehicle can store",
        MAV_MISSION_INVALID => "an item has an invalid parameter value",
        MAV_MISSION_INVALID_PARAM1 => "param1 of an item is invalid",
        MAV_MISSION_INVALID_PARAM2 => "param2 of an item is invalid",
        MAV_MISSION_INVALID_PARAM3 => "param3 of an item is invalid",
        MAV_MISSION_INVALID_PARAM4 => "param4 of an item is invalid",
        MAV_MISSION_INVALID_PARAM5_X => "x / latitude (param5) of an item is invalid",
        MAV_MISSION_INVALID_PARAM6_Y => "y / longitude (param6) of an item is invalid",
        MAV_MISSION_INVALID_PARAM7 => "z / altitude (param7) of an item is invalid",
        MAV_MISSION_INVALID_SEQUENCE => "an item arrived out of sequence",
        MAV_MISSION_DENIED => "denied: another ground station is transferring a mission to this vehicle",
        MAV_MISSION_OPERATION_CANCELLED => "the vehicle cancelled the transfer (its own timeout expired)",
    }
}
