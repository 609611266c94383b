//! Benchmarks, measured in one run on the same work: the GPU kernel alone (timestamp
//! queries where the adapter has them), the whole ensemble end to end, the CPU f32 mirror
//! on one thread and on all cores, and the f64 Dormand-Prince reference; for first-order
//! aero with free-play and for third-order aero with free-play; over instance counts. An
//! FMA-chain probe measures the adapter's attainable f32 rate so the kernel's rate can be
//! stated as a fraction of it (`probe`). This file measures; `report` holds what was
//! measured and draws `bench.md` from it.

mod options;
mod probe;
mod report;

use std::time::Instant;

use rayon::prelude::*;

use crate::analysis::ReducerOptions;
use crate::config::FreeplayLaw;
use crate::error::Result;
use crate::gpu::ensemble::{EnsembleEngine, EnsembleInstance, EnsembleSpec, EnsembleTiming, GpuRunOptions};
use crate::gpu::shaders::ENSEMBLE_WORKGROUP_CANDIDATES;
use crate::gpu::GpuContext;
use crate::model::rhs::RhsCoefficients;
use crate::model::Model;
use crate::reference::{rk4, run_reference, DopriOptions};

pub use options::{BenchOptions, MAX_REPEATS};
pub use probe::{FmaProbe, ProbeRow};
use report::fused_rate;
pub use report::{BenchReport, CaseResult, GpuRow, WorkgroupRow};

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
        let spec = ensemble_spec(&blocks, &inst, reducer);
        let warm = ensemble_spec(&blocks, &inst[..inst.len().min(64)], reducer);
        engine.run(ctx, &warm, STEPS_PER_DISPATCH, &UNTIMED, |_, _| {})?; // compile
        let mut kernel_s = f64::INFINITY;
        for _ in 0..opts.repeats.max(1) {
            kernel_s = kernel_s.min(engine.run(ctx, &spec, STEPS_PER_DISPATCH, &TIMED, |_, _| {})?.timing.kernel_s);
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
    let m = Model::from_config(&c.spec()?);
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

/// The bench's runs of the kernel alone: timed by timestamp queries (where the adapter has
/// them)...
const TIMED: GpuRunOptions<'static> =
    GpuRunOptions { max_batch_instances: None, kernel_timestamps: true, keep_states: false, resume: None };
/// ... and end to end, as a sweep runs (the instrument holds the results back; see
/// `GpuRunOptions::kernel_timestamps`).
const UNTIMED: GpuRunOptions<'static> =
    GpuRunOptions { max_batch_instances: None, kernel_timestamps: false, keep_states: false, resume: None };
/// The steps per dispatch of every bench run (a sweep's default).
const STEPS_PER_DISPATCH: u32 = crate::gpu::ensemble::DEFAULT_STEPS_PER_DISPATCH;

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

/// A GPU case shorter than this repeats until it has run this long (at most `MAX_REPEATS`).
const SHORT_CASE_S: f64 = 0.5;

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
    engine.run(
        ctx,
        &ensemble_spec(&blocks, &warm_inst, reducer_for(opts.dt_s, 4)),
        STEPS_PER_DISPATCH,
        &UNTIMED,
        |_, _| {},
    )?;
    let mut gpu = Vec::new();
    for &n in &opts.instance_counts {
        let inst = instances(n, blocks.len());
        let spec = ensemble_spec(&blocks, &inst, reducer);
        // The best of the repeats, for the kernel and end to end each: on a shared machine
        // the fastest run is the one least disturbed by other load. A short case repeats
        // until it has run for `SHORT_CASE_S` (a millisecond of scheduler noise is a tenth
        // of a 1000-instance run). Each repeat is a pair: a run timing the kernel with
        // timestamp queries, and a run as a sweep makes it, without them, timed end to end
        // (the instrument holds the results back; see `GpuRunOptions::kernel_timestamps`).
        // Which of the two goes first alternates, so neither always follows the other.
        let (mut kernel_s, mut end_to_end_s) = (f64::INFINITY, f64::INFINITY);
        let (mut paired, mut same_run) = (Vec::new(), Vec::new());
        let mut phases: [Vec<f64>; 5] = Default::default();
        let mut runs = opts.repeats.max(1);
        let mut k = 0;
        while k < runs {
            k += 1;
            let run = |gpu: &GpuRunOptions<'_>| -> Result<(f64, EnsembleTiming)> {
                let t = Instant::now();
                let out = engine.run(ctx, &spec, STEPS_PER_DISPATCH, gpu, |_, _| {})?;
                let wall = t.elapsed().as_secs_f64();
                std::hint::black_box(&out.summaries);
                Ok((wall, out.timing))
            };
            let ((timed_wall, tk), (wall, tm)) = if k % 2 == 1 {
                let kernel = run(&TIMED)?;
                (kernel, run(&UNTIMED)?)
            } else {
                let e2e = run(&UNTIMED)?;
                (run(&TIMED)?, e2e)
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
        let ta =
            engine.run(ctx, &ensemble_spec(a.0, &inst, a.1), STEPS_PER_DISPATCH, &TIMED, |_, _| {})?.timing.kernel_s;
        let tb =
            engine.run(ctx, &ensemble_spec(b.0, &inst, b.1), STEPS_PER_DISPATCH, &TIMED, |_, _| {})?.timing.kernel_s;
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
