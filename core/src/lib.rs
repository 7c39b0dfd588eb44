//! serp-core: the bounded-memory planning core of serp.
//!
//! Everything the control tick touches is sized at construction and reused; this crate
//! does no I/O (no files, no sockets, no async runtime).

pub mod footprint;
pub mod kinematics;
