//! What a study says per point of its further axes (per sample of a design): the linear
//! flutter speed and the LCO onset, and for a sampled design the rank correlation of both
//! with each sampled key and, on a Saltelli design, their Sobol indices.
//!
//! The LCO onset of a point (`lco_onset_min_m_s`) is the lowest airspeed of the grid at
//! which any beta0 gives an LCO: where the map's LCO region begins. The onset per beta0 is
//! in `SweepRun::lco_ranges` and in the store (`lco_onset_m_s`).

use serde::Serialize;

use crate::config::SampleMethod;
use crate::sweep::sample::{sobol_indices, spearman, SobolIndices};
use crate::sweep::SweepRun;

/// Spearman's rho of the onset and of the flutter speed with one sampled key, over the
/// samples where each exists.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeyCorrelation {
    pub key: String,
    pub lco_onset_min_m_s: Option<f64>,
    pub flutter_speed_m_s: Option<f64>,
}

/// Sobol indices of one output, or why there are none.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Indices {
    Computed(SobolIndices),
    NotComputed { not_computed: String },
}

/// The Sobol indices of a Saltelli design's outputs, per sampled key (in `keys`' order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SobolReport {
    pub keys: Vec<String>,
    pub flutter_speed_m_s: Indices,
    pub lco_onset_min_m_s: Indices,
}

/// What a sampled design's outputs say of its keys.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignReport {
    pub method: SampleMethod,
    pub samples: usize,
    /// Samples with an LCO onset on the grid, and with a flutter speed in the scan.
    pub with_onset: usize,
    pub with_flutter: usize,
    pub spearman: Vec<KeyCorrelation>,
    /// Only for `method = "saltelli"`.
    pub sobol: Option<SobolReport>,
}

impl DesignReport {
    /// One phrase for the summary line: the samples, and the onset's first-order Sobol
    /// indices where computed, else its rank correlations.
    pub fn phrase(&self) -> String {
        let head = format!("{} samples ({} with an LCO onset)", self.samples, self.with_onset);
        let by_key = |pairs: Vec<(&str, Option<f64>)>| {
            pairs
                .into_iter()
                .map(|(k, v)| format!("{k} {}", v.map_or("-".into(), |v| format!("{v:.2}"))))
                .collect::<Vec<_>>()
                .join(", ")
        };
        match &self.sobol {
            Some(SobolReport { keys, lco_onset_min_m_s: Indices::Computed(s), .. }) => {
                let pairs = keys.iter().map(String::as_str).zip(s.first_order.iter().map(|&v| Some(v))).collect();
                format!("{head}, onset Sobol S1: {}", by_key(pairs))
            }
            _ => {
                let pairs = self.spearman.iter().map(|c| (c.key.as_str(), c.lco_onset_min_m_s)).collect();
                format!("{head}, onset Spearman rho: {}", by_key(pairs))
            }
        }
    }
}

/// Spearman's rho over the pairs where `y` exists.
fn rho(x: &[f64], y: &[Option<f64>]) -> Option<f64> {
    let (xs, ys): (Vec<f64>, Vec<f64>) = x.iter().zip(y).filter_map(|(&a, b)| b.map(|b| (a, b))).unzip();
    spearman(&xs, &ys)
}

/// The indices of `y`, or why not: a missing value breaks the design's pairing.
fn indices(y: &[Option<f64>], d: usize, what: &str) -> Indices {
    let missing = y.iter().filter(|v| v.is_none()).count();
    if missing > 0 {
        return Indices::NotComputed {
            not_computed: format!(
                "{missing} of {} samples have no {what}; widen the grid so every sample has one",
                y.len()
            ),
        };
    }
    let v: Vec<f64> = y.iter().flatten().copied().collect();
    match sobol_indices(&v, d) {
        Some(s) => Indices::Computed(s),
        None => Indices::NotComputed { not_computed: "not a Saltelli design's length".into() },
    }
}

impl SweepRun {
    /// The design's report when the sweep has a sampled design (the design is the only
    /// further axis then, or the correlations are over every point).
    pub fn design_report(&self) -> Option<DesignReport> {
        let p = &self.plan;
        let keys = p.axes.sampled()?;
        let method = p.config.sweep.sample.as_ref()?.method;
        let onset = self.lco_onset_min_m_s();
        let flutter = &p.flutter_speeds_m_s;
        let spearman = keys
            .iter()
            .map(|k| {
                let x: Vec<f64> = (0..onset.len()).map(|pt| p.axes.sampled_value(k, pt)).collect();
                KeyCorrelation {
                    key: k.key.clone(),
                    lco_onset_min_m_s: rho(&x, &onset),
                    flutter_speed_m_s: rho(&x, flutter),
                }
            })
            .collect();
        let single = p.axes.axes.len() == 1;
        let sobol = (method == SampleMethod::Saltelli && single).then(|| SobolReport {
            keys: keys.iter().map(|k| k.key.clone()).collect(),
            flutter_speed_m_s: indices(flutter, keys.len(), "flutter speed in the scan"),
            lco_onset_min_m_s: indices(&onset, keys.len(), "LCO onset on the grid"),
        });
        Some(DesignReport {
            method,
            samples: onset.len(),
            with_onset: onset.iter().flatten().count(),
            with_flutter: flutter.iter().flatten().count(),
            spearman,
            sobol,
        })
    }
}
