//! What the paper reports, in one place: the numbers `reproduce` compares with, what its
//! report prints in the "paper" column, and the tests' known answers for the calibrated
//! set are taken from here. The paper: *Response of a three-degree-of-freedom wing with
//! stiffness and aerodynamic nonlinearities at hypersonic speeds*, Nonlinear Dynamics,
//! Springer, 2015.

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
/// Figs 10-12: the free-play response is shown at this speed, m/s...
pub const FREEPLAY_RESPONSE_SPEED_M_S: f64 = 1920.0;
/// ...with its fundamental in 49.4-49.6 Hz (the middle, Hz).
pub const FREEPLAY_FUNDAMENTAL_HZ: f64 = 49.5;
/// Bilinear hinge (hot, beta0 = 0.5 deg): the LCO onset, m/s...
pub const BILINEAR_LCO_ONSET_M_S: f64 = 1901.0;
/// ...the abrupt end of the LCO region, m/s...
pub const BILINEAR_LCO_END_M_S: f64 = 1912.0;
/// ...the peak amplitude, rad...
pub const BILINEAR_PEAK_AMPLITUDE_RAD: f64 = 0.002;
/// ...and Fig 14's phase plots are near this speed, m/s.
pub const BILINEAR_PHASE_SPEED_M_S: f64 = 1905.0;
/// Cubic hardening hinge (Figs 15-16): the response is shown at this speed, m/s...
pub const HARDENING_RESPONSE_SPEED_M_S: f64 = 1920.0;
/// ...it reaches its LCO after about this long, s...
pub const HARDENING_TIME_TO_LCO_S: f64 = 220.0;
/// ...with an amplitude of about, rad.
pub const HARDENING_LCO_AMPLITUDE_RAD: f64 = 1.0;
/// Fig 18 shows the softening response at these speeds, m/s.
pub const SOFTENING_RESPONSE_SPEEDS_M_S: [f64; 2] = [2015.0, 2013.0];
/// Fig 21 shows the third-order-aero response at this speed, m/s.
pub const THIRD_ORDER_RESPONSE_SPEED_M_S: f64 = 1950.0;

/// The "paper" column of the reproduction report: each statement as the report prints it.
pub mod says {
    pub const COLD_FLUTTER: &str = "2157.7 m/s";
    pub const HOT_FLUTTER: &str = "1901.6 m/s";
    pub const HEATING_FLUTTER_DROP: &str = "257 m/s";
    pub const WORST_FIELD: &str = "spike1";
    pub const HOT_AT_ITS_FLUTTER_SPEED: &str = "neutral oscillation";
    pub const COLD_AT_HOT_FLUTTER_SPEED: &str = "decays";
    pub const FREEPLAY_LCO_ONSET: &str = "1905 m/s";
    pub const FREEPLAY_LCO_END: &str = "2050 m/s";
    pub const FREEPLAY_LCO_BOUND: &str = "+-1.2e-4 rad";
    pub const FREEPLAY_LCO_RANGES: &str = "140 vs 165 m/s";
    pub const FREEPLAY_FUNDAMENTAL: &str = "49.4-49.6 Hz";
    pub const FREEPLAY_HARMONICS: &str = "odd: ~150, 250, 350, 450 Hz";
    pub const BILINEAR_LCO_ONSET: &str = "1901 m/s";
    pub const BILINEAR_LCO_END: &str = "1912 m/s, abrupt";
    pub const BILINEAR_PEAK: &str = "0.002 rad, quasi-periodic";
    pub const HARDENING_TIME_TO_LCO: &str = "~220 s";
    pub const LINEAR_SETTLING: &str = "within 50 s";
    pub const HARDENING_LCO_AMPLITUDE: &str = "~1 rad";
    pub const HARDENING_ONSET_HOT_COLD: &str = "hot below cold (heat lowers the boundary)";
    pub const SOFTENING_BRANCH: &str = "stable, amplitude grows with speed";
    pub const SOFTENING_TWO_BRANCHES_ITEM: &str = "softening: two coexisting branches above 1998 m/s";
    pub const SOFTENING_TWO_BRANCHES: &str = "bounds 0.5/0.6 to -0.4/-0.3 rad and mirror";
    pub const THIRD_ORDER_AMPLITUDE: &str = "grows with speed";
    pub const THIRD_ORDER_FREEPLAY_SHIFT: &str = "1901 -> 1905 m/s (+4)";
    pub const AMPLITUDE_WITH_DELTA: &str = "proportional to delta";
    pub const SENSITIVITY_CUBIC: &str = "onset unchanged by beta0";
    pub const SENSITIVITY_BILINEAR: &str = "boundary 1915 -> 1912 m/s with any beta0";
    pub const SENSITIVITY_FREEPLAY: &str = "boundary drops with |beta0|, asymmetric, decay pockets";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_printed_statements_carry_the_compared_numbers() {
        let m_s = |v: f64| format!("{v} m/s");
        assert_eq!(says::COLD_FLUTTER, m_s(COLD_FLUTTER_M_S));
        assert_eq!(says::HOT_FLUTTER, m_s(HOT_FLUTTER_M_S));
        assert_eq!(says::HEATING_FLUTTER_DROP, m_s(HEATING_FLUTTER_DROP_M_S));
        assert_eq!(says::FREEPLAY_LCO_ONSET, m_s(FREEPLAY_LCO_ONSET_M_S));
        assert_eq!(says::FREEPLAY_LCO_END, m_s(FREEPLAY_LCO_END_M_S));
        assert_eq!(says::FREEPLAY_LCO_BOUND, format!("+-{FREEPLAY_LCO_BOUND_RAD:e} rad"));
        assert_eq!(says::BILINEAR_LCO_ONSET, m_s(BILINEAR_LCO_ONSET_M_S));
        assert!(says::BILINEAR_LCO_END.starts_with(&m_s(BILINEAR_LCO_END_M_S)));
        assert!(says::BILINEAR_PEAK.starts_with(&format!("{BILINEAR_PEAK_AMPLITUDE_RAD} rad")));
        assert_eq!(says::HARDENING_TIME_TO_LCO, format!("~{HARDENING_TIME_TO_LCO_S} s"));
        assert_eq!(says::HARDENING_LCO_AMPLITUDE, format!("~{HARDENING_LCO_AMPLITUDE_RAD} rad"));
        let (lo, hi) = says::FREEPLAY_FUNDAMENTAL.trim_end_matches(" Hz").split_once('-').unwrap();
        let mid = 0.5 * (lo.parse::<f64>().unwrap() + hi.parse::<f64>().unwrap());
        assert!((mid - FREEPLAY_FUNDAMENTAL_HZ).abs() < 1e-9);
        // The paper's drop is the difference of its two speeds, rounded.
        assert!((COLD_FLUTTER_M_S - HOT_FLUTTER_M_S - HEATING_FLUTTER_DROP_M_S).abs() < 1.0);
    }
}
