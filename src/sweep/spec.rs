//! The `[sweep]` table checked, all of it and before anything is allocated: the grid's
//! axes, the time window and its step count, the per-instance limits, the verification and
//! class thresholds, settling, the further axes and the memory the run will need. This is
//! the only validator of `[sweep]`; `plan` builds from what it accepts.

use super::layout;
use super::{axes, settle};
use crate::analysis::ReducerOptions;
use crate::config::{SweepConfig, WingConfig};
use crate::engine::plan::check_steps;
use crate::engine::TraceSample;
use crate::error::{Error, Result};
use crate::model::rhs::RhsCoefficients;

/// A `[sweep]` table that passed every check: its further axes and its airspeed and beta0
/// values.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    pub axes: axes::Axes,
    pub speeds_m_s: Vec<f64>,
    pub beta0_rad: Vec<f64>,
}

impl SweepSpec {
    /// Checks `config`'s `[sweep]` (the model keys each point of the further axes sets
    /// included) and resolves its axes. The first problem is the error, its key named.
    pub fn new(config: &WingConfig) -> Result<Self> {
        let s = &config.sweep;
        // The axes first, then the sizes, and only then is anything allocated.
        check_axis("speed", s.speed_from_m_s, s.speed_to_m_s, s.speed_count)?;
        check_axis("beta0", s.beta0_from_deg, s.beta0_to_deg, s.beta0_count)?;
        let a = config.flow.speed_of_sound_m_s;
        if s.speed_from_m_s <= a {
            return Err(Error::invalid(
                "sweep.speed_from_m_s",
                format!("{} m/s is at or below the speed of sound ({a} m/s)", s.speed_from_m_s),
            ));
        }
        check_window(s)?;
        check_instance_limits(s)?;
        check_verify(&s.verify)?;
        check_classify(&s.classify)?;
        let axes = axes::Axes::resolve(s)?;
        check_sizes(config, &axes)?;
        axes.check_each(config)?;
        let n_instances = s.speed_count * s.beta0_count * axes.point_count();
        if let Some(&i) = s.record_traces.iter().find(|&&i| i >= n_instances) {
            return Err(Error::invalid(
                "sweep.record_traces",
                format!("instance {i} does not exist (the sweep has {n_instances})"),
            ));
        }
        let speeds_m_s = linspace(s.speed_from_m_s, s.speed_to_m_s, s.speed_count);
        let beta0_rad =
            linspace(s.beta0_from_deg, s.beta0_to_deg, s.beta0_count).iter().map(|d| d.to_radians()).collect();
        Ok(SweepSpec { axes, speeds_m_s, beta0_rad })
    }
}

/// Checks one grid axis (`sweep.<key>_from`, `_to`, `_count`): finite, not inverted, not
/// empty, and a single value only once.
fn check_axis(key: &str, from: f64, to: f64, count: usize) -> Result<()> {
    for (k, v) in [("from", from), ("to", to)] {
        if !v.is_finite() {
            return Err(Error::invalid(format!("sweep.{key}_{k}"), format!("{v} is not a finite number")));
        }
    }
    if count == 0 {
        return Err(Error::invalid(format!("sweep.{key}_count"), "the grid is empty (count = 0)"));
    }
    if to < from {
        return Err(Error::invalid(
            format!("sweep.{key}_to"),
            format!("range is inverted: to = {to} is below from = {from}"),
        ));
    }
    if to == from && count > 1 {
        return Err(Error::invalid(
            format!("sweep.{key}_count"),
            format!("{count} points over an empty range (from = to = {from}) repeat one value; use a count of 1"),
        ));
    }
    Ok(())
}

/// `count` evenly spaced values from `from` to `to` (an axis `check_axis` accepted).
fn linspace(from: f64, to: f64, count: usize) -> Vec<f64> {
    if count == 1 {
        return vec![from];
    }
    (0..count).map(|k| from + (to - from) * k as f64 / (count - 1) as f64).collect()
}

