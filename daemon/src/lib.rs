//! serpd: the companion daemon that drives a base with serp's planner.
//!
//! The operator runs `serpd run --config PATH` on the robot; `serpd demo` runs it against the
//! simulator; `serpd memory …` ([`memory_cli`]) fills the parameter memory from simulated
//! drives ([`memorize`], on a [`course`]) and field dumps ([`memory_import`]) and lists it
//! ([`memory_list`]). Tasks: the [`control`] loop (50 Hz), the navigator (global path), the operator
//! link (MAVLink), the perception feed receiver, the base watcher and, with `[params]
//! persist`, the parameter persister ([`param_state`]); they share
//! [`state::Shared`]. Motion reaches the base only through [`safety::Safety`]. With `[gcot]`,
//! [`global_plan`] turns tasks into goals and replans when local recovery is exhausted.

pub mod backup;
pub mod config;
pub mod control;
pub mod control_socket;
pub mod course;
pub mod daemon;
pub mod demo;
pub mod dump;
pub mod events;
pub mod global_plan;
pub mod keys_cli;
pub mod memorize;
pub mod memory_cli;
pub mod memory_import;
pub mod memory_list;
pub mod nav_outcome;
pub mod nav_wait;
pub mod navigator;
pub mod operator;
pub mod param_memory;
pub mod param_protocol;
pub mod param_state;
pub mod perception_feed;
pub mod perception_watch;
pub mod recovery;
pub mod regular_file;
pub mod safety;
pub mod state;
pub mod throttle;
