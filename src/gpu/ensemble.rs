//! The GPU ensemble engine: uploads one coefficient block per airspeed/structure and one
//! state per instance, advances every instance a bounded number of steps per dispatch
//! (desktop drivers kill long dispatches), and reads back only the reductions (and the
//! bifurcation density, accumulated on the GPU with atomics).
//!
//! Instances are grouped by kernel variant (hinge law, aerodynamic order, traced or not:
//! one pipeline each, specialised through WGSL override constants) and split into batches
//! that fit the adapter's storage-binding and buffer limits; each batch's dispatches read
//! their step window from one uniform buffer at dynamic offsets, so a whole group of
//! dispatches goes in one submission. Traced instances run in their own batches, so the
//! trace stores cost nothing to the rest.
//!
//! Host work is kept off the kernel's critical path: one submission is always queued
//! behind the one being waited for; where the adapter shares the CPU's memory the states
//! are written into, and the results read from, the storage buffers themselves; the
//! results are decoded and classified in one pass straight from the mapped memory, the
//! Poincare points of each block of instances in one allocation (`PoincarePoints`).
//!
//! Twin of `shaders/ensemble.wgsl` (every copy of the physics: `gpu::shaders::SHADER_TWINS`).

use std::collections::HashMap;
use std::ops::Range;
use std::sync::Mutex;

use rayon::prelude::*;

use super::context::storage_entry;
use super::layout::{binding, BindingKind, GpuCoefficients, GpuInstance, GpuParams, KernelBinding, KERNEL_BINDINGS};
use super::narrow::f32s_of;
use super::resume::{GpuKept, ResumeKernel};
use super::shaders::ENSEMBLE_WGSL;
use super::tuning::WorkgroupSource;
use super::GpuContext;

mod run;
use crate::analysis::{ClassifyThresholds, PoincarePoints, RawSummary, ReducerOptions, RingBlock, TrajectorySummary};
pub use crate::engine::{
    BatchPlan, DensitySpec, Engine, EnsembleInstance, EnsembleOutput, EnsembleSpec, EnsembleTiming, GpuRunOptions,
    KernelVariant, TraceSample,
};
use crate::error::{Error, Result};

impl KernelVariant {
    fn constants(&self, workgroup_size: u32) -> [(&'static str, f64); 6] {
        [
            ("WORKGROUP_SIZE", f64::from(workgroup_size)),
            ("HINGE_KIND", f64::from(self.hinge_kind.code())),
            ("AERO_ORDER", f64::from(self.aero_order.code())),
            ("TRACES", if self.traces { 1.0 } else { 0.0 }),
            ("DENSITY", if self.density { 1.0 } else { 0.0 }),
            ("LYAPUNOV", if self.lyapunov { 1.0 } else { 0.0 }),
        ]
    }
}

/// The compiled kernel module, its bind-group layout, and one pipeline per variant used so
/// far (built on first use: compiling a variant costs a fraction of a second on lavapipe).
pub struct EnsembleEngine {
    workgroup_size: u32,
    workgroup_source: WorkgroupSource,
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    layout: wgpu::BindGroupLayout,
    pipelines: Mutex<HashMap<KernelVariant, wgpu::ComputePipeline>>,
    /// The packing kernel of resumed runs, compiled on first use.
    resume: std::sync::OnceLock<ResumeKernel>,
    /// States and rings live in buffers the CPU maps directly (unified memory), instead
    /// of going through staging copies.
    direct_mapping: bool,
}

/// The bind group layout entry of one row of the binding table.
fn layout_entry(b: &KernelBinding) -> wgpu::BindGroupLayoutEntry {
    match b.kind {
        BindingKind::StorageRead | BindingKind::StorageReadWrite => {
            storage_entry(b.binding, b.kind == BindingKind::StorageRead)
        }
        BindingKind::ParamsUniform => wgpu::BindGroupLayoutEntry {
            binding: b.binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: true,
                min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<GpuParams>() as u64),
            },
            count: None,
        },
    }
}

/// The steps a dispatch advances unless the engine is told otherwise
/// (`sweep.steps_per_dispatch`'s default).
pub const DEFAULT_STEPS_PER_DISPATCH: u32 = 2000;

/// The GPU engine of a context: an `EnsembleEngine` run through the `Engine` trait.
pub struct GpuEngine<'c> {
    pub ctx: &'c GpuContext,
    pub ensemble: EnsembleEngine,
    /// Steps each dispatch advances (bounded so no dispatch runs long).
    pub steps_per_dispatch: u32,
}

impl<'c> GpuEngine<'c> {
    /// Compiles the kernel for `ctx` (see `EnsembleEngine::new`).
    pub fn new(ctx: &'c GpuContext) -> Result<Self> {
        Ok(GpuEngine { ctx, ensemble: EnsembleEngine::new(ctx)?, steps_per_dispatch: DEFAULT_STEPS_PER_DISPATCH })
    }

    /// The same engine, each dispatch advancing `steps` steps.
    pub fn dispatching(self, steps: u32) -> Self {
        GpuEngine { steps_per_dispatch: steps, ..self }
    }
}

impl Engine for GpuEngine<'_> {
    fn march(&self, spec: &EnsembleSpec<'_>, progress: &mut (dyn FnMut(f64, f64) + Send)) -> Result<EnsembleOutput> {
        self.ensemble.run(self.ctx, spec, self.steps_per_dispatch, &GpuRunOptions::default(), progress)
    }

    fn run_with(
        &self,
        spec: &EnsembleSpec<'_>,
        gpu: &GpuRunOptions<'_>,
        progress: &mut (dyn FnMut(f64, f64) + Send),
    ) -> Result<EnsembleOutput> {
        let mut out = self.ensemble.run(self.ctx, spec, self.steps_per_dispatch, gpu, progress)?;
        crate::engine::confirm_rest(spec, &mut out);
        Ok(out)
    }
}

/// The adapter's largest storage buffer (bytes).
fn largest_binding(ctx: &GpuContext) -> u64 {
    let limits = ctx.device.limits();
    limits.max_storage_buffer_binding_size.min(limits.max_buffer_size)
}

/// How many submissions a batch's dispatches are grouped into (progress updates between).
const SUBMISSIONS_PER_BATCH: u32 = 20;

