//! The MAVLink mission protocol, client side, as sans-IO state machines
//! ([`Uploader`], [`Downloader`], [`Clearer`], [`CommandSender`]; all [`Machine`]s) plus the
//! read-back check. The async side (one task per vehicle driving these machines) lives in
//! [`crate::vehicle`]; the handle API in [`crate::link::Gcs`].
//!
//! Everything here is deterministic: time is an `Instant` passed in, messages are values.
//! That is what lets the tests drop, duplicate and reorder every message in turn.

pub mod command;
pub mod error;
pub mod machine;
pub mod receive;
pub mod send;
pub mod timing;
pub mod verify;
pub mod wire;

pub use command::{Clearer, Command, CommandReport, CommandSender};
pub use error::{MissionError, Stage};
pub use machine::{Direction, Machine, Progress};
pub use receive::{DownloadReport, Downloader};
pub use send::{UploadStats, Uploader};
pub use timing::{MissionTiming, RttEstimator};
pub use verify::{Item0, verify};
pub use wire::Peer;

#[cfg(test)]
mod tests;
