//! A sweep run group by group (`layout`): each group of whole store chunks is marched,
//! settled (`settle`) and handed on; what outlives it is one byte an instance (its class),
//! the figures' cells (`cells::Cells`), the density, the traces and the timing.
//!
//! `crate::store::stream::run` hands each group to a writer thread that puts it into the
//! Zarr store while the engine marches the next group, so the host holds about two groups'
//! results however large the sweep: the one marching and the one being written.

use std::ops::Range;
use std::sync::Mutex;

use super::{cells, layout, settle, BackendUsed, SweepPlan, SweepRun};
use crate::analysis::{Class, TrajectorySummary};
use crate::engine::{Engine, EnsembleInstance, EnsembleTiming, GpuRunOptions, TraceSample};
use crate::error::Result;

/// The group size for the engine a run uses, unless `sweep.group_instances` sets one.
pub fn group_instances(plan: &SweepPlan, backend: &BackendUsed) -> usize {
    if plan.config.sweep.group_instances > 0 {
        return plan.config.sweep.group_instances;
    }
    match backend {
        BackendUsed::Gpu { adapter, .. } if adapter.device_type != "Cpu" => layout::GROUP_INSTANCES,
        _ => layout::CPU_GROUP_INSTANCES,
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
/// the sweep's totals (a sharded sweep records it beside its chunks: `crate::shard::GroupRecord`).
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

/// What a run keeps of its groups.
#[derive(Debug)]
pub struct Totals {
    classes: Vec<Class>,
    cells: cells::Cells,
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
            cells: cells::Cells::new(plan.axes.point_count(), plan.speeds_m_s.len(), plan.beta0_rad.len()),
            density: plan.density.map(|d| vec![0; d.rows as usize * d.beta_bins as usize]),
            traces: Vec::new(),
            timing: EnsembleTiming::default(),
            settle: None,
        }
    }

    /// A sharded sweep's totals before its groups' records are added (`crate::shard`): the
    /// classes and cells read back from the store.
    pub fn from_store(plan: &SweepPlan, classes: Vec<Class>, cells: cells::Cells) -> Self {
        Totals { classes, cells, ..Totals::empty(plan) }
    }

    pub fn add_timing(&mut self, t: &EnsembleTiming) {
        self.timing.add(t);
    }

    pub fn add_settle(&mut self, r: Option<settle::SettleReport>) {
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

/// Marches the plan's `chunks` (all of `SweepPlan::chunks`, or a shard's) group by group (of
/// about `group_instances`: `layout::GROUP_INSTANCES`) on `engine`, settling each group, and hands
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
        let spec = work.spec(plan);
        let gpu = GpuRunOptions { keep_states: settling, ..Default::default() };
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
        let out = engine.run_with(&spec, &gpu, &mut report)?;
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
            totals.cells.take(plan.meta(i), s);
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
