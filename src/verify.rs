//! Built-in verification: a deterministic sample of a sweep's instances (the instances on
//! either side of the class boundaries, thinned evenly beyond a limit, and instances spread
//! over the grid) is recomputed with the f64 Dormand-Prince reference (in parallel) and
//! compared: class, LCO amplitude, Poincare range.

use rayon::prelude::*;
use serde::Serialize;

use crate::analysis::{Class, TrajectorySummary};
use crate::config::VerifyTolerances;
use crate::error::{Error, Result};
use crate::reference::{run_reference, DopriOptions};
use crate::sweep::SweepRun;

/// One verified instance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VerifyRow {
    pub instance: usize,
    pub speed_m_s: f64,
    pub beta0_rad: f64,
    /// The grid point over the further axes (`SweepPlan::axes`).
    pub point: usize,
    /// Next to a class boundary along airspeed.
    pub boundary: bool,
    pub engine_class: Class,
    pub reference_class: Class,
    /// The reference's class over a record window twice as long.
    pub reference_long_class: Class,
    /// The reference run on past the engine's end to its settled end (`settled_end`)...
    pub settled_class: Class,
    /// ...and the simulated time it ended at (s).
    pub settled_at_s: f64,
    pub engine_beta_max_rad: f64,
    pub reference_beta_max_rad: f64,
    /// Where both are LCOs.
    pub amplitude_rel_err: Option<f64>,
    pub poincare_rel_err: Option<f64>,
    /// |sigma engine - sigma reference| (1/s), where neither diverged and both have a fit...
    pub envelope_growth_err_per_s: Option<f64>,
    /// ...and what the tolerances allow it for this instance.
    pub envelope_growth_allowed_per_s: Option<f64>,
    /// |lambda engine - lambda reference| (1/s), where it was measured and neither diverged...
    pub lyapunov_err_per_s: Option<f64>,
    /// ...and what the tolerances allow it for this instance.
    pub lyapunov_allowed_per_s: Option<f64>,
    pub reference_steps: u64,
    pub reference_events: u64,
}

/// The verification of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verification {
    pub samples: usize,
    pub boundary_samples: usize,
    /// Instances beside a class boundary, of which `boundary_samples` were verified.
    pub boundary_candidates: usize,
    pub class_agreement: usize,
    pub class_mismatches_off_boundary: usize,
    /// Samples whose reference class changes when the record window doubles.
    pub window_sensitive: usize,
    /// Samples whose class at the reference's settled end is not the engine's final class.
    pub unsettled_at_end: usize,
    /// Simulated time the long runs added past the engine's ends, all samples (s).
    pub settled_run_s: f64,
    pub max_amplitude_rel_err: Option<f64>,
    pub max_poincare_rel_err: Option<f64>,
    pub max_envelope_growth_err_per_s: Option<f64>,
    /// Rows whose envelope growth rates differ by more than allowed.
    pub envelope_growth_failures: usize,
    pub max_lyapunov_err_per_s: Option<f64>,
    /// Rows whose Lyapunov exponents differ by more than allowed.
    pub lyapunov_failures: usize,
    pub tolerances: VerifyTolerances,
    pub reference_rtol: f64,
    pub passed: bool,
    pub rows: Vec<VerifyRow>,
}

/// The sample (sorted, no repeats, each flagged when it sits at a class boundary) and the
/// number of boundary instances there were: every instance beside a class change along
/// airspeed, evenly thinned to `boundary_limit` where there are more, then evenly spaced
/// instances up to `n` more.
pub fn select(run: &SweepRun, n: usize, boundary_limit: usize) -> (Vec<(usize, bool)>, usize) {
    let p = &run.plan;
    pick(run.classes.len(), |i| Some(run.classes[i]), p.beta0_rad.len(), p.speeds_m_s.len(), n, boundary_limit)
}

/// `select` among the instances whose class is known (a shard's): the boundaries between
/// two of them, and the evenly spaced instances of the whole sweep that are among them.
pub fn select_among(
    plan: &crate::sweep::SweepPlan,
    classes: &[Option<Class>],
    n: usize,
    boundary_limit: usize,
) -> (Vec<(usize, bool)>, usize) {
    let (nb, ns) = (plan.beta0_rad.len(), plan.speeds_m_s.len());
    pick(classes.len(), |i| classes[i], nb, ns, n, boundary_limit)
}

