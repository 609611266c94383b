//! The typed configuration schema (TOML) of the wing model, its documented defaults
//! (model.md section 6, the calibrated set), and its validation.
//!
//! Every section has `deny_unknown_fields`, so a misspelt key or a key in the wrong unit
//! (say `hinge_deg` for `hinge_m`) is an error naming the key. Missing keys take the
//! defaults below, which equal `configs/default.toml` (a test keeps the two in step).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

mod exact;
mod spec;

pub use spec::{DampingSpec, HingeSpec, MachRule, Spring};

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

/// Which engine runs a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The GPU when an adapter exists, else the CPU mirror (said loudly).
    Auto,
    /// The GPU (lavapipe when there is no hardware GPU); an error without an adapter.
    Gpu,
    /// The f32 RK4 mirror of the kernel on all CPU cores (rayon).
    Cpu,
}

/// A model parameter a sweep can vary as a third axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SweepParameter {
    #[serde(rename = "hinge.delta_rad")]
    HingeDelta,
    #[serde(rename = "thermal.blend.weight")]
    BlendWeight,
    #[serde(rename = "springs.stiffness_scale")]
    StiffnessScale,
}

impl SweepParameter {
    pub fn as_str(&self) -> &'static str {
        match self {
            SweepParameter::HingeDelta => "hinge.delta_rad",
            SweepParameter::BlendWeight => "thermal.blend.weight",
            SweepParameter::StiffnessScale => "springs.stiffness_scale",
        }
    }
}

/// The optional third axis of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterAxis {
    pub name: SweepParameter,
    pub values: Vec<f64>,
}

/// Agreement the built-in verification requires (`--strict` fails beyond it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VerifyTolerances {
    /// Relative error of the LCO amplitude (max beta) where both runs find an LCO.
    pub amplitude_rtol: f64,
    /// Relative error of the Poincare range (max - min) where both runs find an LCO.
    pub poincare_rtol: f64,
    /// Class disagreements allowed away from class boundaries.
    pub class_mismatches: usize,
}

impl Default for VerifyTolerances {
    fn default() -> Self {
        VerifyTolerances { amplitude_rtol: 1e-2, poincare_rtol: 5e-2, class_mismatches: 0 }
    }
}

/// A sweep: airspeeds x initial control deflections (x an optional parameter axis).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepConfig {
    pub speed_from_m_s: f64,
    pub speed_to_m_s: f64,
    pub speed_count: usize,
    pub beta0_from_deg: f64,
    pub beta0_to_deg: f64,
    pub beta0_count: usize,
    /// The other initial states [gamma, theta, beta, gamma', theta', beta'] (rad, rad/s);
    /// beta is replaced by each beta0.
    #[serde(deserialize_with = "exact::initial_state")]
    pub initial_state: [f64; 6],
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parameter: Option<ParameterAxis>,
    /// RK4 step.
    pub dt_s: f64,
    /// Transient excluded from the reductions.
    pub transient_s: f64,
    /// Whole run (transient + record).
    pub duration_s: f64,
    /// Poincare points kept per instance (K).
    pub poincare_capacity: usize,
    /// Steps per dispatch.
    pub steps_per_dispatch: u32,
    /// Bins of the on-GPU bifurcation density along beta (0: off).
    pub density_beta_bins: u32,
    /// The density covers beta in [-limit, limit]; Poincare points outside are not counted.
    pub density_beta_limit_rad: f64,
    /// Instances recomputed with the f64 reference, besides the class-boundary ones.
    pub verify_samples: usize,
    /// Class-boundary instances recomputed with the reference: all up to this many, else
    /// this many spread evenly over them.
    pub verify_boundary_limit: usize,
    pub verify: VerifyTolerances,
    /// Instances (indices into instances.csv) whose decimated trajectories are kept.
    pub record_traces: Vec<usize>,
    /// Keep every this many steps of a recorded trace.
    pub trace_every: u32,
    pub backend: Backend,
}

