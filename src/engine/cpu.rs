//! The CPU f32 mirror as an engine: every instance marched in f32 in the shader's
//! operation order, on all cores (rayon over blocks), with the same reduction, density and
//! traces as the GPU engine. Blocks of `lanes::LANES` instances go through the vector
//! kernel (`lanes`, bit-identical to the scalar `reference::rk4` mirror), the traced
//! instances through the scalar mirror one by one. It serves `--backend cpu`, the fallback
//! without an adapter, settling, the verification's engine side, and the checks of the
//! shader against it.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;

use super::lanes::{self, Arithmetic, VectorPath, LANES};
use super::subnormals::FlushSubnormals;
use super::{BatchPlan, Engine, EnsembleInstance, EnsembleOutput, EnsembleSpec, EnsembleTiming, TraceSample};
use crate::analysis::{ClassifyThresholds, Events, RawSummary, Reducer, ReducerOptions, TrajectorySummary};
use crate::error::Result;
use crate::model::rhs::{AeroOrder, HingeLawKind, RhsCoefficients};
use crate::reference::rk4;

/// The f32 RK4 mirror of the kernel on the CPU's cores.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuMirrorEngine;

/// The CPU engine's `fast-math` variant (`backend = "cpu-fast"`): the same, but each
/// multiply-add of the vector blocks' RK4 step is fused (`lanes::Arithmetic::Fused`), so
/// it is not the mirror to the bit. The traced instances still go through the scalar
/// mirror. On a vector path without the fused step (`lanes::VectorPath::fused_set`: a CPU
/// with neither AVX-512 nor AVX2 with FMA, or `WINGSWEEP_CPU_PATH` below them) it runs
/// exact.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuFusedEngine;

/// The density row geometry in f32, as the shader computes it: (beta lo, bins per rad, bins).
#[derive(Debug, Clone, Copy)]
struct DensityRow {
    lo: f32,
    scale: f32,
    bins: usize,
}

/// One instance's results: raw accumulators, density counts (its non-zero bins only: a
/// million instances' full rows would take gigabytes), trace and final state.
type Marched = (RawSummary, Vec<(u32, u32)>, Option<Vec<TraceSample>>, [f32; 6]);

/// One instance's results, classified: summary, raw accumulators (only where the spec
/// keeps them), density counts, trace and final state.
struct Done {
    summary: TrajectorySummary,
    raw: Option<RawSummary>,
    counts: Vec<(u32, u32)>,
    trace: Option<Vec<TraceSample>>,
    last: [f32; 6],
}

impl Done {
    fn new((raw, counts, trace, last): Marched, th: &ClassifyThresholds, keep_raw: bool) -> Self {
        let kept = keep_raw.then(|| raw.clone());
        Done { summary: raw.classify(th), raw: kept, counts, trace, last }
    }
}

/// Whether the tasks hold the instances in order, each a vector block of `LANES` but the
/// last (one hinge law and aero order, nothing traced: a sweep's usual case).
fn in_instance_order(tasks: &[Task], total: usize) -> bool {
    let mut next = 0;
    let ordered = tasks.iter().enumerate().all(|(t, task)| match task {
        Task::Lanes(_, chunk) => {
            let full = chunk.len() == LANES || t + 1 == tasks.len();
            let consecutive = chunk.iter().all(|&i| {
                next += 1;
                i == next - 1
            });
            full && consecutive
        }
        Task::Scalar(_) => false,
    });
    ordered && next == total
}

/// A task marched, each of its instances' results handed to the sink.
type MarchTask<'a> = dyn Fn(&Task, &mut dyn FnMut(usize, Done)) + Sync + 'a;

/// What `in_place` keeps of a result besides its summary and state: instance, raw
/// accumulators (where the spec keeps them) and density counts.
type Rest = (usize, Option<RawSummary>, Vec<(u32, u32)>);