/// The instances (sorted, no repeats) on either side of a pair `(i, j)` of neighbours along
/// airspeed (`j` the next airspeed's, `n_beta` on, at the same point and beta0) for which
/// `differ(i, j)`, of `total` instances ordered (point, airspeed, beta0).
pub fn boundary_instances(
    total: usize,
    n_beta: usize,
    n_speeds: usize,
    differ: impl Fn(usize, usize) -> bool,
) -> Vec<usize> {
    let mut boundary = Vec::new();
    for i in 0..total {
        let j = i + n_beta;
        if (i / n_beta) % n_speeds + 1 < n_speeds && differ(i, j) {
            boundary.push(i);
            boundary.push(j);
        }
    }
    boundary.sort_unstable();
    boundary.dedup();
    boundary
}

/// `select` on the `total` instances' classes (`class_of`, None where unknown), ordered
/// (point, airspeed, beta0).
fn pick(
    total: usize,
    class_of: impl Fn(usize) -> Option<Class>,
    n_beta: usize,
    n_speeds: usize,
    n: usize,
    boundary_limit: usize,
) -> (Vec<(usize, bool)>, usize) {
    let boundary = boundary_instances(total, n_beta, n_speeds, |i, j| {
        let (a, b) = (class_of(i), class_of(j));
        a.is_some() && b.is_some() && a != b
    });
    let candidates = boundary.len();
    // Thinned evenly, so a map with many boundaries (a large sensitivity map) does not make
    // the f64 reference the longest part of the run, nor print thousands of rows.
    let kept = thin_evenly(boundary, boundary_limit);
    let mut chosen: std::collections::BTreeMap<usize, bool> = kept.into_iter().map(|i| (i, true)).collect();
    let fill = n.min(total);
    for k in 0..fill {
        let i = ((k * total) / fill + total / (2 * fill)).min(total - 1);
        if class_of(i).is_some() {
            chosen.entry(i).or_insert(false);
        }
    }
    (chosen.into_iter().collect(), candidates)
}

/// `list`, or `limit` of its entries spread evenly over it where it is longer.
pub fn thin_evenly(list: Vec<usize>, limit: usize) -> Vec<usize> {
    let n = list.len();
    if n <= limit {
        return list;
    }
    (0..limit).map(|k| list[(k * n + n / 2) / limit]).collect()
}

/// What the verification compares of an engine's instance: from its summary
/// (`EngineSide::of`), or read back from a store (`store::engine_sides`).
#[derive(Debug, Clone, PartialEq)]
pub struct EngineSide {
    pub class: Class,
    /// Simulated time at the end of its last window (s).
    pub duration_s: f64,
    pub beta_max_rad: f64,
    /// Its kept Poincare betas (rad).
    pub poincare_beta_rad: Vec<f64>,
    /// sigma and its standard error (1/s).
    pub envelope_per_s: (Option<f64>, Option<f64>),
    /// lambda and its standard error (1/s), where measured.
    pub lyapunov_per_s: (Option<f64>, Option<f64>),
}

impl EngineSide {
    pub fn of(s: &TrajectorySummary, duration_s: f64) -> Self {
        EngineSide {
            class: s.class,
            duration_s,
            beta_max_rad: s.q_max_rad[2],
            poincare_beta_rad: s.poincare.iter().map(|q| q.beta_rad).collect(),
            envelope_per_s: (s.envelope.per_s, s.envelope.stderr_per_s),
            lyapunov_per_s: s.lyapunov.map_or((None, None), |l| (l.per_s, l.stderr_per_s)),
        }
    }
}

fn poincare_range(betas: impl IntoIterator<Item = f64>) -> f64 {
    let (lo, hi) = betas.into_iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p), b.max(p)));
    if hi >= lo {
        hi - lo
    } else {
        0.0
    }
}

/// The same run with its record window twice as long (the transient unchanged).
pub fn doubled_window(r: &crate::analysis::ReducerOptions) -> crate::analysis::ReducerOptions {
    crate::analysis::ReducerOptions { record_steps: 2 * r.record_steps, ..*r }
}

