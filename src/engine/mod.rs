//! The engines' common ground: what an ensemble run takes (`EnsembleSpec`: coefficient
//! blocks, instances, the reduction), what it gives back (`EnsembleOutput`), and the
//! `Engine` trait that the GPU engine (`gpu::ensemble::GpuEngine`) and the CPU f32 mirror
//! (`cpu::CpuMirrorEngine`) both implement. `plan` splits a run into batches, the same way
//! for every engine, and is pure.

pub mod cpu;
pub mod lanes;
pub mod plan;
pub mod subnormals;

use std::any::Any;
use std::sync::Arc;

use crate::analysis::rest::{self, RestCertificate};
use crate::analysis::{RawSummary, ReducerOptions, TrajectorySummary};
use crate::error::Result;
use crate::model::rhs::RhsCoefficients;

pub use cpu::{CpuEngineOn, CpuFusedEngine, CpuMirrorEngine};
pub use lanes::{Arithmetic, VectorPath};
pub use plan::{BatchPlan, KernelVariant};

/// Runs ensembles: every instance of a spec marched and reduced, in the instances' order.
pub trait Engine {
    /// Marches and reduces `spec`, each summary classified by its window alone;
    /// `progress(instance_steps_done, instance_steps_total)` is called as the work advances.
    fn march(&self, spec: &EnsembleSpec<'_>, progress: &mut (dyn FnMut(f64, f64) + Send)) -> Result<EnsembleOutput>;

    /// Runs `spec`: `march`, then each class confirmed against the rest certificate of its
    /// block from its final state (`confirm_rest`).
    fn run(&self, spec: &EnsembleSpec<'_>, progress: &mut (dyn FnMut(f64, f64) + Send)) -> Result<EnsembleOutput> {
        let mut out = self.march(spec, progress)?;
        confirm_rest(spec, &mut out);
        Ok(out)
    }

    /// Runs `spec` as `run` does, with the GPU engine's own options where this is the GPU
    /// engine. Any other engine never sees them: it keeps no states (`kept: None`), so a
    /// resumed run starts each instance from its `x0`, which holds the same states.
    fn run_with(
        &self,
        spec: &EnsembleSpec<'_>,
        _gpu: &GpuRunOptions<'_>,
        progress: &mut (dyn FnMut(f64, f64) + Send),
    ) -> Result<EnsembleOutput> {
        self.run(spec, progress)
    }
}

/// Makes each summary's `decay` mean rest (`analysis::rest::confirm`), from its final
/// state and the certificate of its block (computed once per block the run uses).
pub fn confirm_rest(spec: &EnsembleSpec<'_>, out: &mut EnsembleOutput) {
    use rayon::prelude::*;
    if out.final_states.len() != out.summaries.len() || out.summaries.len() != spec.instances.len() {
        return;
    }
    let th = spec.reducer.thresholds;
    let mut used = vec![false; spec.coefficients.len()];
    for inst in spec.instances {
        used[inst.coefficient_index as usize] = true;
    }
    let certificates: Vec<Option<RestCertificate>> = (0..spec.coefficients.len())
        .into_par_iter()
        .map(|b| used[b].then(|| RestCertificate::of_block(&spec.coefficients[b], &th)))
        .collect();
    out.summaries.par_iter_mut().zip(&out.final_states).zip(spec.instances).for_each(|((s, x), inst)| {
        if let Some(cert) = &certificates[inst.coefficient_index as usize] {
            rest::confirm(s, cert, &x.map(f64::from), &th);
        }
    });
}

/// One instance to march.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnsembleInstance {
    pub coefficient_index: u32,
    pub x0: [f64; 6],
    /// Row of the bifurcation density this instance counts into.
    pub density_row: u32,
    /// Slot of its decimated trace, if it is traced.
    pub trace_slot: Option<u32>,
}

/// The bifurcation-density histogram: `rows` (one per airspeed) x `beta_bins` bins of
/// Poincare beta over `[beta_lo_rad, beta_hi_rad)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DensitySpec {
    pub rows: u32,
    pub beta_bins: u32,
    pub beta_lo_rad: f64,
    pub beta_hi_rad: f64,
}

impl DensitySpec {
    /// One bin's width (rad).
    pub fn bin_width_rad(&self) -> f64 {
        (self.beta_hi_rad - self.beta_lo_rad) / f64::from(self.beta_bins)
    }

    /// Bin `b`'s lower edge (rad); `b = beta_bins` gives the upper end.
    pub fn edge_rad(&self, b: usize) -> f64 {
        self.beta_lo_rad + b as f64 * self.bin_width_rad()
    }

