//! Benchmarks, measured in one run on the same work: the GPU kernel alone (timestamp
//! queries where the adapter has them), the whole ensemble end to end, the CPU f32 mirror
//! on one thread and on all cores, and the f64 Dormand-Prince reference; for first-order
//! aero with free-play and for third-order aero with free-play; over instance counts. An
//! FMA-chain probe measures the adapter's attainable f32 rate so the kernel's rate can be
//! stated as a fraction of it.
//!
//! Twin of `shaders/fma_probe.wgsl` (every copy of the physics: `gpu::shaders::SHADER_TWINS`).

use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;
use wgpu::util::DeviceExt;

use crate::analysis::ReducerOptions;
use crate::config::FreeplayLaw;
use crate::engine::plan::MAX_STEPS;
use crate::error::{Error, Result};
use crate::gpu::ensemble::{EnsembleEngine, EnsembleInstance, EnsembleSpec, EnsembleTiming};
use crate::gpu::shaders::{
    ENSEMBLE_WORKGROUP_CANDIDATES, FMA_PROBE_ENTRY_POINTS, FMA_PROBE_UNROLL, FMA_PROBE_WGSL, FMA_PROBE_WORKGROUP_SIZE,
};
use crate::gpu::GpuContext;
use crate::model::rhs::RhsCoefficients;
use crate::model::Model;
use crate::reference::{rk4, run_reference, DopriOptions};

/// FLOPs of one RK4 step of `shaders/ensemble.wgsl`, first-order aero with free-play,
/// counted from its code (a multiply, add or subtract is 1, so an FMA-able pair is 2;
/// comparisons, selects and the occasional Poincare interpolation are not counted):
/// each of the 4 accelerations is 45 (hinge law 3, stiffness 15, damping 15, combination
/// 12), the stage states 36, the update 36, the record-window sums of squares 6.
pub const KERNEL_FLOP_PER_STEP_FIRST_ORDER: f64 = 4.0 * 45.0 + 36.0 + 36.0 + 6.0;
/// The same with third-order aero: each acceleration adds the cubic forms, 140: c0 and c1
/// of the wing 3 and of the control surface 5, three squares and products per region 6,
/// four cubes per region 8, c2^2 1, and the three partial sums by powers of c2 (8, 6 and 5
/// moment terms, each starting with a multiply: 45 + 33 + 27) joined by two FMAs, 12.
pub const KERNEL_FLOP_PER_STEP_THIRD_ORDER: f64 = KERNEL_FLOP_PER_STEP_FIRST_ORDER + 4.0 * 140.0;

/// What to measure.
#[derive(Debug, Clone, Serialize)]
pub struct BenchOptions {
    pub instance_counts: Vec<usize>,
    pub steps: u64,
    /// Instances timed on one CPU thread.
    pub cpu_single_instances: usize,
    /// Instances timed on all cores.
    pub cpu_rayon_instances: usize,
    /// Instances timed with the f64 reference.
    pub reference_instances: usize,
    pub dt_s: f64,
    /// Runs of each GPU measurement; the fastest is reported (short cases run more, see
    /// `SHORT_CASE_S`).
    pub repeats: u32,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            instance_counts: vec![1_000, 10_000, 100_000],
            steps: 2_000,
            cpu_single_instances: 32,
            cpu_rayon_instances: 1024,
            reference_instances: 4,
            dt_s: 1e-4,
            repeats: 3,
        }
    }
}

impl BenchOptions {
    /// The largest instance count asked for (an empty list is refused).
    pub fn largest_instances(&self) -> Result<usize> {
        self.instance_counts
            .iter()
            .copied()
            .max()
            .ok_or_else(|| Error::invalid("instances", "give one or more positive instance counts"))
    }

    /// Checks the counts before any work: steps within the engine's limit, and the largest
    /// instance count within the memory budget.
    pub fn validate(&self) -> Result<()> {
        if self.instance_counts.is_empty() || self.instance_counts.contains(&0) {
            return Err(Error::invalid("instances", "give one or more positive instance counts"));
        }
        if self.steps < 4 {
            return Err(Error::invalid("steps", format!("{} is fewer than 4", self.steps)));
        }
        if self.steps > MAX_STEPS {
            return Err(Error::invalid(
                "steps",
                format!("{} exceeds the engine's {MAX_STEPS} steps per instance", self.steps),
            ));
        }
        if self.repeats == 0 {
            return Err(Error::invalid("repeats", "must be at least 1"));
        }
        let largest = self.largest_instances()? as f64;
        if largest > crate::sweep::MAX_INSTANCES {
            return Err(Error::invalid(
                "instances",
                format!("{largest} exceeds the engine's limit of {}", crate::sweep::MAX_INSTANCES),
            ));
        }
        let config = crate::config::WingConfig::default();
        crate::budget::MemoryBudget::current()?.check(
            "bench",
            // `bench` runs each count in one engine run, not in groups.
            crate::sweep::HostBytes::of(&config, largest, 1.0, largest, false).total(),
            &format!("{} instances", crate::budget::human_count(largest)),
            "give smaller --instances",
        )
    }
}

