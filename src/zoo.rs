//! The test problems, one definition each, with what is known of them: shared by the unit
//! tests, the end-to-end tests, `bench` and the criterion benches.

use crate::config::{CubicSign, FieldName, FreeplayLaw, HingeConfig, HingeKind, WingConfig};
use crate::paper;

/// All springs scaled by this make the cold structure flutter at the paper's hot speed
/// (`paper::HOT_FLUTTER_M_S`, at 49.69 Hz): a heated wing without a temperature field.
pub const HOT_SPRING_SCALE: f64 = 0.88284;

/// The cold linear wing: the calibrated default set, whose linear flutter speed is the
/// paper's cold one (`paper::COLD_FLUTTER_M_S`, at 52.87 Hz).
pub fn cold_linear_wing() -> WingConfig {
    WingConfig::default()
}

/// The cold wing with its springs scaled by `HOT_SPRING_SCALE`.
pub fn scaled_hot_wing() -> WingConfig {
    let mut c = WingConfig::default();
    c.springs.stiffness_scale = HOT_SPRING_SCALE;
    c
}

/// The paper's free-play hinge (`paper::FREEPLAY_DELTA_RAD`, K_h = 2 K_beta) with `law`.
pub fn paper_freeplay(law: FreeplayLaw) -> HingeConfig {
    HingeConfig::freeplay(paper::FREEPLAY_DELTA_RAD, paper::FREEPLAY_OUTER_STIFFNESS_RATIO, law)
}

/// The scaled-spring hot wing with the paper's free-play hinge.
pub fn scaled_hot_freeplay_wing(law: FreeplayLaw) -> WingConfig {
    WingConfig { hinge: paper_freeplay(law), ..scaled_hot_wing() }
}

/// The wing heated by the spike 1 field (calibrated to flutter at the paper's hot speed)
/// with the paper's free-play hinge: the default sweep's model and `bench`'s case.
pub fn spike1_freeplay_wing(law: FreeplayLaw) -> WingConfig {
    let mut c = WingConfig::default();
    c.thermal.field = FieldName::Spike1;
    c.hinge = paper_freeplay(law);
    c
}

/// The hot bilinear wing of the paper's Figs 13-14 (`configs/paper/fig13_14_bilinear.toml`):
/// the spike 1 field, K_h1 = K_beta outside +-1e-4 rad and K_h2 = 2 K_beta inside.
pub fn spike1_bilinear_wing() -> WingConfig {
    let mut c = WingConfig::default();
    c.thermal.field = FieldName::Spike1;
    c.hinge = HingeConfig {
        kind: HingeKind::Bilinear,
        delta_rad: Some(1e-4),
        outer_stiffness_ratio: Some(1.0),
        inner_stiffness_ratio: Some(2.0),
        ..Default::default()
    };
    c
}

/// The spike 1 wing with a cubic hinge added to its linear spring, `sign` and
/// `cubic_stiffness_n_m_rad3`.
pub fn spike1_cubic_wing(cubic_stiffness_n_m_rad3: f64, sign: CubicSign) -> WingConfig {
    let mut c = WingConfig::default();
    c.thermal.field = FieldName::Spike1;
    c.hinge = HingeConfig {
        kind: HingeKind::Cubic,
        cubic_stiffness_n_m_rad3: Some(cubic_stiffness_n_m_rad3),
        cubic_sign: Some(sign),
        ..Default::default()
    };
    c
}

/// The speed (m/s) and initial beta (rad) at which `large_lco_wing` settles onto its LCO.
pub const LARGE_LCO: (f64, f64) = (2010.0, 0.061086523819801536);

/// The spike 1 wing with third-order aero and a free-play gap of 1e-3 rad (outer stiffness
/// the linear one): at `LARGE_LCO` a stable period-1 LCO of 0.254 rad in beta at 52.8 Hz
/// (the f64 reference over 20-30 s: sigma 1.5e-12 +- 1.3e-11/s, lambda 4.4e-5 +- 3e-4/s).
pub fn large_lco_wing() -> WingConfig {
    let mut c = WingConfig::default();
    c.thermal.field = FieldName::Spike1;
    c.aero.order = 3;
    c.hinge = HingeConfig::freeplay(1e-3, 1.0, FreeplayLaw::Standard);
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_sweep_is_the_spike1_freeplay_wing_over_a_grid() {
        let sweep = WingConfig::embedded_sweep_default();
        let zoo = spike1_freeplay_wing(FreeplayLaw::Standard);
        assert_eq!((sweep.thermal.field, &sweep.hinge), (zoo.thermal.field, &zoo.hinge));
        assert_eq!(WingConfig { sweep: zoo.sweep.clone(), ..sweep }, zoo);
    }
}
