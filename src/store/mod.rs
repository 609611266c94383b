//! The sweep's primary result: a Zarr v3 store (`results.zarr`) that xarray opens.
//!
//! Every per-instance field is an array over the grid's dimensions, named after what they
//! sweep: `speed_m_s`, `beta0_rad`, then each further axis by its config key
//! (`hinge.delta_rad`). Each dimension has a coordinate array of the same name with
//! `units` and `long_name`. The kept Poincare points add a trailing `poincare` dimension,
//! NaN-padded; the density is its own array over airspeed, the further axes and its beta
//! bins. The class and the periodicity are small integers with CF-style `flag_values` and
//! `flag_meanings`. The root group's attributes hold the resolved config (TOML) and its
//! SHA-256, the version, the device, the step and the durations. Every file is written by
//! rename (`atomic`), so a reader never meets a torn one.
//!
//! Arrays are chunked along the grid's dimensions (`sweep.chunk_instances` instances a
//! chunk, the trailing dimensions whole) and gzip-compressed (a pure-Rust codec that
//! zarr-python reads without plugins). The root's `zarr.json` also carries the arrays'
//! metadata consolidated inline, as zarr-python writes it, so `xarray.open_zarr` needs no
//! listing of the store.
//!
//! Every chunk is checksummed and written, and the store's last write is its manifest
//! (`integrity`); the readers here read chunks through `integrity`, which refuses a
//! missing or corrupt one.
//!
//! `read_tables` reads a store back into the rows of `tables`, for `wingsweep export`.

pub mod atomic;
pub mod fields;
pub mod integrity;
pub mod reader;
pub mod stream;
pub mod tables;
pub mod writer;

pub use crate::sweep::layout::INSTANCES_PER_CHUNK;
pub use fields::{Store, LAYOUT_VERSION, STORE_NAME};
pub use reader::*;
pub use writer::StoreWriter;
