//! fbs-cli as a library: the backend registry ([`backends`]) that the `fbs` binary and
//! fbs-bench open every backend through, and the peer renderers it lists (`peers`, cargo
//! feature `peers`).
#![warn(missing_docs)]

pub mod backends;
#[cfg(feature = "peers")]
pub mod peers;
