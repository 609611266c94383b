//! A sweep run group by group (`layout`): each group of whole store chunks is marched,
//! settled (`settle`) and handed on; what outlives it is one byte an instance (its class),
//! the figures' cells (`figures::Cells`), the density, the traces and the timing.
//!
//! `run` hands each group to a writer thread that puts it into the Zarr store while the
//! engine marches the next group, so the host holds about two groups' results however
//! large the sweep: the one marching and the one being written.

use std::ops::Range;
use std::path::Path;
use std::sync::Mutex;

use super::{figures, layout, settle, store, BackendUsed, SweepPlan, SweepRun};
use crate::analysis::{Class, TrajectorySummary};
use crate::engine::{Engine, EnsembleInstance, EnsembleSpec, EnsembleTiming, TraceSample};
use crate::error::{Error, Result};

/// Instances a group holds at most on a hardware GPU (whole chunks; a chunk larger than
/// this is one group): four chunks of `store::INSTANCES_PER_CHUNK`, enough to fill a large
/// GPU (an H100 keeps 270 336 threads resident).
pub const GROUP_INSTANCES: usize = 4 * store::INSTANCES_PER_CHUNK as usize;

/// A group on the CPU engine or a CPU rasteriser (lavapipe): one chunk, which keeps every
/// core busy with a quarter of the results in flight (about 1 KB an instance while it is
/// marched and written: `docs/performance.md`).
pub const CPU_GROUP_INSTANCES: usize = store::INSTANCES_PER_CHUNK as usize;

/// The group size for the engine a run uses, unless `sweep.group_instances` sets one.
pub fn group_instances(plan: &SweepPlan, backend: &BackendUsed) -> usize {
    if plan.config.sweep.group_instances > 0 {
        return plan.config.sweep.group_instances;
    }
    match backend {
        BackendUsed::Gpu { adapter, .. } if adapter.device_type != "Cpu" => GROUP_INSTANCES,
        _ => CPU_GROUP_INSTANCES,
    }
}

/// Where a run is, for the progress bar.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Progress {
    /// Of the whole sweep (0..1), counting each group's first pass.
    pub fraction: f64,
    /// The group marching (from 1), of `groups`.
    pub group: usize,
    pub groups: usize,
    /// The pass of that group (1 is the first; further ones settle).
    pub pass: usize,
    pub pass_instances: usize,
    pub pass_duration_s: f64,
    /// Of the pass (0..1).
    pub pass_fraction: f64,
    /// The pass runs for the density alone (`settle::last_windows_density`).
    pub recount: bool,
    /// Instance-steps marched so far, every pass included.
    pub instance_steps: f64,
}

/// One group's results, in the store's order from `positions.start`, and what it adds to
/// the sweep's totals (a sharded sweep records it beside its chunks: `shard::GroupRecord`).
#[derive(Debug, Clone)]
pub struct Group {
    pub positions: Range<usize>,
    pub summaries: Vec<TrajectorySummary>,
    pub durations_s: Vec<f64>,
    /// The plan's density rows of the group's local rows, and their counts.
    pub density_rows: Vec<u32>,
    pub density: Option<Vec<u32>>,
    pub traces: Vec<Vec<TraceSample>>,
    pub settle: Option<settle::SettleReport>,
    pub timing: EnsembleTiming,
}

impl Group {
    /// Its record for a sharded sweep: its chunks `chunks` (of `store::chunks`) and shard.
    pub fn record(&self, chunks: Range<usize>, shard: usize) -> super::shard::GroupRecord {
        let mut r = super::shard::GroupRecord::new(chunks, shard);
        if let Some(d) = &self.density {
            let bins = d.len() / self.density_rows.len().max(1);
            r.density =
                self.density_rows.iter().zip(d.chunks(bins.max(1))).map(|(&row, c)| (row, c.to_vec())).collect();
        }
        r.set_traces(&self.traces);
        (r.settle, r.timing) = (self.settle.clone(), self.timing);
        r
    }
}

/// What a run keeps of its groups.
#[derive(Debug)]
pub struct Totals {
    classes: Vec<Class>,
    cells: figures::Cells,
    density: Option<Vec<u32>>,
    traces: Vec<Vec<TraceSample>>,
    timing: EnsembleTiming,
    settle: Option<settle::SettleReport>,
}

