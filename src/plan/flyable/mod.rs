//! Flyable paths, the planner's per-path stage: from a waypoint polyline to straight lines
//! joined by transitions each aircraft can fly, and the one check every path handed out
//! passes.
//!
//! * `turn_radius`: the minimum turn radius in an inclined plane (the paper's Eq. 1);
//! * `envelope`: the autopilot's envelope (level turns, climb and sink gradients);
//! * `transitions`: the transitions of a corner and their closed forms;
//! * `field`: every question of a path against the obstacles and the flyable box;
//! * `altitudes`: sets of altitudes, and the free altitudes over a ground point;
//! * `smooth`: smoothing a waypoint path, with the repair of a corner whose turn fails
//!   (`fix_corners`); for autopilot guidance the ground track alone;
//! * `profile`: the altitudes of a ground track within the climb and sink gradients and
//!   the corridor the obstacles leave;
//! * `helix`: a climbing or descending helix at the start or at the target where the
//!   ground track is too short for the height change;
//! * `fit`: a route made a checked flyable path (smoothing, repair, profile, checks);
//! * `validate`: the check of a finished path, from its segments alone.
//!
//! May import: `geometry`, `scenario` and the lower rooms of `plan` (`apmodel`); never the
//! graph, the search, the rendezvous or the pipeline above it. Inside, the files go
//! `turn_radius`, `transitions` < `envelope` < `field`, `altitudes` < `smooth` < `profile` <
//! `helix` < `fit` < `validate`.

pub mod altitudes;
pub mod envelope;
pub mod field;
pub mod fit;
pub mod helix;
pub mod profile;
pub mod smooth;
pub mod transitions;
pub mod turn_radius;
pub mod validate;
