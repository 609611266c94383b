//! The largest Lyapunov exponent lambda (1/s) of a trajectory, by two trajectories
//! (Benettin's method): a shadow starts a small distance from the instance, both are
//! marched by the same integrator, and every `renorm_steps` steps their separation is
//! measured and the shadow pulled back along it to the starting distance. The logs of the
//! separation's growth add up to a cumulative growth; lambda is the least-squares slope of
//! that sum against time over the record window (the transient lets the separation turn
//! into the most unstable direction), with its standard error.
//!
//! Why two trajectories and not the variational equations: the hinge laws have kinks
//! (free-play, bilinear) and the printed free-play law jumps by 2 K delta at +-delta. The
//! tangent flow across a jump needs a saltation matrix at each crossing, and across a kink
//! the Jacobian of the region the step happens to lie in; the shadow instead crosses the
//! boundaries itself, through the same step splitting as the instance, so every law,
//! printed jump included, is treated by the code that marches it, and the GPU, the f32
//! mirror and the f64 reference need no second model.
//!
//! What it costs: a shadow step per step (about twice the plain kernel), and f32 rounding.
//! Both trajectories round independently, about `ulp(|x|)` a step, and that noise, against
//! the separation, sets the floor of what the f32 engines resolve: its square biases
//! lambda upwards. So the separation is `separation` or `relative_separation` times the
//! instance's own size, whichever is larger (`target`): a fixed 1e-5 against a 0.25 rad
//! motion gave the f32 engines lambda = +0.08/s on a stable LCO (docs/analysis.md). The
//! separation is measured in the weighted norm sqrt(|dq|^2 + w^2 |dv|^2), w =
//! `rate_weight_s`, so angles and rates count alike.
//!
//! One definition for every integrator: `Lyapunov::renormalise`, `initial` and `target`
//! are what the shader (`shadow_renormalised`, `shadow_started`, `shadow_target` in
//! shaders/reduce.wgsl) does, in this operation order.

use num_traits::Float;
use serde::Serialize;

use super::EnvelopeFit;
use crate::model::rhs::RhsCoefficients;

/// How the exponent is measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LyapunovOptions {
    /// Steps between renormalisations.
    pub renorm_steps: u64,
    /// The smallest separation the shadow is pulled back to (weighted norm: rad)...
    pub separation: f64,
    /// ...and the separation relative to the instance's weighted norm, where that is more.
    pub relative_separation: f64,
    /// Weight of the rates in the norm (s): 1 / the structure's mean natural frequency.
    pub rate_weight_s: f64,
}

/// Time between renormalisations (s): the fastest growth the sweeps meet (divergence at
/// tens per second) changes the separation by well under e over it, so it stays small.
pub const RENORM_S: f64 = 0.01;

/// The smallest separation the shadow starts at and is pulled back to (weighted norm: rad):
/// small against the smallest free-play gap of the calibrated cases (1e-4 rad), large
/// against f32's rounding of states of that size (docs/analysis.md).
pub const SEPARATION: f64 = 1e-5;

/// The separation relative to the instance's size (weighted norm), where that is larger
/// than `SEPARATION`: f32 rounds a state to about 6e-8 of its size, so a renormalisation
/// interval's rounding noise stays far below the separation (measured: docs/analysis.md);
/// and small against the motion, as the separation must be.
pub const RELATIVE_SEPARATION: f64 = 1e-3;

impl LyapunovOptions {
    /// The defaults for step `dt_s` and the structure of the block `c`.
    pub fn for_block(dt_s: f64, c: &RhsCoefficients<f64>) -> Self {
        LyapunovOptions {
            renorm_steps: ((RENORM_S / dt_s).round() as u64).max(1),
            separation: SEPARATION,
            relative_separation: RELATIVE_SEPARATION,
            rate_weight_s: rate_weight_s(c),
        }
    }
}

/// 1 / sqrt(mean of the diagonal of A^-1 K): a typical natural frequency's period over 2 pi
/// (1 s where that is not positive).
pub fn rate_weight_s(c: &RhsCoefficients<f64>) -> f64 {
    let m = &c.minv_stiffness;
    let mean = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
    if mean > 0.0 && mean.is_finite() {
        1.0 / mean.sqrt()
    } else {
        1.0
    }
}

/// The exponent of one trajectory over its record window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LyapunovExponent {
    /// lambda (1/s); `None` with fewer than four renormalisations in the window.
    pub per_s: Option<f64>,
    pub stderr_per_s: Option<f64>,
}

