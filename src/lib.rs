//! `rendezvous`: plan and fly a simultaneous arrival of fixed-wing UAVs at one target,
//! through a 3D obstacle field, over MAVLink.
//!
//! Data flows one way: telemetry -> [`plan`] -> [`mission`] items -> [`upload`] ->
//! monitoring. [`geometry`], [`scenario`] and [`plan`] are pure (no I/O, no async) and
//! usable on their own.

pub mod api;
pub mod cli;
pub mod flight;
pub mod geometry;
pub mod ids;
pub mod input;
pub mod link;
pub mod mission;
pub mod plan;
pub mod plandoc;
pub mod scenario;
pub mod server;
pub mod service;
pub mod store;
#[cfg(any(test, feature = "test-util"))]
pub mod testkit;
pub mod upload;
pub mod vehicle;
pub mod wire;