impl Default for SweepConfig {
    fn default() -> Self {
        SweepConfig {
            speed_from_m_s: 1850.0,
            speed_to_m_s: 2100.0,
            speed_count: 51,
            beta0_from_deg: -5.0,
            beta0_to_deg: 5.0,
            beta0_count: 11,
            initial_state: [0.0; 6],
            parameter: None,
            dt_s: crate::config::DEFAULT_DT_S,
            transient_s: 3.0,
            duration_s: 4.0,
            poincare_capacity: 16,
            steps_per_dispatch: 2000,
            density_beta_bins: 200,
            density_beta_limit_rad: 0.01,
            verify_samples: 16,
            verify_boundary_limit: 256,
            verify: VerifyTolerances::default(),
            record_traces: Vec::new(),
            trace_every: 10,
            backend: Backend::Auto,
        }
    }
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
    /// Parses and validates a TOML text; `source_name` is used in error messages.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Self> {
        let config: WingConfig = toml::from_str(text).map_err(|e| toml_error_line(source_name, text, &e))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|cause| Error::Io {
            action: "cannot read config",
            path: path.to_path_buf(),
            cause,
        })?;
        let mut config = Self::from_toml_str(&text, &path.display().to_string())?;
        config.base_dir = path.parent().map(|p| p.to_path_buf());
        Ok(config)
    }

    /// The embedded default (calibrated) configuration.
    pub fn embedded_default() -> Self {
        Self::from_toml_str(DEFAULT_TOML, "configs/default.toml (embedded)")
            .expect("the embedded default configuration is valid")
    }

    /// The embedded default sweep configuration.
    pub fn embedded_sweep_default() -> Self {
        Self::from_toml_str(SWEEP_DEFAULT_TOML, "configs/sweep_default.toml (embedded)")
            .expect("the embedded sweep configuration is valid")
    }

    /// Checks every value; the error names the first offending key.
    pub fn validate(&self) -> Result<()> {
        let g = &self.geometry;
        positive("geometry.semi_span_m", g.semi_span_m)?;
        positive("geometry.chord_m", g.chord_m)?;
        finite("geometry.flexural_axis_m", g.flexural_axis_m)?;
        finite("geometry.hinge_m", g.hinge_m)?;
        if !(g.flexural_axis_m >= 0.0 && g.flexural_axis_m <= g.chord_m) {
            return Err(Error::invalid(
                "geometry.flexural_axis_m",
                format!("{} m lies outside the chord [0, {}] m", g.flexural_axis_m, g.chord_m),
            ));
        }
        if !(g.hinge_m > 0.0 && g.hinge_m < g.chord_m) {
            return Err(Error::invalid(
                "geometry.hinge_m",
                format!("{} m lies outside the chord (0, {}) m", g.hinge_m, g.chord_m),
            ));
        }

        let p = &self.plate;
        positive("plate.density_kg_m3", p.density_kg_m3)?;
        positive("plate.thickness_m", p.thickness_m)?;
        if let Some(t) = p.control_surface_thickness_m {
            positive("plate.control_surface_thickness_m", t)?;
        }
        if p.spanwise_panels == 0 {
            return Err(Error::invalid("plate.spanwise_panels", "must be at least 1"));
        }
        if p.chordwise_panels < 2 {
            return Err(Error::invalid(
                "plate.chordwise_panels",
                "must be at least 2 (one edge must lie on the hinge line)",
            ));
        }
        for (key, n) in [("plate.spanwise_panels", p.spanwise_panels), ("plate.chordwise_panels", p.chordwise_panels)] {
            if n > PANELS_PER_SIDE_MAX {
                return Err(Error::invalid(
                    key,
                    format!("{n} exceeds {PANELS_PER_SIDE_MAX}: the panel integrals of a rigid plate converge long before (the calibrated grid is 20 x 40)"),
                ));
            }
        }
        if p.spanwise_panels * p.chordwise_panels > PANELS_MAX {
            return Err(Error::invalid(
                "plate.spanwise_panels",
                format!("{} x {} panels exceed {PANELS_MAX} in all", p.spanwise_panels, p.chordwise_panels),
            ));
        }
        hinge_edge_index(g.chord_m, g.hinge_m, p.chordwise_panels)?;

        let s = &self.springs;
        for (key, spec) in [("springs.flap", &s.flap), ("springs.pitch", &s.pitch), ("springs.control", &s.control)] {
            spec.spec(key)?;
        }
        positive("springs.stiffness_scale", s.stiffness_scale)?;
        let (lo, hi) = STIFFNESS_SCALE_RANGE;
        if !(lo..=hi).contains(&s.stiffness_scale) {
            return Err(Error::invalid(
                "springs.stiffness_scale",
                format!(
                    "{} must lie in [{lo:e}, {hi:e}]: it scales the springs' frequencies by its square root, and beyond that range by more than 1000x",
                    show(s.stiffness_scale)
                ),
            ));
        }

        self.damping.spec()?;

        let f = &self.flow;
        positive("flow.density_kg_m3", f.density_kg_m3)?;
        positive("flow.speed_of_sound_m_s", f.speed_of_sound_m_s)?;
        finite("flow.gamma_c", f.gamma_c)?;
        if !(f.gamma_c > 1.0 && f.gamma_c <= GAMMA_C_MAX) {
            return Err(Error::invalid(
                "flow.gamma_c",
                format!("{} must lie in (1, {GAMMA_C_MAX}]: a ratio of specific heats (1.4 for air)", show(f.gamma_c)),
            ));
        }
        if f.density_kg_m3 > FLOW_DENSITY_MAX_KG_M3 {
            return Err(Error::invalid(
                "flow.density_kg_m3",
                format!(
                    "{} kg/m^3 exceeds {FLOW_DENSITY_MAX_KG_M3} kg/m^3: not a gas (sea-level air is 1.225)",
                    show(f.density_kg_m3)
                ),
            ));
        }
        f.mach_rule()?;

        if self.aero.order != 1 && self.aero.order != 3 {
            return Err(Error::invalid("aero.order", format!("{} is not 1 or 3", self.aero.order)));
        }

        self.hinge.spec()?;
        self.validate_thermal()
    }

    fn validate_thermal(&self) -> Result<()> {
        let t = &self.thermal;
        positive("thermal.reference_temperature_k", t.reference_temperature_k)?;
        non_negative("thermal.hot_rise_k", t.hot_rise_k)?;
        non_negative("thermal.spike_base_rise_k", t.spike_base_rise_k)?;
        non_negative("thermal.spike_peak_rise_k", t.spike_peak_rise_k)?;
        positive("thermal.spike_decay_chord_fraction", t.spike_decay_chord_fraction)?;
        let kind = t.field.as_str();
        match (t.field, t.uniform_rise_k) {
            (FieldName::Uniform, Some(r)) => {
                finite("thermal.uniform_rise_k", r)?;
                if t.reference_temperature_k + r < 0.0 {
                    return Err(Error::invalid("thermal.uniform_rise_k", format!("{r} K takes the plate below 0 K")));
                }
            }
            (FieldName::Blend, _)
                if t.blend.as_ref().is_some_and(|b| b.from == FieldName::Uniform || b.to == FieldName::Uniform) =>
            {
                let r = t
                    .uniform_rise_k
                    .ok_or_else(|| Error::invalid("thermal.uniform_rise_k", "required by a blend with \"uniform\""))?;
                finite("thermal.uniform_rise_k", r)?;
            }
            (FieldName::Uniform, None) => {
                return Err(Error::invalid("thermal.uniform_rise_k", "required by field = \"uniform\""))
            }
            (_, Some(_)) => {
                return Err(Error::invalid(
                    "thermal.uniform_rise_k",
                    format!("is not used by field = \"{kind}\"; remove it"),
                ))
            }
            _ => {}
        }
        match (&t.blend, t.field) {
            (Some(b), FieldName::Blend) => {
                finite("thermal.blend.weight", b.weight)?;
                if !(0.0..=1.0).contains(&b.weight) {
                    return Err(Error::invalid("thermal.blend.weight", format!("{} must lie in [0, 1]", b.weight)));
                }
                for (key, f) in [("thermal.blend.from", b.from), ("thermal.blend.to", b.to)] {
                    if matches!(f, FieldName::Blend | FieldName::Table) {
                        return Err(Error::invalid(
                            key,
                            format!("a blend of \"{}\" is not supported; use a built-in field or uniform", f.as_str()),
                        ));
                    }
                }
            }
            (None, FieldName::Blend) => return Err(Error::invalid("thermal.blend", "required by field = \"blend\"")),
            (Some(_), _) => {
                return Err(Error::invalid("thermal.blend", format!("is not used by field = \"{kind}\"; remove it")))
            }
            (None, _) => {}
        }
        match (&t.table_csv, t.field) {
            (None, FieldName::Table) => {
                return Err(Error::invalid("thermal.table_csv", "required by field = \"table\""))
            }
            (Some(_), f) if f != FieldName::Table => {
                return Err(Error::invalid(
                    "thermal.table_csv",
                    format!("is not used by field = \"{kind}\"; remove it"),
                ))
            }
            _ => {}
        }
        let m = &self.material;
        positive("material.expansion_per_k", m.expansion_per_k).or_else(|e| {
            if m.expansion_per_k == 0.0 {
                Ok(())
            } else {
                Err(e)
            }
        })?;
        if m.modulus_table_k_gpa.len() < 2 {
            return Err(Error::invalid(
                "material.modulus_table_k_gpa",
                "needs at least two rows [temperature K, modulus GPa]",
            ));
        }
        for (k, row) in m.modulus_table_k_gpa.iter().enumerate() {
            finite("material.modulus_table_k_gpa", row[0])?;
            non_negative("material.modulus_table_k_gpa", row[1])?;
            if row[0] < 0.0 {
                return Err(Error::invalid(
                    "material.modulus_table_k_gpa",
                    format!("row {k}: {} K is below absolute zero", row[0]),
                ));
            }
            if k > 0 && row[0] <= m.modulus_table_k_gpa[k - 1][0] {
                return Err(Error::invalid(
                    "material.modulus_table_k_gpa",
                    format!("row {k}: temperatures must ascend"),
                ));
            }
        }
        Ok(())
    }
}

