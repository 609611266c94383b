//! What a run says per point of its further axes: the linear flutter speed and the LCO
//! onset (the lowest airspeed of the grid at which any beta0 gives an LCO; the onset per
//! beta0 is `SweepRun::lco_ranges`).

use serde::Serialize;

use super::SweepRun;
use crate::config::AxisValue;

/// One row of `points.csv` (after the point's axis cells).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct PointRow {
    pub flutter_speed_m_s: Option<f64>,
    pub lco_onset_min_m_s: Option<f64>,
}

impl SweepRun {
    /// Each point's lowest LCO onset over beta0 (None where no beta0 gives an LCO).
    pub fn lco_onset_min_m_s(&self) -> Vec<Option<f64>> {
        let nb = self.plan.beta0_rad.len();
        let ranges = self.lco_ranges();
        (0..self.plan.axes.point_count())
            .map(|pt| ranges[pt * nb..(pt + 1) * nb].iter().filter_map(|r| r.onset_m_s).reduce(f64::min))
            .collect()
    }

    /// `points.csv`'s rows, by point.
    pub fn point_rows(&self) -> Vec<(Vec<AxisValue>, PointRow)> {
        let onsets = self.lco_onset_min_m_s();
        (0..self.plan.axes.point_count())
            .map(|pt| {
                let row =
                    PointRow { flutter_speed_m_s: self.plan.flutter_speeds_m_s[pt], lco_onset_min_m_s: onsets[pt] };
                (self.plan.axes.cells(pt), row)
            })
            .collect()
    }
}
