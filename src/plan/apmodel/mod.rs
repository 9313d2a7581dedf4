//! How ArduPlane really flies a waypoint polyline in AUTO: the time and place at which each
//! waypoint completes, the flown track and its length.
//!
//! The planner times a path by its length, but ArduPlane tracks each leg with its L1
//! look-ahead (wide at corners, ~24 m outside a 150 m arc of 20 m chords), turns flat
//! within its bank limit on an airframe that sideslips, climbs and sinks at TECS's limits,
//! flies true airspeed = EAS x EAS2TAS and completes waypoints by its own rules. This module
//! is the Rust copy of the pymavlink stubs' "ap" guidance (`sitl/rendezvous_sitl/apmodel.py`,
//! whose module doc describes the laws); that model is checked against the ArduPlane 4.5.6
//! SITL binary by `sitl/tools/compare_flight.py` (the time at the last waypoint within 0.38 %
//! on each of 62 flights, 0.14 s on a 7.6 km path) and this copy against it by the golden
//! test (`tests.rs`: the same navigation ticks, positions within 0.1 mm).
//!
//! Positions are ENU metres of the frame the aircraft flies in: for ArduPilot SITL that is
//! its own flat lat/lon <-> metres (111318.8 m per degree of latitude), not WGS84; north-south
//! legs planned in WGS84 metres are 0.33 % longer there (see `sitl/README.md`).
//!
//! The step `dt` may be up to the 0.1 s navigation period: at 0.05 s every waypoint
//! completes within one navigation tick of the 0.02 s (control-rate) result, in ~40 % of
//! the time (`cargo bench --bench autopilot_model`).
//!
//! Pure: no I/O, no async, no randomness (steady wind only).
//!
//! The room of the planner's stages that holds the ArduPlane guidance model, and nothing
//! else: its files import only `geometry` (never a higher room of `plan`). `params` holds the
//! parameters and the airframe, `atmosphere` the ISA and EAS2TAS, `l1` and `tecs` the two
//! control laws, `aircraft` the airframe and its autopilot stepped in time, `track` what a
//! flight returns, and `fly` the entry points ([`simulate`], [`steady_circle_radius`]).
//!
//! May import: `geometry` only (it is the lowest room of `plan`).

mod aircraft;
pub mod atmosphere;
pub mod fly;
mod l1;
mod num;
pub mod params;
mod tecs;
pub mod track;

pub use atmosphere::{autopilot_eas2tas, eas2tas, planning_tas_factor};
pub use fly::{simulate, steady_circle_radius};
pub use params::{Airframe, AutopilotParams, NAV_PERIOD_S};
pub use track::{Completion, FlownTrack, ModelError, Sample, StartState, WaypointCompletion};

#[cfg(test)]
mod tests;