/// The time window: a positive step and duration, a transient inside the run, a record
/// window of at least 4 steps, and no run or settling pass longer than the engine's
/// `MAX_STEPS` (the one step limit, checked here under the key that sets it).
fn check_window(s: &SweepConfig) -> Result<()> {
    if !(s.dt_s.is_finite() && s.dt_s > 0.0) {
        return Err(Error::invalid("sweep.dt_s", format!("{} must be a positive number", s.dt_s)));
    }
    if !(s.duration_s.is_finite() && s.duration_s > 0.0) {
        return Err(Error::invalid("sweep.duration_s", format!("{} must be a positive number", s.duration_s)));
    }
    if !(s.transient_s.is_finite() && s.transient_s >= 0.0 && s.transient_s < s.duration_s) {
        return Err(Error::invalid(
            "sweep.transient_s",
            format!(
                "{} s must lie in [0, duration_s = {} s): the transient is longer than the run",
                s.transient_s, s.duration_s
            ),
        ));
    }
    let record_s = s.duration_s - s.transient_s;
    if record_s < 4.0 * s.dt_s {
        return Err(Error::invalid(
            "sweep.duration_s",
            "the record window (duration_s - transient_s) holds fewer than 4 steps",
        ));
    }
    let first = ReducerOptions::from_durations(s.dt_s, s.transient_s, record_s, 1);
    check_steps("sweep.duration_s", first.total_steps(), s.dt_s)?;
    settle::check(&s.settle, s.duration_s, record_s)?;
    if s.settle.settles(s.duration_s) {
        let (_, pass, _) = settle::further_passes(&first, &s.settle);
        check_steps("sweep.settle.extend_s", pass.total_steps(), s.dt_s)?;
    }
    Ok(())
}

/// What each instance holds and how the run is cut: the initial state and beta0, the
/// Poincare ring, dispatches, chunks, traces and the density's range.
fn check_instance_limits(s: &SweepConfig) -> Result<()> {
    if s.initial_state.iter().any(|v| !v.is_finite()) {
        return Err(Error::invalid("sweep.initial_state", "every component must be a finite number"));
    }
    for (key, deg) in [("sweep.beta0_from_deg", s.beta0_from_deg), ("sweep.beta0_to_deg", s.beta0_to_deg)] {
        crate::analysis::ClassifyThresholds::default().check_initial_beta(key, deg.to_radians())?;
    }
    if s.poincare_capacity == 0 || s.poincare_capacity > 4096 {
        return Err(Error::invalid("sweep.poincare_capacity", format!("{} must lie in 1..=4096", s.poincare_capacity)));
    }
    if s.steps_per_dispatch == 0 {
        return Err(Error::invalid("sweep.steps_per_dispatch", "must be at least 1"));
    }
    if !(1..=1 << 24).contains(&s.chunk_instances) {
        return Err(Error::invalid(
            "sweep.chunk_instances",
            format!("{} must be from 1 to {} (2^24)", s.chunk_instances, 1u64 << 24),
        ));
    }
    if s.trace_every == 0 {
        return Err(Error::invalid("sweep.trace_every", "must be at least 1"));
    }
    if !(s.density_beta_limit_rad.is_finite() && s.density_beta_limit_rad > 0.0) {
        return Err(Error::invalid(
            "sweep.density_beta_limit_rad",
            format!("{} must be a positive number", s.density_beta_limit_rad),
        ));
    }
    Ok(())
}

/// The verification's tolerances: positive, and the standard-error counts non-negative.
fn check_verify(v: &crate::config::VerifyTolerances) -> Result<()> {
    for (key, x) in [
        ("sweep.verify.amplitude_rtol", v.amplitude_rtol),
        ("sweep.verify.poincare_rtol", v.poincare_rtol),
        ("sweep.verify.envelope_growth_atol_per_s", v.envelope_growth_atol_per_s),
        ("sweep.verify.lyapunov_atol_per_s", v.lyapunov_atol_per_s),
    ] {
        if !(x.is_finite() && x > 0.0) {
            return Err(Error::invalid(key, format!("{x} must be a positive number")));
        }
    }
    for (key, x) in [
        ("sweep.verify.envelope_growth_stderrs", v.envelope_growth_stderrs),
        ("sweep.verify.lyapunov_stderrs", v.lyapunov_stderrs),
    ] {
        if !(x.is_finite() && x >= 0.0) {
            return Err(Error::invalid(key, format!("{x} must be a non-negative number")));
        }
    }
    Ok(())
}

/// Each `[sweep.classify]` threshold inside the range its rule can use.
fn check_classify(c: &crate::config::ClassifyConfig) -> Result<()> {
    let checks: [(&str, f64, f64, f64); 5] = [
        ("sweep.classify.amplitude_floor_rad", c.amplitude_floor_rad, 1e-30, 1e-2),
        ("sweep.classify.stationary_per_s", c.stationary_per_s, 1e-12, 10.0),
        ("sweep.classify.significance_stderrs", c.significance_stderrs, 0.0, 100.0),
        ("sweep.classify.decay_straightness", c.decay_straightness, 1e-3, 1.0),
        ("sweep.classify.periodicity_tolerance", c.periodicity_tolerance, 1e-12, 0.5),
    ];
    for (key, v, lo, hi) in checks {
        if !(v >= lo && v <= hi) {
            return Err(Error::invalid(key, format!("{v} must lie in [{lo:e}, {hi:e}]")));
        }
    }
    Ok(())
}

