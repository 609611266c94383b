//! The GPU side: one `GpuContext` (instance, adapter, device, queue) chosen from the
//! environment, the list of adapters, the compute smoke test, the ensemble engine, and
//! its per-adapter workgroup-size tuning.

pub mod context;
pub mod ensemble;
pub mod layout;
pub mod shaders;
pub mod smoke;
pub mod tuning;

pub use context::{AdapterSummary, GpuContext};
