//! What the paper reports, in one place: the numbers `reproduce` compares with and the
//! tests' known answers for the calibrated set are taken from here. The paper:
//! *Response of a three-degree-of-freedom wing with stiffness and aerodynamic
//! nonlinearities at hypersonic speeds*, Nonlinear Dynamics, Springer, 2015.

/// Cold linear flutter speed (first-order piston theory), m/s.
pub const COLD_FLUTTER_M_S: f64 = 2157.7;
/// Hot (spike 1 field) linear flutter speed, m/s.
pub const HOT_FLUTTER_M_S: f64 = 1901.6;
/// The drop of the linear flutter speed from heating (spike 1), m/s.
pub const HEATING_FLUTTER_DROP_M_S: f64 = 257.0;
/// The free-play hinge of the paper's Section 3: dead zone half-width, rad...
pub const FREEPLAY_DELTA_RAD: f64 = 1e-4;
/// ...and outer slope over the control spring, K_h / K_beta.
pub const FREEPLAY_OUTER_STIFFNESS_RATIO: f64 = 2.0;
/// Free-play (hot): the LCO onset speed, m/s...
pub const FREEPLAY_LCO_ONSET_M_S: f64 = 1905.0;
/// ...the speed where the LCO region ends, m/s...
pub const FREEPLAY_LCO_END_M_S: f64 = 2050.0;
/// ...and the bound of the oscillation, rad.
pub const FREEPLAY_LCO_BOUND_RAD: f64 = 1.2e-4;