/// GPU rates at one instance count.
#[derive(Debug, Clone, Serialize)]
pub struct GpuRow {
    pub instances: usize,
    /// The fastest kernel run's kernel time (timestamp queries where the adapter has them).
    pub kernel_s: f64,
    /// The fastest end-to-end run (without timestamp queries, as a sweep runs).
    pub end_to_end_s: f64,
    pub gpu_instance_steps_per_s: f64,
    pub end_to_end_instance_steps_per_s: f64,
    /// How many pairs of runs the row is the best (and the median ratio) of: `repeats`, or
    /// more for a short case. A pair is one run timing the kernel (timestamp queries) and
    /// one end to end as a sweep runs (without them), one right after the other.
    pub runs: u32,
    /// The median over the pairs of the kernel run's own wall time over its own kernel time:
    /// one run, so no drift of the machine between two runs (a shared machine's runs differ
    /// by 10-20 % from minute to minute), but the timestamp queries' own cost in it; so an
    /// upper bound for a sweep, which runs without them.
    pub end_to_end_over_kernel: f64,
    /// The median over the pairs of the end-to-end run's wall time (without timestamp
    /// queries, as a sweep runs) over the kernel run's kernel time: free of the instrument,
    /// but two runs, so the machine's drift between them shows in it where runs are long.
    pub end_to_end_over_kernel_paired: f64,
    pub kernel_flop_per_s: f64,
    /// Where the kernel run's host time beyond its kernel went, medians over the pairs (one
    /// run, so the phases add up exactly; see `EnsembleTiming`): before the first
    /// submission...
    pub host_setup_s: f64,
    /// ...between the first submission and the mapped results, less the kernel's own time
    /// (submitting, the driver's latency, the timestamp queries, mapping)...
    pub host_wait_beyond_kernel_s: f64,
    /// ...decoding and classifying...
    pub host_decode_s: f64,
    /// ...and the rest (the timestamps' read-back, the error scope, releasing the batch).
    pub host_finish_s: f64,
    /// The end-to-end run's wait from its first submission to its mapped results, less the
    /// pair's kernel time: the wait without the timestamp queries (two runs, so the
    /// machine's drift between them shows in it where runs are long).
    pub host_wait_beyond_kernel_untimed_s: f64,
}

/// One case (aero order and hinge).
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    pub case: String,
    pub kernel_flop_per_step: f64,
    pub gpu: Vec<GpuRow>,
    pub cpu_single_instance_steps_per_s: f64,
    pub cpu_rayon_instance_steps_per_s: f64,
    /// The CPU engine (`engine::CpuMirrorEngine`: the vector kernel) on
    /// all cores, the fastest of `repeats` runs (see `cpu_engine_rates`).
    pub cpu_engine_instance_steps_per_s: f64,
    /// Its fast-math variant (`engine::CpuFusedEngine`, `backend = "cpu-fast"`), timed in
    /// the same runs, alternating with it; None where this CPU has no fused step.
    pub cpu_engine_fused_instance_steps_per_s: Option<f64>,
    pub reference_instance_steps_per_s: f64,
    /// At the largest instance count.
    pub gpu_over_cpu_single: f64,
    pub gpu_over_cpu_rayon: f64,
    pub gpu_over_reference: f64,
    pub kernel_fraction_of_fma_peak: f64,
}

/// The whole benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub adapter: String,
    pub driver: String,
    pub cpu_threads: usize,
    /// The CPU engine's vector path (`engine::VectorPath::chosen`: "AVX-512", "AVX2 + FMA", ...).
    pub cpu_vector_path: String,
    pub kernel_time_from_timestamps: bool,
    /// Instance states and results mapped directly (unified memory) instead of staged.
    pub direct_mapping: bool,
    pub options: BenchOptions,
    /// The FMA probe's ceiling: the best of its entry points over the bench's spells.
    pub fma_probe_flop_per_s: f64,
    /// The chains per invocation of the entry point that set the ceiling.
    pub fma_probe_chains: u32,
    pub fma_probe: Vec<ProbeRow>,
    // The first-order free-play case, flat, for scripts:
    pub gpu_instance_steps_per_s: f64,
    pub cpu_single_instance_steps_per_s: f64,
    pub cpu_rayon_instance_steps_per_s: f64,
    pub cpu_engine_instance_steps_per_s: f64,
    pub cpu_engine_fused_instance_steps_per_s: Option<f64>,
    pub kernel_flop_per_step: f64,
    pub kernel_fraction_of_fma_peak: f64,
    /// Third-order over first-order kernel time per step: the fastest third-order run of
    /// `third_order_cost_ratio_pairs_s` over the fastest first-order one (see
    /// `cost_ratio_pairs`).
    pub third_order_cost_ratio: f64,
    /// Kernel seconds of each interleaved pair (first order, third order), in the order
    /// they ran.
    pub third_order_cost_ratio_pairs_s: Vec<[f64; 2]>,
    /// The instance count `third_order_cost_ratio` (and `lyapunov_cost_ratio`) was measured at.
    pub third_order_cost_ratio_instances: usize,
    /// The first-order kernel with the Lyapunov shadow (`lyapunov = true`) over the plain
    /// one, per step, measured as `third_order_cost_ratio`...
    pub lyapunov_cost_ratio: f64,
    /// ...from these pairs (plain, with the shadow).
    pub lyapunov_cost_ratio_pairs_s: Vec<[f64; 2]>,
    /// The workgroup size the cases ran with (see `workgroup_source`).
    pub workgroup_size: u32,
    /// The first-order kernel at each candidate workgroup size the adapter allows.
    pub workgroup_scan: Vec<WorkgroupRow>,
    /// Where `workgroup_size` came from (environment, an earlier bench's record, default).
    pub workgroup_source: String,
    /// The fastest of the scan, recorded for this adapter in `tuning_file`.
    pub best_workgroup_size: u32,
    /// The tuning file the scan was recorded in (none when disabled or homeless).
    pub tuning_file: Option<String>,
    /// Why the scan could not be recorded in the tuning file (the measurements stand).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tuning_error: Option<String>,
    pub cases: Vec<CaseResult>,
}

/// The first-order kernel rate at one workgroup size.
#[derive(Debug, Clone, Serialize)]
pub struct WorkgroupRow {
    pub workgroup_size: u32,
    pub instances: usize,
    pub steps: u64,
    pub gpu_instance_steps_per_s: f64,
}

