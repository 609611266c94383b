//! The `[sweep]` table: the grid of airspeed x initial control deflection (x an optional
//! parameter axis), the integration and reduction settings, the verification's sample and
//! tolerances, traces and the backend.

use serde::{Deserialize, Serialize};

use super::exact;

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
    /// The CPU engine's `fast-math` variant: every multiply-add of the RK4 step fused (on
    /// AVX-512 or AVX2 with FMA; exact elsewhere). Not the mirror to the bit: `wingsweep accuracy` reports
    /// its error.
    #[serde(alias = "cpu-fast")]
    #[value(alias = "cpu_fast")]
    CpuFast,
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

/// The older form of one further axis (`sweep.parameter`), kept working: it is the axis
/// `[[sweep.axes]] key = name, values = values`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterAxis {
    pub name: SweepParameter,
    pub values: Vec<f64>,
}

/// One value of a sweep axis: a number, or the name of an enum key's choice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AxisValue {
    Number(f64),
    Text(String),
    /// An index, such as a design's sample number (never read from a config: a TOML
    /// integer is a `Number`).
    Index(u64),
}

impl std::fmt::Display for AxisValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AxisValue::Number(v) => write!(f, "{v}"),
            AxisValue::Text(t) => write!(f, "\"{t}\""),
            AxisValue::Index(i) => write!(f, "{i}"),
        }
    }
}

/// How `from`..`to` is divided into `count` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Spacing {
    #[default]
    Linear,
    /// Evenly in the logarithm (both ends positive).
    Log,
}

/// `[[sweep.axes]]`: one further dimension of the grid over a model key (`hinge.delta_rad`,
/// `thermal.field`) or an initial-state component (`initial_state.theta_rad`), given as
/// `values` or as `from`, `to`, `count` and `spacing`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisConfig {
    pub key: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<AxisValue>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing: Option<Spacing>,
}

/// How `[sweep.sample]` draws its points in the unit hypercube.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleMethod {
    /// An Owen-scrambled Sobol sequence (`seed` picks the scramble).
    Sobol,
    /// One point in each of `count` equal strata of every key, the strata paired at random.
    LatinHypercube,
    /// Independent uniform draws.
    Random,
    /// Saltelli's design for first-order and total Sobol indices: `count` base rows, each
    /// giving A, one row per key with that key from B, then B (`count` x (keys + 2) samples).
    Saltelli,
}

/// How one sampled key is distributed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Distribution {
    #[default]
    Uniform,
    /// Uniform in the logarithm (both bounds positive).
    LogUniform,
    /// A normal distribution of `mean` and `std`, truncated to [from, to].
    Normal,
}

/// The range of one sampled key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleRange {
    pub from: f64,
    pub to: f64,
    #[serde(default)]
    pub distribution: Distribution,
    /// For `normal`: the mean and the standard deviation before truncation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std: Option<f64>,
}

/// `[sweep.sample]`: a sampled design over model keys (and initial-state components), each
/// sample one structure swept over airspeed x beta0; the keys in sorted order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleConfig {
    pub method: SampleMethod,
    /// Samples (for `saltelli`: base rows).
    pub count: usize,
    #[serde(default)]
    pub seed: u64,
    pub ranges: std::collections::BTreeMap<String, SampleRange>,
}

/// One kind of result a sweep writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputKind {
    /// `results.zarr`: every per-instance field as an array over the grid.
    Zarr,
    /// `instances.csv`, `bifurcation.csv`, `density.csv`.
    Csv,
    /// The maps and the bifurcation diagram (PNG).
    Figures,
}

/// Sweeps up to this many instances write CSV too when `outputs` is left out: 1e5
/// instances make about 90 MB of `bifurcation.csv` at 16 Poincare points each.
pub const CSV_DEFAULT_MAX_INSTANCES: usize = 100_000;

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
    /// The envelope growth rates of engine and reference may differ by this (1/s)...
    pub envelope_growth_atol_per_s: f64,
    /// ...plus this many of the reference fit's standard errors.
    pub envelope_growth_stderrs: f64,
    /// Samples whose reference class changes when its record window doubles, allowed.
    pub window_sensitive: usize,
    /// Samples whose class at the reference's settled end (the reference run on past the
    /// engine's end until it settles, or `max_duration_s`) is not the engine's, allowed.
    pub unsettled_at_end: usize,
    /// The Lyapunov exponents of engine and reference may differ by this (1/s)...
    pub lyapunov_atol_per_s: f64,
    /// ...plus this many of the reference fit's standard errors.
    pub lyapunov_stderrs: f64,
}

impl Default for VerifyTolerances {
    fn default() -> Self {
        VerifyTolerances {
            amplitude_rtol: 1e-2,
            poincare_rtol: 5e-2,
            class_mismatches: 0,
            envelope_growth_atol_per_s: 1e-3,
            envelope_growth_stderrs: 3.0,
            window_sensitive: 0,
            unsettled_at_end: 0,
            lyapunov_atol_per_s: 1e-2,
            lyapunov_stderrs: 3.0,
        }
    }
}

