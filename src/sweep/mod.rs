//! Sweeps: grids of airspeed x initial control deflection (x further axes over model keys,
//! or a sampled design), planned into coefficient blocks and instances (`plan`, `axes`,
//! `sample`), run group by group on the GPU engine or the CPU engine (`backend`, `groups`,
//! `run`) and settled (`settle`), gathering what the figures draw (`cells`) and what each
//! point of the axes says (`points`).
//!
//! The floors above take it from here: `crate::verify` checks a sample against the f64
//! reference, `crate::store` writes and reads the Zarr store, `crate::shard` splits a sweep
//! over a cluster, and `crate::report` draws the figures and the study statistics.

pub mod axes;
pub mod backend;
pub mod cells;
pub mod execute;
pub mod groups;
pub mod layout;
pub mod plan;
pub mod points;
pub mod run;
pub mod sample;
pub mod settle;
pub mod spec;

pub use crate::config::DEFAULT_DT_S;
pub use execute::execute;
pub use layout::InstanceMeta;
pub use plan::{classify_thresholds, plan, SweepPlan, RK4_STABILITY_OMEGA_DT};
pub use run::{arithmetic_used, BackendUsed, Held, LcoRange, SweepRun};
pub use spec::{HostBytes, SweepSpec, GROUP_BYTES_PER_INSTANCE, MAX_INSTANCES};