/// Times the first-order free-play kernel at every candidate workgroup size the adapter
/// allows, on the largest instance count (and at most 1000 steps, so the scan stays short).
fn workgroup_scan(ctx: &GpuContext, opts: &BenchOptions, mut log: impl FnMut(&str)) -> Result<Vec<WorkgroupRow>> {
    let max = EnsembleEngine::max_workgroup_size(ctx);
    let blocks = case_blocks(1)?;
    let n = opts.largest_instances()?;
    let steps = opts.steps.min(1000);
    let inst = instances(n, blocks.len());
    let reducer = reducer_for(opts.dt_s, steps);
    let mut rows = Vec::new();
    for size in ENSEMBLE_WORKGROUP_CANDIDATES.into_iter().filter(|&s| s <= max) {
        let engine = EnsembleEngine::with_workgroup_size(ctx, size)?;
        let spec = kernel_spec(&blocks, &inst, reducer);
        engine.run(ctx, &ensemble_spec(&blocks, &inst[..inst.len().min(64)], reducer), |_, _| {})?; // compile
        let mut kernel_s = f64::INFINITY;
        for _ in 0..opts.repeats.max(1) {
            kernel_s = kernel_s.min(engine.run(ctx, &spec, |_, _| {})?.timing.kernel_s);
        }
        let rate = n as f64 * reducer.total_steps() as f64 / kernel_s;
        log(&format!(
            "  workgroup size {size}: kernel {rate:.3e} instance-steps/s ({n} instances x {} steps)",
            reducer.total_steps()
        ));
        rows.push(WorkgroupRow {
            workgroup_size: size,
            instances: n,
            steps: reducer.total_steps(),
            gpu_instance_steps_per_s: rate,
        });
    }
    Ok(rows)
}

/// The benchmark's coefficient blocks: the hot (spike1) wing with free-play, 32 airspeeds
/// across the flutter boundary, first- or third-order aero (also used by `benches/`).
pub fn case_blocks(order: u8) -> Result<Vec<RhsCoefficients<f64>>> {
    let mut c = crate::zoo::spike1_freeplay_wing(FreeplayLaw::Standard);
    c.aero.order = order;
    let m = Model::from_config(&c)?;
    (0..32).map(|k| RhsCoefficients::from_model(&m, 1880.0 + 7.0 * k as f64)).collect()
}

/// The benchmark's reduction of `steps` steps of `dt_s`: half transient, half record window,
/// a Poincare ring of 16 (also used by `benches/`).
pub fn reducer_for(dt_s: f64, steps: u64) -> ReducerOptions {
    let half_s = steps as f64 * dt_s * 0.5;
    ReducerOptions::from_durations(dt_s, half_s, half_s, 16)
}

/// The benchmark's ensemble: `inst` over `blocks` as a sweep runs it
/// (`EnsembleSpec::plain`; also used by `benches/`).
pub fn ensemble_spec<'a>(
    blocks: &'a [RhsCoefficients<f64>],
    inst: &'a [EnsembleInstance],
    reducer: ReducerOptions,
) -> EnsembleSpec<'a> {
    EnsembleSpec::plain(blocks, inst, reducer)
}

/// `ensemble_spec` with the kernel timed by timestamp queries (where the adapter has them).
pub fn kernel_spec<'a>(
    blocks: &'a [RhsCoefficients<f64>],
    inst: &'a [EnsembleInstance],
    reducer: ReducerOptions,
) -> EnsembleSpec<'a> {
    EnsembleSpec { kernel_timestamps: true, ..ensemble_spec(blocks, inst, reducer) }
}

/// `n` benchmark instances spread over `blocks` coefficient blocks.
pub fn instances(n: usize, blocks: usize) -> Vec<EnsembleInstance> {
    (0..n)
        .map(|i| EnsembleInstance {
            coefficient_index: (i % blocks) as u32,
            // Small deflections (near delta): every instance runs its whole length in both
            // cases, so the rates compare equal work (a diverged instance stops computing).
            x0: [0.0, 0.0, (1.0 + ((i / blocks) % 21) as f64) * 1e-4, 0.0, 0.0, 0.0],
            density_row: (i % blocks) as u32,
            trace_slot: None,
        })
        .collect()
}

/// One entry point of the FMA probe: its best rate over the probe's runs.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeRow {
    /// Independent FMA chains per invocation.
    pub chains: u32,
    pub flop_per_s: f64,
    /// Runs the rate is the best of (over all the bench's spells).
    pub runs: u32,
    /// Loop iterations per invocation, sized so one run lasts `PROBE_RUN_S`.
    pub iterations: u32,
}

/// Invocations of one probe run on a CPU adapter (a few per SIMD lane and thread)...
const PROBE_INVOCATIONS_CPU: u32 = 1 << 16;
/// ... and on a GPU: enough to fill a large one (an H100 holds about 270 000 resident
/// invocations) several times over.
const PROBE_INVOCATIONS_GPU: u32 = 1 << 20;
/// A probe run lasts at least this long (iterations double until it does): as short as the
/// shortest bench case's runs, so the probe gets as many chances at a quiet moment of a
/// shared machine as the kernel does.
const PROBE_RUN_S: f64 = 4e-3;
/// A full spell runs each entry point this long (at most `MAX_REPEATS` runs).
const PROBE_SPELL_S: f64 = 0.5;
/// Between the bench's measurements the best entry point runs this long, so the ceiling
/// is sampled across the whole bench and not only at its two ends.
const PROBE_TOUCH_S: f64 = 0.2;