impl EnsembleEngine {
    /// Compiles `shaders/ensemble.wgsl` with the workgroup size from
    /// `tuning::choose_workgroup_size` (environment, then the size `bench` recorded for
    /// this adapter, then the default).
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let (size, source) = super::tuning::choose_workgroup_size(&ctx.summary, Self::max_workgroup_size(ctx))?;
        log::info!("ensemble workgroup size {size} ({source})");
        Self::build(ctx, size, source)
    }

    /// The same with a given workgroup size (`bench` measures which is fastest).
    pub fn with_workgroup_size(ctx: &GpuContext, workgroup_size: u32) -> Result<Self> {
        Self::build(ctx, workgroup_size, WorkgroupSource::Given)
    }

    /// The largest workgroup size the adapter allows for this one-dimensional kernel.
    pub fn max_workgroup_size(ctx: &GpuContext) -> u32 {
        let limits = ctx.device.limits();
        limits.max_compute_invocations_per_workgroup.min(limits.max_compute_workgroup_size_x)
    }

    /// Whether states and rings are mapped directly instead of copied through staging
    /// buffers (the default on unified-memory adapters).
    pub fn direct_mapping(&self) -> bool {
        self.direct_mapping
    }

    /// Chooses the staging path (`false`) or direct mapping (`true`, unified memory only);
    /// both give the same bits.
    pub fn set_direct_mapping(&mut self, ctx: &GpuContext, on: bool) -> Result<()> {
        if on && !ctx.unified_memory {
            return Err(Error::Gpu(format!(
                "{} does not share memory with the CPU: no direct mapping",
                ctx.summary.name
            )));
        }
        self.direct_mapping = on;
        Ok(())
    }

    /// Where this engine's workgroup size came from.
    pub fn workgroup_source(&self) -> &WorkgroupSource {
        &self.workgroup_source
    }

    /// Its loops are bounded by a uniform, so wgpu's forced loop bounding is switched off
    /// (measured faster on lavapipe); array bounds checks stay on.
    fn build(ctx: &GpuContext, workgroup_size: u32, workgroup_source: WorkgroupSource) -> Result<Self> {
        let max = Self::max_workgroup_size(ctx);
        if workgroup_size == 0 || workgroup_size > max {
            return Err(Error::invalid(
                "workgroup size",
                format!("{workgroup_size} is outside 1..={max}, the range of {}", ctx.summary.name),
            ));
        }
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut checks = wgpu::ShaderRuntimeChecks::checked();
        checks.force_loop_bounding = false;
        // SAFETY: every loop in ensemble.wgsl has a finite bound (each segment loop runs
        // at most `params.steps` steps, a uniform, and the segment loop advances at least
        // one step per pass), which is what dropping the forced loop bounding requires;
        // bounds checks are kept.
        let module = unsafe {
            device.create_shader_module_trusted(
                wgpu::ShaderModuleDescriptor {
                    label: Some("ensemble.module"),
                    source: wgpu::ShaderSource::Wgsl(ENSEMBLE_WGSL.into()),
                },
                checks,
            )
        };
        let entries: Vec<wgpu::BindGroupLayoutEntry> = KERNEL_BINDINGS.iter().map(layout_entry).collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ensemble.bind_group_layout"),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("ensemble.pipeline_layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("ensemble shader rejected: {e}")));
        }
        // Pipelines are built per variant on first use (the module was validated above), so
        // no engine compiles a variant its instances do not run.
        Ok(EnsembleEngine {
            workgroup_size,
            workgroup_source,
            module,
            pipeline_layout,
            layout,
            pipelines: Mutex::new(HashMap::new()),
            resume: std::sync::OnceLock::new(),
            direct_mapping: ctx.unified_memory,
        })
    }

    /// The pipeline of `variant`, compiled on first use.
    pub fn pipeline(&self, ctx: &GpuContext, variant: KernelVariant) -> Result<wgpu::ComputePipeline> {
        let mut cache = self.pipelines.lock().map_err(|_| Error::Gpu("ensemble pipeline cache poisoned".into()))?;
        if let Some(p) = cache.get(&variant) {
            return Ok(p.clone());
        }
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let constants = variant.constants(self.workgroup_size);
        let label = format!("ensemble.pipeline.{variant:?}");
        let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(&label),
            layout: Some(&self.pipeline_layout),
            module: &self.module,
            entry_point: Some("main"),
            compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("ensemble pipeline {variant:?} rejected: {e}")));
        }
        cache.insert(variant, pipeline.clone());
        Ok(pipeline)
    }

    /// The packing kernel of resumed runs (`gpu::resume`), compiled on first use.
    fn resume_kernel(&self, ctx: &GpuContext) -> Result<&ResumeKernel> {
        if let Some(k) = self.resume.get() {
            return Ok(k);
        }
        let kernel = ResumeKernel::new(ctx)?;
        Ok(self.resume.get_or_init(|| kernel))
    }

    /// Invocations per workgroup of this engine's pipelines.
    pub fn workgroup_size(&self) -> u32 {
        self.workgroup_size
    }

    /// The largest batch the adapter's limits allow.
    pub fn max_batch(&self, ctx: &GpuContext, poincare_capacity: usize) -> usize {
        let limits = ctx.device.limits();
        let binding = largest_binding(ctx);
        let per_state = std::mem::size_of::<GpuInstance>() as u64;
        let per_ring = 8 * poincare_capacity.max(1) as u64;
        let by_memory = (binding / per_state).min(binding / per_ring);
        let by_dispatch =
            u64::from(limits.max_compute_workgroups_per_dimension).pow(2) * u64::from(self.workgroup_size);
        usize::try_from(by_memory.min(by_dispatch).max(1)).unwrap_or(usize::MAX)
    }
}

/// One instance's results with its position among the spec's instances: (position, raw
/// accumulators if kept, summary, GPU class code, final state).
type Placed = (usize, Option<RawSummary>, TrajectorySummary, [f32; 6]);

/// A batch decodes this many instances at a time, their Poincare points in one block: the
/// unit of work on the thread pool.
const DECODE_BLOCK: usize = 4096;

/// Below this many instances a batch is written and decoded on the calling thread (waking
/// the thread pool would cost more, and its spinning workers would compete with a software
/// rasteriser's threads).
const PARALLEL_DECODE_MIN: usize = 4096;

const INSTANCE_BYTES: usize = std::mem::size_of::<GpuInstance>();

/// Writes the initial GPU state of the instances `chunk` (indices into `instances`) into
/// `out`, a mapped buffer of exactly that many `GpuInstance`s.
fn write_states(out: wgpu::WriteOnly<'_, [u8]>, chunk: &[usize], instances: &[EnsembleInstance]) {
    let (slots, rest) = out.into_chunks::<INSTANCE_BYTES>();
    debug_assert!(rest.is_empty() && slots.len() == chunk.len());
    // One write-only slot per instance (a slot can move to another thread; a slice cannot).
    let write = |(slot, &j): (wgpu::WriteOnly<'_, [u8; INSTANCE_BYTES]>, &usize)| {
        let i = &instances[j];
        slot.write(bytemuck::cast(GpuInstance::new(f32s_of(i.x0), i.coefficient_index, i.density_row, i.trace_slot)));
    };
    if chunk.len() >= PARALLEL_DECODE_MIN {
        let slots: Vec<_> = slots.into_iter().collect();
        slots.into_par_iter().zip(chunk.par_iter()).for_each(write);
    } else {
        slots.into_iter().zip(chunk).for_each(write);
    }
}

fn final_state(st: &GpuInstance) -> [f32; 6] {
    [st.q[0], st.q[1], st.q[2], st.v[0], st.v[1], st.v[2]]
}

