//! Sampled designs for uncertainty studies (`[sweep.sample]`): points in the unit
//! hypercube by an Owen-scrambled Sobol sequence (`sobol_burley`), a Latin hypercube or
//! independent draws (`rand`), or Saltelli's design, mapped to each key's distribution
//! (uniform, log-uniform, or a normal truncated to its bounds, by its inverse CDF from
//! `statrs`). And the estimators of first-order and total Sobol indices on a Saltelli
//! design, the same as SALib's (`sobol.analyze` with `calc_second_order = False`).

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use statrs::distribution::{ContinuousCDF, Normal};

use crate::config::{Distribution, SampleConfig, SampleMethod, SampleRange};
use crate::error::{Error, Result};

/// Most samples of a Sobol or Saltelli design (the sequence's length).
pub const MAX_SOBOL_SAMPLES: usize = 1 << 16;

/// Most keys one design may sample (a Saltelli design draws twice as many dimensions
/// from a sequence of 256).
pub const MAX_SAMPLED_KEYS: usize = 128;

/// Most samples of any design.
pub const MAX_SAMPLES: usize = 1 << 22;

/// A design: the sampled keys and, per sample, each key's value.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    pub keys: Vec<String>,
    /// `rows[i][k]`: sample i's value of key k.
    pub rows: Vec<Vec<f64>>,
    pub method: SampleMethod,
}

fn invalid(key: &str, reason: impl Into<String>) -> Error {
    Error::invalid(format!("sweep.sample.{key}"), reason)
}

/// A range's distribution as a map from [0, 1), checked.
fn quantile(key: &str, r: &SampleRange) -> Result<Box<dyn Fn(f64) -> f64>> {
    let at = |what: &str| format!("ranges.\"{key}\".{what}");
    if !(r.from.is_finite() && r.to.is_finite() && r.from < r.to) {
        return Err(invalid(&at("to"), format!("from = {} must be below to = {}, both finite", r.from, r.to)));
    }
    let (from, to) = (r.from, r.to);
    match r.distribution {
        Distribution::Uniform | Distribution::LogUniform if r.mean.is_some() || r.std.is_some() => {
            Err(invalid(&at("mean"), "mean and std belong to distribution = \"normal\" only"))
        }
        Distribution::Uniform => Ok(Box::new(move |u| from + (to - from) * u)),
        Distribution::LogUniform if from > 0.0 => {
            let (a, b) = (from.ln(), to.ln());
            Ok(Box::new(move |u| (a + (b - a) * u).exp().clamp(from, to)))
        }
        Distribution::LogUniform => Err(invalid(&at("from"), format!("log_uniform needs from > 0, not {from}"))),
        Distribution::Normal => {
            let (mean, std) = match (r.mean, r.std) {
                (Some(m), Some(s)) if m.is_finite() && s.is_finite() && s > 0.0 => (m, s),
                _ => return Err(invalid(&at("std"), "normal needs a finite mean and a positive std")),
            };
            let n = Normal::new(mean, std).map_err(|e| invalid(&at("std"), e.to_string()))?;
            let (lo, hi) = (n.cdf(from), n.cdf(to));
            if hi - lo < 1e-12 {
                return Err(invalid(&at("from"), format!("[{from}, {to}] holds almost none of N({mean}, {std})")));
            }
            Ok(Box::new(move |u| n.inverse_cdf(lo + (hi - lo) * u).clamp(from, to)))
        }
    }
}

/// `n` points of `d` dimensions in [0, 1).
fn unit_points(method: SampleMethod, n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    match method {
        SampleMethod::Sobol | SampleMethod::Saltelli => {
            // The scramble's seed: the config's, folded to the sequence's 32 bits.
            let s = (seed ^ (seed >> 32)) as u32;
            (0..n).map(|i| (0..d).map(|k| f64::from(sobol_burley::sample(i as u32, k as u32, s))).collect()).collect()
        }
        SampleMethod::Random => (0..n).map(|_| (0..d).map(|_| rng.random::<f64>()).collect()).collect(),
        SampleMethod::LatinHypercube => {
            let mut rows = vec![vec![0.0; d]; n];
            for k in 0..d {
                let mut strata: Vec<usize> = (0..n).collect();
                strata.shuffle(&mut rng);
                for (row, s) in rows.iter_mut().zip(strata) {
                    row[k] = (s as f64 + rng.random::<f64>()) / n as f64;
                }
            }
            rows
        }
    }
}