/// `[sweep.classify]`: the thresholds of the class rules (src/analysis/classify.rs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClassifyConfig {
    /// A late-half amplitude below this is decay; smaller half swings are left out of the
    /// envelope fit (rad).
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

impl Default for ClassifyConfig {
    fn default() -> Self {
        ClassifyConfig {
            amplitude_floor_rad: 1e-8,
            stationary_per_s: 5e-3,
            significance_stderrs: 3.0,
            decay_straightness: 0.8,
            periodicity_tolerance: 1e-3,
        }
    }
}

/// `[sweep.settle]`: run the instances that are `growing` or `unsettled` on, a pass of
/// `extend_s` at a time, until they settle or have run `max_duration_s` in all.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SettleConfig {
    /// The longest an instance runs, all passes together (s); `duration_s` or less: off.
    pub max_duration_s: f64,
    /// Each further pass runs this long (s), at least the record window; its last record
    /// window is the instance's new window. Left out: the longer of 10 s and the record
    /// window.
    pub extend_s: Option<f64>,
    /// An `lco` whose envelope still drifts faster than this (1/s, significantly) runs on
    /// too, so that its amplitude is the cycle's and not that of a motion still landing on
    /// it: the amplitude is then within about this rate over the cycle's own convergence
    /// rate of the cycle's.
    pub lco_drift_per_s: f64,
}

impl Default for SettleConfig {
    fn default() -> Self {
        SettleConfig { max_duration_s: 300.0, extend_s: None, lco_drift_per_s: DEFAULT_LCO_DRIFT_PER_S }
    }
}

/// The default `lco_drift_per_s` (1/s).
pub const DEFAULT_LCO_DRIFT_PER_S: f64 = 1e-3;

/// The default length of a settling pass when `extend_s` is left out (s).
pub const DEFAULT_EXTEND_S: f64 = 10.0;

impl SettleConfig {
    /// Whether instances run on past a first pass of `duration_s` (`max_duration_s`
    /// beyond it).
    pub fn settles(&self, duration_s: f64) -> bool {
        self.max_duration_s > duration_s
    }

    /// The length of each further pass for a record window of `record_s`.
    pub fn extend_s(&self, record_s: f64) -> f64 {
        self.extend_s.unwrap_or(DEFAULT_EXTEND_S.max(record_s))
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
    /// The older single further axis; `axes` is the general form.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parameter: Option<ParameterAxis>,
    /// Further grid dimensions after airspeed and beta0, the first the slowest.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub axes: Vec<AxisConfig>,
    /// A sampled design: one more dimension, `sample`, after the axes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sample: Option<SampleConfig>,
    /// What the sweep writes besides `summary.json`. Left out: the store and the figures,
    /// and the CSV tables up to `CSV_DEFAULT_MAX_INSTANCES` instances.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outputs: Option<Vec<OutputKind>>,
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
    /// Instances a chunk of the Zarr store holds at most: the unit the store is written,
    /// read back and split into shards by (`--shard`).
    pub chunk_instances: u64,
    /// Instances marched at once, in whole chunks (0: one chunk of 65 536 on the CPU engine
    /// and lavapipe, four on a hardware GPU). Fewer hold less memory, and a sharded sweep
    /// killed mid-run loses at most one group.
    pub group_instances: usize,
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
    pub classify: ClassifyConfig,
    pub settle: SettleConfig,
    /// Also measure each instance's largest Lyapunov exponent (`lyapunov_per_s`): a shadow
    /// trajectory per instance, about twice the work.
    pub lyapunov: bool,
    /// Instances (indices into instances.csv) whose decimated trajectories are kept.
    pub record_traces: Vec<usize>,
    /// Keep every this many steps of a recorded trace.
    pub trace_every: u32,
    pub backend: Backend,
}

impl SweepConfig {
    /// Whether a sweep of `instances` writes `kind`.
    pub fn writes(&self, kind: OutputKind, instances: usize) -> bool {
        match &self.outputs {
            Some(list) => list.contains(&kind),
            None => kind != OutputKind::Csv || instances <= CSV_DEFAULT_MAX_INSTANCES,
        }
    }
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
            axes: Vec::new(),
            sample: None,
            outputs: None,
            dt_s: crate::config::DEFAULT_DT_S,
            // The embedded default sweep's window (configs/sweep_default.toml): one default
            // window, whether the [sweep] table is the embedded one or a user's.
            transient_s: 6.0,
            duration_s: 8.0,
            poincare_capacity: 16,
            steps_per_dispatch: 2000,
            chunk_instances: 1 << 16,
            group_instances: 0,
            density_beta_bins: 200,
            density_beta_limit_rad: 0.01,
            verify_samples: 16,
            verify_boundary_limit: 256,
            verify: VerifyTolerances::default(),
            classify: ClassifyConfig::default(),
            settle: SettleConfig::default(),
            lyapunov: false,
            record_traces: Vec::new(),
            trace_every: 10,
            backend: Backend::Auto,
        }
    }
}