/// The most instances one sweep may have (the engine indexes them in 31 bits).
pub const MAX_INSTANCES: f64 = (u32::MAX / 2) as f64;

/// Host memory of one instance of a group while it is marched and written
/// (`groups`), before its Poincare points: its summary, input, state and chunk copies, and
/// the allocator's slack around them (the CPU engine's plateau measured about 1 KB per
/// instance in flight over short windows: the test below).
pub const GROUP_BYTES_PER_INSTANCE: f64 = 512.0;

/// Host memory a sweep plans for, in its parts. The results stream into the store a group
/// at a time, so only the class (one byte) is kept for every instance; two groups are in
/// flight (one marched, one written), the figures keep a bounded set of cells, and the
/// CSV tables, where they are written for a sweep with further axes, are read back from
/// the store whole (without further axes they stream a chunk at a time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostBytes {
    /// The class of every instance and the coefficient blocks (two copies).
    pub instances: f64,
    /// Two groups in flight.
    pub groups: f64,
    /// The figures' cells.
    pub cells: f64,
    /// The CSV tables read back from the store whole (zero without CSV or further axes).
    pub tables: f64,
    /// The density: device, read-back and host copies.
    pub density: f64,
    /// Traces: samples and rows.
    pub traces: f64,
}

impl HostBytes {
    /// For `instances` over `blocks` coefficient blocks, in groups of `group` instances,
    /// with or without further `axes`.
    pub fn of(config: &WingConfig, instances: f64, blocks: f64, group: f64, axes: bool) -> Self {
        let s = &config.sweep;
        let points = s.poincare_capacity as f64;
        let per_block = 2.0 * std::mem::size_of::<RhsCoefficients<f64>>() as f64;
        let samples_per_trace = s.duration_s / s.dt_s / f64::from(s.trace_every.max(1)) + 1.0;
        // The CSV rows are read back whole only with further axes (`app::export`).
        let csv_whole = s.writes(crate::config::OutputKind::Csv, instances as usize) && axes;
        let cell = std::mem::size_of::<super::cells::Cell>() as f64;
        HostBytes {
            instances: instances + blocks * per_block,
            // A host and a device copy of each Poincare point and the store's (41 bytes).
            groups: 2.0 * instances.min(group) * (GROUP_BYTES_PER_INSTANCE + 41.0 * points),
            cells: instances.min(super::cells::MAX_MAP_CELLS as f64) * cell,
            // A row of instances.csv (about 200 bytes) and one of bifurcation.csv per point
            // (60), with their axes' cells.
            tables: if csv_whole { instances * (200.0 + 60.0 * points) } else { 0.0 },
            density: 3.0 * 4.0 * blocks * f64::from(s.density_beta_bins),
            traces: s.record_traces.len() as f64 * samples_per_trace * 2.0 * std::mem::size_of::<TraceSample>() as f64,
        }
    }

    pub fn total(&self) -> f64 {
        self.instances + self.groups + self.cells + self.tables + self.density + self.traces
    }
}

