//! Mission items: from planned paths to the MAVLink items an autopilot flies.

pub mod items;

pub use items::MissionItem;
