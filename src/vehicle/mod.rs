//! One task per vehicle: it owns the vehicle's state and runs its mission-protocol
//! exchanges one at a time; everyone else holds a cheap, cloneable [`VehicleHandle`].
//!
//! ```text
//! link task --frames--> vehicle task --messages--> link task
//!                          ^   |
//!   VehicleHandle --mpsc---+   +--watch--> VehicleState, Progress
//! ```
//!
//! May import: `upload`, `mission` (items), `wire`, `ids`. Never `link` (which spawns the vehicle
//! tasks) or above.

mod actor;
pub mod state;

pub use crate::upload::DownloadReport;
pub(crate) use actor::{Inbound, Outbound, VehicleTask, spawn_vehicle};
pub use actor::{UploadReport, VehicleHandle};
pub use state::{Battery, Home, MissionStatus, NavTarget, Position, VehicleEvent, VehicleState};