impl LyapunovExponent {
    pub fn of_fit(fit: &EnvelopeFit<f64>) -> Self {
        LyapunovExponent { per_s: fit.slope_per_s(), stderr_per_s: fit.stderr_per_s() }
    }
}

/// The shadow of one trajectory and the fit of its cumulative growth.
#[derive(Debug, Clone)]
pub struct Lyapunov<T> {
    /// The shadow's state.
    pub shadow: [T; 6],
    /// The sum of the logs of the growth so far.
    log_sum: T,
    /// The separation after the last renormalisation, as measured.
    separation: T,
    fit: EnvelopeFit<T>,
    opts: LyapunovOptions,
    transient_steps: u64,
    dt: T,
}

/// The weighted norm sqrt(|q|^2 + w^2 |v|^2) of a state (or of a difference of two).
fn norm<T: Float>(d: &[T; 6], w: T) -> T {
    let q = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let v = d[3] * d[3] + d[4] * d[4] + d[5] * d[5];
    (q + w * w * v).sqrt()
}

/// The weighted distance of two states.
pub fn distance<T: Float>(x: &[T; 6], s: &[T; 6], w: T) -> T {
    norm(&std::array::from_fn(|i| s[i] - x[i]), w)
}

/// The separation for a shadow of `x`: `separation`, or `relative` times the weighted norm
/// of `x` where that is more.
pub fn target<T: Float>(x: &[T; 6], separation: T, relative: T, w: T) -> T {
    separation.max(relative * norm(x, w))
}

/// The shadow of `x`: `separation` away along (1, 1, 1, 1/w, 1/w, 1/w) / sqrt(6).
pub fn initial<T: Float>(x: &[T; 6], separation: T, w: T) -> [T; 6] {
    let a = separation * T::from(1.0 / 6f64.sqrt()).unwrap();
    let b = a / w;
    std::array::from_fn(|i| x[i] + if i < 3 { a } else { b })
}

impl<T: Float> Lyapunov<T> {
    /// The shadow of `x0`, for a run whose record window starts after `transient_steps`.
    pub fn new(opts: &LyapunovOptions, x0: &[T; 6], dt_s: f64, transient_steps: u64) -> Self {
        let w = T::from(opts.rate_weight_s).unwrap();
        let shadow = initial(x0, Self::target_of(opts, x0), w);
        Lyapunov {
            shadow,
            log_sum: T::zero(),
            separation: distance(x0, &shadow, w),
            fit: EnvelopeFit::default(),
            opts: *opts,
            transient_steps,
            dt: T::from(dt_s).unwrap(),
        }
    }

    /// After step `n` of the instance, now at `x`: the shadow's own step (`step` marches a
    /// state one step), and the renormalisation when one is due.
    pub fn after_step(&mut self, n: u64, x: &[T; 6], step: impl Fn(&[T; 6]) -> [T; 6]) {
        self.shadow = step(&self.shadow);
        if self.due(n) {
            self.renormalise(n, x);
        }
    }

    /// Whether step `n` ends with a renormalisation.
    pub fn due(&self, n: u64) -> bool {
        n.is_multiple_of(self.opts.renorm_steps)
    }

    /// Steps between renormalisations.
    pub fn renorm_steps(&self) -> u64 {
        self.opts.renorm_steps
    }

    /// At step `n` (the instance at `x`, the shadow marched to the same time): the growth
    /// since the last renormalisation into the sum (and, in the record window, the fit),
    /// and the shadow pulled back to the separation. A shadow gone non-finite (or onto the
    /// instance) starts afresh from `x` and adds nothing.
    pub fn renormalise(&mut self, n: u64, x: &[T; 6]) {
        let (d0, w) = (Self::target_of(&self.opts, x), T::from(self.opts.rate_weight_s).unwrap());
        let norm = distance(x, &self.shadow, w);
        if norm.is_finite() && norm > T::zero() {
            self.log_sum = self.log_sum + (norm / self.separation).ln();
            if n > self.transient_steps {
                let t = T::from(n - self.transient_steps).unwrap() * self.dt;
                self.fit.push_log(t, self.log_sum);
            }
            let scale = d0 / norm;
            self.shadow = std::array::from_fn(|i| x[i] + (self.shadow[i] - x[i]) * scale);
        } else {
            self.shadow = initial(x, d0, w);
        }
        self.separation = distance(x, &self.shadow, w);
    }

    /// `target` of `x` with `opts`.
    fn target_of(opts: &LyapunovOptions, x: &[T; 6]) -> T {
        let f = |v: f64| T::from(v).unwrap();
        target(x, f(opts.separation), f(opts.relative_separation), f(opts.rate_weight_s))
    }