/// The ratio of specific heats is at most this (monatomic gases have 5/3).
pub const GAMMA_C_MAX: f64 = 3.0;
/// The free stream is a gas: denser than this is not (water is 1000 kg/m^3).
pub const FLOW_DENSITY_MAX_KG_M3: f64 = 100.0;
/// `springs.stiffness_scale` lies in this range (frequencies scaled by at most 1000x).
pub const STIFFNESS_SCALE_RANGE: (f64, f64) = (1e-6, 1e6);
/// Panels along one side of the plate, at most.
pub const PANELS_PER_SIDE_MAX: usize = 10_000;
/// Panels in all, at most (about 100 bytes each, cold and expanded).
pub const PANELS_MAX: usize = 4_000_000;

/// Index of the chordwise panel edge that lies on the hinge line, or the error that says
/// there is none.
pub fn hinge_edge_index(chord_m: f64, hinge_m: f64, chordwise_panels: usize) -> Result<usize> {
    let position = hinge_m / chord_m * chordwise_panels as f64;
    let index = position.round();
    if (position - index).abs() > 1e-9 || index < 1.0 || index >= chordwise_panels as f64 {
        return Err(Error::invalid(
            "plate.chordwise_panels",
            format!(
                "{chordwise_panels} uniform panels put no edge on the hinge line x_h = {hinge_m} m \
                 (x_h / c * N_c = {position:.6} must be a whole number)"
            ),
        ));
    }
    Ok(index as usize)
}