/// `verify` of a run that holds its summaries (`execute`).
pub fn verify_held(run: &SweepRun, n: usize, boundary_limit: usize, tol: &VerifyTolerances) -> Result<Verification> {
    let held = run.held.as_ref().ok_or_else(|| Error::Numerical("the run holds no summaries to verify".into()))?;
    verify(run, n, boundary_limit, tol, |picks| {
        Ok(picks.iter().map(|&i| EngineSide::of(&held.summaries[i], held.durations_s[i])).collect())
    })
}

/// Recomputes the sample (`n` spread instances, at most `boundary_limit` boundary ones)
/// with the reference and compares; `sides(picks)` gives the engine's side of each picked
/// instance, in their order.
pub fn verify(
    run: &SweepRun,
    n: usize,
    boundary_limit: usize,
    tol: &VerifyTolerances,
    sides: impl FnOnce(&[usize]) -> Result<Vec<EngineSide>>,
) -> Result<Verification> {
    let (picks, boundary_candidates) = select(run, n, boundary_limit);
    verify_picks(&run.plan, &picks, boundary_candidates, tol, sides)
}

/// Recomputes the instances `picks` (each flagged when at a class boundary, of
/// `boundary_candidates`) of `plan` with the reference and compares; `sides` as `verify`.
pub fn verify_picks(
    plan: &crate::sweep::SweepPlan,
    picks: &[(usize, bool)],
    boundary_candidates: usize,
    tol: &VerifyTolerances,
    sides: impl FnOnce(&[usize]) -> Result<Vec<EngineSide>>,
) -> Result<Verification> {
    let index: Vec<usize> = picks.iter().map(|p| p.0).collect();
    let engine = sides(&index)?;
    let dopri = DopriOptions { rtol: 1e-9, atol: 1e-14, ..Default::default() };
    let rows: Vec<VerifyRow> = picks
        .par_iter()
        .zip(&engine)
        .map(|(&(i, boundary), e)| {
            let inst = plan.instance(i);
            let m = plan.meta(i);
            let reducer = plan.reducer_after(e.duration_s);
            let reference = run_reference(
                &plan.coefficients[inst.coefficient_index as usize],
                inst.x0,
                &reducer,
                &dopri,
                |_, _, _| {},
            )?;
            let long = run_reference(
                &plan.coefficients[inst.coefficient_index as usize],
                inst.x0,
                &doubled_window(&reducer),
                &dopri,
                |_, _, _| {},
            )?;
            let end = settled_end(
                &plan.coefficients[inst.coefficient_index as usize],
                &reference,
                e.duration_s,
                &plan.reducer,
                &plan.config.sweep.settle,
                &dopri,
            )?;
            let r = &reference.summary;
            let both_lco = e.class == Class::Lco && r.class == Class::Lco;
            let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
            // Each rate is a fit with its own standard error; where the two motions part
            // (f32 against f64, over thousands of kink crossings) so do the fits' points,
            // and their difference has both standard errors.
            let both = |r: Option<f64>, e: Option<f64>| r.map(|r| e.map_or(r, |e| r.hypot(e)));
            let sigma = compared(
                (e.class, e.envelope_per_s.0),
                (r.class, r.envelope.per_s, both(r.envelope.stderr_per_s, e.envelope_per_s.1)),
                tol.envelope_growth_atol_per_s,
                tol.envelope_growth_stderrs,
            );
            // The two shadows part from their own rounding: likewise.
            let r_lambda = r.lyapunov.map_or((None, None), |l| (l.per_s, l.stderr_per_s));
            let lambda = compared(
                (e.class, e.lyapunov_per_s.0),
                (r.class, r_lambda.0, both(r_lambda.1, e.lyapunov_per_s.1)),
                tol.lyapunov_atol_per_s,
                tol.lyapunov_stderrs,
            );
            Ok(VerifyRow {
                instance: i,
                speed_m_s: m.speed_m_s,
                beta0_rad: m.beta0_rad,
                point: m.point_index,
                boundary,
                engine_class: e.class,
                reference_class: r.class,
                reference_long_class: long.summary.class,
                settled_class: end.class,
                settled_at_s: end.at_s,
                engine_beta_max_rad: e.beta_max_rad,
                reference_beta_max_rad: r.q_max_rad[2],
                amplitude_rel_err: both_lco.then(|| rel(e.beta_max_rad, r.q_max_rad[2])),
                poincare_rel_err: both_lco.then(|| {
                    rel(
                        poincare_range(e.poincare_beta_rad.iter().copied()),
                        poincare_range(r.poincare.iter().map(|q| q.beta_rad)),
                    )
                }),
                envelope_growth_err_per_s: sigma.0,
                envelope_growth_allowed_per_s: sigma.1,
                lyapunov_err_per_s: lambda.0,
                lyapunov_allowed_per_s: lambda.1,
                reference_steps: reference.stats.steps_accepted,
                reference_events: reference.stats.events,
            })
        })
        .collect::<Result<_>>()?;
    let max = |f: &dyn Fn(&VerifyRow) -> Option<f64>| {
        rows.iter().filter_map(f).fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
    };
    let max_amplitude_rel_err = max(&|r| r.amplitude_rel_err);
    let max_poincare_rel_err = max(&|r| r.poincare_rel_err);
    let max_envelope_growth_err_per_s = max(&|r| r.envelope_growth_err_per_s);
    let envelope_growth_failures = rows.iter().filter(|r| r.envelope_growth_over()).count();
    let max_lyapunov_err_per_s = max(&|r| r.lyapunov_err_per_s);
    let lyapunov_failures = rows.iter().filter(|r| r.lyapunov_over()).count();
    let class_agreement = rows.iter().filter(|r| r.engine_class == r.reference_class).count();
    let class_mismatches_off_boundary =
        rows.iter().filter(|r| r.engine_class != r.reference_class && !r.boundary).count();
    let window_sensitive = rows.iter().filter(|r| r.reference_long_class != r.reference_class).count();
    let unsettled_at_end = rows.iter().filter(|r| r.settled_class != r.engine_class).count();
    let settled_run_s = rows.iter().zip(&engine).map(|(r, e)| r.settled_at_s - e.duration_s).sum();
    let passed = class_mismatches_off_boundary <= tol.class_mismatches
        && window_sensitive <= tol.window_sensitive
        && unsettled_at_end <= tol.unsettled_at_end
        && max_amplitude_rel_err.is_none_or(|e| e <= tol.amplitude_rtol)
        && max_poincare_rel_err.is_none_or(|e| e <= tol.poincare_rtol)
        && envelope_growth_failures == 0
        && lyapunov_failures == 0;
    Ok(Verification {
        samples: rows.len(),
        boundary_samples: rows.iter().filter(|r| r.boundary).count(),
        boundary_candidates,
        class_agreement,
        class_mismatches_off_boundary,
        window_sensitive,
        unsettled_at_end,
        settled_run_s,
        max_amplitude_rel_err,
        max_poincare_rel_err,
        max_envelope_growth_err_per_s,
        envelope_growth_failures,
        max_lyapunov_err_per_s,
        lyapunov_failures,
        tolerances: tol.clone(),
        reference_rtol: dopri.rtol,
        passed,
        rows,
    })
}