/// A batch's results with its Poincare points gathered, `DECODE_BLOCK` instances' points
/// to a block, each instance's raw reduction read from them by index. The indices make
/// the parallel decode an indexed iterator, which rayon writes into the output in place
/// (an unindexed one it collects in pieces and then copies).
struct Gathered<'a> {
    states: &'a [GpuInstance],
    r: &'a ReducerOptions,
    blocks: Vec<(RingBlock, Vec<Range<usize>>)>,
}

impl<'a> Gathered<'a> {
    /// `ring` holds `ring_slots` slots for each of `states`; on all cores if `parallel`.
    fn new(
        states: &'a [GpuInstance],
        ring: &[[f32; 2]],
        ring_slots: usize,
        r: &'a ReducerOptions,
        parallel: bool,
    ) -> Self {
        let gather = |(s, g): (&[GpuInstance], &[[f32; 2]])| gather_points(s, g, ring_slots, r);
        let blocks = if parallel {
            states.par_chunks(DECODE_BLOCK).zip(ring.par_chunks(DECODE_BLOCK * ring_slots)).map(gather).collect()
        } else {
            states.chunks(DECODE_BLOCK).zip(ring.chunks(DECODE_BLOCK * ring_slots)).map(gather).collect()
        };
        Gathered { states, r, blocks }
    }

    /// The raw reduction of instance `i`.
    fn raw(&self, i: usize) -> RawSummary {
        let (block, ranges) = &self.blocks[i / DECODE_BLOCK];
        raw_summary(&self.states[i], self.r, PoincarePoints::of_ring_block(block, ranges[i % DECODE_BLOCK].clone()))
    }
}

/// The Poincare points of consecutive instances in one block, and each instance's range.
fn gather_points(
    states: &[GpuInstance],
    ring: &[[f32; 2]],
    ring_slots: usize,
    r: &ReducerOptions,
) -> (RingBlock, Vec<Range<usize>>) {
    let total: usize = states.iter().map(|st| kept_points(st, r)).sum();
    let mut slots = Vec::with_capacity(total);
    let mut ranges = Vec::with_capacity(states.len());
    for (st, ring) in states.iter().zip(ring.chunks(ring_slots)) {
        let from = slots.len();
        push_slots(st, ring, r, &mut slots);
        ranges.push(from..slots.len());
    }
    (RingBlock::new(slots), ranges)
}

/// A decoded instance classified, with where it goes (`j`) and its GPU class and state.
fn placed(raw: RawSummary, st: &GpuInstance, j: usize, th: &ClassifyThresholds, keep_raw: bool) -> Placed {
    (j, keep_raw.then(|| raw.clone()), raw.classify(th), final_state(st))
}

/// How many of its Poincare points an instance's ring holds.
fn kept_points(st: &GpuInstance, r: &ReducerOptions) -> usize {
    r.poincare_capacity.min(usize::try_from(st.poincare_count).unwrap_or(usize::MAX))
}

/// Appends the ring slots holding an instance's Poincare points to `out`, oldest first.
fn push_slots(st: &GpuInstance, ring: &[[f32; 2]], r: &ReducerOptions, out: &mut Vec<[f32; 2]>) {
    let total = usize::try_from(st.poincare_count).unwrap_or(usize::MAX);
    let cap = r.poincare_capacity;
    // A ring that wrapped starts at the slot the next point would take.
    let start = if total > cap && cap > 0 { total % cap } else { 0 };
    let kept = kept_points(st, r);
    if start + kept <= cap {
        out.extend_from_slice(&ring[start..start + kept]);
    } else {
        out.extend_from_slice(&ring[start..cap]);
        out.extend_from_slice(&ring[..start + kept - cap]);
    }
}

fn raw_summary(st: &GpuInstance, r: &ReducerOptions, poincare: PoincarePoints) -> RawSummary {
    let diverged_step = u64::from(st.diverged_step);
    let last_step = if diverged_step > 0 { diverged_step - 1 } else { r.total_steps() };
    let count = last_step.saturating_sub(r.transient_steps);
    let rms = |i: usize| {
        if count > 0 {
            ((f64::from(st.sumsq[i]) + f64::from(st.sumsq_block[i])) / count as f64).sqrt()
        } else {
            f64::NAN
        }
    };
    RawSummary {
        diverged_at_s: (diverged_step > 0).then_some(diverged_step as f64 * r.dt_s),
        q_min_rad: [0, 1, 2].map(|i| f64::from(st.q_min[i])),
        q_max_rad: [0, 1, 2].map(|i| f64::from(st.q_max[i])),
        q_rms_rad: [rms(0), rms(1), rms(2)],
        early: (f64::from(st.windows[0]), f64::from(st.windows[1])),
        late: (f64::from(st.windows[2]), f64::from(st.windows[3])),
        poincare,
        poincare_count: u64::from(st.poincare_count),
        crossings: (u64::from(st.crossing_count), f64::from(st.crossing[0]), f64::from(st.crossing[1])),
        envelope: (st.envelope_early.fit(), st.envelope_late.fit()),
        lyapunov: r.lyapunov.map(|_| st.lyapunov.fit()),
    }
}

#[cfg(test)]
#[allow(clippy::cast_possible_truncation)]
mod tests {
    use super::*;
    use crate::analysis::{Class, ReducerOptions};
    use crate::config::{FreeplayLaw, HingeConfig, HingeKind, WingConfig};
    use crate::gpu::context::test_context;
    use crate::model::rhs::RhsCoefficients;
    use crate::model::Model;
    use crate::reference::{self, rk4, DopriOptions};

    fn engine() -> (&'static GpuContext, EnsembleEngine) {
        let ctx = test_context();
        // A fixed size, not `new`: the user's tuning file must not steer tests.
        (
            ctx,
            EnsembleEngine::with_workgroup_size(ctx, crate::gpu::shaders::ENSEMBLE_WORKGROUP_SIZE)
                .expect("kernel compiles"),
        )
    }

    /// Euclidean distance of two states, in f64.
    fn distance(a: &[f32; 6], b: &[f32; 6]) -> f64 {
        a.iter().zip(b).map(|(p, q)| (*p as f64 - *q as f64).powi(2)).sum::<f64>().sqrt()
    }

    fn hot_freeplay(law: FreeplayLaw) -> WingConfig {
        crate::zoo::scaled_hot_freeplay_wing(law)
    }

    /// Blocks for several speeds and hinge laws (linear, free-play, cubic with third-order aero).
    fn blocks() -> Vec<RhsCoefficients<f64>> {
        let mut out = Vec::new();
        let mut cubic = WingConfig::default();
        cubic.aero.order = 3;
        cubic.hinge = HingeConfig { kind: HingeKind::Cubic, cubic_stiffness_n_m_rad3: Some(1e6), ..Default::default() };
        for cfg in [WingConfig::default(), hot_freeplay(FreeplayLaw::Standard), cubic] {
            let m = Model::from_config(&cfg.spec().unwrap());
            for u in [1900.0, 2000.0, 2150.0] {
                out.push(RhsCoefficients::from_model(&m, u).unwrap());
            }
        }
        out
    }

