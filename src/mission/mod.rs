//! Mission items: from planned paths to the MAVLink items an autopilot flies.
//!
//! May import: `plan` (its flight model), `par` (per-UAV work on every core), `scenario`,
//! `geometry`, `ids`. Never `plandoc` or above.

pub mod autopilot;
pub mod build;
pub mod check;
pub mod discretise;
pub mod items;
pub mod separation;

pub use items::MissionItem;
