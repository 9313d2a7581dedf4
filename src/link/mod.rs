//! MAVLink links: addresses, framing, signing, and the task that owns each link's socket.

pub mod codec;
pub mod signing;
pub mod url;

pub use signing::{KeyError, Signing, SigningKey};
pub use url::{LinkUrl, LinkUrlError};
