//! serp-core: the bounded-memory planning core of serp.
//!
//! Everything the control tick touches is sized at construction and reused; this crate
//! does no I/O (no files, no sockets, no async runtime).

pub mod ase;
pub mod banded;
pub mod closed_loop;
pub mod distance_field;
pub mod footprint;
pub mod global_path;
pub mod guard;
pub mod hybrid_astar;
mod indexed_heap;
pub mod kinematics;
pub mod mpc;
pub mod params;
pub mod reference;
pub mod scene;
pub mod sensitivity;
#[cfg(test)]
mod test_rng;
pub mod toml_source;
pub mod vehicle;
pub mod world;