/// One group's work: its instances, over only the coefficient blocks they use (renumbered
/// in the group), so a group's cost does not grow with the sweep's number of blocks.
struct GroupWork {
    /// The group's instances, in the store's order.
    index: Vec<usize>,
    instances: Vec<EnsembleInstance>,
    /// The plan's block (and density row) of each of the group's blocks.
    rows: Vec<u32>,
    coefficients: Vec<crate::model::rhs::RhsCoefficients<f64>>,
}

impl GroupWork {
    fn new(plan: &SweepPlan, positions: Range<usize>) -> Self {
        let index: Vec<usize> = positions.map(|k| plan.instance_at(k)).collect();
        let mut instances: Vec<EnsembleInstance> = index.iter().map(|&i| plan.instance(i)).collect();
        let mut rows: Vec<u32> = instances.iter().map(|x| x.coefficient_index).collect();
        rows.sort_unstable();
        rows.dedup();
        for x in &mut instances {
            let local = rows.partition_point(|&r| r < x.coefficient_index) as u32;
            (x.coefficient_index, x.density_row) = (local, local);
        }
        let coefficients = rows.iter().map(|&r| plan.coefficients[r as usize]).collect();
        GroupWork { index, instances, rows, coefficients }
    }

    fn spec<'a>(&'a self, plan: &'a SweepPlan) -> crate::engine::EnsembleSpec<'a> {
        let mut spec = plan.ensemble_spec(&self.instances);
        spec.coefficients = &self.coefficients;
        spec.density = plan.density.map(|d| crate::engine::DensitySpec { rows: self.rows.len() as u32, ..d });
        spec
    }
}

impl Totals {
    pub fn into_run(self, plan: SweepPlan, backend: BackendUsed, held: Option<super::Held>) -> SweepRun {
        SweepRun {
            plan,
            classes: self.classes,
            held,
            cells: self.cells,
            density: self.density,
            traces: self.traces,
            timing: self.timing,
            backend,
            settle: self.settle,
        }
    }

    /// Adds a group's density, whose row `r` is the plan's row `rows[r]`.
    pub fn add_density(&mut self, rows: &[u32], d: Option<&[u32]>) {
        let (Some(sum), Some(d)) = (&mut self.density, d) else { return };
        let bins = d.len() / rows.len().max(1);
        for (&row, counts) in rows.iter().zip(d.chunks(bins.max(1))) {
            let at = row as usize * bins;
            sum[at..at + bins].iter_mut().zip(counts).for_each(|(a, b)| *a += b);
        }
    }

    pub fn add_traces(&mut self, traces: Vec<Vec<TraceSample>>) {
        if self.traces.len() < traces.len() {
            self.traces.resize(traces.len(), Vec::new());
        }
        for (slot, t) in traces.into_iter().enumerate().filter(|(_, t)| !t.is_empty()) {
            self.traces[slot] = t;
        }
    }

    /// Nothing yet: every class `unsettled`, no cells, a zero density.
    pub fn empty(plan: &SweepPlan) -> Self {
        Totals {
            classes: vec![Class::Unsettled; plan.instance_count()],
            cells: figures::Cells::new(plan),
            density: plan.density.map(|d| vec![0; d.rows as usize * d.beta_bins as usize]),
            traces: Vec::new(),
            timing: EnsembleTiming::default(),
            settle: None,
        }
    }

    /// A sharded sweep's totals, put back together from the store (`classes`, `cells`)
    /// and its groups' records (in chunk order, as one process merges its groups).
    pub fn from_parts(
        plan: &SweepPlan,
        classes: Vec<Class>,
        cells: figures::Cells,
        records: &[super::shard::GroupRecord],
    ) -> Self {
        let mut t = Totals { classes, cells, ..Totals::empty(plan) };
        for r in records {
            let rows: Vec<u32> = r.density.iter().map(|d| d.0).collect();
            let counts: Vec<u32> = r.density.iter().flat_map(|d| d.1.iter().copied()).collect();
            t.add_density(&rows, Some(&counts));
            let mut traces = Vec::new();
            for (slot, samples) in r.traces() {
                traces.resize(traces.len().max(slot + 1), Vec::new());
                traces[slot] = samples;
            }
            t.add_traces(traces);
            t.add_settle(r.settle.clone());
            t.timing.add(&r.timing);
        }
        t
    }

    fn add_settle(&mut self, r: Option<settle::SettleReport>) {
        match (&mut self.settle, r) {
            (Some(sum), Some(r)) => sum.merge(r),
            (None, r) => self.settle = r,
            (Some(_), None) => {}
        }
    }

    pub fn timing(&self) -> &EnsembleTiming {
        &self.timing
    }
}

