//! A sweep's plan: the `[sweep]` grid checked and built into coefficient blocks (one per
//! airspeed and point of the further axes), the instances' places, and the memory the run
//! will need, all before any work.

use rayon::prelude::*;

use super::axes;
use super::layout::{self, InstanceMeta};
use super::spec::SweepSpec;
use crate::analysis::{LyapunovOptions, ReducerOptions};
use crate::config::WingConfig;
use crate::engine::{DensitySpec, EnsembleInstance, EnsembleSpec};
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
        let model = Model::from_config(&c);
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

/// Builds a sweep from its config, checked first (`SweepSpec::new`, the only validator of
/// `[sweep]`): the coefficient blocks of every point, on all cores, and the reduction.
pub fn plan(config: &WingConfig) -> Result<SweepPlan> {
    let SweepSpec { axes, speeds_m_s, beta0_rad } = SweepSpec::new(config)?;
    let s = &config.sweep;
    let n_points = axes.point_count();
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
            trace_every: self.config.sweep.trace_every,
            keep_raw: false,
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