/// The tasks (in the instances' order: `in_instance_order`) marched, each writing its
/// instances' summaries and final states straight into their places in the output (each
/// summary is moved once, and no core waits for a serial gather).
fn in_place(spec: &EnsembleSpec<'_>, tasks: &[Task], march_task: &MarchTask<'_>, trace_slots: usize) -> EnsembleOutput {
    let n = spec.instances.len();
    let mut summaries: Vec<TrajectorySummary> = Vec::with_capacity(n);
    let mut states: Vec<[f32; 6]> = Vec::with_capacity(n);
    // The rest of each result (raw accumulators, density counts), where there is any.
    let rest: Vec<Vec<Rest>> = summaries.spare_capacity_mut()[..n]
        .par_chunks_mut(LANES)
        .zip(states.spare_capacity_mut()[..n].par_chunks_mut(LANES))
        .zip(tasks.par_iter())
        .map(|((summary_slots, state_slots), task)| {
            let mut rest = Vec::new();
            let mut k = 0;
            march_task(task, &mut |i, Done { summary, raw, counts, last, .. }| {
                summary_slots[k].write(summary);
                state_slots[k].write(last);
                k += 1;
                if raw.is_some() || !counts.is_empty() {
                    rest.push((i, raw, counts));
                }
            });
            assert_eq!(k, summary_slots.len(), "a task writes each of its slots once");
            rest
        })
        .collect();
    // SAFETY: the tasks hold the instances 0..n in order, `LANES` each but the last
    // (`in_instance_order`), so there are as many chunks as tasks, the zip pairs each
    // chunk with its task and leaves none out, and each task wrote every one of its slots
    // (asserted; a panic in a task never gets here).
    unsafe {
        summaries.set_len(n);
        states.set_len(n);
    }
    let mut out = empty_output(spec, trace_slots);
    let bins = spec.density.map_or(0, |d| d.beta_bins as usize);
    for (i, raw, counts) in rest.into_iter().flatten() {
        if let Some(density) = out.density.as_mut() {
            add_counts(density, bins, &spec.instances[i], &counts);
        }
        out.raw.extend(raw);
    }
    out.summaries = summaries;
    out.final_states = states;
    out
}

/// An instance's density counts into its row.
fn add_counts(density: &mut [u32], bins: usize, inst: &EnsembleInstance, counts: &[(u32, u32)]) {
    let row = &mut density[inst.density_row as usize * bins..][..bins];
    for &(b, c) in counts {
        row[b as usize] += c;
    }
}

/// The tasks' results, each in its instance's place.
fn placed(per_task: Vec<Vec<(usize, Done)>>, total: usize) -> Vec<Done> {
    let mut slots: Vec<Option<Done>> = (0..total).map(|_| None).collect();
    for (i, d) in per_task.into_iter().flatten() {
        slots[i] = Some(d);
    }
    slots.into_iter().map(|d| d.expect("every instance is in one task")).collect()
}

/// The non-zero bins of a density row, as (bin, count).
fn nonzero(counts: &[u32]) -> Vec<(u32, u32)> {
    counts.iter().enumerate().filter(|c| *c.1 > 0).map(|(b, &c)| (b as u32, c)).collect()
}

fn march_one(
    inst: &EnsembleInstance,
    block: &RhsCoefficients<f32>,
    r: &ReducerOptions,
    row: Option<DensityRow>,
    trace_every: u64,
) -> Marched {
    let bins = row.map_or(0, |d| d.bins);
    let mut counts = vec![0u32; bins];
    let x0 = inst.x0.map(|v| v as f32);
    let density = row.map(|d| (d.lo, d.scale));
    if inst.trace_slot.is_none() {
        let density = density.map(|(lo, scale)| (lo, scale, counts.as_mut_slice()));
        let (last, raw) = rk4::simulate_instance_raw(block, x0, r, density);
        return (raw, nonzero(&counts), None, last);
    }
    let mut trace = vec![(0.0, x0)];
    let mut reducer = Reducer::<f32>::new(r, &x0);
    if let Some((lo, scale)) = density {
        reducer = reducer.with_density((lo, scale, &mut counts));
    }
    let (last, lyapunov) = rk4::march_reduced(block, x0, r, &mut reducer, |n, x| {
        if n % trace_every == 0 {
            trace.push((n as f64 * r.dt_s, *x));
        }
    });
    let mut raw = reducer.finish_raw();
    raw.lyapunov = lyapunov;
    (raw, nonzero(&counts), Some(trace), last)
}