    /// The fit of the cumulative growth, in f64.
    pub fn fit(&self) -> EnvelopeFit<f64> {
        self.fit.to_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::{Class, Periodicity, ReducerOptions};
    use crate::config::{FreeplayLaw, HingeConfig};
    use crate::model::Model;
    use crate::reference::{rk4, run_reference, DopriOptions};

    #[test]
    fn a_linear_flow_gives_its_rate_whatever_the_renormalisation() {
        // x' = a x in each component: the separation grows exactly as e^(a t).
        for a in [-2.0, 0.0, 0.7] {
            for renorm_steps in [1, 10, 100] {
                let opts =
                    LyapunovOptions { renorm_steps, separation: 1e-6, relative_separation: 0.0, rate_weight_s: 0.1 };
                let dt = 1e-3;
                let mut l = Lyapunov::<f64>::new(&opts, &[1.0; 6], dt, 500);
                let decay = (a * dt).exp();
                let mut x = [1.0; 6];
                for n in 1..=3000 {
                    x = x.map(|v| v * decay);
                    l.after_step(n, &x, |s| s.map(|v| v * decay));
                }
                let e = LyapunovExponent::of_fit(&l.fit());
                assert!((e.per_s.unwrap() - a).abs() < 1e-7, "a {a}, every {renorm_steps}: {e:?}");
                assert!(e.stderr_per_s.unwrap() < 1e-7, "{e:?}");
            }
        }
    }

    /// The linear decays of three spectra: the hot wing without structural damping, whose
    /// modes all decay at the same rate (piston theory's damping is proportional to the
    /// plate's mass), and modal damping of 0.2 % (rates 5.18, 5.77, 6.17/s) and 1 %
    /// (5.99, 8.95, 10.9/s).
    fn decay_spectra() -> Vec<(&'static str, crate::config::WingConfig, f64)> {
        let modal = |ratio: f64| {
            let mut c = crate::zoo::cold_linear_wing();
            c.damping.kind = crate::config::DampingKind::Modal;
            c.damping.modal_ratio = Some(ratio);
            c
        };
        vec![
            ("equal rates", crate::zoo::scaled_hot_wing(), 1850.0),
            ("close rates", modal(0.002), 2000.0),
            ("separated rates", modal(0.01), 2000.0),
        ]
    }

    /// A decaying linear wing: the largest real part of the state matrix's eigenvalues,
    /// to 1 % over a record window of 4 s or more (docs/analysis.md); over the default 2 s
    /// window within three of its own standard errors (measured: 4.1 % where every mode
    /// decays at the same rate, where the separation beats between modes of different
    /// frequency; 0.05 % and 0.5 % on the others).
    #[test]
    fn a_decaying_linear_wing_gives_the_largest_real_part_of_its_eigenvalues() {
        for (name, cfg, u) in decay_spectra() {
            let m = Model::from_config(&cfg.spec().unwrap());
            let c = RhsCoefficients::from_model(&m, u).unwrap();
            let eig = m.state_matrix(u).unwrap().complex_eigenvalues();
            let largest = eig.iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max);
            assert!(largest < 0.0, "{name}: {u} m/s is below flutter");
            for record_s in [2.0, 4.0, 8.0] {
                let mut r = ReducerOptions::from_durations(1e-4, 6.0, record_s, 16);
                r.lyapunov = Some(LyapunovOptions::for_block(1e-4, &c));
                let x0 = [0.0, 0.0, 0.0087, 0.0, 0.0, 0.0];
                let mirror = rk4::simulate_instance(&c.cast::<f32>(), x0.map(|v| v as f32), &r).lyapunov.unwrap();
                let reference = run_reference(&c, x0, &r, &DopriOptions::default(), |_, _, _| {}).unwrap();
                let reference = reference.summary.lyapunov.unwrap();
                for (what, e) in [("f32 mirror", mirror), ("f64 reference", reference)] {
                    let (lambda, se) = (e.per_s.unwrap(), e.stderr_per_s.unwrap());
                    let allowed = if record_s >= 4.0 { 0.01 * largest.abs() } else { 3.0 * se };
                    assert!(
                        (lambda - largest).abs() <= allowed,
                        "{name}, {record_s} s, {what}: lambda {lambda} +- {se} 1/s, largest real part {largest} 1/s"
                    );
                }
            }
        }
    }

    /// The exponent of a stable period-1 LCO is zero (its motion along the cycle neither
    /// grows nor decays); this much is allowed over a 4 s window (1/s).
    const LCO_LAMBDA_TOLERANCE_PER_S: f64 = 5e-3;

