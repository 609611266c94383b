//! Typed specs: the raw TOML tables of the hinge, damping, springs and Mach rule converted
//! once into enums that carry exactly the values their kind needs. The conversion is
//! those sections' only validation, so the physics matches on the enums and never
//! unwraps an option that "validation made present".

use serde::Serialize;

use super::{
    at_most, non_negative, positive, CubicMode, CubicSign, DampingConfig, DampingKind, FlowConfig, FreeplayLaw,
};
use super::{HingeConfig, HingeKind, SpringSpec, SweepMode};
use super::{DAMPING_MAX_N_M_S_RAD, MODAL_RATIO_MAX, SPRING_FREQUENCY_MAX_HZ, SPRING_STIFFNESS_MAX_N_M_RAD};
use crate::error::{Error, Result};

/// The control hinge's restoring-moment law, validated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum HingeSpec {
    /// `K_beta beta`.
    Linear,
    /// Dead zone `+-delta_rad`, outer slope `outer_stiffness_ratio K_beta`.
    Freeplay { delta_rad: f64, outer_stiffness_ratio: f64, law: FreeplayLaw },
    /// Slope `inner_stiffness_ratio K_beta` inside `+-delta_rad`, `outer_stiffness_ratio K_beta` outside.
    Bilinear { delta_rad: f64, outer_stiffness_ratio: f64, inner_stiffness_ratio: f64 },
    /// `+-K_c beta^3`, added to `K_beta beta` or replacing it.
    Cubic { cubic_stiffness_n_m_rad3: f64, sign: CubicSign, mode: CubicMode },
}

/// Structural damping, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DampingSpec {
    None,
    Diagonal([f64; 3]),
    /// Every in-vacuo mode gets this damping ratio.
    Modal {
        ratio: f64,
    },
}

/// One root spring, validated: its uncoupled frequency or its stiffness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Spring {
    FrequencyHz(f64),
    StiffnessNmRad(f64),
}

/// The laws of a checked wing, typed: what its hinge, damping, springs and Mach rule are,
/// and the chordwise panel edge its hinge line lies on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WingLaws {
    pub hinge: HingeSpec,
    pub damping: DampingSpec,
    /// gamma, theta, beta.
    pub springs: [Spring; 3],
    pub mach: MachRule,
    pub hinge_column: usize,
}

/// How the Mach number follows airspeed, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MachRule {
    /// `M = U / a_inf`.
    Matched,
    /// M held at this value.
    Fixed(f64),
}

fn required(key: &str, value: Option<f64>, kind: &str) -> Result<f64> {
    value.ok_or_else(|| Error::invalid(key, format!("required by kind = \"{kind}\"")))
}

fn unused(key: &str, given: bool, kind: &str) -> Result<()> {
    if given {
        Err(Error::invalid(key, format!("is not used by kind = \"{kind}\"; remove it")))
    } else {
        Ok(())
    }
}

