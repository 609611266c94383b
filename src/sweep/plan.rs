//! A sweep's plan: the `[sweep]` grid checked and built into coefficient blocks (one per
//! airspeed and point of the further axes), the instances' places, and the memory the run
//! will need, all before any work.

use rayon::prelude::*;

use super::layout::{self, InstanceMeta};
use super::{axes, settle};
use crate::analysis::{LyapunovOptions, ReducerOptions};
use crate::config::WingConfig;
use crate::engine::{DensitySpec, EnsembleInstance, EnsembleSpec, TraceSample};
use crate::error::{Error, Result};
use crate::model::rhs::RhsCoefficients;
use crate::model::Model;

/// A validated sweep, ready to run.
#[derive(Debug, Clone)]
pub struct SweepPlan {
    pub config: WingConfig,
    pub speeds_m_s: Vec<f64>,
    pub beta0_rad: Vec<f64>,
    /// The further axes after airspeed and beta0.
    pub axes: axes::Axes,
    /// Each point's linear flutter speed (the first flutter crossing of
    /// `linear::DEFAULT_SCAN`), None where it has none in that range.
    pub flutter_speeds_m_s: Vec<Option<f64>>,
    pub coefficients: Vec<RhsCoefficients<f64>>,
    /// Each point's initial state (beta set per instance from `beta0_rad`). The instances
    /// themselves are made when they run (`instance`, `meta`): none is held for the whole
    /// sweep.
    pub point_x0: Vec<[f64; 6]>,
    pub reducer: ReducerOptions,
    pub density: Option<DensitySpec>,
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

/// RK4 is stable for omega dt up to about 2.78 (on the imaginary axis).
pub const RK4_STABILITY_OMEGA_DT: f64 = 2.78;

/// A step that cannot follow the structure's fastest in-vacuo mode only produces an instant
/// divergence (and a reference that must resolve the mode), so it is refused before work.
fn check_step_resolves(model: &Model, dt_s: f64) -> Result<()> {
    let f_max = model.in_vacuo_frequencies_hz()?.into_iter().fold(0.0, f64::max);
    let omega = 2.0 * std::f64::consts::PI * f_max;
    if omega * dt_s <= RK4_STABILITY_OMEGA_DT {
        return Ok(());
    }
    Err(Error::invalid(
        "sweep.dt_s",
        format!(
            "{dt_s} s cannot follow the structure's {f_max:.3e} Hz in-vacuo mode: RK4 is stable only for dt below \
             {:.3e} s ({RK4_STABILITY_OMEGA_DT} / omega); check springs.*, or use a smaller dt_s",
            RK4_STABILITY_OMEGA_DT / omega
        ),
    ))
}

/// One point's structure: its coefficient block per airspeed, its initial state and its
/// flutter speed.
struct PointBlocks {
    coefficients: Vec<RhsCoefficients<f64>>,
    x0: [f64; 6],
    flutter_speed_m_s: Option<f64>,
}

impl PointBlocks {
    fn build(config: &WingConfig, axes: &axes::Axes, speeds_m_s: &[f64], point: usize) -> Result<Self> {
        let s = &config.sweep;
        let (c, x0) = axes.apply(config, s.initial_state, point)?;
        let model = Model::from_config(&c)?;
        check_step_resolves(&model, s.dt_s)?;
        let coefficients = speeds_m_s.iter().map(|&u| RhsCoefficients::from_model(&model, u)).collect::<Result<_>>()?;
        Ok(PointBlocks { coefficients, x0, flutter_speed_m_s: flutter_speed(&model)? })
    }
}

/// A structure's linear flutter speed over `linear::DEFAULT_SCAN` (from just above the
/// speed of sound where that is higher), None without a flutter crossing in it.
fn flutter_speed(model: &Model) -> Result<Option<f64>> {
    let mut range = crate::linear::DEFAULT_SCAN;
    range.from_m_s = range.from_m_s.max(1.001 * model.flow.speed_of_sound_m_s);
    if range.from_m_s >= range.to_m_s {
        return Ok(None);
    }
    Ok(crate::linear::scan(model, range)?.first_flutter().map(|c| c.speed_m_s))
}

/// Validates `[sweep]` and builds the coefficient blocks and instances.
/// The class rules' thresholds of a `[sweep.classify]` table (the divergence bound fixed).
pub fn classify_thresholds(c: &crate::config::ClassifyConfig) -> crate::analysis::ClassifyThresholds {
    crate::analysis::ClassifyThresholds {
        amplitude_floor_rad: c.amplitude_floor_rad,
        stationary_per_s: c.stationary_per_s,
        significance_stderrs: c.significance_stderrs,
        decay_straightness: c.decay_straightness,
        periodicity_tolerance: c.periodicity_tolerance,
        ..Default::default()
    }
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

pub fn plan(config: &WingConfig) -> Result<SweepPlan> {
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
    if (s.duration_s - s.transient_s) < 4.0 * s.dt_s {
        return Err(Error::invalid(
            "sweep.duration_s",
            "the record window (duration_s - transient_s) holds fewer than 4 steps",
        ));
    }
    if s.duration_s / s.dt_s > 4.0e9 {
        return Err(Error::invalid("sweep.dt_s", "more than 4e9 steps per instance"));
    }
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
    for (key, v) in [
        ("sweep.verify.amplitude_rtol", s.verify.amplitude_rtol),
        ("sweep.verify.poincare_rtol", s.verify.poincare_rtol),
        ("sweep.verify.envelope_growth_atol_per_s", s.verify.envelope_growth_atol_per_s),
        ("sweep.verify.lyapunov_atol_per_s", s.verify.lyapunov_atol_per_s),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::invalid(key, format!("{v} must be a positive number")));
        }
    }
    for (key, v) in [
        ("sweep.verify.envelope_growth_stderrs", s.verify.envelope_growth_stderrs),
        ("sweep.verify.lyapunov_stderrs", s.verify.lyapunov_stderrs),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::invalid(key, format!("{v} must be a non-negative number")));
        }
    }
    for (key, v) in [("sweep.verify.amplitude_rtol", s.verify.amplitude_rtol)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::invalid(key, format!("{v} must be a positive number")));
        }
    }
    check_classify(&s.classify)?;
    settle::check(&s.settle, s.duration_s, s.duration_s - s.transient_s)?;
    let axes = axes::Axes::resolve(s)?;
    check_sizes(config, &axes)?;
    axes.check_each(config)?;
    let speeds_m_s = linspace(s.speed_from_m_s, s.speed_to_m_s, s.speed_count);
    let beta0_deg = linspace(s.beta0_from_deg, s.beta0_to_deg, s.beta0_count);
    let beta0_rad: Vec<f64> = beta0_deg.iter().map(|d| d.to_radians()).collect();
    let n_points = axes.point_count();
    let n_instances = speeds_m_s.len() * beta0_rad.len() * n_points;
    if let Some(&i) = s.record_traces.iter().find(|&&i| i >= n_instances) {
        return Err(Error::invalid(
            "sweep.record_traces",
            format!("instance {i} does not exist (the sweep has {n_instances})"),
        ));
    }
    // Each point's structure on all cores; the first bad point (in point order) is named.
    let built: Vec<Result<PointBlocks>> =
        (0..n_points).into_par_iter().map(|point| PointBlocks::build(config, &axes, &speeds_m_s, point)).collect();
    let mut coefficients = Vec::with_capacity(speeds_m_s.len() * n_points);
    let mut point_x0 = Vec::with_capacity(n_points);
    let mut flutter_speeds_m_s = Vec::with_capacity(n_points);
    for b in built {
        let b = b?;
        coefficients.extend(b.coefficients);
        point_x0.push(b.x0);
        flutter_speeds_m_s.push(b.flutter_speed_m_s);
    }
    let reducer = ReducerOptions {
        thresholds: classify_thresholds(&s.classify),
        // The rate weight of the shadow's norm from the first block's structure.
        lyapunov: coefficients.first().filter(|_| s.lyapunov).map(|c| LyapunovOptions::for_block(s.dt_s, c)),
        ..ReducerOptions::from_durations(s.dt_s, s.transient_s, s.duration_s - s.transient_s, s.poincare_capacity)
    };
    let density = (s.density_beta_bins > 0).then(|| DensitySpec {
        rows: coefficients.len() as u32,
        beta_bins: s.density_beta_bins,
        beta_lo_rad: -s.density_beta_limit_rad,
        beta_hi_rad: s.density_beta_limit_rad,
    });
    Ok(SweepPlan {
        config: config.clone(),
        speeds_m_s,
        beta0_rad,
        axes,
        flutter_speeds_m_s,
        coefficients,
        point_x0,
        reducer,
        density,
    })
}

