//! The fixed-step RK4 CPU mirror of the GPU kernel: generic over the float type (f32 is
//! the shader's arithmetic, f64 measures what f32 costs), the same RHS block, the same
//! operation order as `shaders/ensemble.wgsl`, and the same on-line reduction.
//!
//! Twin of `shaders/rk4.wgsl` and `shaders/ensemble.wgsl` (every copy of the physics:
//! `gpu::shaders::SHADER_TWINS`).

use num_traits::Float;

use crate::analysis::lyapunov::Lyapunov;
use crate::analysis::{EnvelopeFit, RawSummary, Reducer, ReducerOptions, TrajectorySummary};
use crate::model::rhs::{Region, RhsCoefficients};

/// One classical RK4 step of `dt` of the state derivative `f`.
#[inline]
fn rk4_with<T: Float>(f: impl Fn(&[T; 6]) -> [T; 6], x: &[T; 6], dt: T) -> [T; 6] {
    let half = dt * T::from(0.5).unwrap();
    let sixth = dt / T::from(6.0).unwrap();
    let two = T::from(2.0).unwrap();
    let k1 = f(x);
    let x2: [T; 6] = std::array::from_fn(|i| x[i] + half * k1[i]);
    let k2 = f(&x2);
    let x3: [T; 6] = std::array::from_fn(|i| x[i] + half * k2[i]);
    let k3 = f(&x3);
    let x4: [T; 6] = std::array::from_fn(|i| x[i] + dt * k3[i]);
    let k4 = f(&x4);
    std::array::from_fn(|i| x[i] + sixth * (k1[i] + two * (k2[i] + k3[i]) + k4[i]))
}

/// One classical RK4 step of `dt`, the hinge region taken from each stage's state.
#[inline]
pub fn rk4_step<T: Float>(c: &RhsCoefficients<T>, x: &[T; 6], dt: T) -> [T; 6] {
    rk4_with(|y| c.derivative(y), x, dt)
}

/// One classical RK4 step of `dt` with the hinge law held in `region` at every stage.
#[inline]
pub fn rk4_step_in_region<T: Float>(c: &RhsCoefficients<T>, x: &[T; 6], dt: T, region: Region) -> [T; 6] {
    rk4_with(|y| c.derivative_in_region(y, region), x, dt)
}

/// Boundaries one step may cross (outer region -> gap -> other outer region).
pub const MAX_KINK_SPLITS: usize = 2;

/// One step of a law whose moment jumps at +-delta (the printed free-play law): a plain
/// RK4 step across the jump is only first-order accurate, so the step is split where
/// beta crosses a boundary. Each piece is an RK4 step with the region held; a piece that
/// would leave its region is shortened to end on the boundary (a linear first guess and
/// one Newton update on beta(h) = boundary, with beta' as the slope), and the rest of the
/// step continues in the next region. The shader does the same, in the same order.
pub fn kink_split_step<T: Float>(c: &RhsCoefficients<T>, x: &[T; 6], dt: T) -> [T; 6] {
    let d = c.hinge.delta_rad;
    let mut x = *x;
    let mut left = dt;
    let mut region = c.hinge.region_of(x[2]);
    for _ in 0..MAX_KINK_SPLITS {
        let y = rk4_step_in_region(c, &x, left, region);
        let landed = c.hinge.region_of(y[2]);
        // A non-finite piece ends the step as it is, so the divergence is flagged.
        if landed == region || y.iter().any(|v| !v.is_finite()) {
            return y;
        }
        // Out of the gap through the boundary on y's side, or from outside into the gap.
        let (boundary, next): (T, Region) =
            if region == 0 { (if landed > 0 { d } else { -d }, landed) } else { (if region > 0 { d } else { -d }, 0) };
        let h0 = left * ((boundary - x[2]) / (y[2] - x[2]));
        let m0 = rk4_step_in_region(c, &x, h0, region);
        let newton = h0 - (m0[2] - boundary) / m0[5];
        // A grazing crossing (beta' = 0) gives no Newton update: the piece is then empty.
        let h = if newton.is_finite() { newton.max(T::zero()).min(left) } else { T::zero() };
        x = rk4_step_in_region(c, &x, h, region);
        left = left - h;
        region = next;
    }
    rk4_step_in_region(c, &x, left, region)
}

/// The mirror's step: `kink_split_step` for a law with jumps, `rk4_step` otherwise.
#[inline]
pub fn step<T: Float>(c: &RhsCoefficients<T>, x: &[T; 6], dt: T) -> [T; 6] {
    if c.hinge.has_jumps() {
        kink_split_step(c, x, dt)
    } else {
        rk4_step(c, x, dt)
    }
}

/// Marches `steps` fixed steps of `step` from `x0`; the state after each step goes to
/// `observe` with its step index (time = index * dt, never a running sum). Stops early
/// when the observer returns false.
fn march_with<T: Float>(
    step: impl Fn(&[T; 6]) -> [T; 6],
    x0: [T; 6],
    steps: u64,
    mut observe: impl FnMut(u64, &[T; 6]) -> bool,
) -> [T; 6] {
    let mut x = x0;
    for n in 1..=steps {
        x = step(&x);
        if !observe(n, &x) {
            break;
        }
    }
    x
}