/// The FMA probe (`shaders/fma_probe.wgsl`): every entry point's best rate over the spells
/// run so far, timed with timestamp queries where the adapter has them (as the kernel is),
/// otherwise by the host around submit and wait.
pub struct FmaProbe {
    invocations: u32,
    pipelines: Vec<wgpu::ComputePipeline>,
    sink: wgpu::Buffer,
    query: Option<wgpu::QuerySet>,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    rows: Vec<ProbeRow>,
}

impl FmaProbe {
    /// Builds the entry points' pipelines and runs a full spell of each.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = ctx.wgsl_module("fma_probe", FMA_PROBE_WGSL);
        let pipelines =
            FMA_PROBE_ENTRY_POINTS.iter().map(|(entry, _)| ctx.compute_pipeline(entry, None, &module, entry)).collect();
        let timestamps = device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let invocations = if ctx.adapter.get_info().device_type == wgpu::DeviceType::Cpu {
            PROBE_INVOCATIONS_CPU
        } else {
            PROBE_INVOCATIONS_GPU
        };
        let mut probe = FmaProbe {
            invocations,
            pipelines,
            sink: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sink"),
                size: u64::from(invocations) * 4,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            }),
            query: timestamps.then(|| {
                device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("fma_probe"),
                    ty: wgpu::QueryType::Timestamp,
                    count: 2,
                })
            }),
            resolve: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("fma_probe timestamps"),
                size: 16,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            readback: ctx.readback_buffer(16),
            rows: FMA_PROBE_ENTRY_POINTS
                .iter()
                .map(|&(_, chains)| ProbeRow { chains, flop_per_s: 0.0, runs: 0, iterations: 0 })
                .collect(),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("fma probe rejected: {e}")));
        }
        probe.full_spell(ctx)?;
        Ok(probe)
    }

    /// Runs every entry point for `PROBE_SPELL_S`.
    pub fn full_spell(&mut self, ctx: &GpuContext) -> Result<()> {
        for k in 0..self.rows.len() {
            self.spell(ctx, k, PROBE_SPELL_S)?;
        }
        Ok(())
    }

    /// Runs the best entry point so far for `PROBE_TOUCH_S`.
    pub fn touch(&mut self, ctx: &GpuContext) -> Result<()> {
        let best = (0..self.rows.len())
            .max_by(|&a, &b| self.rows[a].flop_per_s.total_cmp(&self.rows[b].flop_per_s))
            .expect("entry points");
        self.spell(ctx, best, PROBE_TOUCH_S)
    }

    /// The rows so far.
    pub fn rows(&self) -> &[ProbeRow] {
        &self.rows
    }

    /// The ceiling: the best entry point's best rate, and its chains per invocation.
    pub fn ceiling(&self) -> (f64, u32) {
        self.rows.iter().map(|r| (r.flop_per_s, r.chains)).fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
    }

    /// Runs entry point `k` for about `seconds`, keeping its best rate.
    fn spell(&mut self, ctx: &GpuContext, k: usize, seconds: f64) -> Result<()> {
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut iterations = self.rows[k].iterations;
        if iterations == 0 {
            // The first run also compiles (lavapipe compiles at the first dispatch), so the
            // length is calibrated on later ones.
            self.run(ctx, k, 1)?;
            iterations = 16;
            while self.run(ctx, k, iterations)? < PROBE_RUN_S && iterations < 1 << 24 {
                iterations *= 2;
            }
            self.rows[k].iterations = iterations;
        }
        let flop = f64::from(self.invocations)
            * f64::from(iterations)
            * f64::from(FMA_PROBE_UNROLL * self.rows[k].chains)
            * 2.0;
        let (mut runs, mut spent) = (0u32, 0.0);
        while spent < seconds && runs < MAX_REPEATS {
            let s = self.run(ctx, k, iterations)?;
            let row = &mut self.rows[k];
            row.flop_per_s = row.flop_per_s.max(flop / s);
            row.runs += 1;
            runs += 1;
            spent += s;
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("fma probe rejected: {e}")));
        }
        Ok(())
    }

    /// One run of entry point `k` for `iterations`, in seconds.
    fn run(&self, ctx: &GpuContext, k: usize, iterations: u32) -> Result<f64> {
        let device = &ctx.device;
        let (entry, _) = FMA_PROBE_ENTRY_POINTS[k];
        let pipeline = &self.pipelines[k];
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("probe"),
            contents: bytemuck::cast_slice(&[iterations, self.invocations, 0, 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(entry),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.sink.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: params.as_entire_binding() },
            ],
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(entry) });
        {
            let timestamp_writes = self.query.as_ref().map(|q| wgpu::ComputePassTimestampWrites {
                query_set: q,
                beginning_of_pass_write_index: Some(0),
                end_of_pass_write_index: Some(1),
            });
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(entry), timestamp_writes });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(self.invocations / FMA_PROBE_WORKGROUP_SIZE, 1, 1);
        }
        if let Some(q) = &self.query {
            enc.resolve_query_set(q, 0..2, &self.resolve, 0);
            enc.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, 16);
        }
        let t = Instant::now();
        let index = ctx.queue.submit([enc.finish()]);
        if self.query.is_none() {
            ctx.wait_for(Some(index))?;
            return Ok(t.elapsed().as_secs_f64());
        }
        let ts: Vec<u64> =
            ctx.map_read_all_after(Some(index), &[&self.readback], |v| bytemuck::pod_collect_to_vec(v[0]))?;
        Ok(ctx.timestamp_span_s(&ts))
    }
}

/// A GPU case shorter than this repeats until it has run this long (at most `MAX_REPEATS`).
const SHORT_CASE_S: f64 = 0.5;
const MAX_REPEATS: u32 = 50;