/// Where the reference's long run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettledEnd {
    pub class: Class,
    /// Simulated time from the instance's start (s).
    pub at_s: f64,
}

/// The reference run on from `reference` (which ended at the engine's end, `end_s`) to its
/// settled end: rest (`decay`, certified or at the floor), divergence, or an LCO whose
/// envelope stays stationary (and stops drifting, `settle::runs_on`) over one more pass;
/// in passes of `[sweep.settle] extend_s`, each with the first pass's record window, as
/// the engine's settling passes. It stops at
/// `max_duration_s`, as the engine does; where settling is off it runs two passes past the
/// engine's end, so that the check does not share the engine's window.
pub fn settled_end(
    c: &crate::model::rhs::RhsCoefficients<f64>,
    reference: &crate::reference::ReferenceRun,
    end_s: f64,
    first: &crate::analysis::ReducerOptions,
    settle: &crate::config::SettleConfig,
    dopri: &DopriOptions,
) -> Result<SettledEnd> {
    let (_, reducer, pass_s) = crate::sweep::settle::further_passes(first, settle);
    let first_s = first.total_steps() as f64 * first.dt_s;
    let horizon_s = if settle.settles(first_s) { settle.max_duration_s } else { end_s + 2.0 * pass_s };
    let th = &first.thresholds;
    let (mut summary, mut x, mut at_s) = (reference.summary.clone(), reference.final_state, end_s);
    // An LCO is settled once it stays one (and stops drifting) over a pass of its own.
    let mut settled_lco = false;
    while (crate::sweep::settle::runs_on(&summary, settle, th) || (summary.class == Class::Lco && !settled_lco))
        && at_s + pass_s <= horizon_s * (1.0 + 1e-12)
    {
        let was_lco = summary.class == Class::Lco;
        let run = run_reference(c, x, &reducer, dopri, |_, _, _| {})?;
        (summary, x, at_s) = (run.summary, run.final_state, at_s + pass_s);
        settled_lco = was_lco && summary.class == Class::Lco;
    }
    Ok(SettledEnd { class: summary.class, at_s })
}

