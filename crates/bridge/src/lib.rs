//! The parts of the Zenoh bridge that do not need Zenoh, tested on their
//! own: the inbound dispatch ([`deliver`]), the hosts' protocol ([`peers`]),
//! the errors ([`error`]). The binary (`main.rs`) holds the Zenoh session,
//! the outbound side and the loops.

pub mod deliver;
pub mod error;
pub mod peers;

pub use error::{BridgeError, zerr};
