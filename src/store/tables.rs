//! The sweep's tables, one row type each: `instances.csv`, `bifurcation.csv` and
//! `density.csv`. A row is its place on the grid (airspeed, beta0), one column per further
//! axis named by its key, then the row's own fields. A finished run's rows and the rows
//! read back from its store (`store::read_tables`) are the same types, so the CSV a sweep
//! writes and the CSV `wingsweep export` writes come from one code path.

use serde::Serialize;

use crate::analysis::classify::MAX_PERIOD;
use crate::analysis::{Periodicity, TrajectorySummary};
use crate::config::AxisValue;
use crate::sweep::points::PointRow;

/// Where a row sits on the airspeed x beta0 grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct At {
    pub speed_m_s: f64,
    pub beta0_rad: f64,
}

/// One instance's results (after its place and its axes' values).
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct InstanceRow {
    pub class: &'static str,
    /// Simulated time at the end of the instance's last window (longer once settling ran it on).
    pub duration_s: f64,
    /// Empty when the instance diverged before the record window.
    pub beta_min_rad: Option<f64>,
    pub beta_max_rad: Option<f64>,
    pub beta_rms_rad: Option<f64>,
    pub fundamental_hz: Option<f64>,
    pub poincare_count: u64,
    pub poincare_distinct: usize,
    /// `period-n`, `aperiodic`, `quasi-periodic` or `chaotic`, for LCOs.
    pub periodicity: Option<String>,
    /// The envelope growth rate sigma and its standard error (`analysis::envelope`).
    pub envelope_growth_per_s: Option<f64>,
    pub envelope_growth_stderr_per_s: Option<f64>,
    /// The largest Lyapunov exponent and its standard error (`analysis::lyapunov`; empty
    /// unless `lyapunov = true`).
    pub lyapunov_per_s: Option<f64>,
    pub lyapunov_stderr_per_s: Option<f64>,
    pub diverged_at_s: Option<f64>,
}

impl InstanceRow {
    pub fn of(r: &TrajectorySummary, duration_s: f64) -> Self {
        InstanceRow {
            class: r.class.as_str(),
            duration_s,
            beta_min_rad: Some(r.q_min_rad[2]).filter(|v| v.is_finite()),
            beta_max_rad: Some(r.q_max_rad[2]).filter(|v| v.is_finite()),
            beta_rms_rad: Some(r.q_rms_rad[2]).filter(|v| v.is_finite()),
            fundamental_hz: r.fundamental_hz,
            poincare_count: r.poincare_count,
            poincare_distinct: r.poincare_distinct,
            periodicity: r.periodicity.map(|p| p.name()),
            envelope_growth_per_s: r.envelope.per_s,
            envelope_growth_stderr_per_s: r.envelope.stderr_per_s,
            lyapunov_per_s: r.lyapunov.and_then(|l| l.per_s),
            lyapunov_stderr_per_s: r.lyapunov.and_then(|l| l.stderr_per_s),
            diverged_at_s: r.diverged_at_s,
        }
    }
}

/// One Poincare point of an instance (after its place and its axes' values).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct BifurcationRow {
    pub beta_rad: f64,
    pub maximum: bool,
}

/// One non-empty bin of the Poincare density (after its airspeed and its axes' values).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct DensityRow {
    pub beta_lo_rad: f64,
    pub beta_hi_rad: f64,
    pub count: u32,
}

/// The airspeed column of a density row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct SpeedAt {
    pub speed_m_s: f64,
}

/// A row type's column names, from its default value.
pub fn header_of<R: Serialize + Default>() -> Vec<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    // A flat struct of scalars always serializes; an empty header would show at once.
    let _ = w.serialize(R::default());
    let text = w.into_inner().unwrap_or_default();
    let line = String::from_utf8_lossy(&text).lines().next().unwrap_or_default().to_string();
    line.split(',').map(str::to_string).collect()
}

/// The columns of a table: `lead`'s, one per axis key, then `rest`'s.
pub fn columns<L: Serialize + Default, R: Serialize + Default>(keys: &[&str]) -> Vec<String> {
    let mut h = header_of::<L>();
    h.extend(keys.iter().map(|k| k.to_string()));
    h.extend(header_of::<R>());
    h
}

/// The periodicity's code in the store: 0 none, n for period-n, then aperiodic,
/// quasi-periodic, chaotic.
pub fn periodicity_code(p: Option<Periodicity>) -> u8 {
    let top = MAX_PERIOD as u8;
    match p {
        None => 0,
        Some(Periodicity::Period(n)) => n.min(MAX_PERIOD) as u8,
        Some(Periodicity::Aperiodic) => top + 1,
        Some(Periodicity::QuasiPeriodic) => top + 2,
        Some(Periodicity::Chaotic) => top + 3,
    }
}

/// Every periodicity code's name, in code order (`periodicity_code`), "none" first.
pub fn periodicity_names() -> Vec<String> {
    let mut names = vec!["none".to_string()];
    names.extend((1..=MAX_PERIOD).map(|n| Periodicity::Period(n).name()));
    names.extend([Periodicity::Aperiodic, Periodicity::QuasiPeriodic, Periodicity::Chaotic].map(|p| p.name()));
    names
}

/// The non-empty density bins as rows, by (point, airspeed, bin); `count(point, speed,
/// bin)` reads the counts wherever they are (the run's rows or the store's array).
pub fn density_rows(
    speeds_m_s: &[f64],
    axes: &crate::sweep::axes::Axes,
    d: &crate::engine::DensitySpec,
    count: impl Fn(usize, usize, usize) -> u32,
) -> Vec<(SpeedAt, Vec<AxisValue>, DensityRow)> {
    let mut rows = Vec::new();
    for pt in 0..axes.point_count() {
        let cells = axes.cells(pt);
        for (s, &speed_m_s) in speeds_m_s.iter().enumerate() {
            for b in 0..d.beta_bins as usize {
                let count = count(pt, s, b);
                if count > 0 {
                    let cell = DensityRow { beta_lo_rad: d.edge_rad(b), beta_hi_rad: d.edge_rad(b + 1), count };
                    rows.push((SpeedAt { speed_m_s }, cells.clone(), cell));
                }
            }
        }
    }
    rows
}

/// `points.csv`'s columns: the axes' cells (`Axes::column_keys`), then the point's results.
pub fn point_columns(keys: &[&str]) -> Vec<String> {
    let mut h: Vec<String> = keys.iter().map(|k| k.to_string()).collect();
    h.extend(header_of::<PointRow>());
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_put_the_axes_between_the_place_and_the_fields() {
        let h = columns::<At, BifurcationRow>(&["hinge.delta_rad"]);
        assert_eq!(h, ["speed_m_s", "beta0_rad", "hinge.delta_rad", "beta_rad", "maximum"]);
        assert_eq!(header_of::<InstanceRow>().len(), 14);
    }

    #[test]
    fn periodicity_codes_name_every_periodicity_once() {
        let names = periodicity_names();
        for p in [None, Some(Periodicity::Period(3)), Some(Periodicity::Chaotic), Some(Periodicity::Aperiodic)] {
            assert_eq!(names[periodicity_code(p) as usize], p.map_or("none".into(), |p| p.name()));
        }
        assert_eq!(names.len(), MAX_PERIOD + 4);
    }
}
