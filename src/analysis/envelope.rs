//! The envelope growth rate: the least-squares slope sigma (1/s) of the log of the
//! envelope at the record window's turning points against time, with its standard error.
//! The envelope at a turning point is its half swing from the previous one,
//! |beta_k - beta_(k-1)| / 2, placed at their mid time: unlike |beta_k| it does not see an
//! offset (a free-play or bilinear motion need not be centred on 0; a control surface at
//! rest inside the dead zone sits anywhere in it), and for e^(sigma t) sin(w t) its log is
//! exactly linear with slope sigma. Half swings below the amplitude floor are left out.
//! One definition for every integrator: `Reducer::push_swing` and `EnvelopeFit::push` are
//! what the shader (`store_kept` in shaders/reduce.wgsl) does at each turning point, in
//! this operation order.
//!
//! The fit is accumulated on line with Welford's updates (means and centred co-moments),
//! not as raw sums: over a 30 s window the raw sums of t^2 would lose f32's digits. Each
//! half of the record window has its own fit; the window's fit merges the two exactly, and
//! the halves' slopes say whether the envelope is straight or still bending.

use num_traits::Float;
use serde::Serialize;

/// The on-line fit of y = ln(amplitude) against t (s from the record window's start).
/// Amplitudes below the floor are left out by the caller: they carry no envelope, only
/// rounding, and a trajectory at rest has no fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvelopeFit<T> {
    /// Points so far (a float, as the shader keeps it: exact below 2^24).
    pub n: T,
    pub mean_t: T,
    pub mean_y: T,
    /// Centred co-moments: sum (t - mean_t)^2, sum (t - mean_t)(y - mean_y), sum (y - mean_y)^2.
    pub c_tt: T,
    pub c_ty: T,
    pub c_yy: T,
}

impl<T: Float> Default for EnvelopeFit<T> {
    fn default() -> Self {
        let z = T::zero();
        EnvelopeFit { n: z, mean_t: z, mean_y: z, c_tt: z, c_ty: z, c_yy: z }
    }
}

impl<T: Float> EnvelopeFit<T> {
    /// Adds the envelope `amplitude` (positive) at time `t` (s from the record start).
    pub fn push(&mut self, t: T, amplitude: T) {
        self.push_log(t, amplitude.ln());
    }

    /// Adds the point (t, y).
    pub fn push_log(&mut self, t: T, y: T) {
        let n = self.n + T::one();
        let dt = t - self.mean_t;
        self.mean_t = self.mean_t + dt / n;
        let dy = y - self.mean_y;
        self.mean_y = self.mean_y + dy / n;
        self.c_tt = self.c_tt + dt * (t - self.mean_t);
        self.c_ty = self.c_ty + dt * (y - self.mean_y);
        self.c_yy = self.c_yy + dy * (y - self.mean_y);
        self.n = n;
    }

    /// The accumulators in f64.
    pub fn to_f64(&self) -> EnvelopeFit<f64> {
        let f = |v: T| v.to_f64().unwrap_or(f64::NAN);
        EnvelopeFit {
            n: f(self.n),
            mean_t: f(self.mean_t),
            mean_y: f(self.mean_y),
            c_tt: f(self.c_tt),
            c_ty: f(self.c_ty),
            c_yy: f(self.c_yy),
        }
    }
}

impl EnvelopeFit<f64> {
    /// The fit of both point sets together (Chan's pairwise update: exact).
    pub fn merged(&self, other: &Self) -> Self {
        if self.n == 0.0 {
            return *other;
        }
        if other.n == 0.0 {
            return *self;
        }
        let n = self.n + other.n;
        let (dt, dy) = (other.mean_t - self.mean_t, other.mean_y - self.mean_y);
        let w = self.n * other.n / n;
        EnvelopeFit {
            n,
            mean_t: self.mean_t + dt * other.n / n,
            mean_y: self.mean_y + dy * other.n / n,
            c_tt: self.c_tt + other.c_tt + dt * dt * w,
            c_ty: self.c_ty + other.c_ty + dt * dy * w,
            c_yy: self.c_yy + other.c_yy + dy * dy * w,
        }
    }

    /// The slope sigma (1/s); `None` below `MIN_FIT_POINTS` points or without a time spread.
    pub fn slope_per_s(&self) -> Option<f64> {
        (self.n >= MIN_FIT_POINTS && self.c_tt > 0.0).then(|| self.c_ty / self.c_tt)
    }

    /// The slope's standard error (1/s): sqrt(residual variance / c_tt), the residual
    /// variance with n - 2 degrees of freedom.
    pub fn stderr_per_s(&self) -> Option<f64> {
        let b = self.slope_per_s()?;
        let residual = (self.c_yy - b * self.c_ty).max(0.0);
        Some((residual / (self.n - 2.0) / self.c_tt).sqrt())
    }
}