/// Saltelli's rows from `n` base points of 2d dimensions: per base row A, then A with key
/// i from B for each i, then B (SALib's order without second-order indices).
fn saltelli_rows(base: &[Vec<f64>], d: usize) -> Vec<Vec<f64>> {
    let mut rows = Vec::with_capacity(base.len() * (d + 2));
    for p in base {
        let (a, b) = p.split_at(d);
        rows.push(a.to_vec());
        for i in 0..d {
            let mut ab = a.to_vec();
            ab[i] = b[i];
            rows.push(ab);
        }
        rows.push(b.to_vec());
    }
    rows
}

/// The design of a `[sweep.sample]` table, checked.
pub fn design(c: &SampleConfig) -> Result<Design> {
    let d = c.ranges.len();
    if d == 0 || d > MAX_SAMPLED_KEYS {
        return Err(invalid("ranges", format!("{d} keys; a design samples 1..={MAX_SAMPLED_KEYS}")));
    }
    let sobol = matches!(c.method, SampleMethod::Sobol | SampleMethod::Saltelli);
    let limit = if sobol { MAX_SOBOL_SAMPLES } else { MAX_SAMPLES };
    if c.count == 0 || c.count > limit {
        return Err(invalid("count", format!("{} must lie in 1..={limit} for this method", c.count)));
    }
    if c.method == SampleMethod::Saltelli && c.count < 2 {
        return Err(invalid("count", "saltelli needs at least 2 base rows for a variance"));
    }
    let maps: Vec<_> = c.ranges.iter().map(|(k, r)| quantile(k, r)).collect::<Result<_>>()?;
    let unit = match c.method {
        SampleMethod::Saltelli => saltelli_rows(&unit_points(c.method, c.count, 2 * d, c.seed), d),
        m => unit_points(m, c.count, d, c.seed),
    };
    let rows = unit.into_iter().map(|u| u.iter().zip(&maps).map(|(&x, f)| f(x)).collect()).collect();
    Ok(Design { keys: c.ranges.keys().cloned().collect(), rows, method: c.method })
}

/// First-order and total Sobol indices of one output, per key, each with the half-width of
/// its bootstrap 95 % interval (SALib's `S1_conf`, `ST_conf`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SobolIndices {
    pub first_order: Vec<f64>,
    pub total: Vec<f64>,
    pub first_order_conf: Vec<f64>,
    pub total_conf: Vec<f64>,
}

/// Bootstrap resamples of the design's base rows behind each interval.
pub const SOBOL_RESAMPLES: usize = 200;

/// The seed of the resampling (fixed, so a report is reproducible).
const SOBOL_RESAMPLE_SEED: u64 = 0x5a17_e111;

/// z of a two-sided 95 % normal interval.
const Z_95: f64 = 1.959_963_984_540_054;

/// The standardised output of a Saltelli design, split as the estimators read it.
struct Saltelli<'a> {
    z: &'a [f64],
    step: usize,
}

impl Saltelli<'_> {
    fn a(&self, j: usize) -> f64 {
        self.z[j * self.step]
    }

    fn b(&self, j: usize) -> f64 {
        self.z[j * self.step + self.step - 1]
    }

    fn ab(&self, j: usize, i: usize) -> f64 {
        self.z[j * self.step + 1 + i]
    }

    /// (S1, ST) of key `i` over the base rows `rows` (with repeats, for a resample).
    fn indices(&self, rows: &[usize], i: usize) -> (f64, f64) {
        let n = rows.len() as f64;
        let m = rows.iter().map(|&j| self.a(j) + self.b(j)).sum::<f64>() / (2.0 * n);
        let var = rows.iter().map(|&j| (self.a(j) - m).powi(2) + (self.b(j) - m).powi(2)).sum::<f64>() / (2.0 * n);
        let s1 = rows.iter().map(|&j| self.b(j) * (self.ab(j, i) - self.a(j))).sum::<f64>() / n / var;
        let st = 0.5 * rows.iter().map(|&j| (self.a(j) - self.ab(j, i)).powi(2)).sum::<f64>() / n / var;
        (s1, st)
    }
}

