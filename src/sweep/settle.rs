//! Run until settled: after the first pass, the instances that are `growing` or
//! `unsettled` go on from their final state, a pass of `extend_s` at a time, packed into
//! new batches of only those instances, until they settle or have run `max_duration_s` in
//! all. Each pass's last record window (as long as the first pass's) is the instance's new
//! window: its class, bounds and Poincare points are that window's.
//!
//! The state goes on exactly: the engines integrate in f32, and the next pass starts from
//! the f32 state the last one ended on. An engine that keeps its states (the GPU engine,
//! `EnsembleSpec::keep_states`) starts the next pass from them where they are
//! (`EnsembleSpec::resume`); the others from the read-back states, the same values. The
//! reduction starts afresh for each pass's window, which lies wholly inside that pass
//! (`extend_s` is at least the record window).
//! The bifurcation density (`density.csv`) counts each `lco` instance's last window and
//! nothing of the others (`settled_density`): the first pass's counts, less those of the
//! instances that went on or did not end `lco`, plus the counts of the last passes of the
//! `lco` ones that went on. Both are counted by running those
//! instances again: their first pass, and their last pass from the state it started from.
//! The engines are deterministic per instance, so these are the counts the passes made.

use serde::Serialize;

use crate::analysis::{Class, ClassifyThresholds, ReducerOptions, TrajectorySummary};
use crate::config::SettleConfig;
use crate::engine::{Engine, EnsembleInstance, EnsembleSpec, EnsembleTiming, GpuRunOptions, KeptStates, Resume};
use crate::error::{Error, Result};

/// Whether a class asks for more time.
pub fn needs_more(class: Class) -> bool {
    matches!(class, Class::Growing | Class::Unsettled)
}

/// Whether an instance runs on: a class that asks for more time, or an `lco` whose
/// envelope still drifts, over its window or either half, faster than `lco_drift_per_s` by
/// more than `significance_stderrs` standard errors (`SettleConfig::lco_drift_per_s`).
pub fn runs_on(s: &TrajectorySummary, settle: &SettleConfig, th: &ClassifyThresholds) -> bool {
    needs_more(s.class) || (s.class == Class::Lco && drifting(s, settle, th))
}

/// An `lco` whose envelope still drifts (see `runs_on`).
fn drifting(s: &TrajectorySummary, settle: &SettleConfig, th: &ClassifyThresholds) -> bool {
    let g = &s.envelope;
    let se = g.stderr_per_s.unwrap_or(0.0);
    [g.per_s, g.early_per_s, g.late_per_s]
        .iter()
        .flatten()
        .any(|r| r.abs() > settle.lco_drift_per_s + th.significance_stderrs * se)
}

/// Instances whose window ended at one duration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct SettleBin {
    /// Simulated time at the end of the instances' last window (s).
    pub duration_s: f64,
    /// Of them, settled (any class but `growing` and `unsettled`)...
    pub settled: usize,
    /// ...and still growing or unsettled (only in the last bin, at `max_duration_s`).
    pub unsettled: usize,
}

/// What the settling passes did (`summary.json`, `settle`).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct SettleReport {
    pub max_duration_s: f64,
    pub extend_s: f64,
    /// Passes run, the first one included.
    pub passes: usize,
    /// Instances run on past the first pass.
    pub extended: usize,
    /// Instances still growing or unsettled when they stopped.
    pub unsettled_left: usize,
    /// Every instance by the duration at which its last window ended.
    pub settling_time_histogram: Vec<SettleBin>,
    /// Engine time of the passes after the first (the density's runs included).
    pub extension_timing: EnsembleTiming,
    /// Instance runs made again for the density (`settled_density`): the first passes taken
    /// out and the last passes put in (0 without a density).
    #[serde(default)]
    pub density_rerun_instances: usize,
}

/// A group's results after its first pass, which the further passes update in place.
pub struct Outcomes<'a> {
    pub summaries: &'a mut [TrajectorySummary],
    pub final_states: &'a mut [[f32; 6]],
    /// Each instance's simulated time so far (s).
    pub durations_s: &'a mut [f64],
    /// The first pass's density counts (the spec's rows x bins), made those of each
    /// instance's last window.
    pub density: Option<&'a mut [u32]>,
    /// The final states as the engine kept them, where it does (the GPU engine: then the
    /// states never leave it between passes).
    pub kept: Option<KeptStates>,
}

