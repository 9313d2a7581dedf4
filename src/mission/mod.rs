//! Mission items: from planned paths to the MAVLink items an autopilot flies.

pub mod autopilot;
pub mod build;
pub mod check;
pub mod discretise;
pub mod items;

pub use items::MissionItem;
