//! Peer renderers, run side by side with fbs (cargo feature `peers`).
