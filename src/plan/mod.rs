//! Planning: waypoint graph (3D Voronoi), k-best paths, flyable smoothing, rendezvous.
//!
//! Pure: no I/O, no async, no clocks except the caller's timing of stages.

pub mod rendezvous;
pub mod smooth;
pub mod transitions;
pub mod turn_radius;
pub mod validate;
