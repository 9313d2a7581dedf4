//! Flying a rendezvous: the aircraft held in LOITER while it plans ([`hold`]), a plan from
//! where they will be on their circles, a coordinated start, following the flights to the
//! target ([`run::fly`]), with in-flight arrival control ([`control`]), the live states the
//! plan starts from ([`live`]), progress along the planned path ([`progress`],
//! [`arrival`]) and the separation between the aircraft ([`watch`]). Used by `rendezvous fly` and the service's flights.
//!
//! May import: `link`, `vehicle`, `upload`, `plandoc`, `mission`, `plan`, `scenario`,
//! `geometry`, `wire`, `ids`.

pub mod abort;
pub mod arrival;
pub mod control;
pub mod flow;
pub mod follow;
pub mod hold;
pub mod launch;
pub mod live;
pub mod progress;
pub mod ready;
pub mod run;
pub mod watch;

pub use abort::OnAbort;

/// Floor of the command re-send timeout while flying (`fly` and the service's flights set
/// it on their links): the start is one command per vehicle and its timing is the
/// rendezvous, so commands are re-sent on the measured round trip, not after a fixed
/// execution allowance.
pub const COMMAND_MIN_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(20);
