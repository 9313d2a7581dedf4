//! One task per vehicle: it owns the vehicle's state and runs its mission-protocol
//! exchanges one at a time; everyone else holds a cheap, cloneable [`VehicleHandle`].
//!
//! ```text
//! link task --frames--> vehicle task --messages--> link task
//!                          ^   |
//!   VehicleHandle --mpsc---+   +--watch--> VehicleState, Progress
//! ```

mod actor;
pub mod state;

pub use crate::upload::DownloadReport;
pub(crate) use actor::{Inbound, Outbound, VehicleTask, spawn_vehicle};
pub use actor::{UploadReport, VehicleHandle};
pub use state::{Battery, Home, MissionStatus, Position, VehicleEvent, VehicleState};