/// A rate (1/s) of engine `e` and reference `r` compared: |difference| where both have it
/// and neither diverged, and what `atol + stderrs * (the standard error)` allows. `e` is the
/// engine's (class, rate), `r` the reference's (class, rate, standard error of the
/// difference).
fn compared(
    e: (Class, Option<f64>),
    r: (Class, Option<f64>, Option<f64>),
    atol: f64,
    stderrs: f64,
) -> (Option<f64>, Option<f64>) {
    let of = |class: Class, rate: Option<f64>| rate.filter(|_| class != Class::Divergent);
    let err = of(e.0, e.1).zip(of(r.0, r.1)).map(|(a, b)| (a - b).abs());
    let allowed = r.2.filter(|_| err.is_some()).map(|se| atol + stderrs * se);
    (err, allowed)
}

/// Over what is allowed (NaN counts as over).
fn over(err: Option<f64>, allowed: Option<f64>) -> bool {
    match (err, allowed) {
        (Some(e), Some(a)) => e.is_nan() || e > a,
        _ => false,
    }
}

impl VerifyRow {
    /// The envelope growth rates differ by more than allowed (NaN counts as more).
    pub fn envelope_growth_over(&self) -> bool {
        over(self.envelope_growth_err_per_s, self.envelope_growth_allowed_per_s)
    }

    /// The Lyapunov exponents differ by more than allowed (NaN counts as more).
    pub fn lyapunov_over(&self) -> bool {
        over(self.lyapunov_err_per_s, self.lyapunov_allowed_per_s)
    }
}

impl Verification {
    /// The table printed after a sweep.
    pub fn table(&self) -> String {
        let of = if self.boundary_candidates > self.boundary_samples {
            format!(" of {}", self.boundary_candidates)
        } else {
            String::new()
        };
        let mut s = format!(
            "verification against f64 Dormand-Prince (rtol {:.0e}): {} samples ({} at class boundaries{of})\n",
            self.reference_rtol, self.samples, self.boundary_samples
        );
        s += "  instance  speed_m_s  beta0_deg  engine     reference  ref_2x_win  settled_end  amp_rel_err  poincare_rel_err  sigma_err_1_s  lambda_err_1_s\n";
        let shown = self.shown_rows();
        for r in shown.iter().map(|&i| &self.rows[i]) {
            let f = |v: Option<f64>| v.map(|v| format!("{v:.2e}")).unwrap_or_else(|| "-".into());
            s += &format!(
                "  {:>8}  {:>9.2}  {:>9.3}  {:<9}  {:<9}  {:<10}  {:<11}  {:>11}  {:>16}  {:>13}  {:>14}{}\n",
                r.instance,
                r.speed_m_s,
                r.beta0_rad.to_degrees(),
                r.engine_class.as_str(),
                r.reference_class.as_str(),
                r.reference_long_class.as_str(),
                r.settled_class.as_str(),
                f(r.amplitude_rel_err),
                f(r.poincare_rel_err),
                f(r.envelope_growth_err_per_s),
                f(r.lyapunov_err_per_s),
                if r.boundary { "  (boundary)" } else { "" }
            );
        }
        if shown.len() < self.rows.len() {
            s += &format!(
                "  ... {} more rows, each with agreeing classes and errors within tolerance and, against the tolerances, no larger than those shown (all {} rows: summary.json, verification.rows)\n",
                self.rows.len() - shown.len(),
                self.rows.len()
            );
        }
        s += &format!(
            "  classes agree {}/{}, off-boundary mismatches {} (allowed {}), window-sensitive {} (allowed {}), unsettled at the settled end {} (allowed {}; {:.0} s run on); max amplitude error {} (tol {:.0e}); max Poincare error {} (tol {:.0e}); max sigma error {} 1/s, {} beyond {:.0e} 1/s + {} stderr{}: {}",
            self.class_agreement,
            self.samples,
            self.class_mismatches_off_boundary,
            self.tolerances.class_mismatches,
            self.window_sensitive,
            self.tolerances.window_sensitive,
            self.unsettled_at_end,
            self.tolerances.unsettled_at_end,
            self.settled_run_s,
            self.max_amplitude_rel_err.map(|v| format!("{v:.2e}")).unwrap_or_else(|| "-".into()),
            self.tolerances.amplitude_rtol,
            self.max_poincare_rel_err.map(|v| format!("{v:.2e}")).unwrap_or_else(|| "-".into()),
            self.tolerances.poincare_rtol,
            self.max_envelope_growth_err_per_s.map(|v| format!("{v:.2e}")).unwrap_or_else(|| "-".into()),
            self.envelope_growth_failures,
            self.tolerances.envelope_growth_atol_per_s,
            self.tolerances.envelope_growth_stderrs,
            self.lyapunov_line(),
            if self.passed { "PASS" } else { "FAIL" }
        );
        s
    }