/// Marches the plan's `chunks` (all of `store::chunks`, or a shard's) group by group (of
/// about `group_instances`: `GROUP_INSTANCES`) on `engine`, settling each group, and hands
/// each to `sink` in the store's order.
pub fn run_groups(
    plan: &SweepPlan,
    engine: &dyn Engine,
    chunks: &[layout::Chunk],
    group_instances: usize,
    sink: &mut dyn FnMut(Group) -> Result<()>,
    progress: &mut (dyn FnMut(&Progress) + Send),
) -> Result<Totals> {
    let groups = layout::groups(chunks, group_instances);
    let s = &plan.config.sweep;
    let settling = s.settle.settles(s.duration_s);
    let mut totals = Totals::empty(plan);
    let total = groups.iter().map(|g| g.len()).sum::<usize>().max(1) as f64;
    let mut done_before = 0.0;
    let state = Mutex::new(Progress { groups: groups.len(), ..Default::default() });
    let lock = || state.lock().unwrap_or_else(|e| e.into_inner());
    // Instance-steps of the passes before the one marching, and the total of that one
    // (as its progress reports give it): a pass's total joins the first when the next
    // pass begins or the group ends.
    let steps = Mutex::new((0.0, 0.0));
    let steps_lock = || steps.lock().unwrap_or_else(|e| e.into_inner());
    let pass_ended = || {
        let mut st = steps_lock();
        *st = (st.0 + st.1, 0.0);
    };
    for (g, positions) in groups.into_iter().enumerate() {
        let mut work = GroupWork::new(plan, positions.clone());
        // Settling passes start from the states the engine kept.
        let spec = EnsembleSpec { keep_states: settling, ..work.spec(plan) };
        let share = positions.len() as f64 / total;
        {
            let mut p = lock();
            (p.group, p.pass, p.pass_instances, p.pass_duration_s) = (g + 1, 1, work.index.len(), s.duration_s);
            p.recount = false;
        }
        let mut report = |done: f64, all: f64| {
            let f = (done / all.max(1e-300)).clamp(0.0, 1.0);
            let mut p = lock();
            p.pass_fraction = f;
            if p.pass == 1 {
                p.fraction = done_before + share * f;
            }
            let mut st = steps_lock();
            st.1 = all;
            p.instance_steps = st.0 + done;
            progress(&p);
        };
        let out = engine.run(&spec, &mut report)?;
        // The group's engine time: its first pass, and the density's reruns where nothing
        // settles (a settling group's reruns are its `settle` report's).
        let mut group_timing = out.timing;
        totals.add_traces(out.traces.clone());
        let (mut summaries, mut states, mut density, kept) = (out.summaries, out.final_states, out.density, out.kept);
        let mut durations_s = vec![s.duration_s; summaries.len()];
        let mut group_settle = None;
        let mut on_pass = |start: settle::PassStart| {
            pass_ended();
            let mut p = lock();
            (p.pass, p.pass_instances, p.pass_duration_s, p.pass_fraction) =
                (start.pass, start.instances, start.duration_s, 0.0);
            p.recount = start.recount;
        };
        if settling {
            let outcomes = settle::Outcomes {
                summaries: &mut summaries,
                final_states: &mut states,
                durations_s: &mut durations_s,
                density: density.as_deref_mut(),
                kept,
            };
            group_settle = Some(settle::run_on(engine, &spec, &s.settle, outcomes, &mut report, &mut on_pass)?);
        } else if let Some(d) = density.as_deref_mut() {
            // No passes: the density still counts only the lco instances.
            let none = vec![false; summaries.len()];
            let last = settle::LastPasses { reducer: spec.reducer, extended: &none, starts: &[], after_pass: 1 };
            let (t, _) = settle::settled_density(engine, &spec, &summaries, &last, d, &mut report, &mut on_pass)?;
            group_timing.add(&t);
        }
        totals.timing.add(&group_timing);
        totals.add_density(&work.rows, density.as_deref());
        totals.add_settle(group_settle.clone());
        pass_ended();
        for (&i, s) in work.index.iter().zip(&summaries) {
            totals.classes[i] = s.class;
            totals.cells.take(plan, i, s);
        }
        done_before += share;
        let (density_rows, traces) = (std::mem::take(&mut work.rows), out.traces);
        drop(work);
        sink(Group {
            positions,
            summaries,
            durations_s,
            density_rows,
            density,
            traces,
            settle: group_settle,
            timing: group_timing,
        })?;
    }
    Ok(totals)
}

