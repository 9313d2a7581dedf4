//! What a flight of the model starts from and returns: the start state, the waypoint
//! completions, the samples of the flown track, and the model's errors.

use crate::geometry::Vec3;

/// Steady level flight at the start: where, which way the air velocity points (radians
/// from north, clockwise) and the equivalent airspeed. The first leg starts here (as after
/// AUTO starts), the others at the previous waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartState {
    pub position: Vec3,
    pub heading_rad: f64,
    pub eas: f64,
}

/// How ArduPlane decided that a waypoint was done (its STATUSTEXT says which).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Completion {
    /// Within the acceptance distance.
    Reached,
    /// Past the line through the waypoint perpendicular to the leg, outside it.
    Passed,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaypointCompletion {
    pub index: usize,
    /// Simulated seconds from the start.
    pub t: f64,
    pub position: Vec3,
    pub how: Completion,
    /// Horizontal distance to the waypoint at completion, m.
    pub distance_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub position: Vec3,
    /// What the airspeed sensor reads, m/s.
    pub eas: f64,
    pub bank_rad: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FlownTrack {
    /// Every step, starting at t = 0.
    pub samples: Vec<Sample>,
    pub waypoints: Vec<WaypointCompletion>,
    /// Length of the 3-D ground track until the last waypoint completed, m.
    pub length_m: f64,
    pub duration_s: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("{radii} acceptance radii for {waypoints} waypoints (give one for all or one per waypoint)")]
    RadiiCount { waypoints: usize, radii: usize },
    #[error("time step {0} s: must be positive and at most the 0.1 s navigation period")]
    BadTimeStep(f64),
    #[error("{what} is not finite")]
    NonFinite { what: &'static str },
    #[error("{what} = {value}: must be positive")]
    NotPositive { what: &'static str, value: f64 },
    #[error("waypoint {index} not reached within {after_s:.0} s of simulated flight")]
    NotReached { index: usize, after_s: f64 },
}
