//! Identifier newtypes, so that a (system, component) pair can never be swapped by position.

use serde::{Deserialize, Serialize};
use std::fmt;

/// MAVLink system id (1..=255 in practice; 0 is the broadcast address).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct SystemId(pub u8);

/// MAVLink component id (1 = autopilot, 190 = mission planner / GCS, 0 = all).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ComponentId(pub u8);

impl ComponentId {
    pub const ALL: ComponentId = ComponentId(0);
    pub const AUTOPILOT: ComponentId = ComponentId(1);
    pub const MISSION_PLANNER: ComponentId = ComponentId(190);
}

impl SystemId {
    pub const BROADCAST: SystemId = SystemId(0);
    pub const DEFAULT_GCS: SystemId = SystemId(255);
    /// The system ids a vehicle may have: 0 is the broadcast address (never a sender's),
    /// and 255 is by convention a ground station's (QGroundControl, Mission Planner,
    /// MAVProxy and this program use it).
    pub const VEHICLES: std::ops::RangeInclusive<u8> = 1..=254;

    pub fn is_vehicle_id(self) -> bool {
        Self::VEHICLES.contains(&self.0)
    }
}

impl fmt::Display for SystemId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl fmt::Display for ComponentId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}