    /// Bin `b`'s centre (rad).
    pub fn centre_rad(&self, b: usize) -> f64 {
        self.beta_lo_rad + (b as f64 + 0.5) * self.bin_width_rad()
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct EnsembleSpec<'a> {
    pub coefficients: &'a [RhsCoefficients<f64>],
    pub instances: &'a [EnsembleInstance],
    pub reducer: ReducerOptions,
    pub density: Option<DensitySpec>,
    /// Traced instances keep every `trace_every`-th step.
    pub trace_every: u32,
    /// Also return the raw accumulators (to compare them with the CPU mirror's).
    pub keep_raw: bool,
}

/// The GPU engine's own options for one run, apart from the work (`EnsembleSpec`): the CPU
/// engines never receive them (`Engine::run_with`). How many steps a dispatch advances is
/// the GPU engine's own setting (`gpu::ensemble::GpuEngine::dispatching`).
#[derive(Debug, Clone, Copy, Default)]
pub struct GpuRunOptions<'a> {
    /// Caps the instances per batch (the adapter's limits cap it anyway).
    pub max_batch_instances: Option<usize>,
    /// Time the compute passes with GPU timestamp queries, where the adapter has them
    /// (`bench`'s kernel runs). They are an instrument, not part of the work, and not free:
    /// on lavapipe the end-of-pass timestamp and its resolve held a 1000 x 2000 batch's
    /// results back by 0.1-0.3 ms (first order; interleaved runs). Off, the kernel time is
    /// the host's, from the first submission to the mapped results.
    pub kernel_timestamps: bool,
    /// Keep the final states where the engine ran them (`EnsembleOutput::kept`), for a
    /// later run to start from (`resume`).
    pub keep_states: bool,
    /// Start each instance where an earlier run of this engine left it, without the state
    /// leaving that engine. The instances' `x0` must be those final states all the same:
    /// an engine that keeps nothing (`kept: None`) starts from `x0`. Resumed instances are
    /// not traced.
    pub resume: Option<Resume<'a>>,
}

impl<'a> EnsembleSpec<'a> {
    /// `instances` over `coefficients` through `reducer`, as a sweep runs them, with no
    /// density and no traces (`bench` and `auto`'s calibration measure this, with
    /// the GPU engine's default options).
    pub fn plain(
        coefficients: &'a [RhsCoefficients<f64>],
        instances: &'a [EnsembleInstance],
        reducer: ReducerOptions,
    ) -> Self {
        EnsembleSpec { coefficients, instances, reducer, density: None, trace_every: 1, keep_raw: false }
    }
}

/// Final states an engine kept where it ran them (the GPU engine: in its instance
/// buffers), for a later run of the same engine to start from. Only that engine reads
/// them.
#[derive(Clone)]
pub struct KeptStates(Arc<dyn Any + Send + Sync>);

impl KeptStates {
    pub fn new<T: Any + Send + Sync>(states: T) -> Self {
        KeptStates(Arc::new(states))
    }

    /// The engine's own form of them, if they are of type `T`.
    pub fn get<T: Any>(&self) -> Option<&T> {
        self.0.downcast_ref()
    }
}

impl std::fmt::Debug for KeptStates {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("KeptStates(..)")
    }
}

/// Where a run's instances start: the states an earlier run kept (`from`), instance `j`
/// from that run's instance `sources[j]`.
#[derive(Debug, Clone, Copy)]
pub struct Resume<'a> {
    pub from: &'a KeptStates,
    pub sources: &'a [usize],
}

/// One sample of a trace: time and state.
pub type TraceSample = (f64, [f32; 6]);

/// Timing of a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct EnsembleTiming {
    /// Wall time of the whole run, uploads and readbacks included.
    pub wall_s: f64,
    /// GPU time of the compute passes (timestamp queries, when the spec asks and the adapter
    /// has them), or else the wall time from each batch's first submission until its results
    /// are mapped (which includes the read-back copies riding in its last submission).
    pub kernel_s: f64,
    pub kernel_time_from_timestamps: bool,
    pub batches: u32,
    pub dispatches: u32,
    pub instance_steps: f64,
    /// Where a GPU run's wall time went on the host, summed over the batches (they add up
    /// to `wall_s`; zero for the CPU mirror): before each batch's first submission
    /// (buffers, the upload, bind groups)...
    pub host_setup_s: f64,
    /// ...from the first submission until the results are mapped (encoding, submitting,
    /// the kernel and the wait for it)...
    pub host_queue_s: f64,
    /// ...decoding and classifying the mapped results...
    pub host_decode_s: f64,
    /// ...and the rest: the timestamps' read-back, progress reports, putting several
    /// variants' results back in order, density and traces, the error scope.
    pub host_finish_s: f64,
}

impl EnsembleTiming {
    /// Adds another run's timing (its batches after these).
    pub fn add(&mut self, t: &EnsembleTiming) {
        self.wall_s += t.wall_s;
        self.kernel_s += t.kernel_s;
        self.kernel_time_from_timestamps = t.kernel_time_from_timestamps;
        self.batches += t.batches;
        self.dispatches += t.dispatches;
        self.instance_steps += t.instance_steps;
        self.host_setup_s += t.host_setup_s;
        self.host_queue_s += t.host_queue_s;
        self.host_decode_s += t.host_decode_s;
        self.host_finish_s += t.host_finish_s;
    }
}

/// The reductions read back.
#[derive(Debug, Clone)]
pub struct EnsembleOutput {
    /// Each instance's classified summary, in the instances' order.
    pub summaries: Vec<TrajectorySummary>,
    /// The raw accumulators behind them, only when the spec asks (`keep_raw`).
    pub raw: Vec<RawSummary>,
    /// The final states (for checks against the CPU mirror).
    pub final_states: Vec<[f32; 6]>,
    /// The same, kept where the engine ran them, where the spec asked and the engine keeps
    /// states (the GPU engine does; the CPU engines start from `x0`).
    pub kept: Option<KeptStates>,
    pub density: Option<Vec<u32>>,
    /// Decimated trajectories, by trace slot (the initial state first).
    pub traces: Vec<Vec<TraceSample>>,
    pub timing: EnsembleTiming,
}