    /// The Lyapunov part of the table's last line (only where it was measured).
    fn lyapunov_line(&self) -> String {
        match self.max_lyapunov_err_per_s {
            Some(v) => format!(
                "; max lambda error {v:.2e} 1/s, {} beyond {:.0e} 1/s + {} stderr",
                self.lyapunov_failures, self.tolerances.lyapunov_atol_per_s, self.tolerances.lyapunov_stderrs
            ),
            None => String::new(),
        }
    }

    /// The rows `table` prints, in instance order: all of them up to `TABLE_ROWS`; beyond
    /// that every row that disagrees or exceeds a tolerance, then those with the largest
    /// errors (relative to their tolerances) up to `TABLE_ROWS`.
    fn shown_rows(&self) -> Vec<usize> {
        if self.rows.len() <= TABLE_ROWS {
            return (0..self.rows.len()).collect();
        }
        let t = &self.tolerances;
        // NaN counts as over (`!(e <= tol)`), as in the verdict.
        let score = |r: &VerifyRow| {
            [(r.amplitude_rel_err, t.amplitude_rtol), (r.poincare_rel_err, t.poincare_rtol)]
                .iter()
                .filter_map(|(e, tol)| e.map(|e| if e.is_nan() { f64::INFINITY } else { e / tol }))
                .fold(0.0, f64::max)
        };
        let (mut shown, mut rest): (Vec<usize>, Vec<usize>) = (0..self.rows.len()).partition(|&i| {
            let r = &self.rows[i];
            r.engine_class != r.reference_class
                || r.reference_long_class != r.reference_class
                || r.settled_class != r.engine_class
                || score(r) > 1.0
                || r.envelope_growth_over()
                || r.lyapunov_over()
        });
        rest.sort_by(|&a, &b| score(&self.rows[b]).total_cmp(&score(&self.rows[a])).then(a.cmp(&b)));
        shown.extend(rest.into_iter().take(TABLE_ROWS.saturating_sub(shown.len())));
        shown.sort_unstable();
        shown
    }
}

/// Rows the printed verification table shows at most, failures aside (the default sweep
/// verifies about 200; every row is in `summary.json`).
const TABLE_ROWS: usize = 20;

#[cfg(test)]
mod tests {
    use super::*;

    fn verification(rows: Vec<VerifyRow>) -> Verification {
        Verification {
            samples: rows.len(),
            boundary_samples: 0,
            boundary_candidates: 0,
            class_agreement: rows.iter().filter(|r| r.engine_class == r.reference_class).count(),
            class_mismatches_off_boundary: 0,
            window_sensitive: 0,
            unsettled_at_end: 0,
            settled_run_s: 0.0,
            max_amplitude_rel_err: None,
            max_poincare_rel_err: None,
            max_envelope_growth_err_per_s: None,
            envelope_growth_failures: 0,
            max_lyapunov_err_per_s: None,
            lyapunov_failures: 0,
            tolerances: VerifyTolerances::default(),
            reference_rtol: 1e-9,
            passed: false,
            rows,
        }
    }