impl SweepPlan {
    /// The chunk shape of the plan's store (`sweep.chunk_instances` a chunk, the trailing
    /// dimensions whole: `layout::chunk_shape`).
    pub fn chunk_shape(&self) -> Vec<u64> {
        layout::chunk_shape(&self.store_shape(), self.config.sweep.chunk_instances)
    }

    /// The chunks of the plan's store, in its order: the units a sweep streams (`groups`).
    pub fn chunks(&self) -> Vec<layout::Chunk> {
        layout::chunks(&self.store_shape(), &self.chunk_shape())
    }

    /// The reduction that gives the last window of an instance that ran `duration_s` in
    /// all, from its start: the first pass's, with the transient lengthened by the settling
    /// passes it ran.
    pub fn reducer_after(&self, duration_s: f64) -> ReducerOptions {
        let r = self.reducer;
        let total = (duration_s / r.dt_s).round() as u64;
        ReducerOptions { transient_steps: total.saturating_sub(r.record_steps).max(r.transient_steps), ..r }
    }

    /// The sweep's instances: airspeeds x beta0 x points.
    pub fn instance_count(&self) -> usize {
        self.speeds_m_s.len() * self.beta0_rad.len() * self.axes.point_count()
    }

    /// Where instance `i` sits. Instances are ordered (point, airspeed, beta0).
    pub fn meta(&self, i: usize) -> InstanceMeta {
        let (ns, nb) = (self.speeds_m_s.len(), self.beta0_rad.len());
        let (speed_index, beta_index) = ((i / nb) % ns, i % nb);
        InstanceMeta {
            speed_m_s: self.speeds_m_s[speed_index],
            beta0_rad: self.beta0_rad[beta_index],
            speed_index,
            beta_index,
            point_index: i / (ns * nb),
        }
    }

