//! The GPU side: one `GpuContext` (instance, adapter, device, queue) chosen from the
//! environment, the list of adapters, and the compute smoke test.

pub mod context;
pub mod ensemble;
pub mod layout;
pub mod shaders;
pub mod smoke;

pub use context::{AdapterSummary, GpuContext};
