//! The typed configuration schema (TOML) of the wing model, its documented defaults
//! (model.md section 6, the calibrated set), and its validation.
//!
//! Every section has `deny_unknown_fields`, so a misspelt key or a key in the wrong unit
//! (say `hinge_deg` for `hinge_m`) is an error naming the key. Missing keys take the
//! defaults below, which equal `configs/default.toml` (a test keeps the two in step).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

mod exact;
mod heating;
mod spec;
mod sweep;
mod thermal;
mod validate;
mod wing;

pub use heating::{table_byte_limit, FieldLaw, Heating, ModulusTable, GROWTH_RANGE, MODULUS_RATIO_MAX};
pub use spec::{DampingSpec, HingeSpec, MachRule, Spring, WingLaws};
pub use sweep::*;
pub use thermal::*;
pub use validate::*;
pub use wing::WingSpec;

/// Default RK4 step (the `accuracy` command measures what it costs and buys).
pub const DEFAULT_DT_S: f64 = 1e-4;

/// The embedded default configuration (the calibrated parameter set).
pub const DEFAULT_TOML: &str = include_str!("../configs/default.toml");
/// The embedded default sweep (hot free-play wing over airspeed x initial deflection).
pub const SWEEP_DEFAULT_TOML: &str = include_str!("../configs/sweep_default.toml");

/// The whole model configuration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WingConfig {
    pub geometry: GeometryConfig,
    pub plate: PlateConfig,
    pub springs: SpringsConfig,
    pub damping: DampingConfig,
    pub flow: FlowConfig,
    pub aero: AeroConfig,
    pub hinge: HingeConfig,
    pub thermal: ThermalConfig,
    pub material: MaterialConfig,
    pub sweep: SweepConfig,
    /// Folder relative paths in the config (e.g. `thermal.table_csv`) are taken from; the
    /// config file's own folder, or the working folder for the embedded default.
    #[serde(skip)]
    pub base_dir: Option<std::path::PathBuf>,
}

/// Planform: a rectangle from the root (y = 0) to the tip (y = s), leading edge x = 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeometryConfig {
    /// Semi-span s.
    pub semi_span_m: f64,
    /// Chord c.
    pub chord_m: f64,
    /// Flexural axis x_f, measured from the leading edge.
    pub flexural_axis_m: f64,
    /// Control-surface hinge line x_h (the paper's x_c), measured from the leading edge.
    pub hinge_m: f64,
}

/// The plate's material and the panel grid used for inertia (and, later, temperature).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlateConfig {
    pub density_kg_m3: f64,
    pub thickness_m: f64,
    /// Thickness of the control-surface panels when it differs from the wing's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub control_surface_thickness_m: Option<f64>,
    /// N_s: panels along the span.
    pub spanwise_panels: usize,
    /// N_c: panels along the chord; one chordwise panel edge must lie on the hinge line.
    pub chordwise_panels: usize,
}

/// One root spring: give either its uncoupled frequency or its stiffness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpringSpec {
    /// Uncoupled frequency f_i; the stiffness is (2 pi f_i)^2 A_ii with the cold inertia.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frequency_hz: Option<f64>,
    /// Stiffness K_i in N m/rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stiffness_n_m_rad: Option<f64>,
}

impl SpringSpec {
    pub fn frequency(frequency_hz: f64) -> Self {
        SpringSpec { frequency_hz: Some(frequency_hz), stiffness_n_m_rad: None }
    }
}

/// The three root springs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpringsConfig {
    pub flap: SpringSpec,
    pub pitch: SpringSpec,
    pub control: SpringSpec,
    /// Multiplies all three stiffnesses (1 = as given).
    pub stiffness_scale: f64,
}

/// How structural damping B is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DampingKind {
    /// B = 0 (the paper).
    None,
    /// B = diag(diagonal_n_m_s_rad).
    Diagonal,
    /// B gives every in-vacuo mode of (D, A) the damping ratio `modal_ratio`.
    Modal,
}