    /// Instance `i` as the engines take it.
    pub fn instance(&self, i: usize) -> EnsembleInstance {
        let m = self.meta(i);
        let mut x0 = self.point_x0[m.point_index];
        x0[2] = m.beta0_rad;
        let row = (m.point_index * self.speeds_m_s.len() + m.speed_index) as u32;
        let trace_slot = self.config.sweep.record_traces.iter().position(|&t| t == i).map(|k| k as u32);
        EnsembleInstance { coefficient_index: row, x0, density_row: row, trace_slot }
    }

    /// The store's grid: (airspeed, beta0, each further axis) sizes.
    pub fn store_shape(&self) -> Vec<u64> {
        let mut shape = vec![self.speeds_m_s.len() as u64, self.beta0_rad.len() as u64];
        shape.extend(self.axes.axes.iter().map(|a| a.values.len() as u64));
        shape
    }

    /// The instance at store position `k` (`layout`).
    pub fn instance_at(&self, k: usize) -> usize {
        let (ns, nb, np) = (self.speeds_m_s.len(), self.beta0_rad.len(), self.axes.point_count());
        let (cell, point) = (k / np, k % np);
        (point * ns + cell / nb) * nb + cell % nb
    }

    /// The store position of instance `i` (`instance_at` inverted).
    pub fn position_of(&self, i: usize) -> usize {
        let cells = self.speeds_m_s.len() * self.beta0_rad.len();
        (i % cells) * self.axes.point_count() + i / cells
    }

    /// A spec that runs `instances` as this sweep runs them.
    pub fn ensemble_spec<'a>(&'a self, instances: &'a [EnsembleInstance]) -> EnsembleSpec<'a> {
        EnsembleSpec {
            coefficients: &self.coefficients,
            instances,
            reducer: self.reducer,
            density: self.density,
            steps_per_dispatch: self.config.sweep.steps_per_dispatch,
            max_batch_instances: None,
            trace_every: self.config.sweep.trace_every,
            keep_raw: false,
            // A sweep does not pay for the instrument; `bench` times the kernel alone.
            kernel_timestamps: false,
            keep_states: false,
            resume: None,
        }
    }

