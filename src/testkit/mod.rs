//! Test support, for the tests and benchmarks only: compiled with the `test-util` cargo
//! feature (the integration tests and benches get it through the package's dev-dependency on
//! itself) or in the library's own unit tests, never in a plain build.
//!
//! - `fields`: random, valid mission fields from a seed, for property tests and benches;
//! - `families`: the seeded field families of issue 23 ([`Family`], [`family_field`]:
//!   paper-like, dense, cities, climbs and descents) with the default aircraft, each
//!   leaving room (`room`: [`FreeCylinder`], [`turn_radius_m`]) for a fixed-wing to leave
//!   its start and reach the target; `mission_toml`: a scenario written back as a mission
//!   file ([`mission_toml()`]; `cargo run --example gen_field` prints one);
//! - an in-process simulated vehicle, in three layers usable separately:
//!   [`SimVehicle`] (`vehicle`), the sans-IO core (messages and time in, messages out),
//!   configured by [`SimConfig`] (`config`); [`SimNet`] (`net`), a deterministic virtual
//!   network joining one [`crate::upload::Machine`] and one [`SimVehicle`], with a
//!   per-message fate (drop, duplicate, delay) for unit tests; [`TestPeer`] (`peer`), the core
//!   on a real UDP socket (like a SITL instance), with loss, duplication and delay knobs, for
//!   integration tests and benchmarks.
//!
//! Imports: any room below it (`ids`, `geometry`, `scenario`, `plan` for the envelope's
//! turn radius and gradients, `mission`, `upload`, `link`); nothing of the library imports
//! it outside tests.

mod config;
mod families;
mod fields;
mod mission_toml;
mod net;
mod peer;
mod room;
mod vehicle;

pub use config::{SimConfig, arduplane_params};
pub use families::{
    CLIMB_BAND_M, CLIMB_HEIGHT_M, Family, GRADIENT_SHARE, HEADING_SPREAD_DEG, MIN_UAV_SEPARATION_M, ROOM_MARGIN_M,
    UnknownFamily, family_field,
};
pub use fields::{DENSE_FREE_SPACE_M, DenseSpec, FIELD_ORIGIN, FieldSpec, dense_scenario, random_scenario};
pub use mission_toml::{MissionTomlError, mission_toml};
pub use net::{Dir, Fate, SimNet};
pub use peer::{LinkKnobs, TestPeer};
pub use room::{FreeCylinder, gradient_limits, side_room, turn_radius_m};
pub use vehicle::{SimStats, SimVehicle};
