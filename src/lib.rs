//! `rendezvous`: plan and fly a simultaneous arrival of fixed-wing UAVs at one target,
//! through a 3D obstacle field, over MAVLink.
//!
//! The rooms, bottom first; each imports only the rooms below it (held by
//! `tests/architecture.rs`):
//!
//! - [`ids`], [`input`], [`par`]: identifier newtypes; reading input files within limits;
//!   per-item work on every core.
//! - [`geometry`]: vectors, frames, obstacles, lines and arcs.
//! - [`scenario`]: mission files (TOML): types, raw shape, validation, source locations.
//! - [`plan`]: planning, pure and synchronous, by stage: `apmodel` (ArduPlane's guidance
//!   model), `flyable` (envelope, turns, smoothing, validation, path-vs-field queries),
//!   `graph` (3D Voronoi waypoint graph), `search` (k-best, shortcuts, flyable
//!   candidates), `rendezvous` (equal arrival), and the pipeline.
//! - [`mission`]: planned paths to MAVLink mission items with one arrival time.
//! - [`plandoc`], [`wire`], [`store`]: the plan document (JSON, its builder, limits,
//!   exports); MAVLink wire-level facts (identity, modes); the service's SQLite store.
//! - [`upload`]: the mission protocol as sans-IO state machines.
//! - [`vehicle`]: one task per vehicle.
//! - [`link`]: links, framing, signing, the [`link::Gcs`] handle.
//! - [`flight`]: `fly`: wait, plan from live states, upload, start, follow, report.
//! - [`service`]: the service behind `serve`, without HTTP.
//! - [`api`]: the HTTP API over the service.
//! - [`server`]: the process of `serve`: listener, signals, systemd.
//! - `testkit` (feature `test-util`): generated fields and a simulated vehicle for tests.
//! - [`cli`]: the command line.

pub mod api;
pub mod cli;
pub mod flight;
pub mod geometry;
pub mod ids;
pub mod input;
pub mod link;
pub mod mission;
pub mod par;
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
