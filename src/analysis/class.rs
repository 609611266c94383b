//! The response classes (`Class`) and the thresholds that tell them apart
//! (`ClassifyThresholds`, `[sweep.classify]`).

use serde::Serialize;

/// Classification thresholds (named so every report can quote them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClassifyThresholds {
    /// |beta| above this, or a non-finite state, is divergence.
    pub divergence_bound_rad: f64,
    /// A late-half beta amplitude below this is decay; turning points below it are left
    /// out of the envelope fit.
    pub amplitude_floor_rad: f64,
    /// An envelope growth rate within this of 0 is stationary (1/s).
    pub stationary_per_s: f64,
    /// A rate beyond `stationary_per_s` by this many standard errors is significant.
    pub significance_stderrs: f64,
    /// A decay is steady when the late half falls at least this fraction as fast as the early.
    pub decay_straightness: f64,
    /// Poincare values closer than this fraction of the amplitude count as one.
    pub periodicity_tolerance: f64,
}

impl Default for ClassifyThresholds {
    fn default() -> Self {
        ClassifyThresholds {
            divergence_bound_rad: 1.5,
            amplitude_floor_rad: 1e-8,
            stationary_per_s: 5e-3,
            significance_stderrs: 3.0,
            decay_straightness: 0.8,
            periodicity_tolerance: 1e-3,
        }
    }
}

impl ClassifyThresholds {
    /// Whether a late-half amplitude is below the amplitude floor (a NaN one counts as
    /// below: the motion has nothing left to measure).
    pub fn below_floor(&self, amplitude_rad: f64) -> bool {
        amplitude_rad.is_nan() || amplitude_rad < self.amplitude_floor_rad
    }

    /// An initial control rotation at or past the divergence bound makes a run that counts
    /// as divergent before its first step: rejected as input, naming `key`.
    pub fn check_initial_beta(&self, key: &str, beta_rad: f64) -> crate::error::Result<()> {
        let bound = self.divergence_bound_rad;
        if beta_rad.abs() >= bound {
            return Err(crate::error::Error::invalid(
                key,
                format!(
                    "initial beta {beta_rad:.4} rad ({:.1} deg) is at or beyond the divergence bound of {bound} rad ({:.1} deg)",
                    beta_rad.to_degrees(),
                    bound.to_degrees()
                ),
            ));
        }
        Ok(())
    }
}

/// Response class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    Decay,
    Lco,
    Growing,
    Divergent,
    Unsettled,
}

impl Class {
    /// Every class, in the order the maps and tables list them.
    pub const ALL: [Class; 5] = [Class::Decay, Class::Lco, Class::Growing, Class::Divergent, Class::Unsettled];

    pub fn as_str(&self) -> &'static str {
        match self {
            Class::Decay => "decay",
            Class::Lco => "lco",
            Class::Growing => "growing",
            Class::Divergent => "divergent",
            Class::Unsettled => "unsettled",
        }
    }
}