/// Fewest turning points a slope is given for (two degrees of freedom left for its error).
pub const MIN_FIT_POINTS: f64 = 4.0;

/// The envelope growth of one trajectory over its record window and each half of it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnvelopeGrowth {
    /// sigma over the record window (1/s): > 0 grows, < 0 decays, 0 stationary.
    pub per_s: Option<f64>,
    pub stderr_per_s: Option<f64>,
    /// sigma over the early and the late half of the window (1/s).
    pub early_per_s: Option<f64>,
    pub late_per_s: Option<f64>,
}

impl EnvelopeGrowth {
    /// From the two halves' fits.
    pub fn from_halves(early: &EnvelopeFit<f64>, late: &EnvelopeFit<f64>) -> Self {
        let all = early.merged(late);
        EnvelopeGrowth {
            per_s: all.slope_per_s(),
            stderr_per_s: all.stderr_per_s(),
            early_per_s: early.slope_per_s(),
            late_per_s: late.slope_per_s(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The straightforward least-squares fit, for comparison.
    fn brute(points: &[(f64, f64)]) -> (f64, f64) {
        let n = points.len() as f64;
        let mt = points.iter().map(|p| p.0).sum::<f64>() / n;
        let my = points.iter().map(|p| p.1).sum::<f64>() / n;
        let stt: f64 = points.iter().map(|p| (p.0 - mt).powi(2)).sum();
        let sty: f64 = points.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
        let b = sty / stt;
        let a = my - b * mt;
        let ssr: f64 = points.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
        (b, (ssr / (n - 2.0) / stt).sqrt())
    }

    #[test]
    fn an_exponential_envelope_gives_its_rate_with_zero_error() {
        let sigma = -0.37;
        let mut fit = EnvelopeFit::<f64>::default();
        for k in 0..200 {
            let t = 0.01 * k as f64;
            fit.push(t, 0.02 * (sigma * t).exp());
        }
        assert_relative_eq!(fit.slope_per_s().unwrap(), sigma, max_relative = 1e-12);
        assert!(fit.stderr_per_s().unwrap() < 1e-7, "{:?}", fit.stderr_per_s());
    }

    #[test]
    fn the_on_line_fit_and_its_merge_equal_the_brute_force_fit() {
        // A noisy, bending envelope: the fit is a least-squares line, whatever the data.
        let points: Vec<(f64, f64)> = (0..301)
            .map(|k| {
                let t = 0.05 * k as f64;
                (t, (1e-3 * (1.0 + 0.3 * (1.7 * t).sin()) * (-0.05 * t).exp()).ln())
            })
            .collect();
        let (b, se) = brute(&points);
        let (mut early, mut late, mut all) = (EnvelopeFit::default(), EnvelopeFit::default(), EnvelopeFit::default());
        for (k, &(t, y)) in points.iter().enumerate() {
            let beta = y.exp();
            all.push(t, beta);
            if k < 150 {
                early.push(t, beta)
            } else {
                late.push(t, beta)
            }
        }
        assert_relative_eq!(all.slope_per_s().unwrap(), b, max_relative = 1e-10);
        assert_relative_eq!(all.stderr_per_s().unwrap(), se, max_relative = 1e-9);
        let merged = early.merged(&late);
        assert_relative_eq!(merged.slope_per_s().unwrap(), b, max_relative = 1e-10);
        assert_relative_eq!(merged.stderr_per_s().unwrap(), se, max_relative = 1e-9);
        let g = EnvelopeGrowth::from_halves(&early, &late);
        assert_eq!(g.per_s, merged.slope_per_s());
        assert!(g.early_per_s.is_some() && g.late_per_s.is_some());
    }

    #[test]
    fn in_f32_a_long_window_keeps_the_rate() {
        // 30 s of turning points 10 ms apart, a slow decay: f32 Welford against f64.
        let (mut f32fit, mut f64fit) = (EnvelopeFit::<f32>::default(), EnvelopeFit::<f64>::default());
        for k in 0..3000 {
            let t = 0.01 * k as f64;
            let beta = 1e-3 * (-0.015 * t).exp() * (1.0 + 0.01 * (k % 2) as f64);
            f32fit.push(t as f32, beta as f32);
            f64fit.push(t, beta);
        }
        let (a, b) = (f32fit.to_f64().slope_per_s().unwrap(), f64fit.slope_per_s().unwrap());
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }

    #[test]
    fn too_few_points_or_one_instant_give_no_rate() {
        let mut fit = EnvelopeFit::<f64>::default();
        for t in [0.0, 0.1, 0.2] {
            fit.push(t, 1e-3);
        }
        assert_eq!(fit.slope_per_s(), None);
        let mut same_time = EnvelopeFit::<f64>::default();
        for _ in 0..5 {
            same_time.push(1.0, 2e-3);
        }
        assert_eq!(same_time.slope_per_s(), None);
        assert_eq!(EnvelopeFit::default().merged(&fit), fit);
    }
}