    fn row(instance: usize, amplitude_rel_err: f64) -> VerifyRow {
        VerifyRow {
            instance,
            speed_m_s: 1900.0,
            beta0_rad: 0.01,
            point: 0,
            boundary: false,
            engine_class: Class::Lco,
            reference_class: Class::Lco,
            reference_long_class: Class::Lco,
            settled_class: Class::Lco,
            settled_at_s: 18.0,
            engine_beta_max_rad: 0.1,
            reference_beta_max_rad: 0.1,
            amplitude_rel_err: Some(amplitude_rel_err),
            poincare_rel_err: Some(1e-6),
            envelope_growth_err_per_s: Some(1e-6),
            envelope_growth_allowed_per_s: Some(1e-3),
            lyapunov_err_per_s: None,
            lyapunov_allowed_per_s: None,
            reference_steps: 1,
            reference_events: 0,
        }
    }

    #[test]
    fn a_long_table_prints_every_failure_and_the_largest_errors_and_says_what_it_left_out() {
        let mut rows: Vec<VerifyRow> = (0..50).map(|i| row(i * 3, 1e-6 * (1 + i % 7) as f64)).collect();
        rows[7].reference_class = Class::Decay;
        rows[30].amplitude_rel_err = Some(0.5);
        rows[41].poincare_rel_err = Some(f64::NAN);
        rows[12].amplitude_rel_err = Some(5e-3);
        rows[20].envelope_growth_err_per_s = Some(0.1);
        rows[25].reference_long_class = Class::Unsettled;
        rows[44].settled_class = Class::Decay;
        (rows[33].lyapunov_err_per_s, rows[33].lyapunov_allowed_per_s) = (Some(0.2), Some(0.01));
        assert!(rows[20].envelope_growth_over() && !rows[21].envelope_growth_over());
        assert!(rows[33].lyapunov_over() && !rows[34].lyapunov_over());
        let v = verification(rows);
        let shown = v.shown_rows();
        assert_eq!(shown.len(), TABLE_ROWS);
        for i in [7, 12, 20, 25, 30, 33, 41, 44] {
            assert!(shown.contains(&i), "row {i} in {shown:?}");
        }
        assert!(shown.windows(2).all(|w| w[0] < w[1]), "instance order");
        // Past the failures and row 12, the largest small errors (i % 7 == 6, then 5, ...).
        let smallest_shown = shown
            .iter()
            .filter(|&&i| ![7, 12, 20, 25, 30, 33, 41, 44].contains(&i))
            .map(|&i| v.rows[i].amplitude_rel_err.unwrap())
            .fold(f64::INFINITY, f64::min);
        let largest_hidden =
            (0..50).filter(|i| !shown.contains(i)).map(|i| v.rows[i].amplitude_rel_err.unwrap()).fold(0.0, f64::max);
        assert!(largest_hidden <= smallest_shown, "{largest_hidden} > {smallest_shown}");
        let table = v.table();
        assert_eq!(table.lines().count(), 2 + TABLE_ROWS + 2, "{table}");
        assert!(table.contains("... 30 more rows") && table.contains("all 50 rows: summary.json"), "{table}");
        assert!(table.contains("settled_end"), "{table}");
        // Failures beyond the limit are all printed.
        let mut bad: Vec<VerifyRow> = (0..30).map(|i| row(i, 1.0)).collect();
        bad.extend((30..60).map(|i| row(i, 1e-6)));
        assert_eq!(verification(bad).shown_rows(), (0..30).collect::<Vec<_>>());
        // A short table is printed whole.
        let short = verification((0..TABLE_ROWS).map(|i| row(i, 1e-6)).collect());
        assert_eq!(short.shown_rows().len(), TABLE_ROWS);
        assert!(!short.table().contains("more rows"));
    }

