//! Free-stream conditions and the piston-theory factors that depend on airspeed
//! (model.md section 3): Mach number, `lambda = M / sqrt(M^2 - 1)` and the linear pressure
//! coefficient `2 rho a lambda`.

use serde::Serialize;

use crate::config::{FlowConfig, MachRule, SweepMode};
use crate::error::{Error, Result};

/// The flow the wing flies in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Flow {
    pub density_kg_m3: f64,
    pub speed_of_sound_m_s: f64,
    pub gamma_c: f64,
    pub sweep_mode: SweepMode,
    pub fixed_mach: Option<f64>,
    #[serde(skip)]
    mach_rule: MachRule,
}

impl Flow {
    /// The flow of a `[flow]` table and its validated Mach rule.
    pub fn new(c: &FlowConfig, mach_rule: MachRule) -> Self {
        Flow {
            density_kg_m3: c.density_kg_m3,
            speed_of_sound_m_s: c.speed_of_sound_m_s,
            gamma_c: c.gamma_c,
            sweep_mode: c.sweep_mode,
            fixed_mach: c.fixed_mach,
            mach_rule,
        }
    }

    /// Rejects an airspeed piston theory cannot use: non-finite, or not above a_inf.
    pub fn check_airspeed(&self, airspeed_m_s: f64) -> Result<()> {
        if !airspeed_m_s.is_finite() {
            return Err(Error::invalid("airspeed_m_s", format!("{airspeed_m_s} is not a finite number")));
        }
        if airspeed_m_s <= self.speed_of_sound_m_s {
            return Err(Error::invalid(
                "airspeed_m_s",
                format!("{airspeed_m_s} m/s is at or below the speed of sound ({} m/s); piston theory needs supersonic flow", self.speed_of_sound_m_s),
            ));
        }
        Ok(())
    }

    /// Mach number at this airspeed (fixed in `fixed_mach` mode).
    pub fn mach(&self, airspeed_m_s: f64) -> f64 {
        match self.mach_rule {
            MachRule::Matched => airspeed_m_s / self.speed_of_sound_m_s,
            MachRule::Fixed(m) => m,
        }
    }

    /// `lambda = M / sqrt(M^2 - 1)`.
    pub fn lambda(&self, airspeed_m_s: f64) -> Result<f64> {
        self.check_airspeed(airspeed_m_s)?;
        let m = self.mach(airspeed_m_s);
        Ok(m / (m * m - 1.0).sqrt())
    }

    /// `2 rho a lambda`, the factor of the linear piston pressure `dp = 2 rho a lambda w`.
    pub fn linear_pressure_coefficient(&self, airspeed_m_s: f64) -> Result<f64> {
        Ok(2.0 * self.density_kg_m3 * self.speed_of_sound_m_s * self.lambda(airspeed_m_s)?)
    }

    /// `((gamma_c + 1) / 6) rho lambda^3 / a`, the factor of the cubic piston pressure.
    pub fn cubic_pressure_coefficient(&self, airspeed_m_s: f64) -> Result<f64> {
        let l = self.lambda(airspeed_m_s)?;
        Ok((self.gamma_c + 1.0) / 6.0 * self.density_kg_m3 * l * l * l / self.speed_of_sound_m_s)
    }
}
