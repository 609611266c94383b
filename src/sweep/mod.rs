//! Sweeps: grids of airspeed x initial control deflection (x an optional parameter), run
//! on the GPU engine or the CPU mirror, verified against the f64 reference, and written
//! out as tables and maps.

/// Default RK4 step.
pub const DEFAULT_DT_S: f64 = 1e-4;