fn run_case(
    ctx: &GpuContext,
    engine: &EnsembleEngine,
    order: u8,
    opts: &BenchOptions,
    probe: &mut FmaProbe,
    mut log: impl FnMut(&str),
) -> Result<CaseResult> {
    let blocks = case_blocks(order)?;
    let reducer = reducer_for(opts.dt_s, opts.steps);
    let flop = if order == 3 { KERNEL_FLOP_PER_STEP_THIRD_ORDER } else { KERNEL_FLOP_PER_STEP_FIRST_ORDER };
    // Warm-up: each case runs its own pipeline variant, which wgpu builds on first use and
    // drivers compile lazily (lavapipe at the first dispatch); a one-time cost, not timed.
    let warm_inst = instances(64, blocks.len());
    engine.run(ctx, &ensemble_spec(&blocks, &warm_inst, reducer_for(opts.dt_s, 4)), |_, _| {})?;
    let mut gpu = Vec::new();
    for &n in &opts.instance_counts {
        let inst = instances(n, blocks.len());
        let (timed, untimed) = (kernel_spec(&blocks, &inst, reducer), ensemble_spec(&blocks, &inst, reducer));
        // The best of the repeats, for the kernel and end to end each: on a shared machine
        // the fastest run is the one least disturbed by other load. A short case repeats
        // until it has run for `SHORT_CASE_S` (a millisecond of scheduler noise is a tenth
        // of a 1000-instance run). Each repeat is a pair: a run timing the kernel with
        // timestamp queries, and a run as a sweep makes it, without them, timed end to end
        // (the instrument holds the results back; see `EnsembleSpec::kernel_timestamps`).
        // Which of the two goes first alternates, so neither always follows the other.
        let (mut kernel_s, mut end_to_end_s) = (f64::INFINITY, f64::INFINITY);
        let (mut paired, mut same_run) = (Vec::new(), Vec::new());
        let mut phases: [Vec<f64>; 5] = Default::default();
        let mut runs = opts.repeats.max(1);
        let mut k = 0;
        while k < runs {
            k += 1;
            let run = |spec: &EnsembleSpec<'_>| -> Result<(f64, EnsembleTiming)> {
                let t = Instant::now();
                let out = engine.run(ctx, spec, |_, _| {})?;
                let wall = t.elapsed().as_secs_f64();
                std::hint::black_box(&out.summaries);
                Ok((wall, out.timing))
            };
            let ((timed_wall, tk), (wall, tm)) = if k % 2 == 1 {
                let kernel = run(&timed)?;
                (kernel, run(&untimed)?)
            } else {
                let e2e = run(&untimed)?;
                (run(&timed)?, e2e)
            };
            let kernel = tk.kernel_s;
            end_to_end_s = end_to_end_s.min(wall);
            kernel_s = kernel_s.min(kernel);
            paired.push(wall / kernel);
            same_run.push(timed_wall / kernel);
            // What `run` could not time itself (releasing its buffers on return) counts as
            // finishing.
            let beyond = [
                tk.host_setup_s,
                tk.host_queue_s - kernel,
                tk.host_decode_s,
                tk.host_finish_s + (timed_wall - tk.wall_s),
                tm.host_queue_s - kernel,
            ];
            for (p, v) in phases.iter_mut().zip(beyond) {
                p.push(v);
            }
            if k == 1 {
                runs = runs.max(((SHORT_CASE_S / (wall + kernel)).ceil() as u32).min(MAX_REPEATS));
            }
        }
        let work = n as f64 * reducer.total_steps() as f64;
        let row = GpuRow {
            instances: n,
            kernel_s,
            end_to_end_s,
            gpu_instance_steps_per_s: work / kernel_s,
            end_to_end_instance_steps_per_s: work / end_to_end_s,
            end_to_end_over_kernel: median(&same_run),
            end_to_end_over_kernel_paired: median(&paired),
            runs,
            kernel_flop_per_s: work / kernel_s * flop,
            host_setup_s: median(&phases[0]),
            host_wait_beyond_kernel_s: median(&phases[1]),
            host_decode_s: median(&phases[2]),
            host_finish_s: median(&phases[3]),
            host_wait_beyond_kernel_untimed_s: median(&phases[4]),
        };
        log(&format!(
            "  order {order}, {n} instances: kernel {:.3e} instance-steps/s, end to end {:.3e} ({:.3}x kernel in the kernel run itself, {:.3}x without timestamps in the paired run; host beyond the kernel: setup {:.3} ms, wait {:.3} ms ({:.3} ms without timestamps), decode {:.3} ms, rest {:.3} ms)",
            row.gpu_instance_steps_per_s,
            row.end_to_end_instance_steps_per_s,
            row.end_to_end_over_kernel,
            row.end_to_end_over_kernel_paired,
            1e3 * row.host_setup_s,
            1e3 * row.host_wait_beyond_kernel_s,
            1e3 * row.host_wait_beyond_kernel_untimed_s,
            1e3 * row.host_decode_s,
            1e3 * row.host_finish_s
        ));
        gpu.push(row);
        probe.touch(ctx)?;
    }
    let cpu_blocks: Vec<RhsCoefficients<f32>> = blocks.iter().map(|b| b.cast::<f32>()).collect();
    let single = instances(opts.cpu_single_instances, blocks.len());
    let t = Instant::now();
    for i in &single {
        std::hint::black_box(rk4::simulate_instance_raw(
            &cpu_blocks[i.coefficient_index as usize],
            i.x0.map(|v| v as f32),
            &reducer,
            None,
        ));
    }
    let cpu_single = single.len() as f64 * reducer.total_steps() as f64 / t.elapsed().as_secs_f64();
    let many = instances(opts.cpu_rayon_instances, blocks.len());
    let t = Instant::now();
    many.par_iter().for_each(|i| {
        std::hint::black_box(rk4::simulate_instance_raw(
            &cpu_blocks[i.coefficient_index as usize],
            i.x0.map(|v| v as f32),
            &reducer,
            None,
        ));
    });
    let cpu_rayon = many.len() as f64 * reducer.total_steps() as f64 / t.elapsed().as_secs_f64();
    let (cpu_engine, cpu_fused) = cpu_engine_rates(&blocks, &reducer, opts)?;
    let refs = instances(opts.reference_instances, blocks.len());
    let t = Instant::now();
    for i in &refs {
        std::hint::black_box(run_reference(
            &blocks[i.coefficient_index as usize],
            i.x0,
            &reducer,
            &DopriOptions::default(),
            |_, _, _| {},
        )?);
    }
    let reference = refs.len() as f64 * reducer.total_steps() as f64 / t.elapsed().as_secs_f64();
    log(&format!("  order {order}: CPU mirror {cpu_single:.3e} (1 thread), {cpu_rayon:.3e} (all cores); CPU engine {cpu_engine:.3e} (all cores), its fused variant {}; f64 reference {reference:.3e} instance-steps/s", fused_rate(cpu_fused)));
    let top = gpu.last().map(|r| r.gpu_instance_steps_per_s).unwrap_or(f64::NAN);
    Ok(CaseResult {
        case: if order == 3 { "third_order_aero_freeplay".into() } else { "first_order_aero_freeplay".into() },
        kernel_flop_per_step: flop,
        gpu,
        cpu_single_instance_steps_per_s: cpu_single,
        cpu_rayon_instance_steps_per_s: cpu_rayon,
        cpu_engine_instance_steps_per_s: cpu_engine,
        cpu_engine_fused_instance_steps_per_s: cpu_fused,
        reference_instance_steps_per_s: reference,
        gpu_over_cpu_single: top / cpu_single,
        gpu_over_cpu_rayon: top / cpu_rayon,
        gpu_over_reference: top / reference,
        // Filled in by `run` once the probe's last spell is in.
        kernel_fraction_of_fma_peak: f64::NAN,
    })
}