impl Engine for CpuMirrorEngine {
    fn march(&self, spec: &EnsembleSpec<'_>, progress: &mut (dyn FnMut(f64, f64) + Send)) -> Result<EnsembleOutput> {
        run_on_cores(spec, progress, VectorPath::chosen()?, Arithmetic::Exact)
    }
}

impl Engine for CpuFusedEngine {
    fn march(&self, spec: &EnsembleSpec<'_>, progress: &mut (dyn FnMut(f64, f64) + Send)) -> Result<EnsembleOutput> {
        run_on_cores(spec, progress, VectorPath::chosen()?, Arithmetic::Fused)
    }
}

/// The CPU engine on a vector path of this CPU's choosing by its caller, not
/// `VectorPath::chosen`: to run, test and measure a narrower path than the widest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CpuEngineOn {
    path: VectorPath,
    arithmetic: Arithmetic,
}

impl CpuEngineOn {
    /// The engine with `arithmetic` on `path`, if this CPU has it.
    pub fn new(path: VectorPath, arithmetic: Arithmetic) -> Result<Self> {
        Ok(CpuEngineOn { path: path.require()?, arithmetic })
    }
}

impl Engine for CpuEngineOn {
    fn march(&self, spec: &EnsembleSpec<'_>, progress: &mut (dyn FnMut(f64, f64) + Send)) -> Result<EnsembleOutput> {
        run_on_cores(spec, progress, self.path, self.arithmetic)
    }
}

/// Every CPU engine's run: rayon over the tasks, the vector blocks with `arithmetic` on
/// `path` (one of this CPU's).
fn run_on_cores(
    spec: &EnsembleSpec<'_>,
    progress: &mut (dyn FnMut(f64, f64) + Send),
    path: VectorPath,
    arithmetic: Arithmetic,
) -> Result<EnsembleOutput> {
    let start = Instant::now();
    // The same checks as every engine's; the mirror needs no batches.
    let plan = BatchPlan::new(spec, spec.instances.len())?;
    let r = spec.reducer;
    let row = spec.density.map(|d| DensityRow {
        lo: d.beta_lo_rad as f32,
        scale: (f64::from(d.beta_bins) / (d.beta_hi_rad - d.beta_lo_rad)) as f32,
        bins: d.beta_bins as usize,
    });
    let blocks: Vec<RhsCoefficients<f32>> = spec.coefficients.iter().map(|c| c.cast::<f32>()).collect();
    let per_instance = r.total_steps() as f64;
    let total = spec.instances.len();
    let done = AtomicUsize::new(0);
    let progress = Mutex::new(progress);
    let trace_every = u64::from(spec.trace_every.max(1));
    let tasks = tasks(spec);
    let th = r.thresholds;
    // One task marched on its core, each of its instances' results classified there and
    // handed to `sink`, the progress reported.
    let march_task = |task: &Task, sink: &mut dyn FnMut(usize, Done)| {
        let flush = FlushSubnormals::new();
        let finish = |m: Marched| Done::new(m, &th, spec.keep_raw);
        let marched = match task {
            Task::Lanes(kind, chunk) => {
                march_lanes(*kind, chunk, spec, &blocks, row, (path, arithmetic), &mut |i, m| sink(i, finish(m)));
                chunk.len()
            }
            &Task::Scalar(i) => {
                let inst = &spec.instances[i];
                sink(i, finish(march_one(inst, &blocks[inst.coefficient_index as usize], &r, row, trace_every)));
                1
            }
        };
        drop(flush);
        let before = done.fetch_add(marched, Ordering::Relaxed);
        let k = before + marched;
        if k / 64 > before / 64 || k == total {
            if let Ok(mut p) = progress.lock() {
                (*p)(k as f64 * per_instance, total as f64 * per_instance);
            }
        }
    };
    let slots = plan.trace_slots() as usize;
    let mut out = if in_instance_order(&tasks, total) {
        in_place(spec, &tasks, &march_task, slots)
    } else {
        // One vector per task (an indexed collect), then each result put in its place.
        let per_task: Vec<Vec<(usize, Done)>> = tasks
            .par_iter()
            .map(|task| {
                let mut v = Vec::new();
                march_task(task, &mut |i, d| v.push((i, d)));
                v
            })
            .collect();
        gather(spec, placed(per_task, total).into_iter(), slots)
    };
    let wall = start.elapsed().as_secs_f64();
    out.timing = EnsembleTiming {
        wall_s: wall,
        kernel_s: wall,
        kernel_time_from_timestamps: false,
        batches: 1,
        dispatches: 0,
        instance_steps: total as f64 * per_instance,
        ..Default::default()
    };
    Ok(out)
}

