//! MAVLink links: addresses, framing, signing, the task that owns each link's socket, and
//! the [`Gcs`] handle over all of them.
//!
//! One task per link owns its transport (for `udpin` the socket itself, with a peer table
//! keyed by the system id learned from HEARTBEAT, so many vehicles share one port, a
//! vehicle that comes back from a new port is followed, and a second address claiming a
//! live vehicle's id is an identity conflict: see [`ingress`]). One task per vehicle owns
//! its state and mission exchanges ([`crate::vehicle`]). Frames are parsed here
//! ([`codec`]: linear time on garbage, lenient on enum values the dialect does not know)
//! and serialised with the `mavlink` crate; MAVLink 1 and 2 are accepted, MAVLink 2 is
//! sent.
//!
//! May import: `vehicle`, `upload`, `mission` (items), `wire`, `input`, `ids`. Never `flight` or
//! above.

pub mod codec;
mod gcs;
pub mod ingress;
pub mod signing;
mod status;
mod task;
pub mod udp;
pub mod url;

pub use gcs::{Gcs, GcsError, LinkConfig, LinkConfigError, LinkOptions, SigningOptions};
pub use signing::{KeyError, Signing, SigningKey};
pub use status::LinkStatus;
pub use task::{GcsIdentity, LinkId, VehicleTable};
pub use url::{LinkUrl, LinkUrlError};