/// `march` with plain RK4 steps whatever the law (to measure what the splitting buys).
pub fn march_plain<T: Float>(
    c: &RhsCoefficients<T>,
    x0: [T; 6],
    dt: T,
    steps: u64,
    observe: impl FnMut(u64, &[T; 6]) -> bool,
) -> [T; 6] {
    march_with(|x| rk4_step(c, x, dt), x0, steps, observe)
}

/// The mirror's march: `step` (split at the printed law's jumps), as the shader.
pub fn march<T: Float>(
    c: &RhsCoefficients<T>,
    x0: [T; 6],
    dt: T,
    steps: u64,
    observe: impl FnMut(u64, &[T; 6]) -> bool,
) -> [T; 6] {
    march_with(|x| step(c, x, dt), x0, steps, observe)
}

/// One instance through the mirror with the on-line reduction the GPU performs.
pub fn simulate_instance<T: Float>(c: &RhsCoefficients<T>, x0: [T; 6], opts: &ReducerOptions) -> TrajectorySummary {
    simulate_instance_raw(c, x0, opts, None).1.classify(&opts.thresholds)
}

/// The mirror's final state and raw reduction; Poincare points are also binned into
/// `density` (lo, scale, bins, counts) exactly as the shader bins them.
pub fn simulate_instance_raw<T: Float>(
    c: &RhsCoefficients<T>,
    x0: [T; 6],
    opts: &ReducerOptions,
    density: Option<(T, T, &mut [u32])>,
) -> ([T; 6], RawSummary) {
    let mut reducer = Reducer::<T>::new(opts, &x0);
    if let Some(d) = density {
        reducer = reducer.with_density(d);
    }
    let (last, lyapunov) = march_reduced(c, x0, opts, &mut reducer, |_, _| {});
    let mut raw = reducer.finish_raw();
    raw.lyapunov = lyapunov;
    (last, raw)
}

/// Marches one instance as the shader does: each state into `reducer`, then to `observe`
/// (while the run goes on), then the shadow's step of the Lyapunov exponent where
/// `opts.lyapunov` asks for it. The last state kept, and the exponent's fit.
pub fn march_reduced<T: Float>(
    c: &RhsCoefficients<T>,
    x0: [T; 6],
    opts: &ReducerOptions,
    reducer: &mut Reducer<'_, T>,
    mut observe: impl FnMut(u64, &[T; 6]),
) -> ([T; 6], Option<EnvelopeFit<f64>>) {
    let dt = T::from(opts.dt_s).unwrap();
    let mut shadow = opts.lyapunov.map(|l| Lyapunov::new(&l, &x0, opts.dt_s, opts.transient_steps));
    let mut last = x0;
    march(c, x0, dt, opts.total_steps(), |n, x| {
        let go = reducer.push(n, x);
        if go {
            last = *x;
            observe(n, x);
            if let Some(l) = shadow.as_mut() {
                l.after_step(n, x, |s| step(c, s, dt));
            }
        }
        go
    });
    (last, shadow.map(|l| l.fit()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WingConfig;
    use crate::model::Model;

    fn block(order: u8) -> (Model, RhsCoefficients<f64>) {
        let mut cfg = WingConfig::default();
        cfg.aero.order = order;
        let m = Model::from_config(&cfg.spec().unwrap());
        let c = RhsCoefficients::from_model(&m, 2100.0).unwrap();
        (m, c)
    }

    fn run<T: Float>(c: &RhsCoefficients<T>, x0: [T; 6], dt: f64, t_end: f64) -> [T; 6] {
        let steps = (t_end / dt).round() as u64;
        march(c, x0, T::from(dt).unwrap(), steps, |_, _| true)
    }

    #[test]
    fn rk4_error_falls_sixteen_fold_when_dt_halves() {
        let (m, c) = block(1);
        let x0 = [0.001, 0.002, 0.01, 0.0, 0.0, 0.0];
        let t = 0.08;
        let exact = (m.state_matrix(2100.0).unwrap() * t).exp() * crate::reference::State::from(x0);
        let err = |dt: f64| {
            let x = run(&c, x0, dt, t);
            (crate::reference::State::from(x) - exact).norm()
        };
        let (e1, e2, e3) = (err(2e-4), err(1e-4), err(5e-5));
        for ratio in [e1 / e2, e2 / e3] {
            assert!((ratio - 16.0).abs() < 1.0, "ratio {ratio} (errors {e1:e} {e2:e} {e3:e})");
        }
    }

    #[test]
    fn f32_mirror_tracks_f64_on_a_smooth_nonlinear_case() {
        let (_, c) = block(3);
        let x0 = [0.0, 0.01, 0.05, 0.0, 0.0, 0.0];
        let a = run(&c, x0, 1e-4, 0.05);
        let b = run(&c.cast::<f32>(), x0.map(|v| v as f32), 1e-4, 0.05);
        let norm = a.iter().map(|v| v * v).sum::<f64>().sqrt();
        let diff = a.iter().zip(&b).map(|(p, q)| (p - *q as f64).powi(2)).sum::<f64>().sqrt();
        assert!(diff / norm < 1e-4, "f32 vs f64 relative difference {:e}", diff / norm);
    }
}