    /// Every instance, in order (for small runs and tests).
    pub fn instances(&self) -> Vec<EnsembleInstance> {
        (0..self.instance_count()).map(|i| self.instance(i)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_classify_table_s_defaults_are_the_rules_defaults_and_bad_values_are_refused() {
        let c = crate::config::ClassifyConfig::default();
        assert_eq!(classify_thresholds(&c), crate::analysis::ClassifyThresholds::default());
        let mut cfg = WingConfig::embedded_sweep_default();
        assert_eq!(plan(&cfg).unwrap().reducer.thresholds, classify_thresholds(&cfg.sweep.classify));
        cfg.sweep.classify.decay_straightness = 1.5;
        let e = plan(&cfg).err().unwrap().to_string();
        assert!(e.contains("sweep.classify.decay_straightness"), "{e}");
    }

    #[test]
    fn the_embedded_default_sweep_is_the_hot_freeplay_map_of_the_issue() {
        let c = WingConfig::embedded_sweep_default();
        assert_eq!(c.thermal.field, crate::config::FieldName::Spike1);
        assert_eq!(c.hinge.kind, crate::config::HingeKind::Freeplay);
        let p = plan(&c).unwrap();
        assert_eq!((p.speeds_m_s[0], *p.speeds_m_s.last().unwrap()), (1850.0, 2100.0));
        assert!(
            (p.beta0_rad[0] + 5f64.to_radians()).abs() < 1e-15
                && (p.beta0_rad.last().unwrap() - 5f64.to_radians()).abs() < 1e-15
        );
        assert_eq!(p.instance_count(), p.speeds_m_s.len() * p.beta0_rad.len());
        // Instances are ordered (point, speed, beta0), as `verify::select` assumes.
        assert_eq!(p.meta(1).beta_index, 1);
        assert_eq!(p.meta(p.beta0_rad.len()).speed_index, 1);
    }

    /// Measured with the CPU engine (groups of one chunk), peak RSS of the default sweep's
    /// model over 0.05 s, store and figures, no CSV: 295 MB at 1e7 instances, 246 MB at
    /// 1e6, 143 MB at 1e5 (two groups, one of them short: `docs/performance.md`).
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
    fn the_older_parameter_axis_still_multiplies_the_grid() {
        use crate::config::{ParameterAxis, SweepParameter};
        let mut c = WingConfig::embedded_sweep_default();
        c.sweep.speed_count = 3;
        c.sweep.beta0_count = 2;
        c.sweep.parameter = Some(ParameterAxis { name: SweepParameter::HingeDelta, values: vec![1e-4, 2e-4] });
        let p = plan(&c).unwrap();
        assert_eq!(p.instance_count(), 12);
        assert_eq!(p.coefficients.len(), 6);
        assert_eq!(p.coefficients[3].hinge.delta_rad, 2e-4);
        assert_eq!(p.axes.keys(), vec!["hinge.delta_rad"]);
        c.sweep.parameter = Some(ParameterAxis { name: SweepParameter::BlendWeight, values: vec![0.5] });
        assert!(plan(&c).unwrap_err().to_string().contains("thermal.blend"));
        c.sweep.parameter = Some(ParameterAxis { name: SweepParameter::HingeDelta, values: vec![-1.0] });
        assert!(plan(&c).unwrap_err().to_string().contains("hinge.delta_rad"));
    }

    #[test]
    fn axes_over_model_keys_and_the_initial_state_make_one_block_row_per_point_and_speed() {
        use crate::config::{AxisConfig, AxisValue};
        let mut c = WingConfig::embedded_sweep_default();
        c.sweep.speed_count = 2;
        c.sweep.beta0_count = 3;
        let axis = |key: &str, v: Vec<AxisValue>| AxisConfig {
            key: key.into(),
            values: Some(v),
            from: None,
            to: None,
            count: None,
            spacing: None,
        };
        c.sweep.axes = vec![
            axis("hinge.delta_rad", vec![AxisValue::Number(1e-4), AxisValue::Number(3e-4)]),
            axis("initial_state.theta_rad", vec![AxisValue::Number(0.0), AxisValue::Number(0.02)]),
        ];
        let p = plan(&c).unwrap();
        assert_eq!((p.instance_count(), p.coefficients.len()), (24, 8));
        // Point 3 is (delta 3e-4, theta 0.02): its instances start at 3 x 2 x 3.
        let i = 18;
        assert_eq!(p.meta(i).point_index, 3);
        assert_eq!(p.coefficients[p.instance(i).coefficient_index as usize].hinge.delta_rad, 3e-4);
        assert_eq!(p.instance(i).x0[1], 0.02);
        c.sweep.parameter =
            Some(crate::config::ParameterAxis { name: crate::config::SweepParameter::HingeDelta, values: vec![1e-4] });
        assert!(plan(&c).unwrap_err().to_string().contains("[[sweep.axes]]"));
    }
}
