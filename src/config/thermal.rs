//! The `[thermal]` and `[material]` tables: the temperature field over the panels, and
//! the plate material's modulus table, expansion and density rule.

use serde::{Deserialize, Serialize};

use super::exact;
use crate::error::{Error, Result};

/// A named temperature field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum FieldName {
    /// Cold: every panel at the reference temperature.
    None,
    /// Roughly uniform heating, 100 % (`hot_rise_k`).
    Hot1,
    /// 50 % of hot1's rise.
    Hot2,
    /// Leading-edge spike, 100 %.
    Spike1,
    /// 50 % of spike1's rise.
    Spike2,
    /// A uniform rise of `uniform_rise_k`.
    Uniform,
    /// `(1 - weight) from + weight to`.
    Blend,
    /// Panel temperatures from `table_csv`.
    Table,
}

impl FieldName {
    pub fn as_str(&self) -> &'static str {
        match self {
            FieldName::None => "none",
            FieldName::Hot1 => "hot1",
            FieldName::Hot2 => "hot2",
            FieldName::Spike1 => "spike1",
            FieldName::Spike2 => "spike2",
            FieldName::Uniform => "uniform",
            FieldName::Blend => "blend",
            FieldName::Table => "table",
        }
    }

    /// Parses a field name as given on the command line.
    pub fn parse(name: &str) -> Result<Self> {
        FieldName::deserialize(toml::Value::String(name.to_string())).map_err(|_| {
            Error::invalid("thermal", format!("no temperature field named {name:?} (expected none, hot1, hot2, spike1, spike2, uniform, blend or table)"))
        })
    }
}

/// A linear blend of two fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlendConfig {
    pub from: FieldName,
    pub to: FieldName,
    /// 0 gives `from`, 1 gives `to`.
    pub weight: f64,
}

/// The steady temperature field over the panel grid (model.md section 5). Temperatures in
/// kelvin. The built-in forms: hot `T = T_ref + k dT_h`, spike
/// `T = T_ref + k (dT_b + dT_s exp(-x / (decay c)))`, with k = 1 ("1") or 0.5 ("2"),
/// averaged exactly over each panel. The amplitudes are calibrated (see
/// `configs/thermal_calibration.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThermalConfig {
    pub field: FieldName,
    pub reference_temperature_k: f64,
    /// dT_h of hot1.
    pub hot_rise_k: f64,
    /// dT_b of spike1 (the level away from the leading edge).
    pub spike_base_rise_k: f64,
    /// dT_s of spike1 (the extra rise at the leading edge).
    pub spike_peak_rise_k: f64,
    /// The spike's decay length over the chord (model.md: 0.05).
    pub spike_decay_chord_fraction: f64,
    /// Only for `field = "uniform"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uniform_rise_k: Option<f64>,
    /// Only for `field = "blend"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub blend: Option<BlendConfig>,
    /// Only for `field = "table"`: a CSV of N_s rows (root to tip) by N_c columns (leading
    /// to trailing edge) of panel temperatures in K, no header.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table_csv: Option<std::path::PathBuf>,
}

/// How the plate density follows heating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DensityMode {
    /// Density unchanged, so an expanded panel gains mass (the paper).
    Constant,
    /// Density falls by (1 + alpha dT)^3, so every panel keeps its mass.
    MassConserving,
}

/// Plate material data for heating.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialConfig {
    /// Young's modulus table: rows [temperature K, modulus GPa], temperatures ascending;
    /// interpolated linearly, an error outside it.
    #[serde(deserialize_with = "exact::modulus_rows")]
    pub modulus_table_k_gpa: Vec<[f64; 2]>,
    /// Linear thermal expansion coefficient alpha_m.
    pub expansion_per_k: f64,
    pub density_mode: DensityMode,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        ThermalConfig {
            field: FieldName::None,
            reference_temperature_k: 288.0,
            hot_rise_k: HOT_RISE_K,
            spike_base_rise_k: SPIKE_BASE_RISE_K,
            spike_peak_rise_k: SPIKE_PEAK_RISE_K,
            spike_decay_chord_fraction: 0.05,
            uniform_rise_k: None,
            blend: None,
            table_csv: None,
        }
    }
}

/// Calibrated amplitudes (configs/thermal_calibration.md).
pub const HOT_RISE_K: f64 = 165.0;
pub const SPIKE_BASE_RISE_K: f64 = 155.0;
pub const SPIKE_PEAK_RISE_K: f64 = 200.0;

impl Default for MaterialConfig {
    fn default() -> Self {
        // EN 1999-1-2 aluminium (model.md section 5), degrees C converted to K; the 20 C
        // value is held down to 0 C, as the standard takes E constant below 20 C.
        let c = [
            (0.0, 70.0),
            (20.0, 70.0),
            (50.0, 69.3),
            (100.0, 67.9),
            (150.0, 65.1),
            (200.0, 60.2),
            (250.0, 54.6),
            (300.0, 47.6),
            (350.0, 37.8),
            (400.0, 28.0),
            (550.0, 0.0),
        ];
        MaterialConfig {
            modulus_table_k_gpa: c.iter().map(|&(t, e)| [t + 273.15, e]).collect(),
            expansion_per_k: 23e-6,
            density_mode: DensityMode::Constant,
        }
    }
}