/// The indices of output `y` on a Saltelli design of `d` keys (`y` in the design's order),
/// by Saltelli et al. (2010) for S1 and Jansen's estimator for ST, on `y` standardised
/// first, as SALib computes them; each interval is 1.96 standard deviations (n - 1) of the
/// index over `SOBOL_RESAMPLES` resamples of the base rows with replacement, as SALib's.
/// `None` when `y` has a non-finite value or is not a Saltelli design's length; zeros when
/// `y` is constant.
pub fn sobol_indices(y: &[f64], d: usize) -> Option<SobolIndices> {
    let step = d + 2;
    if y.is_empty() || !y.len().is_multiple_of(step) || y.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let n = y.len() / step;
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let sd = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len() as f64).sqrt();
    let z: Vec<f64> = y.iter().map(|v| (v - mean) / sd).collect();
    let design = Saltelli { z: &z, step };
    let (lo, hi) = (0..n)
        .flat_map(|j| [design.a(j), design.b(j)])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
    if sd.is_nan() || sd <= 0.0 || hi - lo <= f64::EPSILON {
        let zeros = vec![0.0; d];
        return Some(SobolIndices {
            first_order: zeros.clone(),
            total: zeros.clone(),
            first_order_conf: zeros.clone(),
            total_conf: zeros,
        });
    }
    let all: Vec<usize> = (0..n).collect();
    let mut rng = rand::rngs::StdRng::seed_from_u64(SOBOL_RESAMPLE_SEED);
    let resamples: Vec<Vec<usize>> =
        (0..SOBOL_RESAMPLES).map(|_| (0..n).map(|_| rng.random_range(0..n)).collect()).collect();
    let spread = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        Z_95 * (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    };
    let mut out = SobolIndices { first_order: vec![], total: vec![], first_order_conf: vec![], total_conf: vec![] };
    for i in 0..d {
        let (s1, st) = design.indices(&all, i);
        let (boot_s1, boot_st): (Vec<f64>, Vec<f64>) = resamples.iter().map(|r| design.indices(r, i)).unzip();
        out.first_order.push(s1);
        out.total.push(st);
        out.first_order_conf.push(spread(&boot_s1));
        out.total_conf.push(spread(&boot_st));
    }
    Some(out)
}

/// Spearman's rank correlation of `x` and `y` (ties given their mean rank); `None` for
/// fewer than 3 pairs or a constant series.
pub fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() || x.len() < 3 {
        return None;
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let mean = (n + 1.0) / 2.0;
    let cov: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - mean) * (b - mean)).sum();
    let (vx, vy): (f64, f64) =
        (rx.iter().map(|a| (a - mean).powi(2)).sum(), ry.iter().map(|b| (b - mean).powi(2)).sum());
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