    /// Instance `i`'s Poincare points on the GPU (`gr`) and in the mirror (`mr`): the same
    /// count, and the ring holds the same last points in the same order.
    fn assert_same_ring(i: usize, gr: &RawSummary, mr: &RawSummary) {
        assert_eq!(gr.poincare_count, mr.poincare_count, "instance {i} Poincare count");
        assert_eq!(gr.poincare.len(), mr.poincare.len(), "instance {i} ring");
        let scale = mr.q_max_rad[2].abs().max(mr.q_min_rad[2].abs()).max(1e-12);
        for (a, b) in gr.poincare.iter().zip(&mr.poincare) {
            assert_eq!(a.maximum, b.maximum, "instance {i} ring order");
            assert!(
                (a.t_s - b.t_s).abs() <= 1e-6 && (a.beta_rad - b.beta_rad).abs() <= 1e-5 * scale,
                "instance {i}: ring {a:?} vs mirror {b:?}"
            );
        }
    }

    fn instances(n: usize, n_blocks: usize) -> Vec<EnsembleInstance> {
        (0..n)
            .map(|i| EnsembleInstance {
                coefficient_index: (i % n_blocks) as u32,
                x0: [0.0, 0.001 * ((i % 7) as f64 - 3.0), 0.01 * ((i % 5) as f64 - 2.0) + 0.003, 0.0, 0.0, 0.0],
                density_row: (i % n_blocks) as u32,
                trace_slot: None,
            })
            .collect()
    }

    fn spec<'a>(c: &'a [RhsCoefficients<f64>], inst: &'a [EnsembleInstance], r: ReducerOptions) -> EnsembleSpec<'a> {
        EnsembleSpec {
            coefficients: c,
            instances: inst,
            reducer: r,
            density: Some(DensitySpec { rows: c.len() as u32, beta_bins: 64, beta_lo_rad: -0.05, beta_hi_rad: 0.05 }),
            trace_every: 1,
            keep_raw: true,
        }
    }

    /// The steps per dispatch of these tests' runs (not the default, so that a run's
    /// dispatches do not line up with its windows).
    const TEST_STEPS: u32 = 700;

    /// How far the GPU's envelope growth rates may be from the mirror's: 1e-4/s, plus
    /// 1e-5 of the rate, plus 1e-3 of the rate's standard error. The shader's `log` and
    /// division are not the CPU's correctly rounded ones (WGSL allows 3 and 2.5 ULP); the
    /// fit amplifies those roundings as it does the scatter of ln|beta|, most at turning
    /// points near beta = 0. Measured on lavapipe: 4e-6/s apart at sigma = -16.4/s, and
    /// 1.7e-4/s at -1.62 +- 9.6/s.
    const ENVELOPE_GPU_MIRROR: (f64, f64, f64) = (1e-4, 1e-5, 1e-3);

    /// The same turning points in each half's fit, and the rates within
    /// `ENVELOPE_GPU_MIRROR`.
    fn assert_envelopes_agree(i: usize, gr: &RawSummary, mr: &RawSummary) {
        for (half, g, m) in [("early", &gr.envelope.0, &mr.envelope.0), ("late", &gr.envelope.1, &mr.envelope.1)] {
            assert_eq!(g.n, m.n, "instance {i}: {half} envelope points");
        }
        let (g, m) =
            (gr.clone().classify(&Default::default()).envelope, mr.clone().classify(&Default::default()).envelope);
        for (what, a, b) in [
            ("sigma", g.per_s, m.per_s),
            ("early sigma", g.early_per_s, m.early_per_s),
            ("late sigma", g.late_per_s, m.late_per_s),
        ] {
            match (a, b) {
                (Some(a), Some(b)) => assert!(
                    (a - b).abs()
                        <= ENVELOPE_GPU_MIRROR.0
                            + ENVELOPE_GPU_MIRROR.1 * b.abs()
                            + ENVELOPE_GPU_MIRROR.2 * m.stderr_per_s.unwrap_or(0.0),
                    "instance {i} {what}: {a:e} vs {b:e} 1/s (stderr {:?})",
                    m.stderr_per_s
                ),
                (a, b) => assert_eq!(a.is_some(), b.is_some(), "instance {i} {what}: {a:?} vs {b:?}"),
            }
        }
    }

