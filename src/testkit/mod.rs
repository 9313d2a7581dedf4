//! Test support, for the tests and benchmarks only: compiled with the `test-util` cargo
//! feature (the integration tests and benches get it through the package's dev-dependency on
//! itself) or in the library's own unit tests, never in a plain build.
//!
//! - `fields`: random, valid mission fields from a seed, for property tests and benches;
//! - an in-process simulated vehicle, in three layers usable separately:
//!   [`SimVehicle`] (`vehicle`), the sans-IO core (messages and time in, messages out),
//!   configured by [`SimConfig`] (`config`); [`SimNet`] (`net`), a deterministic virtual
//!   network joining one [`crate::upload::Machine`] and one [`SimVehicle`], with a
//!   per-message fate (drop, duplicate, delay) for unit tests; [`TestPeer`] (`peer`), the core
//!   on a real UDP socket (like a SITL instance), with loss, duplication and delay knobs, for
//!   integration tests and benchmarks.
//!
//! Imports: any room below it (`ids`, `geometry`, `scenario`, `mission`, `upload`, `link`);
//! nothing of the library imports it outside tests.

mod config;
mod fields;
mod net;
mod peer;
mod vehicle;

pub use config::{SimConfig, arduplane_params};
pub use fields::{DENSE_FREE_SPACE_M, DenseSpec, FieldSpec, dense_scenario, random_scenario};
pub use net::{Dir, Fate, SimNet};
pub use peer::{LinkKnobs, TestPeer};
pub use vehicle::{SimStats, SimVehicle};
