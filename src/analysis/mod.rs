//! Trajectory analysis, defined once: the on-line reduction every integrator feeds (the
//! GPU kernel performs the same steps in WGSL) and the classification of its result.
//!
//! Windows: steps `1..=transient_steps` are the transient (only divergence is watched);
//! the `record_steps` after them are the record window, split into an early and a late
//! half. Over the record window: min, max and RMS of each DOF; Poincare points (beta
//! where beta' changes sign, maxima and minima, located by linear interpolation of beta'
//! and evaluated on the cubic Hermite interpolant of beta); the fundamental frequency
//! from upward crossings, in the late half, of the early half's mid-level of beta; the
//! envelope growth rate from the turning points (`envelope`).
//!
//! Twin of `shaders/reduce.wgsl` (every copy of the physics: `gpu::shaders::SHADER_TWINS`).

pub mod class;
pub mod classify;
pub mod envelope;
pub mod lyapunov;
mod points;
pub mod rest;
pub mod spectrum;

pub use class::{Class, ClassifyThresholds};
pub use classify::Periodicity;
pub use envelope::{EnvelopeFit, EnvelopeGrowth};
pub use lyapunov::{LyapunovExponent, LyapunovOptions};
pub use points::{PoincarePoints, RingBlock};

use num_traits::Float;
use serde::Serialize;

/// Windows and limits of the reduction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReducerOptions {
    pub dt_s: f64,
    pub transient_steps: u64,
    pub record_steps: u64,
    /// How many of the latest Poincare points are kept.
    pub poincare_capacity: usize,
    /// Squares are summed in blocks of this many record steps, then added to the total
    /// (keeps f32 RMS accurate over long records; fixed so that splitting a run into
    /// dispatches cannot change the result).
    pub flush_interval: u64,
    pub thresholds: ClassifyThresholds,
    /// Also measure the largest Lyapunov exponent (`lyapunov`).
    pub lyapunov: Option<LyapunovOptions>,
}

/// Default `flush_interval`.
pub const FLUSH_INTERVAL: u64 = 1024;

impl ReducerOptions {
    /// Windows from durations in seconds (rounded to whole steps).
    pub fn from_durations(dt_s: f64, transient_s: f64, record_s: f64, poincare_capacity: usize) -> Self {
        ReducerOptions {
            dt_s,
            transient_steps: (transient_s / dt_s).round() as u64,
            record_steps: ((record_s / dt_s).round() as u64).max(2),
            poincare_capacity,
            flush_interval: FLUSH_INTERVAL,
            thresholds: ClassifyThresholds::default(),
            lyapunov: None,
        }
    }

    pub fn total_steps(&self) -> u64 {
        self.transient_steps + self.record_steps
    }

    /// The step whose end is at `t_s` (a time the run reached: a multiple of dt).
    pub fn step_at(&self, t_s: f64) -> u64 {
        (t_s / self.dt_s).round() as u64
    }
}

/// One Poincare point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoincarePoint {
    pub t_s: f64,
    pub beta_rad: f64,
    /// true for a maximum of beta (beta' from + to -), false for a minimum.
    pub maximum: bool,
}

/// What the reduction says about one trajectory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectorySummary {
    pub class: Class,
    pub diverged_at_s: Option<f64>,
    /// Min, max, RMS over the record window, [gamma, theta, beta] in rad.
    pub q_min_rad: [f64; 3],
    pub q_max_rad: [f64; 3],
    pub q_rms_rad: [f64; 3],
    pub beta_early_amplitude_rad: f64,
    pub beta_late_amplitude_rad: f64,
    /// The latest Poincare points (at most the capacity), oldest first.
    pub poincare: PoincarePoints,
    /// All Poincare points seen in the record window.
    pub poincare_count: u64,
    pub fundamental_hz: Option<f64>,
    /// Distinct Poincare values (maxima and minima); 2 means a periodic one-loop LCO.
    pub poincare_distinct: usize,
    /// What an LCO's Poincare set repeats (`None` for other classes, or too few points).
    pub periodicity: Option<Periodicity>,
    /// The envelope growth rate over the record window (`envelope`).
    pub envelope: EnvelopeGrowth,
    /// The largest Lyapunov exponent over the record window, where it was asked for.
    pub lyapunov: Option<LyapunovExponent>,
}