/// Checks `[sweep.settle]` against the run's windows (`record_s` long, first pass
/// `duration_s`).
pub fn check(s: &SettleConfig, duration_s: f64, record_s: f64) -> Result<()> {
    if !s.max_duration_s.is_finite() || s.max_duration_s < 0.0 {
        return Err(Error::invalid(
            "sweep.settle.max_duration_s",
            format!("{} must be a number >= 0", s.max_duration_s),
        ));
    }
    let extend_s = s.extend_s(record_s);
    if s.settles(duration_s) && !(extend_s.is_finite() && extend_s >= record_s) {
        return Err(Error::invalid(
            "sweep.settle.extend_s",
            format!(
                "{extend_s} s must be at least the record window (duration_s - transient_s = {record_s} s), so each pass holds its own window"
            ),
        ));
    }
    Ok(())
}

/// The reducer of a further pass: `extend_s` long, its record window as long as `first`'s.
fn pass_reducer(first: &ReducerOptions, extend_s: f64) -> ReducerOptions {
    let steps = (extend_s / first.dt_s).round() as u64;
    ReducerOptions { transient_steps: steps.saturating_sub(first.record_steps), ..*first }
}

/// The further passes of `settle` after a first pass reduced by `first`: their `extend_s`,
/// their reducer and their simulated length (s).
pub fn further_passes(first: &ReducerOptions, settle: &SettleConfig) -> (f64, ReducerOptions, f64) {
    let extend_s = settle.extend_s(first.record_steps as f64 * first.dt_s);
    let reducer = pass_reducer(first, extend_s);
    (extend_s, reducer, reducer.total_steps() as f64 * reducer.dt_s)
}

/// A run of the engine `run_on` is about to start (its `on_pass` hears it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassStart {
    /// The group's pass (the first is 1; the density's runs number on after the last).
    pub pass: usize,
    pub instances: usize,
    /// Simulated time the run marches (s).
    pub duration_s: f64,
    /// A run for the density alone (`last_windows_density`), not a settling pass.
    pub recount: bool,
}

/// Runs the further passes on `engine`, updating `outcomes` in place. `on_pass` hears
/// each run before it starts.
pub fn run_on(
    engine: &dyn Engine,
    first: &EnsembleSpec<'_>,
    settle: &SettleConfig,
    outcomes: Outcomes<'_>,
    progress: &mut (dyn FnMut(f64, f64) + Send),
    on_pass: &mut dyn FnMut(PassStart),
) -> Result<SettleReport> {
    let Outcomes { summaries, final_states, durations_s, density, mut kept } = outcomes;
    // Each instance's place in the run that left `kept` (the first pass: all, in order).
    let mut kept_at: Vec<Option<usize>> = (0..summaries.len()).map(Some).collect();
    let (extend_s, reducer, pass_s) = further_passes(&first.reducer, settle);
    let mut passes = 1;
    let mut extended = vec![false; summaries.len()];
    // The state each extended instance's latest pass started from.
    let mut pass_starts = vec![[0.0f32; 6]; summaries.len()];
    let mut timing = EnsembleTiming::default();
    loop {
        // (A hair of slack: durations are sums of the pass lengths.)
        let pending: Vec<usize> = (0..summaries.len())
            .filter(|&i| {
                runs_on(&summaries[i], settle, &first.reducer.thresholds)
                    && durations_s[i] + pass_s <= settle.max_duration_s * (1.0 + 1e-12)
            })
            .collect();
        if pending.is_empty() {
            break;
        }
        passes += 1;
        on_pass(PassStart { pass: passes, instances: pending.len(), duration_s: pass_s, recount: false });
        let instances: Vec<EnsembleInstance> = pending
            .iter()
            .map(|&i| EnsembleInstance { x0: final_states[i].map(f64::from), trace_slot: None, ..first.instances[i] })
            .collect();
        // The density stays on (and its counts are dropped): the passes then run the first
        // pass's pipeline, where one without it would be compiled anew (0.3-0.8 s on lavapipe).
        // From the kept states where the engine kept them (the same f32 states as `x0`).
        let sources: Option<Vec<usize>> = pending.iter().map(|&i| kept_at[i]).collect();
        let resume = kept.as_ref().zip(sources.as_deref()).map(|(from, sources)| Resume { from, sources });
        let spec = EnsembleSpec { instances: &instances, reducer, keep_raw: false, ..first.clone() };
        let out =
            engine.run_with(&spec, &GpuRunOptions { keep_states: true, resume, ..Default::default() }, progress)?;
        kept = out.kept;
        kept_at.fill(None);
        for (k, &i) in pending.iter().enumerate() {
            kept_at[i] = Some(k);
        }
        for ((&i, mut s), state) in pending.iter().zip(out.summaries).zip(out.final_states) {
            pass_starts[i] = final_states[i];
            if let Some(t) = s.diverged_at_s.as_mut() {
                *t += durations_s[i];
            }
            summaries[i] = s;
            final_states[i] = state;
            durations_s[i] += pass_s;
            extended[i] = true;
        }
        timing.add(&out.timing);
    }
    let mut density_rerun_instances = 0;
    if let Some(d) = density.filter(|_| first.density.is_some()) {
        let last = LastPasses { reducer, extended: &extended, starts: &pass_starts, after_pass: passes };
        let (t, reruns) = settled_density(engine, first, summaries, &last, d, progress, on_pass)?;
        timing.add(&t);
        density_rerun_instances = reruns;
    }
    Ok(SettleReport {
        max_duration_s: settle.max_duration_s,
        extend_s,
        passes,
        extended: extended.iter().filter(|&&e| e).count(),
        unsettled_left: summaries.iter().filter(|s| needs_more(s.class)).count(),
        settling_time_histogram: histogram(summaries, durations_s),
        extension_timing: timing,
        density_rerun_instances,
    })
}