/// Structural damping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DampingConfig {
    pub kind: DampingKind,
    #[serde(skip_serializing_if = "Option::is_none", deserialize_with = "exact::damping_diagonal", default)]
    pub diagonal_n_m_s_rad: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modal_ratio: Option<f64>,
}

/// How Mach number follows airspeed in a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepMode {
    /// Fixed altitude: density and speed of sound fixed, M = U / a_inf.
    Matched,
    /// M held at `fixed_mach` while U varies (density and a_inf as given).
    FixedMach,
}

/// Free-stream conditions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowConfig {
    pub density_kg_m3: f64,
    pub speed_of_sound_m_s: f64,
    /// Ratio of specific heats gamma_c (dimensionless).
    pub gamma_c: f64,
    pub sweep_mode: SweepMode,
    /// The Mach number held when `sweep_mode = "fixed_mach"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fixed_mach: Option<f64>,
}

/// Piston-theory options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AeroConfig {
    /// `false` switches all aerodynamic forces off (in-vacuo structure).
    pub enabled: bool,
    /// Piston-theory order: 1 (linear) or 3 (adds the cubic term).
    pub order: u8,
}

/// Which restoring-moment law the control hinge follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HingeKind {
    Linear,
    Freeplay,
    Bilinear,
    Cubic,
}

/// The two readings of the paper's free-play law (model.md section 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FreeplayLaw {
    /// Continuous: K_h (beta - delta) above delta, zero inside, K_h (beta + delta) below.
    Standard,
    /// The paper's Eq 24 literally: K_h beta + K_h delta above delta (jumps at +-delta).
    AsPrinted,
}

/// Sign of the cubic term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CubicSign {
    Hardening,
    Softening,
}

/// Whether the cubic term adds to the linear spring or replaces it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CubicMode {
    Added,
    Replaces,
}

/// The hinge nonlinearity. Only the keys of the chosen `kind` may be given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HingeConfig {
    pub kind: HingeKind,
    /// Half-width of the free-play dead zone, or the bilinear switch angle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delta_rad: Option<f64>,
    /// Free-play only; default `standard`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub freeplay_law: Option<FreeplayLaw>,
    /// Outer slope over K_beta: K_h / K_beta (free-play) or K_h1 / K_beta (bilinear).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outer_stiffness_ratio: Option<f64>,
    /// Bilinear only: inner slope over K_beta, K_h2 / K_beta.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inner_stiffness_ratio: Option<f64>,
    /// Cubic only: K_c.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cubic_stiffness_n_m_rad3: Option<f64>,
    /// Cubic only; default `hardening`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cubic_sign: Option<CubicSign>,
    /// Cubic only; default `added`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cubic_mode: Option<CubicMode>,
}

impl Default for GeometryConfig {
    fn default() -> Self {
        GeometryConfig { semi_span_m: 7.5, chord_m: 2.0, flexural_axis_m: 0.96, hinge_m: 1.6 }
    }
}

impl Default for PlateConfig {
    fn default() -> Self {
        PlateConfig {
            density_kg_m3: 2700.0,
            thickness_m: 0.0314565,
            control_surface_thickness_m: None,
            spanwise_panels: 20,
            chordwise_panels: 40,
        }
    }
}

impl Default for SpringsConfig {
    fn default() -> Self {
        SpringsConfig {
            flap: SpringSpec::frequency(53.0),
            pitch: SpringSpec::frequency(70.0),
            control: SpringSpec::frequency(25.0),
            stiffness_scale: 1.0,
        }
    }
}

impl Default for DampingConfig {
    fn default() -> Self {
        DampingConfig { kind: DampingKind::None, diagonal_n_m_s_rad: None, modal_ratio: None }
    }
}

impl Default for FlowConfig {
    fn default() -> Self {
        FlowConfig {
            density_kg_m3: 1.225,
            speed_of_sound_m_s: 340.29,
            gamma_c: 1.4,
            sweep_mode: SweepMode::Matched,
            fixed_mach: None,
        }
    }
}

impl Default for AeroConfig {
    fn default() -> Self {
        AeroConfig { enabled: true, order: 1 }
    }
}

