//! The planner's search stage: the candidate paths of each UAV through the waypoint graph.
//!
//! * `kbest`: k best loopless paths (Yen) and distinct ones (overlap-limited, penalised
//!   searches), under per-UAV rules (allowed edges, forbidden corners);
//! * `shortcut`: line-of-sight shortcutting of a graph path;
//! * `flown`: how alike two candidates are as flown (on their shortcut polylines):
//!   duplicates and overlap;
//! * `bands`: a route search whose labels carry the altitudes an aircraft within its
//!   gradients can be at (dense 3-D fields, autopilot guidance);
//! * `turns`: a route search whose moves are the aircraft's turns (a hybrid A*), where the
//!   band routes through a dense field's nodes are too tight for them;
//! * `candidates`: the k candidates of a UAV that are flyable, forbidding failing corners
//!   and searching again, distinct as flown.
//!
//! May import: `geometry`, `scenario` and the lower rooms of `plan` (`graph`, `flyable`);
//! never the rendezvous or the pipeline above it. Inside, `candidates` uses `kbest` and
//! `flown`.

pub mod bands;
pub mod candidates;
pub mod flown;
pub mod kbest;
pub mod shortcut;
pub mod turns;