    #[test]
    fn a_stable_period_one_lco_has_an_exponent_near_zero() {
        let mut cfg = crate::zoo::scaled_hot_wing();
        cfg.hinge = HingeConfig::freeplay(1e-4, crate::paper::FREEPLAY_OUTER_STIFFNESS_RATIO, FreeplayLaw::Standard);
        let c = RhsCoefficients::from_model(&Model::from_config(&cfg.spec().unwrap()), 2000.0).unwrap();
        let mut r = ReducerOptions::from_durations(1e-4, 6.0, 4.0, 16);
        r.lyapunov = Some(LyapunovOptions::for_block(1e-4, &c));
        let x0 = [0.0, 0.0, 3e-4, 0.0, 0.0, 0.0];
        let mirror = rk4::simulate_instance(&c.cast::<f32>(), x0.map(|v| v as f32), &r);
        let reference = run_reference(&c, x0, &r, &DopriOptions::default(), |_, _, _| {}).unwrap().summary;
        for (what, s) in [("f32 mirror", &mirror), ("f64 reference", &reference)] {
            assert_eq!((s.class, s.periodicity), (Class::Lco, Some(Periodicity::Period(1))), "{what}");
            let lambda = s.lyapunov.unwrap().per_s.unwrap();
            assert!(lambda.abs() < LCO_LAMBDA_TOLERANCE_PER_S, "{what}: lambda {lambda} 1/s");
        }
        let (a, b) = (mirror.lyapunov.unwrap().per_s.unwrap(), reference.lyapunov.unwrap().per_s.unwrap());
        assert!((a - b).abs() < 1e-3, "mirror {a} vs reference {b} 1/s");
    }

    /// A stable period-1 LCO of large amplitude (`zoo::large_lco_wing`, 0.254 rad). With
    /// the shadow always pulled back to 1e-5, the f32 rounding of states this large against
    /// so small a separation gave the f32 engines lambda = +0.098 +- 0.0009/s here (the
    /// reference 4e-5/s): twenty times the margin that names a motion `chaotic`.
    #[test]
    fn a_large_lco_has_an_exponent_near_zero_in_f32_too() {
        let (u, beta0) = crate::zoo::LARGE_LCO;
        let c =
            RhsCoefficients::from_model(&Model::from_config(&crate::zoo::large_lco_wing().spec().unwrap()), u).unwrap();
        let mut r = ReducerOptions::from_durations(1e-4, 20.0, 10.0, 64);
        r.lyapunov = Some(LyapunovOptions::for_block(1e-4, &c));
        let x0 = [0.0, 0.0, beta0, 0.0, 0.0, 0.0];
        let mirror = rk4::simulate_instance(&c.cast::<f32>(), x0.map(|v| v as f32), &r);
        let reference = run_reference(&c, x0, &r, &DopriOptions::default(), |_, _, _| {}).unwrap().summary;
        for (what, s) in [("f32 mirror", &mirror), ("f64 reference", &reference)] {
            assert_eq!((s.class, s.periodicity), (Class::Lco, Some(Periodicity::Period(1))), "{what}");
            assert!(s.beta_late_amplitude_rad > 0.25, "{what}: {}", s.beta_late_amplitude_rad);
            let lambda = s.lyapunov.unwrap().per_s.unwrap();
            assert!(lambda.abs() < LCO_LAMBDA_TOLERANCE_PER_S, "{what}: lambda {lambda} 1/s");
        }
    }

    #[test]
    fn a_shadow_gone_non_finite_starts_again_without_a_point() {
        let opts = LyapunovOptions { renorm_steps: 1, separation: 1e-6, relative_separation: 1e-3, rate_weight_s: 1.0 };
        let mut l = Lyapunov::<f32>::new(&opts, &[0.0; 6], 1e-3, 0);
        l.after_step(1, &[0.0; 6], |_| [f32::NAN; 6]);
        assert!(l.shadow.iter().all(|v| v.is_finite()));
        assert_eq!(l.fit().n, 0.0);
        let d = distance(&[0.0; 6], &l.shadow, 1.0);
        assert!((d - 1e-6).abs() < 1e-12, "{d}");
    }

    #[test]
    fn the_rate_weight_is_one_over_the_mean_natural_frequency() {
        let m = Model::from_config(&crate::config::WingConfig::default().spec().unwrap());
        let c = RhsCoefficients::from_model(&m, 2000.0).unwrap();
        let w = rate_weight_s(&c);
        let k = c.minv_stiffness;
        assert!((w.powi(-2) - (k[0][0] + k[1][1] + k[2][2]) / 3.0).abs() < 1e-9 * w.powi(-2));
        assert!(w > 1e-4 && w < 1.0, "{w}");
    }
}
