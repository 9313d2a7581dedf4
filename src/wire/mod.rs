//! MAVLink at the wire level, shared by the links and the vehicles: where a vehicle is
//! heard ([`Identity`], [`IdentityConflict`]), enum values a dialect does not know
//! ([`UnknownEnum`]), and the autopilots' own numbers ([`modes`]: ArduPlane's custom modes).
//!
//! Message ids are not written here by hand: use the `mavlink` crate's `*_DATA::ID`.
//!
//! May import: `ids` (and the `mavlink` crate). Nothing of the crate above it.

pub mod modes;

use std::net::SocketAddr;
use std::time::Duration;

/// An enum value the dialect has no name for, as it was on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnknownEnum {
    /// The field's name in the MAVLink XML (`type`, `autopilot`, `fix_type`, ...).
    pub field: &'static str,
    pub value: u32,
}

/// A system id heard from two addresses at once.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct IdentityConflict {
    /// The address heard first, still used.
    pub kept: SocketAddr,
    /// The other address (the latest one, if there were several).
    pub rival: SocketAddr,
}

/// Where a vehicle is heard, as the link task publishes it to the vehicle.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Identity {
    /// The UDP address its frames are accepted from (`None` on stream links).
    pub address: Option<SocketAddr>,
    /// Times it moved to a new address after a silence.
    pub address_changes: u32,
    pub conflict: Option<IdentityConflict>,
    /// How long one address must be silent to end a conflict.
    pub conflict_silence: Duration,
}