    #[test]
    fn the_settled_end_of_a_fall_onto_a_cycle_is_the_cycle() {
        // The hot bilinear wing at 1898 m/s from beta0 = 0.5 deg falls at 0.12/s through
        // 6e-3 rad over its first 4 s, far above the floor and not certified (`unsettled`),
        // and settles onto an LCO of 3.39e-3 rad; at 1884 m/s from 5 deg the fall comes to
        // rest, later; at 1850 m/s from 0.5 deg it is certain to within the 4 s.
        let cfg = crate::zoo::spike1_bilinear_wing();
        let model = crate::model::Model::from_config(&cfg.spec().unwrap());
        let first = crate::analysis::ReducerOptions::from_durations(1e-4, 3.0, 1.0, 16);
        let settle = crate::config::SettleConfig::default();
        let dopri = DopriOptions { rtol: 1e-9, atol: 1e-14, ..Default::default() };
        let cases = [
            (1898.0, 0.5, Class::Unsettled, Class::Lco),
            (1884.0, 5.0, Class::Unsettled, Class::Decay),
            (1850.0, 0.5, Class::Decay, Class::Decay),
        ];
        for (u, beta0_deg, at_4_s, settled) in cases {
            let c = crate::model::rhs::RhsCoefficients::from_model(&model, u).unwrap();
            let x0 = [0.0, 0.0, f64::to_radians(beta0_deg), 0.0, 0.0, 0.0];
            let reference = run_reference(&c, x0, &first, &dopri, |_, _, _| {}).unwrap();
            assert_eq!(reference.summary.class, at_4_s, "{u} m/s over 4 s");
            let end = settled_end(&c, &reference, 4.0, &first, &settle, &dopri).unwrap();
            assert_eq!(end.class, settled, "{u} m/s: {end:?}");
            let ran_on = at_4_s != settled;
            assert!(
                if ran_on { end.at_s > 4.0 && end.at_s <= settle.max_duration_s } else { end.at_s == 4.0 },
                "{end:?}"
            );
        }
    }

    #[test]
    fn boundaries_are_all_verified_up_to_the_limit_then_thinned_evenly() {
        let (n_speeds, n_beta) = (40, 50);
        // Instances on an n_speeds x n_beta grid (one point), speed-major.
        let speed_index = |i: usize| i / n_beta;
        // Decay below speed index 10 and at odd indices above 30: speed indices 9, 10 and
        // 30..=39 sit beside a change, 12 per beta0 row.
        let class = |s: usize| if s < 10 || (s > 30 && s % 2 == 1) { Class::Decay } else { Class::Lco };
        let classes: Vec<Class> = (0..n_speeds * n_beta).map(|i| class(speed_index(i))).collect();
        let boundary_instances = 12 * n_beta;
        let class_of = |i: usize| Some(classes[i]);
        let (all, candidates) = pick(classes.len(), class_of, n_beta, n_speeds, 16, usize::MAX);
        assert_eq!(candidates, boundary_instances);
        assert_eq!(all.iter().filter(|c| c.1).count(), boundary_instances);
        assert!(all.windows(2).all(|w| w[0].0 < w[1].0), "sorted, no repeats");
        for &(i, b) in &all {
            let s = speed_index(i);
            let beside = |t: usize| t < n_speeds && class(t) != class(s);
            assert_eq!(b, beside(s + 1) || (s > 0 && beside(s - 1)), "instance {i}");
        }
        let (thin, candidates) = pick(classes.len(), class_of, n_beta, n_speeds, 16, 100);
        assert_eq!(candidates, boundary_instances);
        let kept: Vec<usize> = thin.iter().filter(|c| c.1).map(|c| c.0).collect();
        assert_eq!(kept.len(), 100);
        assert!(kept.iter().all(|i| all.iter().any(|c| c.0 == *i && c.1)), "only boundary instances are flagged");
        // Evenly over the map: each quarter of the boundary list gives a quarter of them.
        let boundary: Vec<usize> = all.iter().filter(|c| c.1).map(|c| c.0).collect();
        for q in 0..4 {
            let (lo, hi) =
                (boundary[q * boundary.len() / 4], boundary[((q + 1) * boundary.len() / 4).min(boundary.len() - 1)]);
            let n = kept.iter().filter(|&&i| i >= lo && i < hi).count();
            assert!((20..=30).contains(&n), "quarter {q}: {n}");
        }
        // The spread samples are there too.
        assert!(thin.iter().filter(|c| !c.1).count() >= 8);
    }
}
