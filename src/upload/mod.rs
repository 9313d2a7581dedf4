//! The MAVLink mission protocol, client side, as sans-IO state machines
//! ([`Uploader`], [`Downloader`], [`Clearer`], [`CommandSender`], [`ParamReader`]; all
//! [`Machine`]s) plus the
//! read-back check. The async side (one task per vehicle driving these machines) lives in
//! [`crate::vehicle`]; the handle API in [`crate::link::Gcs`].
//!
//! Everything here is deterministic: time is an `Instant` passed in, messages are values.
//! That is what lets the tests drop, duplicate and reorder every message in turn.
//!
//! ## Answers that are not what they seem
//!
//! - MAV_MISSION_INVALID_SEQUENCE never ends anything: ArduPilot sends it for every
//!   duplicate or out-of-order item.
//! - A generic MAV_MISSION_ERROR is treated like silence (no progress, no immediate
//!   failure): ArduPilot also sends it for every stray copy of an item that arrives after an
//!   upload completed, and such strays can reach us in bursts during the next exchange. If
//!   no progress follows, the exchange fails at its first miss at the full timeout, with
//!   the ERROR as the reason. After the last item of an upload has been sent, an ERROR
//!   means "already complete" (our ACK was lost or is on its way): the upload ends
//!   unconfirmed and the read-back decides. A download restarts from MISSION_REQUEST_LIST
//!   after an ERROR (PX4 aborts a download with it). Specific codes (NO_SPACE,
//!   INVALID_PARAM*, UNSUPPORTED*, DENIED, OPERATION_CANCELLED) are final at once.
//! - A stray MISSION_ACK(ACCEPTED) can end a clear early, so the vehicle handle verifies a
//!   clear (and every upload) by reading the mission back.
//!
//! May import: `mission` (items), `wire`, `ids`; in tests `testkit`. Never `vehicle`, `link` or
//! above.

pub mod command;
pub mod error;
pub mod machine;
pub mod param;
pub mod receive;
pub mod send;
pub mod timing;
pub mod verify;
pub mod wire;

pub use command::{Clearer, Command, CommandReport, CommandSender};
pub use error::{MissionError, Stage};
pub use machine::{Direction, Machine, Progress};
pub use param::{ParamReader, ParamReport};
pub use receive::{DownloadReport, Downloader};
pub use send::{UploadStats, Uploader};
pub use timing::{MissionTiming, RttEstimator};
pub use verify::{Item0, Storage, ardupilot_plane_stored, verify, verify_stored};
pub use wire::Peer;

#[cfg(test)]
mod tests;
