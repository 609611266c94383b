//! wingsweep: the nonlinear aeroelastic response of a hypersonic 3-DOF wing with a control
//! surface (flap, pitch, control rotation), from linear flutter analysis to GPU ensembles.
//!
//! `config` is the TOML schema, `model` the one home of the physics, `linear` the flutter
//! analysis, `gpu` the wgpu engine, `output` and `plot` the files a run writes, and `app`
//! the commands the binary runs.

// The integrators index small fixed arrays (the three coordinates, the state and its
// coefficient rows) in lockstep, as the shader does; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod app;
pub mod budget;
pub mod config;
pub mod console;
pub mod engine;
pub mod error;
pub mod gpu;
pub mod linear;
pub mod model;
pub mod orbits;
pub mod output;
pub mod paper;
pub mod plot;
pub mod reference;
pub mod report;
pub mod shard;
pub mod store;
pub mod studies;
pub mod sweep;
pub mod verify;
pub mod zoo;

pub use error::{Error, Result};