/// A number as an error message shows it: plain when it reads well, else in scientific
/// notation (1e300, not 301 digits).
pub fn show(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

pub(crate) fn finite(key: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{} is not a finite number", show(v))))
    }
}

pub(crate) fn positive(key: &str, v: f64) -> Result<()> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{} must be positive", show(v))))
    }
}

pub(crate) fn non_negative(key: &str, v: f64) -> Result<()> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{} must not be negative", show(v))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(toml: &str) -> String {
        WingConfig::from_toml_str(toml, "test.toml").unwrap_err().to_string()
    }

    #[test]
    fn default_file_equals_the_documented_defaults() {
        assert_eq!(WingConfig::embedded_default(), WingConfig::default());
        assert_eq!(WingConfig::from_toml_str("", "empty").unwrap(), WingConfig::default());
    }

    #[test]
    fn every_error_is_one_line_and_names_the_problem() {
        let cases: &[(&str, &[&str])] = &[
            ("[geometry]\nchord = 2.0\n", &["line 2", "unknown field `chord`"]),
            ("[geometry]\nhinge_deg = 10.0\n", &["unknown field `hinge_deg`"]),
            ("[wing]\nx = 1\n", &["unknown field `wing`"]),
            ("[geometry]\nsemi_span_m = -1.0\n", &["geometry.semi_span_m", "must be positive"]),
            ("[geometry]\nchord_m = 0.0\n", &["geometry.chord_m", "must be positive"]),
            ("[plate]\nthickness_m = 0.0\n", &["plate.thickness_m", "must be positive"]),
            ("[plate]\ndensity_kg_m3 = -2700.0\n", &["plate.density_kg_m3"]),
            ("[geometry]\nflexural_axis_m = 2.5\n", &["geometry.flexural_axis_m", "outside the chord"]),
            ("[geometry]\nhinge_m = 2.0\n", &["geometry.hinge_m", "outside the chord"]),
            ("[geometry]\nhinge_m = -0.1\n", &["geometry.hinge_m", "outside the chord"]),
            ("[plate]\nchordwise_panels = 7\n", &["plate.chordwise_panels", "no edge on the hinge line"]),
            ("[geometry]\nsemi_span_m = nan\n", &["geometry.semi_span_m", "not a finite number"]),
            ("[flow]\ndensity_kg_m3 = inf\n", &["flow.density_kg_m3", "not a finite number"]),
            ("[springs]\nflap = { frequency_hz = 53.0, stiffness_n_m_rad = 1.0 }\n", &["springs.flap", "not both"]),
            ("[springs]\npitch = {}\n", &["springs.pitch", "needs frequency_hz"]),
            ("[springs]\ncontrol = { frequency_hz = nan }\n", &["springs.control.frequency_hz", "not a finite"]),
            ("[flow]\nsweep_mode = \"fixed_mach\"\n", &["flow.fixed_mach", "required"]),
            ("[flow]\nsweep_mode = \"fixed_mach\"\nfixed_mach = 0.9\n", &["flow.fixed_mach", "M > 1"]),
            ("[flow]\nsweep_mode = \"sideways\"\n", &["unknown variant `sideways`"]),
            ("[aero]\norder = 2\n", &["aero.order", "not 1 or 3"]),
            ("[hinge]\nkind = \"freeplay\"\nouter_stiffness_ratio = 2.0\n", &["hinge.delta_rad", "required"]),
            ("[hinge]\nkind = \"linear\"\ndelta_rad = 1e-4\n", &["hinge.delta_rad", "not used"]),
            ("[hinge]\nkind = \"cubic\"\n", &["hinge.cubic_stiffness_n_m_rad3", "required"]),
            (
                "[hinge]\nkind = \"bilinear\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 1.0\n",
                &["hinge.inner_stiffness_ratio"],
            ),
            ("[damping]\nkind = \"modal\"\n", &["damping.modal_ratio", "required"]),
            ("[geometry]\nchord_m = \"two\"\n", &["invalid type"]),
        ];
        for (toml, needles) in cases {
            let e = err(toml);
            assert!(!e.contains('\n'), "multi-line error for {toml:?}: {e}");
            for n in *needles {
                assert!(e.contains(n), "error for {toml:?} lacks {n:?}: {e}");
            }
        }
    }

    #[test]
    fn valid_nonlinearities_parse() {
        for toml in [
            "[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\nfreeplay_law = \"as_printed\"\n",
            "[hinge]\nkind = \"bilinear\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 1.0\ninner_stiffness_ratio = 2.0\n",
            "[hinge]\nkind = \"cubic\"\ncubic_stiffness_n_m_rad3 = 1e6\ncubic_sign = \"softening\"\ncubic_mode = \"replaces\"\n",
            "[springs]\nflap = { stiffness_n_m_rad = 2.6e9 }\n",
            "[flow]\nsweep_mode = \"fixed_mach\"\nfixed_mach = 6.0\n",
            "[damping]\nkind = \"diagonal\"\ndiagonal_n_m_s_rad = [1.0, 2.0, 0.0]\n",
        ] {
            WingConfig::from_toml_str(toml, "t").unwrap_or_else(|e| panic!("{toml}: {e}"));
        }
    }
}