/// A piece of work: up to `LANES` instances of one hinge law and aero order through the
/// vector kernel, or one (traced) instance through the scalar mirror.
enum Task {
    Lanes(HingeLawKind, Vec<usize>),
    Scalar(usize),
}

/// The instances cut into tasks: the untraced ones in blocks of `LANES` per hinge law and
/// aero order, in their order; the traced ones one by one.
fn tasks(spec: &EnsembleSpec<'_>) -> Vec<Task> {
    let mut by_law: std::collections::BTreeMap<(HingeLawKind, AeroOrder), Vec<usize>> = Default::default();
    let mut tasks = Vec::new();
    for (i, inst) in spec.instances.iter().enumerate() {
        let c = &spec.coefficients[inst.coefficient_index as usize];
        if inst.trace_slot.is_none() {
            by_law.entry((c.hinge.kind, c.aero_order)).or_default().push(i);
        } else {
            tasks.push(Task::Scalar(i));
        }
    }
    for ((kind, _), all) in by_law {
        tasks.extend(all.chunks(LANES).map(|c| Task::Lanes(kind, c.to_vec())));
    }
    tasks
}

/// The instances `chunk` (at most `LANES`, all of hinge law `kind` and one aero order) through the vector
/// kernel, each one's results to `sink`; a short chunk fills its spare lanes with
/// its last instance, whose copies are dropped.
fn march_lanes(
    kind: HingeLawKind,
    chunk: &[usize],
    spec: &EnsembleSpec<'_>,
    blocks: &[RhsCoefficients<f32>],
    row: Option<DensityRow>,
    (path, arithmetic): (VectorPath, Arithmetic),
    sink: &mut dyn FnMut(usize, Marched),
) {
    let at = |l: usize| &spec.instances[chunk[l.min(chunk.len() - 1)]];
    let lane_blocks: [&RhsCoefficients<f32>; LANES] =
        std::array::from_fn(|l| &blocks[at(l).coefficient_index as usize]);
    let x0: [[f32; 6]; LANES] = std::array::from_fn(|l| at(l).x0.map(|v| v as f32));
    let bins = row.map_or(0, |d| d.bins);
    let mut counts: Vec<Vec<u32>> = (0..LANES).map(|_| vec![0u32; bins]).collect();
    let events = counts
        .iter_mut()
        .map(|c| {
            let e = Events::new(&spec.reducer);
            match row {
                Some(d) => e.with_density((d.lo, d.scale, c.as_mut_slice())),
                None => e,
            }
        })
        .collect();
    let results = lanes::march(kind, &lane_blocks, &x0, &spec.reducer, events, path, arithmetic);
    for ((&i, (raw, last)), c) in chunk.iter().zip(results).zip(counts) {
        sink(i, (raw, nonzero(&c), None, last));
    }
}