    /// Two engines agree on one spec to the GPU-vs-mirror tolerances: final states,
    /// extrema, windows, RMS and level crossings to 1e-5 relative, the same Poincare rings
    /// and classes, the density in all
    /// but 1 % of its counts. Returns the second engine's output.
    fn assert_engines_agree(a: &dyn Engine, b: &dyn Engine, spec: &EnsembleSpec<'_>) -> EnsembleOutput {
        let oa = a.run(spec, &mut |_, _| {}).unwrap();
        let ob = b.run(spec, &mut |_, _| {}).unwrap();
        assert_eq!((oa.raw.len(), ob.raw.len()), (spec.instances.len(), spec.instances.len()), "keep_raw runs");
        for i in 0..spec.instances.len() {
            let (x, g) = (ob.final_states[i], oa.final_states[i]);
            let (norm, diff) = (distance(&x, &[0.0; 6]), distance(&x, &g));
            assert!(diff <= 1e-5 * norm, "instance {i}: relative state error {:e}", diff / norm);
            let (gr, mr) = (&oa.raw[i], &ob.raw[i]);
            assert!(
                (gr.q_max_rad[2] - mr.q_max_rad[2]).abs() <= 1e-5 * mr.q_max_rad[2].abs().max(1e-12),
                "instance {i} beta max"
            );
            assert_same_ring(i, gr, mr);
            let close = |a: f64, b: f64, what: &str| {
                assert!((a - b).abs() <= 1e-5 * b.abs().max(1e-9), "instance {i} {what}: {a:e} vs {b:e}")
            };
            for (what, a, b) in [("early window", gr.early, mr.early), ("late window", gr.late, mr.late)] {
                close(a.0, b.0, what);
                close(a.1, b.1, what);
            }
            for j in 0..3 {
                close(gr.q_rms_rad[j], mr.q_rms_rad[j], "rms");
            }
            assert_eq!(gr.crossings.0, mr.crossings.0, "instance {i} level crossings");
            if mr.crossings.0 > 0 {
                close(gr.crossings.1, mr.crossings.1, "first crossing");
                close(gr.crossings.2, mr.crossings.2, "last crossing");
            }
            assert_envelopes_agree(i, gr, mr);
            assert_eq!(oa.summaries[i].class, ob.summaries[i].class, "instance {i} class");
        }
        if let (Some(da), Some(db)) = (&oa.density, &ob.density) {
            let diff: i64 = da.iter().zip(db).map(|(a, b)| (i64::from(*a) - i64::from(*b)).abs()).sum();
            let total: u64 = db.iter().map(|&v| u64::from(v)).sum();
            assert!(total > 0 && diff as f64 <= 0.01 * total as f64, "density differs in {diff} of {total} counts");
        }
        assert_eq!(oa.density.is_some(), ob.density.is_some());
        ob
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn gpu_matches_the_cpu_f32_mirror_over_a_short_horizon() {
        let (ctx, eng) = engine();
        let gpu = GpuEngine { ctx, ensemble: eng, steps_per_dispatch: TEST_STEPS };
        let c = blocks();
        // Not a multiple of the workgroup size.
        let inst = instances(100, c.len());
        // A ring of 4 for ~10 points per instance: it wraps, across dispatches too.
        let r = ReducerOptions::from_durations(1e-4, 0.05, 0.1, 4);
        let mirror = assert_engines_agree(&gpu, &crate::engine::CpuMirrorEngine, &spec(&c, &inst, r));
        let with_crossings = mirror.raw.iter().filter(|m| m.crossings.0 > 0).count();
        assert!(with_crossings >= inst.len() / 2, "only {with_crossings} instances cross their mid level");
        assert!(mirror.raw.iter().filter(|s| s.poincare_count > 4).count() >= inst.len() / 2, "the rings should wrap");
    }

    /// How far the GPU's Lyapunov exponent may be from the mirror's: 2e-3/s plus half its
    /// standard error. The shadow is 1e-5 from the instance, and the two engines' f32
    /// states part by about 1e-5 of their size (their roundings differ: fused multiply-adds,
    /// the shader's `log` and division), up to 1e-2 of the separation on the larger
    /// motions here: part of the scatter the standard error measures. Measured on
    /// lavapipe over a 0.6 s window: at most 0.4 standard errors apart (0.022/s at
    /// 0.15 +- 0.054/s).
    const LYAPUNOV_GPU_MIRROR: (f64, f64) = (2e-3, 0.5);

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn the_gpu_measures_the_lyapunov_exponent_as_the_mirror_does() {
        let (ctx, eng) = engine();
        let gpu = GpuEngine { ctx, ensemble: eng, steps_per_dispatch: TEST_STEPS };
        let mut c = blocks();
        for hinge in [
            crate::zoo::paper_freeplay(FreeplayLaw::AsPrinted),
            HingeConfig {
                kind: HingeKind::Bilinear,
                delta_rad: Some(crate::paper::FREEPLAY_DELTA_RAD),
                outer_stiffness_ratio: Some(2.0),
                inner_stiffness_ratio: Some(0.5),
                ..Default::default()
            },
        ] {
            let m = Model::from_config(&WingConfig { hinge, ..crate::zoo::scaled_hot_wing() }.spec().unwrap());
            c.push(RhsCoefficients::from_model(&m, 1950.0).unwrap());
        }
        let inst = instances(60, c.len());
        let mut r = ReducerOptions::from_durations(1e-4, 0.3, 0.6, 16);
        r.lyapunov = Some(crate::analysis::LyapunovOptions::for_block(1e-4, &c[0]));
        // 700 steps a dispatch: renormalisations (every 100) fall across dispatch ends.
        let on_gpu = gpu.run(&spec(&c, &inst, r), &mut |_, _| {}).unwrap();
        let mirror = crate::engine::CpuMirrorEngine.run(&spec(&c, &inst, r), &mut |_, _| {}).unwrap();
        // The shadow leaves the instances alone: the same bits as without it.
        let plain = gpu.run(&spec(&c, &inst, ReducerOptions { lyapunov: None, ..r }), &mut |_, _| {}).unwrap();
        assert_eq!(plain.final_states, on_gpu.final_states);
        assert!(plain.summaries.iter().all(|s| s.lyapunov.is_none()));
        for (i, (g, m)) in on_gpu.summaries.iter().zip(&mirror.summaries).enumerate() {
            let (g, m) = (g.lyapunov.unwrap(), m.lyapunov.unwrap());
            let (a, b) = (g.per_s.expect("a GPU exponent"), m.per_s.expect("a mirror exponent"));
            let allowed = LYAPUNOV_GPU_MIRROR.0 + LYAPUNOV_GPU_MIRROR.1 * m.stderr_per_s.unwrap();
            assert!((a - b).abs() <= allowed, "instance {i}: lambda {a} vs {b} 1/s (stderr {:?})", m.stderr_per_s);
        }
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn a_run_resumed_from_kept_states_has_the_bits_of_one_from_read_back_states() {
        let (ctx, eng) = engine();
        let gpu = GpuEngine { ctx, ensemble: eng, steps_per_dispatch: TEST_STEPS };
        let c = blocks();
        let inst = instances(300, c.len());
        let mut r = ReducerOptions::from_durations(1e-4, 0.02, 0.05, 4);
        r.lyapunov = Some(crate::analysis::LyapunovOptions::for_block(1e-4, &c[0]));
        // Several batches of several variants (hinge laws, aero orders) kept...
        let first = spec(&c, &inst, r);
        let keep = GpuRunOptions { keep_states: true, max_batch_instances: Some(64), ..Default::default() };
        let out = gpu.run_with(&first, &keep, &mut |_, _| {}).unwrap();
        let kept = out.kept.expect("the GPU engine keeps its states when asked");
        assert!(out.timing.batches > 4, "{} batches", out.timing.batches);
        // ...and two thirds of them resumed in another order and other batches.
        let sources: Vec<usize> = (0..inst.len()).rev().filter(|i| i % 3 != 1).collect();
        let again: Vec<EnsembleInstance> =
            sources.iter().map(|&i| EnsembleInstance { x0: out.final_states[i].map(f64::from), ..inst[i] }).collect();
        let base = EnsembleSpec { keep_raw: true, ..spec(&c, &again, r) };
        let batches = GpuRunOptions { max_batch_instances: Some(50), ..Default::default() };
        let resume = Some(crate::engine::Resume { from: &kept, sources: &sources });
        let resumed = gpu.run_with(&base, &GpuRunOptions { resume, ..batches }, &mut |_, _| {}).unwrap();
        let uploaded = gpu.run_with(&base, &batches, &mut |_, _| {}).unwrap();
        let bits = |x: &[[f32; 6]]| x.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&resumed.final_states), bits(&uploaded.final_states));
        for (i, (a, b)) in resumed.raw.iter().zip(&uploaded.raw).enumerate() {
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "instance {i}'s reduction");
        }
        assert_eq!(resumed.density, uploaded.density);
        // A source the run did not have, a traced instance, and states another engine kept
        // are refused.
        let from = |resume| GpuRunOptions { resume: Some(resume), ..Default::default() };
        let none = [usize::MAX];
        let one = [again[0]];
        let bad = crate::engine::Resume { from: &kept, sources: &none };
        let e = gpu.run_with(&spec(&c, &one, r), &from(bad), &mut |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("no kept state"), "{e}");
        let traced = [EnsembleInstance { trace_slot: Some(0), ..again[0] }];
        let ok = crate::engine::Resume { from: &kept, sources: &sources[..1] };
        let e = gpu.run_with(&spec(&c, &traced, r), &from(ok), &mut |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("not traced"), "{e}");
        let foreign = crate::engine::KeptStates::new(0u8);
        let bad = crate::engine::Resume { from: &foreign, sources: &sources[..1] };
        let e = gpu.run_with(&spec(&c, &one, r), &from(bad), &mut |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("not kept by the GPU engine"), "{e}");
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn turning_points_closer_than_an_event_block_are_all_kept() {
        let (ctx, eng) = engine();
        let c = blocks();
        let inst = instances(60, c.len());
        // At 5e-4 s these wings turn beta around within a few steps now and then, so some
        // event blocks (32 steps) meet a second turning point and take a step again.
        let dt = 5e-4;
        let r = ReducerOptions::from_durations(dt, 0.02, 0.3, 64);
        let out = eng.run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap();
        let mut close_pairs = 0;
        for (i, inst) in inst.iter().enumerate() {
            let block = c[inst.coefficient_index as usize].cast::<f32>();
            let (x, mr) = rk4::simulate_instance_raw(&block, inst.x0.map(|v| v as f32), &r, None);
            let gr = &out.raw[i];
            // (Six times the default step: the f32 rounding differences grow to ~3e-5 here.)
            assert!(distance(&x, &out.final_states[i]) <= 1e-4 * distance(&x, &[0.0; 6]), "instance {i}: final state");
            assert!(mr.poincare_count <= 64, "instance {i}: the ring should hold every point");
            assert_same_ring(i, gr, &mr);
            close_pairs += mr.poincare.to_vec().windows(2).filter(|w| w[1].t_s - w[0].t_s < 8.0 * dt).count();
        }
        // Each pair under 8 steps apart shares a block with probability over 3/4.
        assert!(close_pairs >= 20, "only {close_pairs} turning points within 8 steps of the previous one");
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn batching_and_dispatch_splitting_are_bit_identical_and_runs_repeat() {
        let (ctx, eng) = engine();
        let c = blocks();
        let inst = instances(150, c.len());
        let r = ReducerOptions::from_durations(1e-4, 0.02, 0.05, 8);
        let one = eng.run(ctx, &spec(&c, &inst, r), 100_000, &GpuRunOptions::default(), |_, _| {}).unwrap();
        let mut reports: Vec<(f64, f64)> = Vec::new();
        let split = eng
            .run(
                ctx,
                &spec(&c, &inst, r),
                97,
                &GpuRunOptions { max_batch_instances: Some(37), ..Default::default() },
                |done, total| reports.push((done, total)),
            )
            .unwrap();
        // Progress (reported one submission behind the queue) rises to the total.
        let total = 150.0 * r.total_steps() as f64;
        assert!(
            reports.len() >= 6 && reports.windows(2).all(|w| w[1].0 > w[0].0) && reports.iter().all(|p| p.1 == total),
            "{reports:?}"
        );
        assert_eq!(reports.last().unwrap().0, total);
        let again = eng
            .run(
                ctx,
                &spec(&c, &inst, r),
                97,
                &GpuRunOptions { max_batch_instances: Some(37), ..Default::default() },
                |_, _| {},
            )
            .unwrap();
        // Timestamps, where asked and the adapter has them, time the passes alone; otherwise
        // the kernel time is the host's wait for the results. They change no result.
        let timed = eng
            .run(
                ctx,
                &spec(&c, &inst, r),
                97,
                &GpuRunOptions { max_batch_instances: Some(37), kernel_timestamps: true, ..Default::default() },
                |_, _| {},
            )
            .unwrap();
        let has_timestamps = ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        assert_eq!(
            (timed.timing.kernel_time_from_timestamps, again.timing.kernel_time_from_timestamps),
            (has_timestamps, false)
        );
        assert!(
            timed.timing.kernel_s > 0.0 && timed.timing.kernel_s <= timed.timing.host_queue_s,
            "{:?}",
            timed.timing
        );
        assert_eq!(again.timing.kernel_s, again.timing.host_queue_s);
        // Three kernel variants (linear, free-play, cubic + third order) of ~50 instances,
        // 37 per batch: two batches each.
        assert_eq!((one.timing.batches, split.timing.batches), (3, 6));
        // The host phases cover the whole run, batch after batch.
        for t in [one.timing, split.timing] {
            let phases = [t.host_setup_s, t.host_queue_s, t.host_decode_s, t.host_finish_s];
            assert!(
                phases.iter().all(|p| *p >= 0.0)
                    && (phases.iter().sum::<f64>() - t.wall_s).abs() <= 1e-9 * t.wall_s.max(1.0),
                "{t:?}"
            );
            assert!(t.host_queue_s > 0.0 && t.host_setup_s > 0.0 && t.host_decode_s > 0.0, "{t:?}");
        }
        assert!(split.timing.dispatches > one.timing.dispatches);
        for other in [&split, &again, &timed] {
            assert_eq!(one.final_states, other.final_states);
            assert_eq!(one.raw, other.raw);
            assert_eq!(one.summaries, other.summaries);
            assert_eq!(one.density, other.density);
        }
    }

    #[test]
    fn a_batch_decodes_into_shared_blocks_exactly_as_instance_by_instance() {
        // No GPU: made-up states whose rings hold none, some, all and more (wrapped) points.
        let r = ReducerOptions::from_durations(1e-4, 0.01, 0.02, 4);
        let states: Vec<GpuInstance> = (0..7u32)
            .map(|i| {
                let mut st = GpuInstance::new([0.0; 6], 0, 0, None);
                st.poincare_count = [0, 1, 3, 4, 5, 9, 2][i as usize];
                st.windows = [-1e-3, 2e-3, -1e-4, 3e-4];
                st
            })
            .collect();
        let ring: Vec<[f32; 2]> =
            (0..7 * 4).map(|k| [if k % 2 == 0 { 0.1 + k as f32 } else { -0.1 - k as f32 }, 1e-3 * k as f32]).collect();
        // Instance by instance, each ring's points in a block of their own.
        let one_by_one: Vec<RawSummary> = states
            .iter()
            .zip(ring.chunks(4))
            .map(|(st, ring)| {
                let mut slots = Vec::new();
                push_slots(st, ring, &r, &mut slots);
                let range = 0..slots.len();
                raw_summary(st, &r, PoincarePoints::of_ring_block(&RingBlock::new(slots), range))
            })
            .collect();
        let decoded = |parallel| {
            let g = Gathered::new(&states, &ring, 4, &r, parallel);
            (0..states.len()).map(|i| g.raw(i)).collect::<Vec<_>>()
        };
        let batch = decoded(false);
        assert_eq!(batch, one_by_one);
        assert_eq!(decoded(true), one_by_one);
        assert_eq!(batch.iter().map(|s| s.poincare.len()).collect::<Vec<_>>(), [0, 1, 3, 4, 4, 4, 2]);
        // The wrapped ring of 5 starts at its oldest slot (5 % 4 = 1).
        assert_eq!(batch[4].poincare.get(0).unwrap().t_s, f64::from(ring[4 * 4 + 1][0].abs()));
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn staging_and_direct_mapping_and_parallel_decoding_give_the_same_results() {
        let (ctx, mut eng) = engine();
        // A software rasteriser shares the CPU's memory: CI (lavapipe) runs both paths.
        assert!(
            ctx.unified_memory || ctx.summary.device_type != "Cpu",
            "{} should map storage buffers directly",
            ctx.summary.name
        );
        assert_eq!(eng.direct_mapping(), ctx.unified_memory);
        let c = blocks();
        let r = ReducerOptions::from_durations(1e-4, 0.005, 0.01, 8);
        // One variant in the instances' order, and three interleaved; both with batches
        // above and below the size that is decoded in parallel.
        let single: Vec<_> = instances(PARALLEL_DECODE_MIN + 300, 1);
        let mixed = instances(3 * PARALLEL_DECODE_MIN + 30, c.len());
        for inst in [&single, &mixed] {
            let paths: Vec<bool> = if ctx.unified_memory { vec![false, true] } else { vec![false] };
            let mut runs = Vec::new();
            for direct in paths {
                eng.set_direct_mapping(ctx, direct).unwrap();
                runs.push(eng.run(ctx, &spec(&c, inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap());
            }
            eng.set_direct_mapping(ctx, false).unwrap();
            let small = eng
                .run(
                    ctx,
                    &spec(&c, inst, r),
                    TEST_STEPS,
                    &GpuRunOptions { max_batch_instances: Some(PARALLEL_DECODE_MIN / 3), ..Default::default() },
                    |_, _| {},
                )
                .unwrap();
            // Without the raw accumulators (as sweeps run) the decode takes its own paths.
            let lean = eng
                .run(
                    ctx,
                    &EnsembleSpec { keep_raw: false, ..spec(&c, inst, r) },
                    TEST_STEPS,
                    &GpuRunOptions::default(),
                    |_, _| {},
                )
                .unwrap();
            let lean_small = eng
                .run(
                    ctx,
                    &EnsembleSpec { keep_raw: false, ..spec(&c, inst, r) },
                    TEST_STEPS,
                    &GpuRunOptions { max_batch_instances: Some(PARALLEL_DECODE_MIN / 3), ..Default::default() },
                    |_, _| {},
                )
                .unwrap();
            let base = &runs[0];
            assert_eq!(base.summaries.len(), inst.len());
            for other in [&lean, &lean_small] {
                assert!(other.raw.is_empty());
                assert_eq!(base.summaries, other.summaries);
                assert_eq!(base.final_states, other.final_states);
            }
            for other in runs.iter().skip(1).chain([&small]) {
                assert_eq!(base.final_states, other.final_states);
                assert_eq!(base.raw, other.raw);
                assert_eq!(base.summaries, other.summaries);
                assert_eq!(base.density, other.density);
            }
            // The summaries are the classified raw accumulators, each in its place.
            for (raw, summary) in base.raw.iter().zip(&base.summaries) {
                assert_eq!(&raw.clone().classify(&r.thresholds), summary);
            }
        }
        if !ctx.unified_memory {
            assert!(eng.set_direct_mapping(ctx, true).is_err(), "direct mapping needs unified memory");
        }
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn printed_law_steps_are_split_at_its_jumps_as_in_the_mirror() {
        let (ctx, eng) = engine();
        let m = Model::from_config(&hot_freeplay(FreeplayLaw::AsPrinted).spec().unwrap());
        let c: Vec<_> = [1950.0, 2000.0, 2080.0].iter().map(|&u| RhsCoefficients::from_model(&m, u).unwrap()).collect();
        let inst = instances(60, c.len());
        let r = ReducerOptions::from_durations(1e-4, 0.05, 0.1, 16);
        let out = eng.run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap();
        let mut split_steps = 0;
        for (i, inst) in inst.iter().enumerate() {
            let block = c[inst.coefficient_index as usize].cast::<f32>();
            let (x, raw) = rk4::simulate_instance_raw(&block, inst.x0.map(|v| v as f32), &r, None);
            let g = out.final_states[i];
            let (norm, diff) = (distance(&x, &[0.0; 6]), distance(&x, &g));
            // Looser than the smooth laws' 1e-5: a boundary decision that rounding flips
            // (fused multiply-adds on the GPU) moves the split, and the jump amplifies it.
            assert!(diff <= 1e-4 * norm, "instance {i}: relative state error {:e}", diff / norm);
            assert_eq!(out.raw[i].poincare_count, raw.poincare_count, "instance {i}");
            assert!(
                (out.raw[i].q_max_rad[2] - raw.q_max_rad[2]).abs() <= 1e-5 * raw.q_max_rad[2].abs(),
                "instance {i} beta max"
            );
            // The plain RK4 march ends elsewhere (beyond the agreement tolerance): the
            // split steps were really taken.
            let plain = rk4::march_plain(&block, inst.x0.map(|v| v as f32), 1e-4, r.total_steps(), |_, _| true);
            let off = distance(&plain, &g);
            if off > 1e-4 * norm {
                split_steps += 1;
            }
        }
        assert!(split_steps >= inst.len() / 2, "only {split_steps} instances differ from plain RK4");
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn every_workgroup_size_gives_the_same_bits_and_bad_sizes_are_refused() {
        let (ctx, eng) = engine();
        let c = blocks();
        let inst = instances(150, c.len());
        let r = ReducerOptions::from_durations(1e-4, 0.01, 0.02, 8);
        let base = eng.run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap();
        for size in [1, 32, 256] {
            let other = EnsembleEngine::with_workgroup_size(ctx, size).unwrap();
            assert_eq!(other.workgroup_size(), size);
            let out = other.run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap();
            assert_eq!(out.final_states, base.final_states, "workgroup size {size}");
            assert_eq!(out.raw, base.raw, "workgroup size {size}");
            assert_eq!(out.density, base.density, "workgroup size {size}");
        }
        for bad in [0, 1 << 20] {
            let e = EnsembleEngine::with_workgroup_size(ctx, bad).err().expect("refused").to_string();
            assert!(e.contains("workgroup size") && e.contains(&bad.to_string()), "{e}");
        }
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn a_diverging_instance_is_flagged_and_leaves_its_neighbours_alone() {
        let (ctx, eng) = engine();
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let c =
            vec![RhsCoefficients::from_model(&m, 2000.0).unwrap(), RhsCoefficients::from_model(&m, 2600.0).unwrap()];
        let mk = |k: u32| EnsembleInstance {
            coefficient_index: k,
            x0: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
            density_row: k,
            trace_slot: None,
        };
        let inst = vec![mk(0), mk(1), mk(0)];
        let r = ReducerOptions::from_durations(1e-4, 0.5, 1.5, 8);
        let out = eng.run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap();
        let t = out.raw[1].diverged_at_s.expect("linear flutter at 2600 m/s diverges");
        assert_eq!(out.summaries[1].class, Class::Divergent);
        let mirror = rk4::simulate_instance(&c[1].cast::<f32>(), [0.0, 0.0, 0.01, 0.0, 0.0, 0.0], &r);
        assert_eq!(mirror.diverged_at_s, Some(t), "divergence time matches the mirror");
        let solo = eng.run(ctx, &spec(&c, &inst[..1], r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap();
        assert_eq!(out.raw[0], solo.raw[0]);
        assert_eq!(out.raw[2], solo.raw[0]);
        assert_eq!(out.summaries[0].class, Class::Decay);
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn gpu_agrees_with_the_f64_reference_on_lco_and_decay_and_converges_with_dt() {
        let (ctx, eng) = engine();
        let m = Model::from_config(&hot_freeplay(FreeplayLaw::Standard).spec().unwrap());
        let lin = Model::from_config(&WingConfig::default().spec().unwrap());
        let c =
            vec![RhsCoefficients::from_model(&m, 2000.0).unwrap(), RhsCoefficients::from_model(&lin, 2000.0).unwrap()];
        let inst = vec![
            EnsembleInstance {
                coefficient_index: 0,
                x0: [0.0, 0.0, 3e-4, 0.0, 0.0, 0.0],
                density_row: 0,
                trace_slot: Some(0),
            },
            EnsembleInstance {
                coefficient_index: 1,
                x0: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
                density_row: 1,
                trace_slot: None,
            },
        ];
        let mut errors = Vec::new();
        for dt in [crate::config::DEFAULT_DT_S * 2.0, crate::config::DEFAULT_DT_S] {
            let r = ReducerOptions::from_durations(dt, 3.0, 1.0, 16);
            let out = eng.run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap();
            let reference: Vec<_> = (0..2)
                .map(|i| {
                    reference::run_reference(
                        &c[i],
                        inst[i].x0,
                        &r,
                        &DopriOptions { rtol: 1e-10, atol: 1e-16, ..Default::default() },
                        |_, _, _| {},
                    )
                    .unwrap()
                    .summary
                })
                .collect();
            assert_eq!(reference[0].class, Class::Lco);
            assert_eq!(reference[1].class, Class::Decay);
            for i in 0..2 {
                assert_eq!(out.summaries[i].class, reference[i].class, "dt {dt}: instance {i} class");
            }
            let gpu_amp = out.raw[0].q_max_rad[2];
            let err = (gpu_amp - reference[0].q_max_rad[2]).abs() / reference[0].q_max_rad[2];
            errors.push(err);
        }
        assert!(errors[1] <= 1e-3, "LCO amplitude error at the default dt: {:e}", errors[1]);
        assert!(errors[1] < errors[0], "error shrinks when dt halves: {errors:?}");
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn traced_instances_keep_their_decimated_trajectory() {
        let (ctx, eng) = engine();
        let c = blocks();
        let mut inst = instances(70, c.len());
        inst[3].trace_slot = Some(1);
        inst[65].trace_slot = Some(0);
        let r = ReducerOptions::from_durations(1e-4, 0.01, 0.03, 8);
        let out = eng
            .run(
                ctx,
                &EnsembleSpec { trace_every: 50, ..spec(&c, &inst, r) },
                TEST_STEPS,
                &GpuRunOptions::default(),
                |_, _| {},
            )
            .unwrap();
        assert_eq!(out.traces.len(), 2);
        for (slot, i) in [(1usize, 3usize), (0, 65)] {
            let block = c[inst[i].coefficient_index as usize].cast::<f32>();
            let mut expected = vec![(0.0, inst[i].x0.map(|v| v as f32))];
            rk4::march(&block, inst[i].x0.map(|v| v as f32), 1e-4f32, r.total_steps(), |n, x| {
                if n % 50 == 0 {
                    expected.push((n as f64 * 1e-4, *x));
                }
                true
            });
            let got = &out.traces[slot];
            assert_eq!(got.len(), expected.len());
            for ((tg, xg), (te, xe)) in got.iter().zip(&expected) {
                assert!((tg - te).abs() < 1e-12);
                let norm = xe.iter().map(|v| v.abs()).fold(0.0f32, f32::max).max(1e-12);
                for k in 0..6 {
                    assert!((xg[k] - xe[k]).abs() <= 1e-5 * norm, "slot {slot} t {tg}: {xg:?} vs {xe:?}");
                }
            }
        }
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn third_order_aero_is_computed_on_the_gpu() {
        let (ctx, eng) = engine();
        // Large motion, where the cubic piston term is far above f32 rounding.
        let mk = |order: u8| {
            let mut cfg = WingConfig::default();
            cfg.aero.order = order;
            RhsCoefficients::from_model(&Model::from_config(&cfg.spec().unwrap()), 2500.0).unwrap()
        };
        let c = vec![mk(1), mk(3)];
        let x0 = [0.0, 0.05, 0.3, 0.0, 0.0, 0.0];
        let inst: Vec<EnsembleInstance> =
            (0..2).map(|k| EnsembleInstance { coefficient_index: k, x0, density_row: k, trace_slot: None }).collect();
        let r = ReducerOptions::from_durations(1e-4, 0.0, 0.02, 8);
        let out = eng.run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {}).unwrap();
        let (x1, _) = rk4::simulate_instance_raw(&c[1].cast::<f32>(), x0.map(|v| v as f32), &r, None);
        let (x_lin, _) = rk4::simulate_instance_raw(&c[0].cast::<f32>(), x0.map(|v| v as f32), &r, None);
        let d = |a: &[f32; 6], b: &[f32; 6]| a.iter().zip(b).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
        let scale = x1.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
        assert!(d(&x1, &x_lin) > 1e-3 * scale, "the cubic term matters here");
        assert!(
            d(&out.final_states[1], &x1) <= 1e-5 * scale,
            "GPU third order {:?} vs mirror {:?}",
            out.final_states[1],
            x1
        );
        assert!(d(&out.final_states[0], &x_lin) <= 1e-5 * scale);
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn an_instance_of_a_missing_coefficient_block_is_refused_by_name() {
        let (ctx, eng) = engine();
        let c = blocks();
        let r = ReducerOptions::from_durations(1e-4, 0.0, 0.001, 4);
        let mut inst = instances(10, c.len());
        inst[7].coefficient_index = c.len() as u32;
        inst[8].coefficient_index = c.len() as u32 + 5;
        let e = eng
            .run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {})
            .expect_err("refused")
            .to_string();
        assert!(e.contains(&format!("coefficient block {} of {}", c.len(), c.len())), "{e}");
        assert!(!e.contains('\n'), "{e}");
        // The engine is still usable.
        inst[7].coefficient_index = 0;
        inst[8].coefficient_index = 0;
        assert_eq!(
            eng.run(ctx, &spec(&c, &inst, r), TEST_STEPS, &GpuRunOptions::default(), |_, _| {})
                .unwrap()
                .summaries
                .len(),
            10
        );
    }
}
