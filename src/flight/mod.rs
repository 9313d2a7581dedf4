//! Flying a rendezvous: plan from live telemetry, a coordinated start, following the
//! flights to the target. Used by `rendezvous fly` and the daemon.

pub mod arrival;
pub mod control;
pub mod live;
pub mod progress;
pub mod run;
