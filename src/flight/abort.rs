//! What becomes of the aircraft of a flight that cannot go on (a start that failed for one
//! of them, an operator's abort): each is commanded `on_abort`'s mode (RTL or LOITER), and
//! it counts as done only when the COMMAND_ACK accepts it and the aircraft then reports the
//! mode in its HEARTBEAT. `fly` and the service's flights both abort through here.

use super::hold::MODE_CONFIRM;
use super::live::wait_until;
use crate::upload::{Command, MissionError};
use crate::vehicle::VehicleHandle;
use crate::wire::modes::ArduPlaneMode;
use std::time::Duration;
use tokio::time::Instant;

/// What an abort commands every UAV of the flight to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OnAbort {
    /// Return to launch: ArduPlane's RTL, loitering over home.
    #[default]
    Rtl,
    /// Loiter where it is.
    Loiter,
}

impl OnAbort {
    /// The ArduPlane mode it commands.
    pub fn arduplane_mode(self) -> ArduPlaneMode {
        match self {
            OnAbort::Rtl => ArduPlaneMode::Rtl,
            OnAbort::Loiter => ArduPlaneMode::Loiter,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            OnAbort::Rtl => "RTL",
            OnAbort::Loiter => "LOITER",
        }
    }
}

/// How long an abort waits for one aircraft's COMMAND_ACK (the mode then within
/// [`MODE_CONFIRM`]).
pub const ABORT_TIMEOUT: Duration = Duration::from_secs(15);

/// Why one aircraft of an aborted flight was not put in its abort mode.
#[derive(Debug, thiserror::Error)]
pub enum AbortFailure {
    #[error("{uav}: never heard, nothing to command")]
    NotHeard { uav: String },
    #[error("{uav}: {mode} not acknowledged: {error}")]
    Refused { uav: String, mode: &'static str, error: MissionError },
    #[error("{uav}: {mode} not acknowledged within {waited:?}")]
    Timeout { uav: String, mode: &'static str, waited: Duration },
    #[error("{uav}: {mode} acknowledged but not shown (mode {shown}) within {waited:?}")]
    NotShown { uav: String, mode: &'static str, shown: u32, waited: Duration },
}

/// Command `h` (UAV `uav`) into `on_abort`'s mode and wait until it shows it.
pub async fn abort_one(uav: &str, h: &VehicleHandle, on_abort: OnAbort) -> Result<(), AbortFailure> {
    let mode = on_abort.arduplane_mode().number();
    let name = on_abort.name();
    match tokio::time::timeout(ABORT_TIMEOUT, h.command(Command::set_custom_mode(mode))).await {
        Ok(Ok(_)) => {}
        Ok(Err(error)) => return Err(AbortFailure::Refused { uav: uav.to_string(), mode: name, error }),
        Err(_) => return Err(AbortFailure::Timeout { uav: uav.to_string(), mode: name, waited: ABORT_TIMEOUT }),
    }
    if wait_until(h, Instant::now() + MODE_CONFIRM, |s| s.custom_mode == mode).await {
        return Ok(());
    }
    let shown = h.state().borrow().custom_mode;
    Err(AbortFailure::NotShown { uav: uav.to_string(), mode: name, shown, waited: MODE_CONFIRM })
}

/// [`abort_one`] for every `(uav, handle)` at once; per UAV, in order, the result.
pub async fn abort_all(uavs: &[(String, VehicleHandle)], on_abort: OnAbort) -> Vec<Result<(), AbortFailure>> {
    futures::future::join_all(uavs.iter().map(|(id, h)| abort_one(id, h, on_abort))).await
}

/// One line: who is in which mode, and who is not and why.
pub fn summary(uavs: &[(String, VehicleHandle)], results: &[Result<(), AbortFailure>], on_abort: OnAbort) -> String {
    let done: Vec<&str> = uavs.iter().zip(results).filter(|(_, r)| r.is_ok()).map(|((id, _), _)| id.as_str()).collect();
    let failed: Vec<String> = results.iter().filter_map(|r| r.as_ref().err().map(|e| e.to_string())).collect();
    let mut out = if done.is_empty() {
        format!("no UAV confirmed {}", on_abort.name())
    } else {
        format!("{} in {} (acknowledged and shown)", done.join(", "), on_abort.name())
    };
    if !failed.is_empty() {
        out += &format!("; not: {}", failed.join("; "));
    }
    out
}