/// Whether the density counts an instance's Poincare points: only an `lco`'s, whose
/// points lie on its attractor. A `decay`'s attractor is its rest point, and the turning
/// points of its window are on the way there; a `growing`, `unsettled` or `divergent`
/// instance has none.
pub fn counted_in_density(class: Class) -> bool {
    match class {
        Class::Lco => true,
        Class::Decay | Class::Growing | Class::Unsettled | Class::Divergent => false,
    }
}

/// Which instances went on past the first pass, and how their last passes ran.
pub struct LastPasses<'a> {
    pub reducer: ReducerOptions,
    /// By instance: whether it went on.
    pub extended: &'a [bool],
    /// By instance: the state its last pass started from.
    pub starts: &'a [[f32; 6]],
    /// The number of the last settling pass.
    pub after_pass: usize,
}

/// Makes `density` (the first pass's counts) count each `lco` instance's last window and
/// nothing of the others (`counted_in_density`): the first-pass counts of the instances
/// that went on, or that are not counted and have Poincare points in their window, are
/// taken out, and the counts of the last passes of the counted ones that went on put in, both from runs of those instances again (an engine gives an instance the
/// same counts whatever it runs beside). Returns the runs' timing and how many instances
/// they ran.
pub fn settled_density(
    engine: &dyn Engine,
    first: &EnsembleSpec<'_>,
    summaries: &[TrajectorySummary],
    last: &LastPasses<'_>,
    density: &mut [u32],
    progress: &mut (dyn FnMut(f64, f64) + Send),
    on_pass: &mut dyn FnMut(PassStart),
) -> Result<(EnsembleTiming, usize)> {
    let counted = |i: usize| counted_in_density(summaries[i].class);
    let taken: Vec<usize> = (0..summaries.len())
        .filter(|&i| last.extended[i] || (!counted(i) && summaries[i].poincare_count > 0))
        .collect();
    let put: Vec<usize> = (0..summaries.len()).filter(|&i| last.extended[i] && counted(i)).collect();
    let again = |which: &[usize], x0: &dyn Fn(usize) -> [f64; 6]| -> Vec<EnsembleInstance> {
        which.iter().map(|&i| EnsembleInstance { x0: x0(i), trace_slot: None, ..first.instances[i] }).collect()
    };
    let firsts = again(&taken, &|i| first.instances[i].x0);
    let lasts = again(&put, &|i| last.starts[i].map(f64::from));
    let mut timing = EnsembleTiming::default();
    let mut run = |k: usize, instances: &[EnsembleInstance], reducer: ReducerOptions| -> Result<Vec<u32>> {
        if instances.is_empty() {
            return Ok(vec![0; density.len()]);
        }
        let duration_s = reducer.total_steps() as f64 * reducer.dt_s;
        on_pass(PassStart { pass: last.after_pass + k, instances: instances.len(), duration_s, recount: true });
        let spec = EnsembleSpec { instances, reducer, keep_raw: false, ..first.clone() };
        let out = engine.run(&spec, progress)?;
        timing.add(&out.timing);
        out.density.ok_or_else(|| Error::Numerical("an engine returned no density for a spec with one".into()))
    };
    let taken_counts = run(1, &firsts, first.reducer)?;
    let put_counts = run(2, &lasts, last.reducer)?;
    for ((d, t), p) in density.iter_mut().zip(taken_counts).zip(put_counts) {
        *d = d.checked_sub(t).ok_or_else(|| {
            Error::Numerical("the first pass ran again counted more turning points than it had".into())
        })? + p;
    }
    Ok((timing, firsts.len() + lasts.len()))
}

