//! Geometry: vectors, frames, and the path primitives (lines, arcs) every later stage uses.
//!
//! Pure: no I/O, no async. Everything is in local ENU metres unless a name says otherwise.
//!
//! May import: nothing of the crate (the `nalgebra` crate only).

pub mod frames;
pub mod vector;

pub use vector::{DIRECTION_MIN_NORM, Rotation3, Unit, UnitVec3, Vec3, Vec3Ext, Vector3};

/// Standard gravity, m/s^2 (the one value every turn-radius formula uses).
pub const G: f64 = 9.80665;
pub mod obstacle;

pub use obstacle::{GroundLeg, Obstacle, ObstacleIndex};
pub mod path;

pub use path::{Arc, Line, Path, Segment};