/// Counts and sizes before anything is allocated: the grid's size from its counts, duplicate
/// trace indices, and the memory the run plans for against the budget, the largest part named.
fn check_sizes(config: &WingConfig, axes: &axes::Axes) -> Result<()> {
    let s = &config.sweep;
    let n_parameter = axes.point_count_f64();
    let instances = s.speed_count as f64 * s.beta0_count as f64 * n_parameter;
    let count = crate::budget::human_count;
    if instances > MAX_INSTANCES {
        return Err(Error::invalid(
            "sweep",
            format!(
                "{} instances ({} speeds x {} beta0 x {n_parameter} points of the further axes) exceed the engine's limit of {}: use fewer, or split the grid",
                count(instances),
                s.speed_count,
                s.beta0_count,
                count(MAX_INSTANCES)
            ),
        ));
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some(i) = s.record_traces.iter().find(|&&i| !seen.insert(i)) {
        return Err(Error::invalid("sweep.record_traces", format!("instance {i} is listed twice")));
    }
    let blocks = s.speed_count as f64 * n_parameter;
    // The larger group (a hardware GPU's): the engine is chosen after the plan.
    let group = if s.group_instances > 0 { s.group_instances } else { layout::GROUP_INSTANCES };
    let need = HostBytes::of(config, instances, blocks, group as f64, !axes.axes.is_empty());
    let per_instance = need.instances + need.groups + need.cells + need.tables;
    let (for_what, advice) = if need.density >= per_instance.max(need.traces) {
        (
            format!("a density of {} rows x {} bins", count(blocks), s.density_beta_bins),
            "use a smaller sweep.density_beta_bins",
        )
    } else if need.traces >= per_instance {
        let samples = s.duration_s / s.dt_s / f64::from(s.trace_every);
        (
            format!("{} traces of {} samples", s.record_traces.len(), count(samples)),
            "trace fewer instances or raise sweep.trace_every",
        )
    } else {
        let advice = if need.tables > 0.0 {
            "write no CSV (leave \"csv\" out of sweep.outputs), or use fewer instances"
        } else {
            "use fewer instances or a smaller sweep.poincare_capacity"
        };
        (format!("{} instances", count(instances)), advice)
    };
    crate::budget::MemoryBudget::current()?.check("[sweep]", need.total(), &for_what, advice)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Measured with the CPU engine (groups of one chunk), peak RSS of the default sweep's
    /// model over 0.05 s, store and figures, no CSV: 295 MB at 1e7 instances, 246 MB at
    /// 1e6, 143 MB at 1e5 (two groups, one of them short: `docs/performance-log.md`).
    const MEASURED_PEAK_1E7_BYTES: f64 = 295e6;

    /// What the process holds before its first group (binary, libraries, the plan).
    const MEASURED_BASE_BYTES: f64 = 65e6;

    #[test]
    fn the_memory_estimate_covers_the_measured_peak_without_doubling_it_and_is_flat_in_the_instances() {
        let mut c = WingConfig::embedded_sweep_default();
        c.sweep.outputs = Some(vec![crate::config::OutputKind::Zarr, crate::config::OutputKind::Figures]);
        let group = super::layout::CPU_GROUP_INSTANCES as f64;
        let at = |n: f64| HostBytes::of(&c, n, 2500.0, group, false).total();
        let need = at(1e7) + MEASURED_BASE_BYTES;
        assert!((MEASURED_PEAK_1E7_BYTES..=2.0 * MEASURED_PEAK_1E7_BYTES).contains(&need), "{need} bytes");
        // Beyond two groups and the figures' cells, an instance adds its class byte.
        assert_eq!(at(1e8) - at(1e7), 9e7);
        // CSV with further axes reads every row back: that part grows with the instances.
        c.sweep.outputs = None;
        assert!(HostBytes::of(&c, 1e5, 0.0, group, true).tables > 1e5 * 1000.0);
        assert_eq!(HostBytes::of(&c, 1e5, 0.0, group, false).tables, 0.0, "streamed a chunk at a time");
        assert_eq!(HostBytes::of(&c, 1e6, 0.0, group, true).tables, 0.0, "CSV is off above 1e5 by default");
        // Poincare points and density bins scale it as the buffers do.
        let mut big = c.clone();
        big.sweep.poincare_capacity = 4096;
        assert!(HostBytes::of(&big, 1.0, 0.0, group, false).groups > 4096.0 * 16.0);
        big.sweep.density_beta_bins = 1000;
        assert_eq!(HostBytes::of(&big, 0.0, 10.0, group, false).density, 12.0 * 10.0 * 1000.0);
    }

    #[test]
    fn the_step_limit_is_one_check_under_the_key_that_sets_it() {
        let mut c = WingConfig::embedded_sweep_default();
        c.sweep.dt_s = 1e-9;
        let e = SweepSpec::new(&c).unwrap_err().to_string();
        assert!(e.contains("sweep.duration_s") && e.contains(&MAX_STEPS_TEXT.to_string()), "{e}");
        // A settling pass longer than the limit is named by its own key.
        let mut c = WingConfig::embedded_sweep_default();
        c.sweep.settle.max_duration_s = 1e9;
        c.sweep.settle.extend_s = Some(1e6);
        let e = SweepSpec::new(&c).unwrap_err().to_string();
        assert!(e.contains("sweep.settle.extend_s") && e.contains("exceed the engine's"), "{e}");
        // Just inside it, both pass.
        let mut c = WingConfig::embedded_sweep_default();
        c.sweep.settle.max_duration_s = 1e5;
        c.sweep.settle.extend_s = Some(1e5);
        assert!(SweepSpec::new(&c).is_ok());
    }

    const MAX_STEPS_TEXT: u64 = crate::engine::plan::MAX_STEPS;
}