impl SettleReport {
    /// Adds another group's passes (`groups`): the passes are the most any group ran.
    pub fn merge(&mut self, other: SettleReport) {
        self.passes = self.passes.max(other.passes);
        self.extended += other.extended;
        self.unsettled_left += other.unsettled_left;
        self.density_rerun_instances += other.density_rerun_instances;
        self.extension_timing.add(&other.extension_timing);
        let mut bins = std::mem::take(&mut self.settling_time_histogram);
        bins.extend(other.settling_time_histogram);
        bins.sort_by(|a, b| a.duration_s.total_cmp(&b.duration_s));
        for b in bins {
            match self.settling_time_histogram.last_mut() {
                Some(last) if same_duration(last.duration_s, b.duration_s) => {
                    last.settled += b.settled;
                    last.unsettled += b.unsettled;
                }
                _ => self.settling_time_histogram.push(b),
            }
        }
    }
}

/// Durations are sums of pass lengths: equal to a hair.
fn same_duration(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1.0)
}

/// One bin per distinct duration (they are the first pass's plus whole passes).
fn histogram(summaries: &[TrajectorySummary], durations_s: &[f64]) -> Vec<SettleBin> {
    let mut bins: Vec<SettleBin> = Vec::new();
    let mut order: Vec<usize> = (0..durations_s.len()).collect();
    order.sort_by(|&a, &b| durations_s[a].total_cmp(&durations_s[b]));
    for i in order {
        let d = durations_s[i];
        if bins.last().is_none_or(|b| !same_duration(b.duration_s, d)) {
            bins.push(SettleBin { duration_s: d, settled: 0, unsettled: 0 });
        }
        let bin = bins.last_mut().expect("pushed above");
        if needs_more(summaries[i].class) {
            bin.unsettled += 1;
        } else {
            bin.settled += 1;
        }
    }
    bins
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WingConfig;
    use crate::engine::CpuMirrorEngine;

    /// The hot bilinear wing at 1898 m/s from beta0 = 0.5 deg, 8 s: still levelling off.
    fn levelling() -> WingConfig {
        let text = include_str!("../../configs/paper/fig13_14_bilinear.toml");
        let mut c = WingConfig::from_toml_str(text, "fig13_14_bilinear.toml").unwrap();
        let s = &mut c.sweep;
        (s.speed_from_m_s, s.speed_to_m_s, s.speed_count) = (1898.0, 1898.0, 1);
        (s.beta0_from_deg, s.beta0_to_deg, s.beta0_count) = (0.5, 0.5, 1);
        c
    }

    fn settle_run(c: &WingConfig, settle: SettleConfig) -> (TrajectorySummary, f64, SettleReport) {
        settle_on(&CpuMirrorEngine, c, settle)
    }

    fn settle_on(engine: &dyn Engine, c: &WingConfig, settle: SettleConfig) -> (TrajectorySummary, f64, SettleReport) {
        let (mut summaries, _, durations, report, _) = settle_all(engine, c, settle, true);
        (summaries.remove(0), durations[0], report)
    }

    /// `engine`, keeping states only if `keep` (else every pass starts from the read-back
    /// ones), counting the runs resumed from kept states.
    struct Watched<'a> {
        engine: &'a dyn Engine,
        keep: bool,
        resumed: std::cell::Cell<usize>,
    }

    impl Engine for Watched<'_> {
        fn march(
            &self,
            spec: &EnsembleSpec<'_>,
            progress: &mut (dyn FnMut(f64, f64) + Send),
        ) -> crate::error::Result<crate::engine::EnsembleOutput> {
            self.engine.run(spec, progress)
        }

        fn run_with(
            &self,
            spec: &EnsembleSpec<'_>,
            gpu: &GpuRunOptions<'_>,
            progress: &mut (dyn FnMut(f64, f64) + Send),
        ) -> crate::error::Result<crate::engine::EnsembleOutput> {
            self.resumed.set(self.resumed.get() + usize::from(gpu.resume.is_some()));
            self.engine.run_with(spec, &GpuRunOptions { keep_states: self.keep && gpu.keep_states, ..*gpu }, progress)
        }
    }

    /// Every instance of `c` settled on `engine`, the passes from the states it kept if
    /// `keep`, else from the read-back ones: summaries, final states, durations (s).
    fn settle_all(
        engine: &dyn Engine,
        c: &WingConfig,
        settle: SettleConfig,
        keep: bool,
    ) -> (Vec<TrajectorySummary>, Vec<[f32; 6]>, Vec<f64>, SettleReport, usize) {
        let watched = Watched { engine, keep, resumed: std::cell::Cell::new(0) };
        let engine: &dyn Engine = &watched;
        let plan = super::super::plan(c).unwrap();
        let instances = plan.instances();
        let spec = plan.ensemble_spec(&instances);
        let keep = GpuRunOptions { keep_states: true, ..Default::default() };
        let out = engine.run_with(&spec, &keep, &mut |_, _| {}).unwrap();
        let (mut summaries, mut states) = (out.summaries, out.final_states);
        let mut durations = vec![c.sweep.duration_s; summaries.len()];
        let mut passes = Vec::new();
        let outcomes = Outcomes {
            summaries: &mut summaries,
            final_states: &mut states,
            durations_s: &mut durations,
            density: None,
            kept: out.kept,
        };
        let report = run_on(engine, &spec, &settle, outcomes, &mut |_, _| {}, &mut |p| passes.push(p)).unwrap();
        assert_eq!(passes.len(), report.passes - 1);
        (summaries, states, durations, report, watched.resumed.get())
    }

    #[test]
    fn a_levelling_instance_runs_on_until_its_envelope_is_stationary() {
        let c = levelling();
        let (first, _, _) = settle_run(&c, SettleConfig { max_duration_s: 0.0, extend_s: None, ..Default::default() });
        assert_eq!(first.class, Class::Unsettled);
        let (s, duration, report) =
            settle_run(&c, SettleConfig { max_duration_s: 60.0, extend_s: Some(5.0), ..Default::default() });
        assert_eq!(s.class, Class::Lco, "{:?}", s.envelope);
        assert!(duration > 8.0 && duration <= 60.0, "{duration}");
        assert_eq!((report.extended, report.unsettled_left), (1, 0));
        assert_eq!(report.settling_time_histogram, vec![SettleBin { duration_s: duration, settled: 1, unsettled: 0 }]);
        // Stopped short of settling: still unsettled, at the longest duration allowed.
        let (s, duration, report) =
            settle_run(&c, SettleConfig { max_duration_s: 13.0, extend_s: Some(5.0), ..Default::default() });
        assert_eq!((s.class, duration, report.unsettled_left), (Class::Unsettled, 13.0, 1));
    }

    /// Brute force: each settled instance (`classes`) run once, as long as it ran in all,
    /// its record window the last one: the sum of their densities.
    fn one_run_each_density(
        engine: &dyn Engine,
        spec: &EnsembleSpec<'_>,
        durations_s: &[f64],
        classes: &[Class],
        pass_steps: u64,
    ) -> Vec<u32> {
        let first_steps = spec.reducer.total_steps();
        let mut sum = vec![0u32; spec.density.map_or(0, |d| (d.rows * d.beta_bins) as usize)];
        for ((x, &d), _) in spec.instances.iter().zip(durations_s).zip(classes).filter(|(_, &c)| counted_in_density(c))
        {
            let further = ((d - spec.reducer.total_steps() as f64 * spec.reducer.dt_s)
                / (pass_steps as f64 * spec.reducer.dt_s))
                .round() as u64;
            let total = first_steps + further * pass_steps;
            let reducer = ReducerOptions { transient_steps: total - spec.reducer.record_steps, ..spec.reducer };
            let one = [EnsembleInstance { trace_slot: None, ..*x }];
            let out = engine.run(&EnsembleSpec { instances: &one, reducer, ..spec.clone() }, &mut |_, _| {});
            for (s, c) in sum.iter_mut().zip(out.unwrap().density.unwrap()) {
                *s += c;
            }
        }
        sum
    }

    /// Settles a few speeds of the levelling wing on `engine` and checks the density against
    /// `one_run_each_density`.
    fn density_is_the_last_windows_on(engine: &dyn Engine) {
        let mut c = levelling();
        let s = &mut c.sweep;
        // 1880 m/s decays in the first pass; 1898 and 1902 m/s go on.
        (s.speed_from_m_s, s.speed_to_m_s, s.speed_count) = (1880.0, 1904.0, 7);
        (s.density_beta_bins, s.density_beta_limit_rad) = (40, 0.1);
        let settle = SettleConfig { max_duration_s: 28.0, extend_s: Some(5.0), ..Default::default() };
        let plan = super::super::plan(&c).unwrap();
        let instances = plan.instances();
        let spec = plan.ensemble_spec(&instances);
        let keep = GpuRunOptions { keep_states: true, ..Default::default() };
        let out = engine.run_with(&spec, &keep, &mut |_, _| {}).unwrap();
        let first_density = out.density.clone().unwrap();
        let (mut summaries, mut states, mut density) = (out.summaries, out.final_states, out.density);
        let mut durations = vec![c.sweep.duration_s; summaries.len()];
        let outcomes = Outcomes {
            summaries: &mut summaries,
            final_states: &mut states,
            durations_s: &mut durations,
            density: density.as_deref_mut(),
            kept: out.kept,
        };
        let mut recounts = Vec::new();
        let report = run_on(engine, &spec, &settle, outcomes, &mut |_, _| {}, &mut |p| {
            if p.recount {
                recounts.push((p.pass, p.instances));
            }
        })
        .unwrap();
        let n = summaries.len();
        assert!(report.extended > 0 && report.extended < n, "{report:?}");
        let went_on = |i: usize| durations[i] > c.sweep.duration_s + 1e-9;
        let counted = |i: usize| counted_in_density(summaries[i].class);
        let taken = (0..n).filter(|&i| went_on(i) || (!counted(i) && summaries[i].poincare_count > 0)).count();
        let put = (0..n).filter(|&i| went_on(i) && counted(i)).count();
        assert!(put > 0 && taken > put, "some settle, some are left out: {taken} taken out, {put} put in");
        assert_eq!(report.density_rerun_instances, taken + put);
        assert_eq!(recounts, vec![(report.passes + 1, taken), (report.passes + 2, put)], "the recounts are announced");
        let pass_steps = pass_reducer(&spec.reducer, 5.0).total_steps();
        let classes: Vec<Class> = summaries.iter().map(|s| s.class).collect();
        let expected = one_run_each_density(engine, &spec, &durations, &classes, pass_steps);
        let density = density.unwrap();
        assert_eq!(density, expected, "the density is the instances' last windows'");
        assert_ne!(first_density, expected, "the first pass's density alone is not");
        assert!(expected.iter().sum::<u32>() > 100, "the windows have turning points in range");
    }

    #[test]
    fn the_density_counts_each_instance_s_last_window() {
        density_is_the_last_windows_on(&CpuMirrorEngine);
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn the_gpu_density_counts_each_instance_s_last_window() {
        let ctx = crate::gpu::GpuContext::new().expect("a GPU adapter");
        density_is_the_last_windows_on(&crate::gpu::ensemble::GpuEngine::new(&ctx).unwrap());
    }

    #[test]
    fn the_paper_s_cubic_hardening_case_settles_under_the_default_settling() {
        // Fig 15: the paper's hot hardening wing reaches its LCO about 220 s after leaving
        // beta = 0.01 rad. In the calibrated set it does at 1920 m/s in 3 s; this close to
        // the hot flutter speed (1901.59 m/s) its growth is slow enough to take as long:
        // at 1901.64 m/s the f64 reference first comes within 10 % of the LCO bound at
        // 199.8 s (`simulate`).
        let text = include_str!("../../configs/paper/fig15_16_cubic_hardening.toml");
        let mut c = WingConfig::from_toml_str(text, "fig15_16_cubic_hardening.toml").unwrap();
        let s = &mut c.sweep;
        (s.speed_from_m_s, s.speed_to_m_s, s.speed_count) = (1901.64, 1901.64, 1);
        let beta0_deg = 0.01f64.to_degrees();
        (s.beta0_from_deg, s.beta0_to_deg, s.beta0_count) = (beta0_deg, beta0_deg, 1);
        let (s, duration, report) = settle_run(&c, SettleConfig::default());
        assert_eq!(s.class, Class::Lco, "after {duration} s: {:?}", s.envelope);
        assert!(duration > 150.0, "{duration} s: {report:?}");
        assert!(s.q_max_rad[2] > 0.5, "{:?}", s.q_max_rad);
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn the_gpu_settles_as_the_mirror_does() {
        let ctx = crate::gpu::GpuContext::new().expect("a GPU adapter");
        let gpu = crate::gpu::ensemble::GpuEngine::new(&ctx).unwrap();
        let settle = SettleConfig { max_duration_s: 60.0, extend_s: Some(5.0), ..Default::default() };
        let (g, dg, rg) = settle_on(&gpu, &levelling(), settle.clone());
        let (m, dm, rm) = settle_run(&levelling(), settle);
        assert_eq!((g.class, dg, rg.passes), (m.class, dm, rm.passes));
        let rel = (g.q_max_rad[2] - m.q_max_rad[2]).abs() / m.q_max_rad[2];
        assert!(rel < 1e-4, "beta max {} vs {}", g.q_max_rad[2], m.q_max_rad[2]);
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn the_gpu_settles_from_the_states_it_kept_as_from_the_read_back_ones() {
        let ctx = crate::gpu::GpuContext::new().expect("a GPU adapter");
        let gpu = crate::gpu::ensemble::GpuEngine::new(&ctx).unwrap();
        let mut c = levelling();
        let s = &mut c.sweep;
        // 1880 m/s decays in the first pass; 33 of the 42 go on, in 5 passes in all.
        (s.speed_from_m_s, s.speed_to_m_s, s.speed_count) = (1880.0, 1906.0, 14);
        (s.beta0_from_deg, s.beta0_to_deg, s.beta0_count) = (0.25, 1.0, 3);
        let settle = SettleConfig { max_duration_s: 28.0, extend_s: Some(5.0), ..Default::default() };
        let (sk, xk, dk, rk, resumed) = settle_all(&gpu, &c, settle.clone(), true);
        let (sr, xr, dr, rr, uploaded) = settle_all(&gpu, &c, settle, false);
        assert!(rk.passes >= 3 && rk.extended > 0 && rk.extended < sk.len(), "{rk:?}");
        assert_eq!((resumed, uploaded), (rk.passes - 1, 0), "every further pass from kept states, or none");
        assert_eq!((rk.passes, rk.extended, rk.unsettled_left), (rr.passes, rr.extended, rr.unsettled_left));
        assert_eq!(dk, dr);
        // (Debug forms: a summary may hold a NaN, which equals nothing.)
        for (i, (a, b)) in sk.iter().zip(&sr).enumerate() {
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "instance {i}'s summary");
        }
        let bits = |x: &[[f32; 6]]| x.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&xk), bits(&xr), "the same final states, bit for bit");
    }

    #[test]
    fn extension_passes_must_hold_their_window() {
        let e = check(&SettleConfig { max_duration_s: 30.0, extend_s: Some(1.0), ..Default::default() }, 8.0, 2.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sweep.settle.extend_s") && e.contains("record window"), "{e}");
        assert!(
            check(&SettleConfig { max_duration_s: 8.0, extend_s: Some(1.0), ..Default::default() }, 8.0, 2.0).is_ok(),
            "off"
        );
        assert!(
            check(&SettleConfig { max_duration_s: f64::NAN, extend_s: None, ..Default::default() }, 8.0, 2.0).is_err()
        );
        // Left out, a pass is 10 s, or the record window where that is longer.
        assert_eq!((SettleConfig::default().extend_s(2.0), SettleConfig::default().extend_s(20.0)), (10.0, 20.0));
        assert!(check(&SettleConfig::default(), 30.0, 20.0).is_ok());
    }
}