/// The CPU engine's rates, exact and fused (where this CPU has the fused step): the
/// fastest of `repeats` whole runs of each through the `Engine` trait, as `--backend cpu`
/// and `cpu-fast` run a sweep, at the largest instance count, the two alternating.
fn cpu_engine_rates(
    blocks: &[RhsCoefficients<f64>],
    reducer: &ReducerOptions,
    opts: &BenchOptions,
) -> Result<(f64, Option<f64>)> {
    use crate::engine::{CpuFusedEngine, CpuMirrorEngine, Engine};
    let n = opts.largest_instances()?;
    let inst = instances(n, blocks.len());
    let spec = ensemble_spec(blocks, &inst, *reducer);
    let fused = crate::engine::VectorPath::chosen()?.fused_set().is_some();
    let (mut exact_s, mut fused_s) = (f64::INFINITY, f64::INFINITY);
    let time = |engine: &dyn Engine, best: &mut f64| -> Result<()> {
        let t = Instant::now();
        std::hint::black_box(engine.run(&spec, &mut |_, _| {})?);
        *best = best.min(t.elapsed().as_secs_f64());
        Ok(())
    };
    for _ in 0..opts.repeats {
        time(&CpuMirrorEngine, &mut exact_s)?;
        if fused {
            time(&CpuFusedEngine, &mut fused_s)?;
        }
    }
    let work = n as f64 * reducer.total_steps() as f64;
    Ok((work / exact_s, fused.then(|| work / fused_s)))
}

/// The cost-ratio runs stop at this many instances (enough to fill any adapter, and
/// short enough to repeat).
const COST_RATIO_MAX_INSTANCES: usize = 100_000;

/// At least this many cost-ratio pairs (or `repeats` if more).
const COST_RATIO_MIN_PAIRS: u32 = 7;

/// Kernel seconds of interleaved first-order and third-order runs on the same instances,
/// one pair after another. The ratio taken from them is the fastest of each over the
/// fastest of the other: a shared machine only ever slows a run, and its slow spells come
/// in bursts of about a second that can fall on one half of a pair (a single pair's ratio
/// read 2.2 to 3.4 in one run here), so the least disturbed run of each order is the
/// estimate, as for the rates in the table.
fn cost_ratio_pairs(
    ctx: &GpuContext,
    engine: &EnsembleEngine,
    n: usize,
    opts: &BenchOptions,
    [a, b]: [(&[RhsCoefficients<f64>], ReducerOptions); 2],
) -> Result<Vec<[f64; 2]>> {
    let inst = instances(n, a.0.len());
    let mut pairs = Vec::new();
    for _ in 0..opts.repeats.max(COST_RATIO_MIN_PAIRS) {
        let ta = engine.run(ctx, &kernel_spec(a.0, &inst, a.1), |_, _| {})?.timing.kernel_s;
        let tb = engine.run(ctx, &kernel_spec(b.0, &inst, b.1), |_, _| {})?.timing.kernel_s;
        pairs.push([ta, tb]);
    }
    Ok(pairs)
}