/// The on-line reduction of one trajectory: the per-step accumulators here, the rare
/// events (turning points, level crossings) in `Events`.
#[derive(Debug)]
pub struct Reducer<'d, T> {
    opts: ReducerOptions,
    prev: [T; 6],
    min: [T; 3],
    max: [T; 3],
    sumsq: [T; 3],
    sumsq_block: [T; 3],
    count: u64,
    early: (T, T),
    late: (T, T),
    events: Events<'d, T>,
    diverged_at_step: Option<u64>,
}

/// What a trajectory's turning points and level crossings leave: the Poincare ring, the
/// crossings, the envelope fits, the density row. Shared by the scalar `Reducer` and the
/// CPU engine's lanes (`engine::lanes`), which call the same methods with the same values.
#[derive(Debug)]
pub struct Events<'d, T> {
    ring: Vec<PoincarePoint>,
    ring_next: usize,
    poincare_count: u64,
    crossings: (u64, f64, f64),
    /// The envelope fits of the early and the late half of the record window.
    envelope: (EnvelopeFit<T>, EnvelopeFit<T>),
    /// The record window's latest turning point: (time from the record start, beta).
    last_turn: Option<(T, T)>,
    /// Bifurcation-density row: (beta lo, bins per rad, counts).
    density: Option<(T, T, &'d mut [u32])>,
}

impl<'d, T: Float> Events<'d, T> {
    pub fn new(opts: &ReducerOptions) -> Self {
        Events {
            ring: Vec::with_capacity(opts.poincare_capacity),
            ring_next: 0,
            poincare_count: 0,
            crossings: (0, 0.0, 0.0),
            envelope: (EnvelopeFit::default(), EnvelopeFit::default()),
            last_turn: None,
            density: None,
        }
    }

    /// Also bins every Poincare value into a density row, as the shader does.
    pub fn with_density(mut self, density: (T, T, &'d mut [u32])) -> Self {
        self.density = Some(density);
        self
    }

    /// A turning point of beta in record step `k` (run step `n`), from (b0, v0) before it
    /// to (beta, v1) after; `early`: in the first half of the window.
    #[allow(clippy::too_many_arguments)]
    pub fn turned(&mut self, opts: &ReducerOptions, k: u64, n: u64, b0: T, v0: T, beta: T, v1: T, early: bool) {
        let dt = T::from(opts.dt_s).unwrap();
        let s = v0 / (v0 - v1);
        let value = hermite(b0, v0 * dt, beta, v1 * dt, s);
        let t = (T::from(n - 1).unwrap() + s) * dt;
        let t_record = (T::from(k - 1).unwrap() + s) * dt;
        self.push_swing(opts, t_record, value, early);
        self.push_poincare(
            opts,
            PoincarePoint { t_s: t.to_f64().unwrap(), beta_rad: value.to_f64().unwrap(), maximum: v0 > T::zero() },
        );
        if let Some((lo, scale, counts)) = self.density.as_mut() {
            let bin = (value - *lo) * *scale;
            if bin >= T::zero() && bin < T::from(counts.len()).unwrap() {
                counts[bin.to_usize().unwrap()] += 1;
            }
        }
    }

    /// An upward crossing of `level` in run step `n`, from b0 to beta.
    pub fn crossed(&mut self, opts: &ReducerOptions, n: u64, level: T, b0: T, beta: T) {
        let dt = T::from(opts.dt_s).unwrap();
        let s = (level - b0) / (beta - b0);
        let t = ((T::from(n - 1).unwrap() + s) * dt).to_f64().unwrap();
        let (count, first, _) = self.crossings;
        self.crossings = (count + 1, if count == 0 { t } else { first }, t);
    }

    /// The half swing from the previous turning point to this one, at their mid time, into
    /// the envelope fit of this point's half of the window (`envelope`).
    fn push_swing(&mut self, opts: &ReducerOptions, t_record: T, value: T, early: bool) {
        let half = T::from(0.5).unwrap();
        if let Some((t0, b0)) = self.last_turn {
            let swing = (value - b0).abs() * half;
            if swing >= T::from(opts.thresholds.amplitude_floor_rad).unwrap() {
                let fit = if early { &mut self.envelope.0 } else { &mut self.envelope.1 };
                fit.push((t0 + t_record) * half, swing);
            }
        }
        self.last_turn = Some((t_record, value));
    }

    /// The ring's points, oldest first; the ring is left empty.
    pub fn take_points(&mut self, opts: &ReducerOptions) -> Vec<PoincarePoint> {
        let mut points = std::mem::take(&mut self.ring);
        if points.len() == opts.poincare_capacity && opts.poincare_capacity > 0 {
            points.rotate_left(self.ring_next);
        }
        self.ring_next = 0;
        points
    }

    fn push_poincare(&mut self, opts: &ReducerOptions, p: PoincarePoint) {
        self.poincare_count += 1;
        let cap = opts.poincare_capacity;
        if cap == 0 {
            return;
        }
        if self.ring.len() < cap {
            self.ring.push(p);
        } else {
            self.ring[self.ring_next] = p;
        }
        // The next slot, wrapped at the capacity (a compare, not an integer division).
        self.ring_next = if self.ring_next + 1 == cap { 0 } else { self.ring_next + 1 };
    }
}

/// The per-step accumulators of one trajectory at its end, in f32 or f64.
pub struct Accumulated<T> {
    pub diverged_at_step: Option<u64>,
    pub min: [T; 3],
    pub max: [T; 3],
    pub sumsq: [T; 3],
    pub sumsq_block: [T; 3],
    pub count: u64,
    pub early: (T, T),
    pub late: (T, T),
}

impl<T: Float> Accumulated<T> {
    /// The raw reduction of these accumulators and `events`.
    pub fn raw(self, opts: &ReducerOptions, mut events: Events<'_, T>) -> RawSummary {
        // The ring itself becomes the summary's block (no copy).
        let poincare = events.take_points(opts).into();
        self.raw_with(opts, &events, poincare)
    }

