//! Mission items: from planned paths to the MAVLink items an autopilot flies.

pub mod discretise;
pub mod items;

pub use items::MissionItem;