/// The instances' classified results, in their order, into the output: density rows
/// summed, traces by slot (`trace_slots` of them, as the GPU engine returns them; a slot no
/// instance uses stays empty).
fn gather(spec: &EnsembleSpec<'_>, marched: impl Iterator<Item = Done>, trace_slots: usize) -> EnsembleOutput {
    let bins = spec.density.map_or(0, |d| d.beta_bins as usize);
    let mut out = empty_output(spec, trace_slots);
    out.summaries.reserve(spec.instances.len());
    out.final_states.reserve(spec.instances.len());
    for (inst, Done { summary, raw, counts, trace, last }) in spec.instances.iter().zip(marched) {
        if let Some(d) = out.density.as_mut() {
            add_counts(d, bins, inst, &counts);
        }
        if let (Some(slot), Some(t)) = (inst.trace_slot, trace) {
            out.traces[slot as usize] = t;
        }
        out.raw.extend(raw);
        out.summaries.push(summary);
        out.final_states.push(last);
    }
    out
}

/// An output with no instance in it yet: the density's rows zero, `trace_slots` empty
/// traces.
fn empty_output(spec: &EnsembleSpec<'_>, trace_slots: usize) -> EnsembleOutput {
    EnsembleOutput {
        summaries: Vec::new(),
        raw: Vec::new(),
        final_states: Vec::new(),
        kept: None,
        density: spec.density.map(|d| vec![0u32; d.rows as usize * d.beta_bins as usize]),
        traces: vec![Vec::new(); trace_slots],
        timing: EnsembleTiming::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::rest::{self, RestCertificate};
    use crate::config::WingConfig;
    use crate::engine::subnormals::subnormals_survive;
    use crate::engine::DensitySpec;
    use crate::model::Model;

    /// A sweep's usual run (one law, nothing traced: results written in place) and the
    /// same with a traced instance after it (each result put in its place) give every
    /// instance its own scalar-mirror result: summary, raw accumulators, final state and
    /// density counts.
    #[test]
    fn results_written_in_place_and_placed_are_each_instance_s_own() {
        let m = Model::from_config(
            &crate::zoo::scaled_hot_freeplay_wing(crate::config::FreeplayLaw::Standard).spec().unwrap(),
        );
        let blocks: Vec<_> = [1880.0, 1950.0, 2050.0].map(|u| RhsCoefficients::from_model(&m, u).unwrap()).into();
        let r = ReducerOptions::from_durations(1e-4, 0.05, 0.1, 8);
        // 2 full blocks and a part one; instance i in density row i % 2.
        let plain: Vec<EnsembleInstance> = (0..2 * LANES + 5)
            .map(|i| EnsembleInstance {
                coefficient_index: (i % 3) as u32,
                x0: [0.0, 0.0, 0.004 * (1 + i % 11) as f64, 0.0, 0.0, 0.0],
                density_row: (i % 2) as u32,
                trace_slot: None,
            })
            .collect();
        let mut traced = plain.clone();
        traced.push(EnsembleInstance { trace_slot: Some(0), density_row: 2, ..plain[0] });
        let density = DensitySpec { rows: 3, beta_bins: 32, beta_lo_rad: -0.05, beta_hi_rad: 0.05 };
        for (inst, in_order) in [(&plain, true), (&traced, false)] {
            let spec = EnsembleSpec { density: Some(density), keep_raw: true, ..EnsembleSpec::plain(&blocks, inst, r) };
            assert_eq!(in_instance_order(&tasks(&spec), inst.len()), in_order);
            let out = CpuMirrorEngine.run(&spec, &mut |_, _| {}).unwrap();
            let (lo, scale) = (-0.05f32, (32.0 / 0.1) as f32);
            let mut want_density = vec![0u32; 3 * 32];
            for (i, x) in inst.iter().enumerate() {
                let block = blocks[x.coefficient_index as usize].cast::<f32>();
                let mut counts = vec![0u32; 32];
                let (last, raw) =
                    rk4::simulate_instance_raw(&block, x.x0.map(|v| v as f32), &r, Some((lo, scale, &mut counts)));
                for (d, c) in want_density[x.density_row as usize * 32..][..32].iter_mut().zip(counts) {
                    *d += c;
                }
                assert_eq!(format!("{:?}", out.raw[i]), format!("{raw:?}"), "instance {i} raw");
                // The engine's class is confirmed against the rest certificate, as `run` does.
                let mut summary = raw.classify(&r.thresholds);
                let certificate = RestCertificate::of_block(&blocks[x.coefficient_index as usize], &r.thresholds);
                rest::confirm(&mut summary, &certificate, &last.map(f64::from), &r.thresholds);
                assert_eq!(format!("{:?}", out.summaries[i]), format!("{summary:?}"), "instance {i}");
                assert_eq!(out.final_states[i].map(f32::to_bits), last.map(f32::to_bits), "instance {i}");
            }
            assert_eq!(out.density.as_deref(), Some(&want_density[..]));
            assert_eq!(
                (out.summaries.len(), out.raw.len(), out.final_states.len()),
                (inst.len(), inst.len(), inst.len())
            );
        }
    }

    /// The default wing far below its flutter speed decays by about 5/s, past the smallest
    /// normal f32 (1.2e-38) after about 17 s. In IEEE arithmetic its f32 state then sticks
    /// at subnormal values (a step of `x + dt k x` rounds back to `x`), each step some
    /// hundred times slower. Both CPU engines flush subnormals to zero: every final state
    /// is zero or normal, the scalar mirror (the traced instance) and the vector blocks
    /// still agree to the bit, and the rayon threads get IEEE arithmetic back afterwards.
    #[test]
    fn a_decay_past_the_smallest_normal_f32_ends_at_zero_and_the_paths_agree() {
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let blocks = vec![RhsCoefficients::from_model(&m, 1000.0).unwrap()];
        let r = ReducerOptions::from_durations(1e-4, 28.0, 2.0, 16);
        let x0 = |i: usize| [0.0, 0.0, 0.01 * (1 + i % LANES) as f64, 0.0, 0.0, 0.0];
        // One block of lanes, and the first instance again, traced (the scalar mirror).
        let mut inst: Vec<EnsembleInstance> = (0..LANES)
            .map(|i| EnsembleInstance { coefficient_index: 0, x0: x0(i), density_row: 0, trace_slot: None })
            .collect();
        inst.push(EnsembleInstance { coefficient_index: 0, x0: x0(0), density_row: 0, trace_slot: Some(0) });
        let mut spec = EnsembleSpec::plain(&blocks, &inst, r);
        spec.trace_every = 10_000;
        for (engine, exact) in [(&CpuMirrorEngine as &dyn Engine, true), (&CpuFusedEngine, false)] {
            let out = engine.run(&spec, &mut |_, _| {}).unwrap();
            for (i, x) in out.final_states.iter().enumerate() {
                assert!(x.iter().all(|v| *v == 0.0 || v.is_normal()), "instance {i}: {x:?}");
            }
            assert!(out.summaries.iter().all(|s| s.class == crate::analysis::Class::Decay));
            let (lanes, scalar) = (&out.final_states[0], &out.final_states[LANES]);
            // (The fused blocks are not the scalar mirror to the bit, by design.)
            if exact {
                assert_eq!(lanes.map(f32::to_bits), scalar.map(f32::to_bits));
                assert_eq!(format!("{:?}", out.summaries[0]), format!("{:?}", out.summaries[LANES]));
            }
        }
        assert!(subnormals_survive(), "the calling thread flushes subnormals after the run");
        assert!(rayon::broadcast(|_| subnormals_survive()).into_iter().all(|s| s), "a rayon thread flushes them");
    }
}