    /// `raw`, with the Poincare points taken from `events` already (`Events::take_points`).
    pub fn raw_with(self, opts: &ReducerOptions, events: &Events<'_, T>, poincare: PoincarePoints) -> RawSummary {
        let f = |v: T| v.to_f64().unwrap();
        let sumsq: [T; 3] = std::array::from_fn(|i| self.sumsq[i] + self.sumsq_block[i]);
        RawSummary {
            diverged_at_s: self.diverged_at_step.map(|n| n as f64 * opts.dt_s),
            q_min_rad: self.min.map(f),
            q_max_rad: self.max.map(f),
            q_rms_rad: sumsq.map(|s| if self.count > 0 { (f(s) / self.count as f64).sqrt() } else { f64::NAN }),
            early: (f(self.early.0), f(self.early.1)),
            late: (f(self.late.0), f(self.late.1)),
            poincare,
            poincare_count: events.poincare_count,
            crossings: events.crossings,
            envelope: (events.envelope.0.to_f64(), events.envelope.1.to_f64()),
            lyapunov: None,
        }
    }
}

impl<'d, T: Float> Reducer<'d, T> {
    pub fn new(opts: &ReducerOptions, x0: &[T; 6]) -> Self {
        let inf = T::infinity();
        Reducer {
            opts: *opts,
            prev: *x0,
            min: [inf; 3],
            max: [-inf; 3],
            sumsq: [T::zero(); 3],
            sumsq_block: [T::zero(); 3],
            count: 0,
            early: (inf, -inf),
            late: (inf, -inf),
            events: Events::new(opts),
            diverged_at_step: None,
        }
    }