/// The fastest second run over the fastest first (see `cost_ratio_pairs`).
pub fn cost_ratio_of(pairs: &[[f64; 2]]) -> f64 {
    let best = |k: usize| pairs.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
    best(1) / best(0)
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs every measurement.
pub fn run(ctx: &GpuContext, opts: &BenchOptions, mut log: impl FnMut(&str)) -> Result<BenchReport> {
    opts.validate()?;
    let engine = EnsembleEngine::new(ctx)?;
    // The probe runs before, between and after the measurements and keeps each entry
    // point's best: a slow spell of a shared machine during some of them does not lower the
    // ceiling the kernel is compared with.
    let mut probe = FmaProbe::new(ctx)?;
    let mut first = run_case(ctx, &engine, 1, opts, &mut probe, &mut log)?;
    let mut third = run_case(ctx, &engine, 3, opts, &mut probe, &mut log)?;
    let scan = workgroup_scan(ctx, opts, &mut log)?;
    let rates: Vec<(u32, f64)> = scan.iter().map(|r| (r.workgroup_size, r.gpu_instance_steps_per_s)).collect();
    let best = crate::gpu::tuning::fastest(&rates).unwrap_or(engine.workgroup_size());
    // The measurements are kept whatever becomes of the tuning record.
    let (tuning_file, tuning_error) = match crate::gpu::tuning::tuning_path() {
        Some(path) if !scan.is_empty() => match crate::gpu::tuning::record(&path, &ctx.summary, &rates) {
            Ok(_) => {
                log(&format!("recorded workgroup size {best} for {} in {}", ctx.summary.name, path.display()));
                (Some(path.display().to_string()), None)
            }
            Err(e) => {
                log(&format!("warning: the workgroup size was not recorded: {e}"));
                (None, Some(e.to_string()))
            }
        },
        _ => (None, None),
    };
    // `auto`'s record: the engines' whole-run rates on the first-order case (the GPU's end
    // to end at the largest count, beside the CPU engine's there).
    if let (Some(path), Some(top)) = (crate::gpu::tuning::tuning_path(), first.gpu.last()) {
        let rates = crate::gpu::tuning::BackendRates {
            gpu_instance_steps_per_s: top.end_to_end_instance_steps_per_s,
            cpu_engine_instance_steps_per_s: first.cpu_engine_instance_steps_per_s,
            cpu_threads: rayon::current_num_threads(),
            measured_by: "bench".into(),
        };
        if let Err(e) = crate::gpu::tuning::record_backends(&path, &ctx.summary, rates) {
            log(&format!("warning: the backend rates were not recorded: {e}"));
        }
    }
    let ratio_instances = opts.largest_instances()?.min(COST_RATIO_MAX_INSTANCES);
    let reducer = reducer_for(opts.dt_s, opts.steps);
    let (first_blocks, third_blocks) = (case_blocks(1)?, case_blocks(3)?);
    let pairs =
        cost_ratio_pairs(ctx, &engine, ratio_instances, opts, [(&first_blocks, reducer), (&third_blocks, reducer)])?;
    let ratio = cost_ratio_of(&pairs);
    log(&format!("third order over first order, the fastest of {} interleaved runs of each at {ratio_instances} instances: {ratio:.2}x per step", pairs.len()));
    let lyapunov = ReducerOptions {
        lyapunov: Some(crate::analysis::LyapunovOptions::for_block(opts.dt_s, &first_blocks[0])),
        ..reducer
    };
    let lyapunov_pairs =
        cost_ratio_pairs(ctx, &engine, ratio_instances, opts, [(&first_blocks, reducer), (&first_blocks, lyapunov)])?;
    let lyapunov_ratio = cost_ratio_of(&lyapunov_pairs);
    log(&format!("the Lyapunov shadow, first order, the fastest of {} interleaved runs with and without it: {lyapunov_ratio:.2}x per step", lyapunov_pairs.len()));
    probe.full_spell(ctx)?;
    let (ceiling, probe_chains) = probe.ceiling();
    for r in probe.rows() {
        log(&format!(
            "FMA probe on {}, {} chains per invocation: {:.3e} FLOP/s (best of {} runs)",
            ctx.summary.name, r.chains, r.flop_per_s, r.runs
        ));
    }
    for c in [&mut first, &mut third] {
        c.kernel_fraction_of_fma_peak = c.gpu.last().map_or(f64::NAN, |r| r.kernel_flop_per_s) / ceiling;
    }
    Ok(BenchReport {
        adapter: ctx.summary.name.clone(),
        driver: format!("{} {}", ctx.summary.driver, ctx.summary.driver_info),
        cpu_threads: rayon::current_num_threads(),
        cpu_vector_path: crate::engine::VectorPath::chosen()?.name().into(),
        kernel_time_from_timestamps: ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY),
        direct_mapping: engine.direct_mapping(),
        options: opts.clone(),
        fma_probe_flop_per_s: ceiling,
        fma_probe_chains: probe_chains,
        fma_probe: probe.rows().to_vec(),
        gpu_instance_steps_per_s: first.gpu.last().unwrap().gpu_instance_steps_per_s,
        cpu_single_instance_steps_per_s: first.cpu_single_instance_steps_per_s,
        cpu_rayon_instance_steps_per_s: first.cpu_rayon_instance_steps_per_s,
        cpu_engine_instance_steps_per_s: first.cpu_engine_instance_steps_per_s,
        cpu_engine_fused_instance_steps_per_s: first.cpu_engine_fused_instance_steps_per_s,
        kernel_flop_per_step: first.kernel_flop_per_step,
        kernel_fraction_of_fma_peak: first.kernel_fraction_of_fma_peak,
        third_order_cost_ratio: ratio,
        third_order_cost_ratio_pairs_s: pairs,
        third_order_cost_ratio_instances: ratio_instances,
        lyapunov_cost_ratio: lyapunov_ratio,
        lyapunov_cost_ratio_pairs_s: lyapunov_pairs,
        workgroup_size: engine.workgroup_size(),
        workgroup_source: engine.workgroup_source().to_string(),
        workgroup_scan: scan,
        best_workgroup_size: best,
        tuning_file,
        tuning_error,
        cases: vec![first, third],
    })
}

/// A fused rate in words ("none" where this CPU has no fused step).
fn fused_rate(rate: Option<f64>) -> String {
    rate.map_or("none".into(), |r| format!("{r:.3e}"))
}