/// 1-based ranks, ties at their mean rank.
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut out = vec![0.0; v.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && v[order[j + 1]] == v[order[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            out[k] = rank;
        }
        i = j + 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn config(method: SampleMethod, count: usize, ranges: &[(&str, SampleRange)]) -> SampleConfig {
        let ranges: BTreeMap<String, SampleRange> = ranges.iter().map(|(k, r)| (k.to_string(), r.clone())).collect();
        SampleConfig { method, count, seed: 1, ranges }
    }

    fn uniform(from: f64, to: f64) -> SampleRange {
        SampleRange { from, to, distribution: Distribution::Uniform, mean: None, std: None }
    }

    #[test]
    fn every_method_stays_in_its_ranges_and_a_latin_hypercube_fills_each_stratum_once() {
        let log = SampleRange { distribution: Distribution::LogUniform, ..uniform(1e-5, 1e-3) };
        let normal =
            SampleRange { distribution: Distribution::Normal, mean: Some(1.0), std: Some(0.1), ..uniform(0.8, 1.1) };
        for method in [SampleMethod::Sobol, SampleMethod::LatinHypercube, SampleMethod::Random, SampleMethod::Saltelli]
        {
            let c = config(method, 64, &[("a", log.clone()), ("b", normal.clone()), ("c", uniform(-1.0, 1.0))]);
            let d = design(&c).unwrap();
            assert_eq!(d.rows.len(), if method == SampleMethod::Saltelli { 64 * 5 } else { 64 });
            for row in &d.rows {
                assert!(
                    (1e-5..=1e-3).contains(&row[0]) && (0.8..=1.1).contains(&row[1]) && (-1.0..=1.0).contains(&row[2])
                );
            }
            assert_eq!(design(&c).unwrap(), d, "{method:?} is not deterministic for its seed");
        }
        let d = design(&config(SampleMethod::LatinHypercube, 10, &[("x", uniform(0.0, 10.0))])).unwrap();
        let mut strata: Vec<usize> = d.rows.iter().map(|r| r[0].floor() as usize).collect();
        strata.sort_unstable();
        assert_eq!(strata, (0..10).collect::<Vec<_>>());
    }

    #[test]
    fn the_truncated_normal_has_its_median_at_the_mean() {
        let normal =
            SampleRange { distribution: Distribution::Normal, mean: Some(1.0), std: Some(0.1), ..uniform(0.8, 1.2) };
        let mut v: Vec<f64> =
            design(&config(SampleMethod::Sobol, 1024, &[("k", normal)])).unwrap().rows.iter().map(|r| r[0]).collect();
        v.sort_by(f64::total_cmp);
        assert!((v[512] - 1.0).abs() < 2e-3, "median {}", v[512]);
    }

    /// The Ishigami function's first-order and total indices are known in closed form
    /// (a = 7, b = 0.1): S1 = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424, 0.2437).
    #[test]
    fn the_saltelli_indices_of_the_ishigami_function_are_its_analytic_ones() {
        let pi = std::f64::consts::PI;
        let r = uniform(-pi, pi);
        let d =
            design(&config(SampleMethod::Saltelli, 8192, &[("x1", r.clone()), ("x2", r.clone()), ("x3", r)])).unwrap();
        let y: Vec<f64> =
            d.rows.iter().map(|x| x[0].sin() + 7.0 * x[1].sin().powi(2) + 0.1 * x[2].powi(4) * x[0].sin()).collect();
        let s = sobol_indices(&y, 3).unwrap();
        for (got, want) in s.first_order.iter().zip([0.3139, 0.4424, 0.0]) {
            assert!((got - want).abs() < 0.02, "S1 {:?}", s.first_order);
        }
        for (got, want) in s.total.iter().zip([0.5576, 0.4424, 0.2437]) {
            assert!((got - want).abs() < 0.02, "ST {:?}", s.total);
        }
        assert!(sobol_indices(&y[..y.len() - 1], 3).is_none());
    }

    #[test]
    fn the_bootstrap_intervals_cover_the_ishigami_indices_and_shrink_as_one_over_root_n() {
        let pi = std::f64::consts::PI;
        let r = uniform(-pi, pi);
        let at = |count: usize| {
            let ranges = [("x1", r.clone()), ("x2", r.clone()), ("x3", r.clone())];
            let d = design(&config(SampleMethod::Saltelli, count, &ranges)).unwrap();
            let y: Vec<f64> = d
                .rows
                .iter()
                .map(|x| x[0].sin() + 7.0 * x[1].sin().powi(2) + 0.1 * x[2].powi(4) * x[0].sin())
                .collect();
            sobol_indices(&y, 3).unwrap()
        };
        let (small, large) = (at(1024), at(16384));
        for s in [&small, &large] {
            for ((got, conf), want) in s.first_order.iter().zip(&s.first_order_conf).zip([0.3139, 0.4424, 0.0]) {
                assert!((got - want).abs() <= conf * 1.5, "S1 {got} +- {conf}, analytic {want}");
            }
            for ((got, conf), want) in s.total.iter().zip(&s.total_conf).zip([0.5576, 0.4424, 0.2437]) {
                assert!((got - want).abs() <= conf * 1.5, "ST {got} +- {conf}, analytic {want}");
            }
        }
        // 16 times the rows: intervals about 4 times narrower.
        for (a, b) in small.first_order_conf.iter().zip(&large.first_order_conf) {
            let ratio = a / b;
            assert!((2.5..6.0).contains(&ratio), "S1 interval ratio {ratio}");
        }
    }

    #[test]
    fn spearman_is_one_for_any_increasing_map_and_minus_one_for_a_decreasing_one() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let up: Vec<f64> = x.iter().map(|v: &f64| v.exp()).collect();
        let down: Vec<f64> = x.iter().map(|v| -v * v).collect();
        assert!((spearman(&x, &up).unwrap() - 1.0).abs() < 1e-15);
        assert!((spearman(&x, &down).unwrap() + 1.0).abs() < 1e-15);
        assert_eq!(ranks(&[3.0, 1.0, 3.0]), vec![2.5, 1.0, 2.5]);
        assert!(spearman(&x, &[1.0; 5]).is_none());
    }

    #[test]
    fn bad_ranges_name_their_key() {
        let e =
            design(&config(SampleMethod::Sobol, 8, &[("hinge.delta_rad", uniform(2.0, 1.0))])).unwrap_err().to_string();
        assert!(e.contains("sweep.sample.ranges.\"hinge.delta_rad\".to"), "{e}");
        let e = design(&config(SampleMethod::Sobol, 1 << 17, &[("k", uniform(0.0, 1.0))])).unwrap_err().to_string();
        assert!(e.contains("sweep.sample.count"), "{e}");
        let bad = SampleRange { distribution: Distribution::Normal, ..uniform(0.0, 1.0) };
        assert!(design(&config(SampleMethod::Random, 8, &[("k", bad)])).unwrap_err().to_string().contains("std"));
    }
}