    /// Also bins every Poincare value into a density row, as the shader does.
    pub fn with_density(mut self, density: (T, T, &'d mut [u32])) -> Self {
        self.events = self.events.with_density(density);
        self
    }

    /// Feeds the state after step `n` (1-based); returns false once the run may stop.
    pub fn push(&mut self, n: u64, x: &[T; 6]) -> bool {
        let bound = T::from(self.opts.thresholds.divergence_bound_rad).unwrap();
        // The shader's test, in its order: a non-finite component makes the sum non-finite
        // (finite ones overflow it only far beyond any divergence bound), and one test of the
        // sum is cheaper on the GPU than six.
        if !(x[0] + x[1] + x[2] + x[3] + x[4] + x[5]).is_finite() || x[2].abs() > bound {
            self.diverged_at_step = Some(n);
            return false;
        }
        if n > self.opts.transient_steps {
            let k = n - self.opts.transient_steps;
            self.record(k, n, x);
        }
        self.prev = *x;
        true
    }

    fn record(&mut self, k: u64, n: u64, x: &[T; 6]) {
        for i in 0..3 {
            self.min[i] = self.min[i].min(x[i]);
            self.max[i] = self.max[i].max(x[i]);
            self.sumsq_block[i] = self.sumsq_block[i] + x[i] * x[i];
        }
        if k.is_multiple_of(self.opts.flush_interval) {
            for i in 0..3 {
                self.sumsq[i] = self.sumsq[i] + self.sumsq_block[i];
                self.sumsq_block[i] = T::zero();
            }
        }
        self.count += 1;
        let beta = x[2];
        let early = k <= self.opts.record_steps / 2;
        if early {
            self.early = (self.early.0.min(beta), self.early.1.max(beta));
        } else {
            self.late = (self.late.0.min(beta), self.late.1.max(beta));
        }
        let (b0, v0, v1) = (self.prev[2], self.prev[5], x[5]);
        let turned_down = v0 > T::zero() && v1 <= T::zero();
        let turned_up = v0 < T::zero() && v1 >= T::zero();
        if turned_down || turned_up {
            self.events.turned(&self.opts, k, n, b0, v0, beta, v1, early);
        }
        if !early {
            let two = T::from(2.0).unwrap();
            let level = (self.early.0 + self.early.1) / two;
            if b0 < level && beta >= level {
                self.events.crossed(&self.opts, n, level, b0, beta);
            }
        }
    }

    /// The summary, classified.
    pub fn finish(self) -> TrajectorySummary {
        let th = self.opts.thresholds;
        self.finish_raw().classify(&th)
    }

    /// The raw accumulators, as the GPU reads them back.
    pub fn finish_raw(self) -> RawSummary {
        let acc = Accumulated {
            diverged_at_step: self.diverged_at_step,
            min: self.min,
            max: self.max,
            sumsq: self.sumsq,
            sumsq_block: self.sumsq_block,
            count: self.count,
            early: self.early,
            late: self.late,
        };
        acc.raw(&self.opts, self.events)
    }
}

/// A reduction's raw accumulators, as the GPU reads them back.
#[derive(Debug, Clone, PartialEq)]
pub struct RawSummary {
    pub diverged_at_s: Option<f64>,
    pub q_min_rad: [f64; 3],
    pub q_max_rad: [f64; 3],
    pub q_rms_rad: [f64; 3],
    /// (min, max) of beta in the early and late halves.
    pub early: (f64, f64),
    pub late: (f64, f64),
    pub poincare: PoincarePoints,
    pub poincare_count: u64,
    /// (count, first time, last time) of the level crossings.
    pub crossings: (u64, f64, f64),
    /// The envelope fits of the early and the late half of the record window.
    pub envelope: (EnvelopeFit<f64>, EnvelopeFit<f64>),
    /// The fit of the cumulative separation growth (`lyapunov`), where it was measured.
    pub lyapunov: Option<EnvelopeFit<f64>>,
}

/// The cubic Hermite interpolant on [0, 1] with end values y0, y1 and end slopes m0, m1
/// (per unit s).
pub fn hermite<T: Float>(y0: T, m0: T, y1: T, m1: T, s: T) -> T {
    let one = T::one();
    let two = T::from(2.0).unwrap();
    let three = T::from(3.0).unwrap();
    let s2 = s * s;
    let s3 = s2 * s;
    let h00 = two * s3 - three * s2 + one;
    let h10 = s3 - two * s2 + s;
    let h01 = three * s2 - two * s3;
    let h11 = s3 - s2;
    h00 * y0 + h10 * m0 + h01 * y1 + h11 * m1
}

/// Number of distinct values among `values`, clustering those closer than `tol`.
pub fn distinct_count(values: &mut [f64], tol: f64) -> usize {
    values.sort_by(f64::total_cmp);
    let mut n = 0;
    let mut last = f64::NEG_INFINITY;
    for &v in values.iter() {
        if v - last > tol {
            n += 1;
            last = v;
        }
    }
    n
}

/// Points sorted on the stack up to this many (a million summaries are classified after
/// each GPU run; a heap buffer each would cost more than the classification).
const DISTINCT_ON_STACK: usize = 64;

/// `distinct_count` of the maxima and that of the minima among `points`, in one pass.
fn distinct_turning_points(points: &PoincarePoints, tol: f64) -> (usize, usize) {
    if points.len() <= DISTINCT_ON_STACK {
        let (mut maxima, mut minima) = ([0.0; DISTINCT_ON_STACK], [0.0; DISTINCT_ON_STACK]);
        let (mut n_max, mut n_min) = (0, 0);
        for p in points {
            if p.maximum {
                maxima[n_max] = p.beta_rad;
                n_max += 1;
            } else {
                minima[n_min] = p.beta_rad;
                n_min += 1;
            }
        }
        (distinct_count(&mut maxima[..n_max], tol), distinct_count(&mut minima[..n_min], tol))
    } else {
        let (maxima, minima): (Vec<_>, Vec<_>) = points.iter().partition(|p| p.maximum);
        let values = |v: Vec<PoincarePoint>| v.into_iter().map(|p| p.beta_rad).collect::<Vec<_>>();
        (distinct_count(&mut values(maxima), tol), distinct_count(&mut values(minima), tol))
    }
}

impl RawSummary {
    /// Applies the class definitions (`classify`).
    pub fn classify(self, th: &ClassifyThresholds) -> TrajectorySummary {
        let amp_early = 0.5 * (self.early.1 - self.early.0);
        let amp_late = 0.5 * (self.late.1 - self.late.0);
        let envelope = EnvelopeGrowth::from_halves(&self.envelope.0, &self.envelope.1);
        let class = classify::class_of(self.diverged_at_s.is_some(), amp_late, &envelope, th);
        let tol = th.periodicity_tolerance * amp_late.max(th.amplitude_floor_rad);
        let (maxima, minima) = distinct_turning_points(&self.poincare, tol);
        let poincare_distinct = maxima + minima;
        let lyapunov = self.lyapunov.as_ref().map(LyapunovExponent::of_fit);
        let periodicity = (class == Class::Lco)
            .then(|| Periodicity::from_distinct(maxima, minima, self.poincare.len()))
            .flatten()
            .map(|p| p.with_lyapunov(lyapunov.as_ref(), th));
        let (count, first, last) = self.crossings;
        let fundamental_hz = (count >= 2 && last > first).then(|| (count - 1) as f64 / (last - first));
        TrajectorySummary {
            class,
            diverged_at_s: self.diverged_at_s,
            q_min_rad: self.q_min_rad,
            q_max_rad: self.q_max_rad,
            q_rms_rad: self.q_rms_rad,
            beta_early_amplitude_rad: amp_early,
            beta_late_amplitude_rad: amp_late,
            poincare: self.poincare,
            poincare_count: self.poincare_count,
            fundamental_hz,
            poincare_distinct,
            periodicity,
            envelope,
            lyapunov,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> ReducerOptions {
        ReducerOptions {
            dt_s: 1e-3,
            transient_steps: 100,
            record_steps: 2000,
            poincare_capacity: 16,
            flush_interval: 64,
            thresholds: ClassifyThresholds::default(),
            lyapunov: None,
        }
    }

    fn feed(f: impl Fn(f64) -> (f64, f64)) -> TrajectorySummary {
        let o = opts();
        let x0 = [0.0, 0.0, f(0.0).0, 0.0, 0.0, f(0.0).1];
        let mut r = Reducer::<f64>::new(&o, &x0);
        for n in 1..=o.total_steps() {
            let (b, v) = f(n as f64 * o.dt_s);
            if !r.push(n, &[0.0, 0.0, b, 0.0, 0.0, v]) {
                break;
            }
        }
        r.finish()
    }

    #[test]
    fn a_damped_or_growing_sine_gives_its_exponent_as_the_envelope_growth_rate() {
        // The extrema of e^(sigma t) sin(w t) lie on C e^(sigma t): ln|beta| is exactly
        // linear at the turning points, so the fit returns sigma, in each half too.
        let w = 2.0 * std::f64::consts::PI * 9.0;
        for sigma in [-1.3, -0.05, 0.0, 0.4] {
            let s = feed(|t| {
                let e = 1e-3 * (sigma * t).exp();
                (e * (w * t).sin(), e * (sigma * (w * t).sin() + w * (w * t).cos()))
            });
            let g = s.envelope;
            for (what, v) in [("window", g.per_s), ("early", g.early_per_s), ("late", g.late_per_s)] {
                let v = v.unwrap_or_else(|| panic!("sigma {sigma}: no {what} fit"));
                assert!((v - sigma).abs() < 2e-4, "sigma {sigma}: {what} {v}");
            }
            assert!(g.stderr_per_s.unwrap() < 1e-4, "{g:?}");
        }
        // At rest (below the amplitude floor): no fit at all.
        let rest = feed(|t| (1e-12 * (w * t).sin(), 1e-12 * w * (w * t).cos()));
        assert_eq!(rest.envelope.per_s, None);
    }

    #[test]
    fn a_sine_is_a_periodic_lco_with_its_frequency_and_extrema() {
        let w = 2.0 * std::f64::consts::PI * 7.0;
        let s = feed(|t| (0.3 * (w * t).sin() + 0.05, 0.3 * w * (w * t).cos()));
        assert_eq!(s.class, Class::Lco);
        assert!((s.fundamental_hz.unwrap() - 7.0).abs() < 1e-3, "{:?}", s.fundamental_hz);
        for p in &s.poincare {
            let expected = if p.maximum { 0.35 } else { -0.25 };
            assert!((p.beta_rad - expected).abs() < 1e-7, "{p:?}");
            assert!(((w * p.t_s).cos()).abs() < 1e-3, "extremum time {p:?}");
        }
        assert_eq!(s.poincare.len(), 16);
        assert_eq!(s.poincare_distinct, 2);
        assert!((s.q_rms_rad[2] - (0.045f64 + 0.0025).sqrt()).abs() < 2e-3);
        assert!(s.poincare.to_vec().windows(2).all(|w| w[1].t_s > w[0].t_s), "ring is oldest first");
    }

    #[test]
    fn decay_growth_and_divergence_are_told_apart() {
        let w = 2.0 * std::f64::consts::PI * 5.0;
        let decay = feed(|t| ((-3.0 * t).exp() * (w * t).sin(), (-3.0 * t).exp() * w * (w * t).cos()));
        assert_eq!(decay.class, Class::Decay);
        let grow = feed(|t| (1e-3 * (3.0 * t).exp() * (w * t).sin(), 1e-3 * (3.0 * t).exp() * w * (w * t).cos()));
        // Bounded so far, growing at 3/s: growing, not divergent.
        assert_eq!(grow.class, Class::Growing);
        assert_eq!(grow.diverged_at_s, None);
        assert!((grow.envelope.per_s.unwrap() - 3.0).abs() < 1e-3, "{:?}", grow.envelope);
        let blow = feed(|t| (t * t, 2.0 * t));
        assert_eq!(blow.class, Class::Divergent);
        let t = blow.diverged_at_s.unwrap();
        assert!((t - 1.5f64.sqrt()).abs() < 2e-3, "{t}");
        let nan = feed(|t| if t > 0.5 { (f64::NAN, 0.0) } else { (0.0, 0.0) });
        assert_eq!(nan.class, Class::Divergent);
    }

    #[test]
    fn distinct_extrema_count_the_same_on_the_stack_and_on_the_heap() {
        // Three maxima levels and two minima levels, repeated with tiny jitter; the longer
        // list takes the heap path, the shorter the stack path.
        let point = |k: usize| {
            let jitter = 1e-9 * ((k * 7919) % 13) as f64;
            let maximum = k.is_multiple_of(2);
            let level = if maximum { [0.3, 0.5, 0.9][k % 3] } else { [-0.2, -0.6][k % 5 % 2] };
            PoincarePoint { t_s: k as f64, beta_rad: level + jitter, maximum }
        };
        for len in [10, DISTINCT_ON_STACK, DISTINCT_ON_STACK + 1, 3 * DISTINCT_ON_STACK] {
            let points: Vec<_> = (0..len).map(point).collect();
            let naive = |maxima: bool| {
                let mut v: Vec<f64> = points.iter().filter(|p| p.maximum == maxima).map(|p| p.beta_rad).collect();
                distinct_count(&mut v, 1e-6)
            };
            assert_eq!((naive(true), naive(false)), (3, 2), "len {len}");
            assert_eq!(distinct_turning_points(&points.clone().into(), 1e-6), (3, 2), "len {len}");
            // The same points as a GPU ring stores them (t signed by the kind, f32), less
            // the first: at t = 0 a maximum cannot carry its sign.
            let slots = points
                .iter()
                .map(|p| [if p.maximum { p.t_s as f32 } else { -(p.t_s as f32) }, p.beta_rad as f32])
                .collect::<Vec<_>>();
            let ring = PoincarePoints::of_ring_block(&RingBlock::new(slots), 1..len);
            assert_eq!(ring.iter().filter(|p| p.maximum).count(), (len - 1) / 2, "len {len}");
            assert_eq!(distinct_turning_points(&ring, 1e-6), (3, 2), "len {len}");
        }
    }

    #[test]
    fn two_tone_signal_has_many_distinct_poincare_values() {
        let (w1, w2) = (2.0 * std::f64::consts::PI * 5.0, 2.0 * std::f64::consts::PI * 5.0 * 2f64.sqrt());
        let s = feed(|t| ((w1 * t).sin() + 0.5 * (w2 * t).sin(), w1 * (w1 * t).cos() + 0.5 * w2 * (w2 * t).cos()));
        assert!(s.poincare_distinct > 4, "{}", s.poincare_distinct);
    }
}