impl HingeConfig {
    /// The free-play law in force: `freeplay_law`, or `standard` when it is not given.
    pub fn law(&self) -> FreeplayLaw {
        self.freeplay_law.unwrap_or(FreeplayLaw::Standard)
    }

    /// The cubic term's sign in force: `cubic_sign`, or `hardening` when it is not given.
    pub fn sign(&self) -> CubicSign {
        self.cubic_sign.unwrap_or(CubicSign::Hardening)
    }

    /// Whether the cubic term adds to the linear spring: `cubic_mode`, or `added`.
    pub fn mode(&self) -> CubicMode {
        self.cubic_mode.unwrap_or(CubicMode::Added)
    }

    /// A free-play hinge: dead zone +-`delta_rad`, outer slope `outer_stiffness_ratio`
    /// K_beta, moment `law`.
    pub fn freeplay(delta_rad: f64, outer_stiffness_ratio: f64, law: FreeplayLaw) -> Self {
        HingeConfig {
            kind: HingeKind::Freeplay,
            delta_rad: Some(delta_rad),
            outer_stiffness_ratio: Some(outer_stiffness_ratio),
            freeplay_law: Some(law),
            ..Default::default()
        }
    }
}

impl Default for HingeConfig {
    fn default() -> Self {
        HingeConfig {
            kind: HingeKind::Linear,
            delta_rad: None,
            freeplay_law: None,
            outer_stiffness_ratio: None,
            inner_stiffness_ratio: None,
            cubic_stiffness_n_m_rad3: None,
            cubic_sign: None,
            cubic_mode: None,
        }
    }
}

/// Turns a TOML parse error into one line: where it is and what is wrong.
pub(crate) fn toml_error_line(source_name: &str, text: &str, err: &toml::de::Error) -> Error {
    let mut message = err.message().split_whitespace().collect::<Vec<_>>().join(" ");
    if let Some(span) = err.span() {
        let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
        message = format!("line {line}: {message}");
    }
    Error::ConfigSyntax { source_name: source_name.to_string(), message }
}

impl WingConfig {
    /// Parses and checks a TOML text; `source_name` is used in error messages.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        WingSpec::from_toml_str(text, source_name).map(WingSpec::into_config)
    }

    /// Reads, parses and checks a TOML file.
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        WingSpec::from_file(path).map(WingSpec::into_config)
    }

    /// Parses a TOML text, unchecked (`WingSpec::new` checks it).
    pub(crate) fn parse(text: &str, source_name: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| toml_error_line(source_name, text, &e))
    }
}

impl WingSpec {
    /// Parses and checks a TOML text; `source_name` is used in error messages.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        WingSpec::new(WingConfig::parse(text, source_name)?)
    }

    /// Reads, parses and checks a TOML file (relative paths in it are taken from its folder).
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|cause| Error::Io {
            action: "cannot read config",
            path: path.to_path_buf(),
            cause,
        })?;
        let mut config = WingConfig::parse(&text, &path.display().to_string())?;
        config.base_dir = path.parent().map(|p| p.to_path_buf());
        WingSpec::new(config)
    }
}

impl WingConfig {
    /// The embedded default (calibrated) configuration.
    pub fn embedded_default() -> Self {
        WingSpec::embedded_default().into_config()
    }

    /// The embedded default sweep configuration.
    pub fn embedded_sweep_default() -> Self {
        WingSpec::embedded_sweep_default().into_config()
    }
}

impl WingSpec {
    /// The embedded default (calibrated) configuration, checked.
    pub fn embedded_default() -> Self {
        Self::from_toml_str(DEFAULT_TOML, "configs/default.toml (embedded)")
            .expect("the embedded default configuration is valid")
    }

    /// The embedded default sweep configuration, checked.
    pub fn embedded_sweep_default() -> Self {
        Self::from_toml_str(SWEEP_DEFAULT_TOML, "configs/sweep_default.toml (embedded)")
            .expect("the embedded sweep configuration is valid")
    }
}

#[cfg(test)]
mod tests;