impl BenchReport {
    /// The markdown table of the report.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "Device: {} (driver {}), {} CPU threads (vector path {}); FMA probe {:.3e} FLOP/s ({}); kernel time from {}; end to end timed on runs without timestamp queries, as a sweep runs, each paired with a kernel run; states and results {}.\n\n",
            self.adapter,
            self.driver,
            self.cpu_threads,
            self.cpu_vector_path,
            self.fma_probe_flop_per_s,
            self.fma_probe.iter().map(|r| format!("{} chains {:.3e}", r.chains, r.flop_per_s)).collect::<Vec<_>>().join(", "),
            if self.kernel_time_from_timestamps { "timestamp queries" } else { "submit/wait wall time" },
            if self.direct_mapping { "mapped directly (unified memory)" } else { "through staging copies" }
        );
        s += "| case | instances | pairs of runs | GPU kernel (inst-steps/s) | GPU end to end | end-to-end / kernel (one run) | same, without timestamps (paired runs) | kernel FLOP/s | fraction of FMA peak |\n|---|---|---|---|---|---|---|---|---|\n";
        for c in &self.cases {
            for r in &c.gpu {
                s += &format!(
                    "| {} | {} | {} | {:.3e} | {:.3e} | {:.3} | {:.3} | {:.3e} | {:.3} |\n",
                    c.case,
                    r.instances,
                    r.runs,
                    r.gpu_instance_steps_per_s,
                    r.end_to_end_instance_steps_per_s,
                    r.end_to_end_over_kernel,
                    r.end_to_end_over_kernel_paired,
                    r.kernel_flop_per_s,
                    r.kernel_flop_per_s / self.fma_probe_flop_per_s
                );
            }
        }
        s += "\nHost time of the kernel run beyond its kernel (medians over the pairs, ms): before the first submission, between it and the mapped results less the kernel (with the timestamp queries), decoding and classifying, the rest; and the end-to-end run's wait less the pair's kernel (without them).\n\n| case | instances | setup | wait beyond the kernel | decode | rest | wait, without timestamps |\n|---|---|---|---|---|---|---|\n";
        for c in &self.cases {
            for r in &c.gpu {
                s += &format!(
                    "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
                    c.case,
                    r.instances,
                    1e3 * r.host_setup_s,
                    1e3 * r.host_wait_beyond_kernel_s,
                    1e3 * r.host_decode_s,
                    1e3 * r.host_finish_s,
                    1e3 * r.host_wait_beyond_kernel_untimed_s
                );
            }
        }
        s += "\n| case | CPU mirror 1 thread | CPU mirror all cores | CPU engine all cores | CPU engine, fused | f64 reference | GPU / CPU 1 thread | GPU / CPU all cores | GPU / reference |\n|---|---|---|---|---|---|---|---|---|\n";
        for c in &self.cases {
            s += &format!(
                "| {} | {:.3e} | {:.3e} | {:.3e} | {} | {:.3e} | {:.1} | {:.1} | {:.1} |\n",
                c.case,
                c.cpu_single_instance_steps_per_s,
                c.cpu_rayon_instance_steps_per_s,
                c.cpu_engine_instance_steps_per_s,
                fused_rate(c.cpu_engine_fused_instance_steps_per_s),
                c.reference_instance_steps_per_s,
                c.gpu_over_cpu_single,
                c.gpu_over_cpu_rayon,
                c.gpu_over_reference
            );
        }
        s += &format!(
            "\nThird-order aero costs {:.2}x first-order per step (kernel time; the fastest of {} interleaved runs of each, at {} instances; the pairs' own ratios {:.2}-{:.2}).\n",
            self.third_order_cost_ratio,
            self.third_order_cost_ratio_pairs_s.len(),
            self.third_order_cost_ratio_instances,
            self.third_order_cost_ratio_pairs_s.iter().map(|p| p[1] / p[0]).fold(f64::INFINITY, f64::min),
            self.third_order_cost_ratio_pairs_s.iter().map(|p| p[1] / p[0]).fold(f64::NEG_INFINITY, f64::max),
        );
        s += &format!(
            "\nThe Lyapunov exponent (`lyapunov = true`) costs {:.2}x the plain first-order kernel per step (measured alike; the pairs' own ratios {:.2}-{:.2}).\n",
            self.lyapunov_cost_ratio,
            self.lyapunov_cost_ratio_pairs_s.iter().map(|p| p[1] / p[0]).fold(f64::INFINITY, f64::min),
            self.lyapunov_cost_ratio_pairs_s.iter().map(|p| p[1] / p[0]).fold(f64::NEG_INFINITY, f64::max),
        );
        s += &format!("\nWorkgroup size (first-order kernel; the cases above ran with {}, {}):\n\n| workgroup size | instances x steps | GPU kernel (inst-steps/s) |\n|---|---|---|\n", self.workgroup_size, self.workgroup_source);
        for r in &self.workgroup_scan {
            s += &format!(
                "| {} | {} x {} | {:.3e} |\n",
                r.workgroup_size, r.instances, r.steps, r.gpu_instance_steps_per_s
            );
        }
        s += &match &self.tuning_file {
            Some(f) => format!(
                "\nFastest here: {}; recorded for this adapter in {f}, which later runs on it use (WINGSWEEP_WORKGROUP_SIZE={} sets it by hand).\n",
                self.best_workgroup_size, self.best_workgroup_size
            ),
            None => {
                format!("\nFastest here: {} (no tuning file; set WINGSWEEP_WORKGROUP_SIZE={} to use it).\n", self.best_workgroup_size, self.best_workgroup_size)
            }
        };
        s
    }
}
