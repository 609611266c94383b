//! Built-in verification: a deterministic sample of a sweep's instances, always including
//! the instances on either side of every class boundary, is recomputed with the f64
//! Dormand-Prince reference (in parallel) and compared: class, LCO amplitude, Poincare range.

use rayon::prelude::*;
use serde::Serialize;

use super::SweepRun;
use crate::analysis::Class;
use crate::config::VerifyTolerances;
use crate::error::Result;
use crate::reference::{run_reference, DopriOptions};

/// One verified instance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VerifyRow {
    pub instance: usize,
    pub speed_m_s: f64,
    pub beta0_rad: f64,
    pub parameter: Option<f64>,
    /// Next to a class boundary along airspeed.
    pub boundary: bool,
    pub engine_class: Class,
    pub reference_class: Class,
    pub engine_beta_max_rad: f64,
    pub reference_beta_max_rad: f64,
    /// Where both are LCOs.
    pub amplitude_rel_err: Option<f64>,
    pub poincare_rel_err: Option<f64>,
    pub reference_steps: u64,
    pub reference_events: u64,
}

/// The verification of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verification {
    pub samples: usize,
    pub boundary_samples: usize,
    pub class_agreement: usize,
    pub class_mismatches_off_boundary: usize,
    pub max_amplitude_rel_err: Option<f64>,
    pub max_poincare_rel_err: Option<f64>,
    pub tolerances: VerifyTolerances,
    pub reference_rtol: f64,
    pub passed: bool,
    pub rows: Vec<VerifyRow>,
}

/// The sample: every instance beside a class change along airspeed, then evenly spaced
/// instances up to `n` in all; sorted, no repeats.
pub fn select(run: &SweepRun, n: usize) -> Vec<(usize, bool)> {
    let meta = &run.plan.meta;
    let n_beta = run.plan.beta0_rad.len();
    let mut boundary = Vec::new();
    for (i, m) in meta.iter().enumerate() {
        // Instances are ordered (parameter, speed, beta0): the next speed is n_beta on.
        let j = i + n_beta;
        if m.speed_index + 1 < run.plan.speeds_m_s.len() && run.summaries[i].class != run.summaries[j].class {
            boundary.push(i);
            boundary.push(j);
        }
    }
    boundary.sort_unstable();
    boundary.dedup();
    let mut chosen: Vec<(usize, bool)> = boundary.iter().map(|&i| (i, true)).collect();
    let fill = n.saturating_sub(chosen.len());
    let total = meta.len();
    for k in 0..fill.min(total) {
        let i = (k * total) / fill.min(total).max(1) + total / (2 * fill.min(total).max(1));
        let i = i.min(total - 1);
        if !chosen.iter().any(|c| c.0 == i) {
            chosen.push((i, false));
        }
    }
    chosen.sort_unstable();
    chosen
}

fn poincare_range(s: &crate::analysis::TrajectorySummary) -> f64 {
    let (lo, hi) = s.poincare.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.beta_rad), b.max(p.beta_rad)));
    if hi >= lo {
        hi - lo
    } else {
        0.0
    }
}

/// Recomputes the sample with the reference and compares.
pub fn verify(run: &SweepRun, n: usize, tol: &VerifyTolerances) -> Result<Verification> {
    let picks = select(run, n);
    let dopri = DopriOptions { rtol: 1e-9, atol: 1e-14, ..Default::default() };
    let rows: Vec<VerifyRow> = picks
        .par_iter()
        .map(|&(i, boundary)| {
            let inst = &run.plan.instances[i];
            let m = &run.plan.meta[i];
            let reference = run_reference(&run.plan.coefficients[inst.coefficient_index as usize], inst.x0, &run.plan.reducer, &dopri, |_, _, _| {})?;
            let (e, r) = (&run.summaries[i], &reference.summary);
            let both_lco = e.class == Class::Lco && r.class == Class::Lco;
            let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
            Ok(VerifyRow {
                instance: i,
                speed_m_s: m.speed_m_s,
                beta0_rad: m.beta0_rad,
                parameter: m.parameter,
                boundary,
                engine_class: e.class,
                reference_class: r.class,
                engine_beta_max_rad: e.q_max_rad[2],
                reference_beta_max_rad: r.q_max_rad[2],
                amplitude_rel_err: both_lco.then(|| rel(e.q_max_rad[2], r.q_max_rad[2])),
                poincare_rel_err: both_lco.then(|| rel(poincare_range(e), poincare_range(r))),
                reference_steps: reference.stats.steps_accepted,
                reference_events: reference.stats.events,
            })
        })
        .collect::<Result<_>>()?;
    let max = |f: &dyn Fn(&VerifyRow) -> Option<f64>| rows.iter().filter_map(f).fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))));
    let max_amplitude_rel_err = max(&|r| r.amplitude_rel_err);
    let max_poincare_rel_err = max(&|r| r.poincare_rel_err);
    let class_agreement = rows.iter().filter(|r| r.engine_class == r.reference_class).count();
    let class_mismatches_off_boundary = rows.iter().filter(|r| r.engine_class != r.reference_class && !r.boundary).count();
    let passed = class_mismatches_off_boundary <= tol.class_mismatches
        && max_amplitude_rel_err.is_none_or(|e| e <= tol.amplitude_rtol)
        && max_poincare_rel_err.is_none_or(|e| e <= tol.poincare_rtol);
    Ok(Verification {
        samples: rows.len(),
        boundary_samples: rows.iter().filter(|r| r.boundary).count(),
        class_agreement,
        class_mismatches_off_boundary,
        max_amplitude_rel_err,
        max_poincare_rel_err,
        tolerances: tol.clone(),
        reference_rtol: dopri.rtol,
        passed,
        rows,
    })
}

impl Verification {
    /// The table printed after a sweep.
    pub fn table(&self) -> String {
        let mut s = format!(
            "verification against f64 Dormand-Prince (rtol {:.0e}): {} samples ({} at class boundaries)\n",
            self.reference_rtol, self.samples, self.boundary_samples
        );
        s += "  instance  speed_m_s  beta0_deg  engine     reference  amp_rel_err  poincare_rel_err\n";
        for r in &self.rows {
            let f = |v: Option<f64>| v.map(|v| format!("{v:.2e}")).unwrap_or_else(|| "-".into());
            s += &format!(
                "  {:>8}  {:>9.2}  {:>9.3}  {:<9}  {:<9}  {:>11}  {:>16}{}\n",
                r.instance,
                r.speed_m_s,
                r.beta0_rad.to_degrees(),
                r.engine_class.as_str(),
                r.reference_class.as_str(),
                f(r.amplitude_rel_err),
                f(r.poincare_rel_err),
                if r.boundary { "  (boundary)" } else { "" }
            );
        }
        s += &format!(
            "  classes agree {}/{}, off-boundary mismatches {} (allowed {}); max amplitude error {} (tol {:.0e}); max Poincare error {} (tol {:.0e}): {}",
            self.class_agreement,
            self.samples,
            self.class_mismatches_off_boundary,
            self.tolerances.class_mismatches,
            self.max_amplitude_rel_err.map(|v| format!("{v:.2e}")).unwrap_or_else(|| "-".into()),
            self.tolerances.amplitude_rtol,
            self.max_poincare_rel_err.map(|v| format!("{v:.2e}")).unwrap_or_else(|| "-".into()),
            self.tolerances.poincare_rtol,
            if self.passed { "PASS" } else { "FAIL" }
        );
        s
    }
}
