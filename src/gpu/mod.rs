//! The GPU side: one `GpuContext` (instance, adapter, device, queue) chosen from the
//! environment, the list of adapters, the compute smoke test, the ensemble engine, and
//! its per-adapter workgroup-size tuning.

// A size or index silently cut to 32 bits corrupts GPU memory: narrowing goes through
// `narrow`, which refuses what does not fit.
#![deny(clippy::cast_possible_truncation)]

pub mod context;
pub mod ensemble;
pub mod layout;
pub mod narrow;
pub mod resume;
pub mod shaders;
pub mod smoke;
pub mod tuning;

pub use context::{AdapterSummary, GpuContext};