/// Runs the plan into a new store at `dir` in groups of about `group_instances`, writing
/// each group while the next marches. The store's root attributes and its per-point
/// arrays are written by `StoreWriter::finish`.
pub fn run(
    plan: SweepPlan,
    engine: &dyn Engine,
    group_instances: usize,
    backend: BackendUsed,
    dir: &Path,
    progress: &mut (dyn FnMut(&Progress) + Send),
) -> Result<(SweepRun, store::StoreWriter)> {
    let writer = store::StoreWriter::create(&plan, dir)?;
    let chunks = store::chunks(&plan);
    let (totals, writer) = run_into(&plan, engine, &chunks, group_instances, writer, &|_| Ok(()), progress)?;
    Ok((totals.into_run(plan, backend, None), writer))
}

/// Runs `chunks` of the plan into `writer`'s store, writing each group while the next
/// marches; `written(g)` runs on the writer's thread once a group's chunks are in the store.
pub fn run_into(
    plan: &SweepPlan,
    engine: &dyn Engine,
    chunks: &[layout::Chunk],
    group_instances: usize,
    mut writer: store::StoreWriter,
    written: &(dyn Fn(&Group) -> Result<()> + Sync),
    progress: &mut (dyn FnMut(&Progress) + Send),
) -> Result<(Totals, store::StoreWriter)> {
    // Handed over as the writer takes it: one group is written while the next marches,
    // and the engine waits on the disk only where the disk is the slower.
    let (tx, rx) = std::sync::mpsc::sync_channel::<Group>(0);
    std::thread::scope(|scope| {
        let handle = scope.spawn(move || -> Result<store::StoreWriter> {
            for g in rx {
                writer.write_group(&g)?;
                written(&g)?;
            }
            Ok(writer)
        });
        let mut sink = |g: Group| tx.send(g).map_err(|_| Error::Numerical("the store's writer stopped".into()));
        let totals = run_groups(plan, engine, chunks, group_instances, &mut sink, progress);
        drop(tx);
        let written = handle.join().unwrap_or_else(|_| Err(Error::Numerical("the store's writer panicked".into())));
        // The writer's own error says more than "it stopped".
        match (totals, written) {
            (_, Err(e)) => Err(e),
            (Err(e), _) => Err(e),
            (Ok(t), Ok(w)) => Ok((t, w)),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{SettleConfig, WingConfig};
    use crate::engine::CpuMirrorEngine;
    use crate::sweep::{tables::InstanceRow, verify::EngineSide};

    /// 150 000 instances (three chunks, the last one short) over a short window, with
    /// settling passes: enough to make groups, little enough to run in seconds.
    fn three_chunks() -> WingConfig {
        let mut c = WingConfig::embedded_sweep_default();
        let s = &mut c.sweep;
        (s.speed_count, s.beta0_count) = (300, 500);
        (s.duration_s, s.transient_s) = (0.02, 0.01);
        s.settle = SettleConfig { max_duration_s: 0.04, extend_s: Some(0.01), ..Default::default() };
        s.record_traces = vec![7, 149_999];
        s.density_beta_bins = 40;
        c
    }

    fn cpu() -> BackendUsed {
        BackendUsed::Cpu {
            threads: 1,
            fallback_reason: None,
            reason: "test".into(),
            arithmetic: "exact".into(),
            vector_path: "baseline".into(),
        }
    }

    #[test]
    fn a_sweep_streamed_in_groups_stores_what_the_whole_run_holds() {
        streamed_equals_whole(None, &CpuMirrorEngine);
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn the_gpu_streamed_in_groups_stores_what_its_whole_run_holds() {
        let ctx = crate::gpu::GpuContext::new().expect("a GPU adapter");
        let gpu = crate::gpu::ensemble::GpuEngine::new(&ctx).unwrap();
        streamed_equals_whole(Some(&ctx), &gpu);
    }

    /// The plan run whole on `ctx`'s engine (the CPU engine without one) against the same
    /// run streamed in groups of one chunk on `engine`, the same engine.
    fn streamed_equals_whole(ctx: Option<&crate::gpu::GpuContext>, engine: &dyn Engine) {
        let plan = crate::sweep::plan(&three_chunks()).unwrap();
        assert_eq!(layout::groups(&store::chunks(&plan), store::INSTANCES_PER_CHUNK as usize).len(), 3);
        let whole = crate::sweep::execute(plan.clone(), ctx, None, "test".into(), |_| {}).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.zarr");
        std::fs::create_dir(&path).unwrap();
        let (mut groups, mut steps, mut fraction) = (0, 0.0f64, 0.0f64);
        let (streamed, writer) = run(plan, engine, store::INSTANCES_PER_CHUNK as usize, cpu(), &path, &mut |p| {
            (groups, steps, fraction) = (groups.max(p.group), steps.max(p.instance_steps), fraction.max(p.fraction))
        })
        .unwrap();
        assert_eq!(groups, 3);
        // The progress counts every pass's instance-steps, and ends at the whole sweep.
        let ext = streamed.settle.as_ref().unwrap().extension_timing.instance_steps;
        assert_eq!(steps, streamed.timing.instance_steps + ext);
        assert_eq!(fraction, 1.0);
        writer.finish(&streamed, Default::default()).unwrap();
        let held = whole.held.as_ref().unwrap();
        assert!(streamed.held.is_none());
        // What outlives the groups is what the whole run has.
        assert_eq!(streamed.classes, whole.classes);
        assert_eq!(streamed.classes, held.summaries.iter().map(|s| s.class).collect::<Vec<_>>());
        assert!(streamed.density == whole.density, "the densities differ");
        let trace_lengths = |r: &SweepRun| r.traces.iter().map(Vec::len).collect::<Vec<_>>();
        assert_eq!(trace_lengths(&streamed), trace_lengths(&whole));
        for (slot, (a, b)) in streamed.traces.iter().zip(&whole.traces).enumerate() {
            let first = a.iter().zip(b).position(|(x, y)| x != y);
            assert!(
                first.is_none(),
                "trace {slot} differs from sample {first:?}: {:?} vs {:?}",
                first.map(|k| a[k]),
                first.map(|k| b[k])
            );
        }
        assert_eq!(streamed.traces.iter().filter(|t| !t.is_empty()).count(), 2);
        let (a, b) = (streamed.settle.as_ref().unwrap(), whole.settle.as_ref().unwrap());
        assert!(a.extended > 0 && a.passes > 1, "{a:?}");
        assert_eq!((a.passes, a.extended, a.unsettled_left), (b.passes, b.extended, b.unsettled_left));
        assert_eq!(a.settling_time_histogram, b.settling_time_histogram);
        assert_eq!(streamed.lco_ranges(), whole.lco_ranges());
        assert!(streamed.cells.all().eq(whole.cells.all()));
        // The store holds every instance's row, as the whole run's summaries give it.
        let t = store::read_tables(&path, false).unwrap();
        assert_eq!(t.instances.len(), held.summaries.len());
        for (i, (_, _, row)) in t.instances.iter().enumerate() {
            assert_eq!(row, &InstanceRow::of(&held.summaries[i], held.durations_s[i]), "instance {i}");
        }
        let points: usize = held.summaries.iter().map(|s| s.poincare.len()).sum();
        assert_eq!(t.bifurcation.len(), points);
        // Read a chunk at a time (the store has no further axes), the rows are the same.
        let chunked = store::ChunkRows::open(&path, false).unwrap().expect("a store without further axes");
        assert_eq!(chunked.chunk_count(), 3);
        let rows: Vec<_> = (0..3).flat_map(|c| chunked.instances(c).unwrap()).collect();
        assert!(rows == t.instances, "instance rows differ");
        let points: Vec<_> = (0..3).flat_map(|c| chunked.bifurcation(c).unwrap()).collect();
        assert!(points == t.bifurcation, "bifurcation rows differ");
        // The verification reads the store back as the held summaries say.
        let picks = [0, 1, 65_535, 65_536, 100_000, 149_999];
        let sides = store::engine_sides(&path, &streamed.plan, &picks).unwrap();
        for (&i, side) in picks.iter().zip(&sides) {
            let mut expected = EngineSide::of(&held.summaries[i], held.durations_s[i]);
            expected.beta_max_rad = if expected.beta_max_rad.is_finite() { expected.beta_max_rad } else { f64::NAN };
            assert_eq!(format!("{side:?}"), format!("{expected:?}"), "instance {i}");
        }
        // And the whole verification, from the store, is the held run's.
        let (n, limit, tol) = (16, 64, crate::config::VerifyTolerances::default());
        let from_store = crate::sweep::verify::verify(&streamed, n, limit, &tol, |picks| {
            store::engine_sides(&path, &streamed.plan, picks)
        })
        .unwrap();
        let held_verification = crate::sweep::verify::verify_held(&whole, n, limit, &tol).unwrap();
        assert!(from_store.samples >= n);
        let json = |v| serde_json::to_value(v).unwrap();
        assert_eq!(json(&from_store), json(&held_verification));
    }
}