impl HingeConfig {
    /// The hinge law this table describes; only the keys of its `kind` may be given.
    pub fn spec(&self) -> Result<HingeSpec> {
        let kind = match self.kind {
            HingeKind::Linear => "linear",
            HingeKind::Freeplay => "freeplay",
            HingeKind::Bilinear => "bilinear",
            HingeKind::Cubic => "cubic",
        };
        let piecewise = matches!(self.kind, HingeKind::Freeplay | HingeKind::Bilinear);
        let cubic = self.kind == HingeKind::Cubic;
        unused("hinge.delta_rad", self.delta_rad.is_some() && !piecewise, kind)?;
        unused("hinge.outer_stiffness_ratio", self.outer_stiffness_ratio.is_some() && !piecewise, kind)?;
        unused("hinge.freeplay_law", self.freeplay_law.is_some() && self.kind != HingeKind::Freeplay, kind)?;
        unused(
            "hinge.inner_stiffness_ratio",
            self.inner_stiffness_ratio.is_some() && self.kind != HingeKind::Bilinear,
            kind,
        )?;
        unused("hinge.cubic_stiffness_n_m_rad3", self.cubic_stiffness_n_m_rad3.is_some() && !cubic, kind)?;
        unused("hinge.cubic_sign", self.cubic_sign.is_some() && !cubic, kind)?;
        unused("hinge.cubic_mode", self.cubic_mode.is_some() && !cubic, kind)?;
        let piece = || -> Result<(f64, f64)> {
            let delta = required("hinge.delta_rad", self.delta_rad, kind)?;
            positive("hinge.delta_rad", delta)?;
            let outer = required("hinge.outer_stiffness_ratio", self.outer_stiffness_ratio, kind)?;
            positive("hinge.outer_stiffness_ratio", outer)?;
            Ok((delta, outer))
        };
        Ok(match self.kind {
            HingeKind::Linear => HingeSpec::Linear,
            HingeKind::Freeplay => {
                let (delta_rad, outer_stiffness_ratio) = piece()?;
                HingeSpec::Freeplay { delta_rad, outer_stiffness_ratio, law: self.law() }
            }
            HingeKind::Bilinear => {
                let (delta_rad, outer_stiffness_ratio) = piece()?;
                let inner = required("hinge.inner_stiffness_ratio", self.inner_stiffness_ratio, kind)?;
                non_negative("hinge.inner_stiffness_ratio", inner)?;
                HingeSpec::Bilinear { delta_rad, outer_stiffness_ratio, inner_stiffness_ratio: inner }
            }
            HingeKind::Cubic => {
                let k = required("hinge.cubic_stiffness_n_m_rad3", self.cubic_stiffness_n_m_rad3, kind)?;
                non_negative("hinge.cubic_stiffness_n_m_rad3", k)?;
                HingeSpec::Cubic { cubic_stiffness_n_m_rad3: k, sign: self.sign(), mode: self.mode() }
            }
        })
    }
}

impl DampingConfig {
    /// The damping this table describes; only the keys of its `kind` may be given.
    pub fn spec(&self) -> Result<DampingSpec> {
        let (diagonal, modal) = (self.diagonal_n_m_s_rad.is_some(), self.modal_ratio.is_some());
        match self.kind {
            DampingKind::None => {
                unused("damping.diagonal_n_m_s_rad", diagonal, "none")?;
                unused("damping.modal_ratio", modal, "none")?;
                Ok(DampingSpec::None)
            }
            DampingKind::Diagonal => {
                let b = self
                    .diagonal_n_m_s_rad
                    .ok_or_else(|| Error::invalid("damping.diagonal_n_m_s_rad", "required by kind = \"diagonal\""))?;
                for v in b {
                    at_most("damping.diagonal_n_m_s_rad", v, DAMPING_MAX_N_M_S_RAD)?;
                }
                unused("damping.modal_ratio", modal, "diagonal")?;
                Ok(DampingSpec::Diagonal(b))
            }
            DampingKind::Modal => {
                let z = self
                    .modal_ratio
                    .ok_or_else(|| Error::invalid("damping.modal_ratio", "required by kind = \"modal\""))?;
                at_most("damping.modal_ratio", z, MODAL_RATIO_MAX)?;
                unused("damping.diagonal_n_m_s_rad", diagonal, "modal")?;
                Ok(DampingSpec::Modal { ratio: z })
            }
        }
    }
}

impl SpringSpec {
    /// The spring this entry describes (`key` names it in errors: `springs.flap`).
    pub fn spec(&self, key: &str) -> Result<Spring> {
        match (self.frequency_hz, self.stiffness_n_m_rad) {
            (Some(f), None) => {
                let key = format!("{key}.frequency_hz");
                positive(&key, f).and(at_most(&key, f, SPRING_FREQUENCY_MAX_HZ)).map(|()| Spring::FrequencyHz(f))
            }
            (None, Some(k)) => {
                let key = format!("{key}.stiffness_n_m_rad");
                positive(&key, k)
                    .and(at_most(&key, k, SPRING_STIFFNESS_MAX_N_M_RAD))
                    .map(|()| Spring::StiffnessNmRad(k))
            }
            (Some(_), Some(_)) => Err(Error::invalid(key, "give either frequency_hz or stiffness_n_m_rad, not both")),
            (None, None) => Err(Error::invalid(key, "needs frequency_hz or stiffness_n_m_rad")),
        }
    }
}

impl FlowConfig {
    /// How the Mach number follows airspeed.
    pub fn mach_rule(&self) -> Result<MachRule> {
        match (self.sweep_mode, self.fixed_mach) {
            (SweepMode::FixedMach, None) => {
                Err(Error::invalid("flow.fixed_mach", "required by sweep_mode = \"fixed_mach\""))
            }
            (SweepMode::FixedMach, Some(m)) => {
                super::finite("flow.fixed_mach", m)?;
                if m <= 1.0 {
                    return Err(Error::invalid(
                        "flow.fixed_mach",
                        format!("{m} is not supersonic; piston theory needs M > 1"),
                    ));
                }
                Ok(MachRule::Fixed(m))
            }
            (SweepMode::Matched, Some(_)) => {
                Err(Error::invalid("flow.fixed_mach", "only used with sweep_mode = \"fixed_mach\""))
            }
            (SweepMode::Matched, None) => Ok(MachRule::Matched),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_hinge_kind_converts_to_exactly_its_parameters_and_strays_are_refused() {
        let free = HingeConfig::freeplay(1e-4, 2.0, FreeplayLaw::AsPrinted);
        assert_eq!(
            free.spec().unwrap(),
            HingeSpec::Freeplay { delta_rad: 1e-4, outer_stiffness_ratio: 2.0, law: FreeplayLaw::AsPrinted }
        );
        let cubic = HingeConfig { kind: HingeKind::Cubic, cubic_stiffness_n_m_rad3: Some(1e6), ..Default::default() };
        assert_eq!(
            cubic.spec().unwrap(),
            HingeSpec::Cubic { cubic_stiffness_n_m_rad3: 1e6, sign: CubicSign::Hardening, mode: CubicMode::Added }
        );
        assert_eq!(HingeConfig::default().spec().unwrap(), HingeSpec::Linear);
        let stray = HingeConfig { cubic_sign: Some(CubicSign::Softening), ..free.clone() };
        assert!(stray.spec().unwrap_err().to_string().contains("hinge.cubic_sign"));
        let bilinear = HingeConfig { kind: HingeKind::Bilinear, freeplay_law: None, ..free };
        assert!(bilinear.spec().unwrap_err().to_string().contains("hinge.inner_stiffness_ratio"));
    }

    #[test]
    fn damping_springs_and_mach_rules_convert_or_name_the_key() {
        let d = DampingConfig { kind: DampingKind::Modal, diagonal_n_m_s_rad: None, modal_ratio: Some(0.02) };
        assert_eq!(d.spec().unwrap(), DampingSpec::Modal { ratio: 0.02 });
        let both = SpringSpec { frequency_hz: Some(1.0), stiffness_n_m_rad: Some(1.0) };
        assert!(both.spec("springs.flap").unwrap_err().to_string().contains("springs.flap"));
        assert_eq!(SpringSpec::frequency(25.0).spec("springs.control").unwrap(), Spring::FrequencyHz(25.0));
        let fixed = FlowConfig { sweep_mode: SweepMode::FixedMach, fixed_mach: Some(6.0), ..Default::default() };
        assert_eq!(fixed.mach_rule().unwrap(), MachRule::Fixed(6.0));
        assert_eq!(FlowConfig::default().mach_rule().unwrap(), MachRule::Matched);
    }
}
