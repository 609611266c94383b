//! Dormand-Prince 5(4) in f64 (nalgebra): embedded error estimate, PI step-size control,
//! rtol/atol and a maximum step, the standard continuous extension (dense output), and
//! event location at the kinks `|beta| = delta` of piecewise hinge laws.
//!
//! The hinge region is held fixed over each step and switched only at a located kink, so
//! no accepted step straddles a kink and the method keeps its order across them.

use nalgebra::SVector;

use crate::error::{Error, Result};
use crate::model::rhs::{Region, RhsCoefficients};

pub type State = SVector<f64, 6>;

/// A system the integrator can march: a derivative per hinge region, and the kinks.
pub trait PiecewiseSystem {
    fn derivative(&self, x: &State, region: Region) -> State;
    /// The region a state lies in.
    fn region_of(&self, x: &State) -> Region;
    /// Half-width delta of the switching surfaces `beta = +-delta` (index 2), if any.
    fn kink_rad(&self) -> Option<f64>;
}

impl PiecewiseSystem for RhsCoefficients<f64> {
    fn derivative(&self, x: &State, region: Region) -> State {
        State::from(self.derivative_in_region(&(*x).into(), region))
    }
    fn region_of(&self, x: &State) -> Region {
        self.hinge.region_of(x[2])
    }
    fn kink_rad(&self) -> Option<f64> {
        self.hinge.is_piecewise().then_some(self.hinge.delta_rad)
    }
}

/// Integrator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DopriOptions {
    pub rtol: f64,
    pub atol: f64,
    pub max_step_s: f64,
    /// A step below this ends the run with an error.
    pub min_step_s: f64,
    /// More accepted and rejected steps than this per simulated second end the run with an
    /// error: a model too stiff to verify (a mode of GHz) would otherwise run for hours.
    pub max_steps_per_s: f64,
}

impl Default for DopriOptions {
    fn default() -> Self {
        // 1e7 steps a second is 100x what the stiffest calibrated case takes at rtol 1e-9.
        DopriOptions { rtol: 1e-9, atol: 1e-12, max_step_s: 1e-3, min_step_s: 1e-13, max_steps_per_s: 1e7 }
    }
}

/// Counters of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct DopriStats {
    pub steps_accepted: u64,
    pub steps_rejected: u64,
    pub events: u64,
}

/// The continuous extension over one accepted step.
#[derive(Debug, Clone)]
pub struct Dense {
    pub t0: f64,
    pub h: f64,
    r: [State; 5],
}

impl Dense {
    pub fn t1(&self) -> f64 {
        self.t0 + self.h
    }

    /// The state at `t` in `[t0, t0 + h]`.
    pub fn eval(&self, t: f64) -> State {
        let s = (t - self.t0) / self.h;
        let s1 = 1.0 - s;
        self.r[0] + (self.r[1] + (self.r[2] + (self.r[3] + self.r[4] * s1) * s) * s1) * s
    }
}

// Dormand-Prince tableau (the system is autonomous, so the nodes c_i are not needed).
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense-output coefficients (Hairer, Norsett & Wanner).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

struct Trial {
    y1: State,
    k7: State,
    err: f64,
    dense: Dense,
}

fn trial<S: PiecewiseSystem>(
    sys: &S,
    t: f64,
    y: &State,
    k1: &State,
    h: f64,
    region: Region,
    opts: &DopriOptions,
) -> Trial {
    let k2 = sys.derivative(&(y + k1 * (h * A21)), region);
    let k3 = sys.derivative(&(y + (k1 * A31 + k2 * A32) * h), region);
    let k4 = sys.derivative(&(y + (k1 * A41 + k2 * A42 + k3 * A43) * h), region);
    let k5 = sys.derivative(&(y + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h), region);
    let k6 = sys.derivative(&(y + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h), region);
    let y1 = y + (k1 * A71 + k3 * A73 + k4 * A74 + k5 * A75 + k6 * A76) * h;
    let k7 = sys.derivative(&y1, region);
    let e = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h;
    let mut sum = 0.0;
    for i in 0..6 {
        let scale = opts.atol + opts.rtol * y[i].abs().max(y1[i].abs());
        sum += (e[i] / scale).powi(2);
    }
    let err = (sum / 6.0).sqrt();
    let r1 = y1 - y;
    let r2 = k1 * h - r1;
    let r3 = r1 - k7 * h - r2;
    let r4 = (k1 * D1 + k3 * D3 + k4 * D4 + k5 * D5 + k6 * D6 + k7 * D7) * h;
    Trial { y1, k7, err, dense: Dense { t0: t, h, r: [*y, r1, r2, r3, r4] } }
}

/// How far a state is inside `region` (negative once it has left): the event function.
fn inside(delta: f64, region: Region, beta: f64) -> f64 {
    match region {
        1 => beta - delta,
        -1 => -delta - beta,
        _ => (delta - beta).min(beta + delta),
    }
}

/// What the observer says after each step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// The state `span_s` after `x0` (the system is autonomous).
pub fn flow<S: PiecewiseSystem>(sys: &S, x0: State, span_s: f64, opts: &DopriOptions) -> Result<State> {
    let mut end = x0;
    integrate(sys, x0, span_s, opts, |d| {
        end = d.eval(d.t1());
        Flow::Continue
    })?;
    Ok(end)
}

/// Integrates from `t = 0` to `t_end`; `observe` sees every accepted step's dense output.
pub fn integrate<S: PiecewiseSystem>(
    sys: &S,
    x0: State,
    t_end: f64,
    opts: &DopriOptions,
    mut observe: impl FnMut(&Dense) -> Flow,
) -> Result<DopriStats> {
    let mut stats = DopriStats::default();
    let mut t = 0.0;
    let mut y = x0;
    let mut region = sys.region_of(&y);
    let mut k1 = sys.derivative(&y, region);
    let mut h = opts.max_step_s.min(1e-5).min(t_end);
    let mut err_prev: f64 = 1e-4;
    let step_budget = (opts.max_steps_per_s * t_end).max(1e5);
    while t < t_end {
        if (stats.steps_accepted + stats.steps_rejected) as f64 > step_budget {
            return Err(Error::Numerical(format!(
                "the f64 reference took more than {:e} steps a simulated second (at t = {t:.6} s): the model is too \
                 stiff to integrate, a mode far faster than the wing's (check the springs)",
                opts.max_steps_per_s
            )));
        }
        if t + h > t_end {
            h = t_end - t;
        }
        if h < opts.min_step_s {
            return Err(Error::Numerical(format!(
                "step size {h:.3e} s collapsed below the floor {:.1e} s at t = {t:.9} s",
                opts.min_step_s
            )));
        }
        let tr = trial(sys, t, &y, &k1, h, region, opts);
        if !tr.err.is_finite() || tr.y1.iter().any(|v| !v.is_finite()) {
            if h <= opts.min_step_s * 2.0 || y.iter().any(|v| !v.is_finite()) {
                return Err(Error::Numerical(format!("non-finite state at t = {t:.9} s")));
            }
            stats.steps_rejected += 1;
            h *= 0.2;
            continue;
        }
        if tr.err > 1.0 {
            stats.steps_rejected += 1;
            h *= (0.9 * tr.err.powf(-0.2)).max(0.2);
            continue;
        }
        // Accepted in error; now make sure it does not cross a kink.
        let mut step = tr;
        let mut next_region = region;
        if let Some(delta) = sys.kink_rad() {
            let g = |d: &Dense, s: f64| inside(delta, region, d.eval(d.t0 + s * d.h)[2]);
            let samples = [0.25, 0.5, 0.75, 1.0];
            if let Some(k) = samples.iter().position(|&s| g(&step.dense, s) < 0.0) {
                let (mut lo, mut hi) = (if k == 0 { 0.0 } else { samples[k - 1] }, samples[k]);
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if g(&step.dense, mid) < 0.0 {
                        hi = mid
                    } else {
                        lo = mid
                    }
                    if hi - lo < 1e-15 {
                        break;
                    }
                }
                // Land on the kink: redo the step to the located time, then polish it
                // with Newton on beta (its rate is the state's own beta').
                let mut h_event = 0.5 * (lo + hi) * h;
                let mut landed = trial(sys, t, &y, &k1, h_event, region, opts);
                for _ in 0..6 {
                    let miss = inside(delta, region, landed.y1[2]);
                    let rate = match region {
                        1 => landed.y1[5],
                        -1 => -landed.y1[5],
                        _ => {
                            if landed.y1[2] > 0.0 {
                                -landed.y1[5]
                            } else {
                                landed.y1[5]
                            }
                        }
                    };
                    if miss.abs() <= 1e-15 * delta.max(landed.y1[2].abs()) || rate == 0.0 {
                        break;
                    }
                    h_event = (h_event - miss / rate).clamp(1e-12 * h, h);
                    landed = trial(sys, t, &y, &k1, h_event, region, opts);
                }
                let b = landed.y1[2];
                next_region = match region {
                    0 => {
                        if b > 0.0 {
                            1
                        } else {
                            -1
                        }
                    }
                    _ => 0,
                };
                stats.events += 1;
                step = landed;
            }
        }
        stats.steps_accepted += 1;
        let flow = observe(&step.dense);
        t = step.dense.t1();
        y = step.y1;
        if next_region != region {
            region = next_region;
            k1 = sys.derivative(&y, region);
        } else {
            k1 = step.k7;
        }
        if flow == Flow::Stop {
            break;
        }
        // PI controller (Hairer's alpha = 0.17, beta = 0.04).
        let err = step.err.max(1e-10);
        let factor = (0.9 * err.powf(-0.17) * err_prev.powf(0.04)).clamp(0.2, 10.0);
        err_prev = err;
        h = (step.dense.h.max(h) * factor).min(opts.max_step_s);
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WingConfig;
    use crate::model::rhs::{HingeLaw, HingeLawKind};
    use crate::model::Model;

    fn linear_block(u: f64) -> (Model, RhsCoefficients<f64>) {
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let c = RhsCoefficients::from_model(&m, u).unwrap();
        (m, c)
    }

    fn end_state<S: PiecewiseSystem>(sys: &S, x0: State, t_end: f64, opts: &DopriOptions) -> (State, DopriStats) {
        let mut last = x0;
        let stats = integrate(sys, x0, t_end, opts, |d| {
            last = d.eval(d.t1());
            Flow::Continue
        })
        .unwrap();
        (last, stats)
    }

    #[test]
    fn linear_case_matches_the_matrix_exponential() {
        for u in [1500.0, 2100.0, 2300.0] {
            let (m, c) = linear_block(u);
            let x0 = State::from([0.001, -0.002, 0.01, 0.0, 0.05, -0.3]);
            let t = 0.2;
            let exact = (m.state_matrix(u).unwrap() * t).exp() * x0;
            let opts = DopriOptions { rtol: 1e-12, atol: 1e-16, ..Default::default() };
            let (got, _) = end_state(&c, x0, t, &opts);
            let rel = (got - exact).norm() / exact.norm();
            assert!(rel < 1e-9, "U = {u}: relative error {rel:e}");
        }
    }

    #[test]
    fn dense_output_is_accurate_inside_steps() {
        let (m, c) = linear_block(2000.0);
        let x0 = State::from([0.0, 0.0, 0.01, 0.0, 0.0, 0.0]);
        let a = m.state_matrix(2000.0).unwrap();
        let opts = DopriOptions { rtol: 1e-10, atol: 1e-14, ..Default::default() };
        let mut worst: f64 = 0.0;
        integrate(&c, x0, 0.05, &opts, |d| {
            for s in [0.3, 0.5, 0.8] {
                let t = d.t0 + s * d.h;
                let exact = (a * t).exp() * x0;
                worst = worst.max((d.eval(t) - exact).norm() / x0.norm());
            }
            Flow::Continue
        })
        .unwrap();
        assert!(worst < 1e-7, "dense output error {worst:e}");
    }

    #[test]
    fn dopri_meets_its_tolerance() {
        let (m, c) = linear_block(2000.0);
        let x0 = State::from([0.0, 0.001, 0.01, 0.0, 0.0, 0.0]);
        let t = 0.5;
        let exact = (m.state_matrix(2000.0).unwrap() * t).exp() * x0;
        let mut previous_steps = 0;
        for rtol in [1e-5, 1e-7, 1e-9] {
            let opts = DopriOptions { rtol, atol: rtol * 1e-3, ..Default::default() };
            let (got, stats) = end_state(&c, x0, t, &opts);
            let rel = (got - exact).norm() / exact.norm();
            // Global error stays within a modest multiple of the local tolerance.
            assert!(rel < 50.0 * rtol, "rtol {rtol:e}: error {rel:e}");
            assert!(stats.steps_accepted > previous_steps, "tighter tolerance takes more steps");
            previous_steps = stats.steps_accepted;
        }
    }

    /// beta'' = -M(beta) / I on its own: a 1-DOF free-play oscillator in the beta slots.
    struct Oscillator {
        law: HingeLaw<f64>,
        inertia: f64,
    }

    impl PiecewiseSystem for Oscillator {
        fn derivative(&self, x: &State, region: Region) -> State {
            let mut d = State::zeros();
            d[2] = x[5];
            d[5] = -self.law.moment_in_region(x[2], region) / self.inertia;
            d
        }
        fn region_of(&self, x: &State) -> Region {
            self.law.region_of(x[2])
        }
        fn kink_rad(&self) -> Option<f64> {
            Some(self.law.delta_rad)
        }
    }

    fn freeplay(kind: HingeLawKind, delta: f64, k: f64) -> HingeLaw<f64> {
        HingeLaw {
            kind,
            delta_rad: delta,
            linear_n_m_rad: 0.0,
            outer_n_m_rad: k,
            inner_n_m_rad: 0.0,
            cubic_n_m_rad3: 0.0,
        }
    }

    #[test]
    fn kink_crossings_are_located_to_1e_10_s() {
        let (delta, k, inertia) = (1e-3, 400.0, 1.0);
        let sys = Oscillator { law: freeplay(HingeLawKind::FreeplayStandard, delta, k), inertia };
        let w = (k / inertia).sqrt();
        // From beta = 2 delta at rest: a quarter period outside, a free flight of 2 delta
        // at speed delta w inside, half a period outside, and again.
        let quarter = std::f64::consts::FRAC_PI_2 / w;
        let flight = 2.0 / w;
        let expected = [
            quarter,
            quarter + flight,
            3.0 * quarter + flight,
            3.0 * quarter + 2.0 * flight,
            5.0 * quarter + 2.0 * flight,
        ];
        let mut events = Vec::new();
        let opts = DopriOptions { rtol: 1e-11, atol: 1e-15, max_step_s: 1e-2, ..Default::default() };
        let x0 = State::from([0.0, 0.0, 2.0 * delta, 0.0, 0.0, 0.0]);
        let stats = integrate(&sys, x0, expected[4] + 0.01, &opts, |d| {
            let b = d.eval(d.t1())[2];
            if (b.abs() - delta).abs() < 1e-12 * delta {
                events.push(d.t1());
            }
            Flow::Continue
        })
        .unwrap();
        assert_eq!(stats.events, 5);
        assert_eq!(events.len(), 5, "{events:?}");
        for (got, want) in events.iter().zip(expected) {
            assert!((got - want).abs() < 1e-10, "event at {got}, expected {want}");
        }
    }

    #[test]
    fn discontinuous_as_printed_law_is_integrated_across_its_jumps() {
        // The printed law jumps by 2 K_h delta at the kinks, but M depends on beta alone,
        // so V(beta) = int M is continuous and the energy is still conserved; events keep
        // each step on one side of the jump.
        let (delta, k) = (1e-3, 400.0);
        let sys = Oscillator { law: freeplay(HingeLawKind::FreeplayAsPrinted, delta, k), inertia: 1.0 };
        let potential = |b: f64| {
            let a = b.abs();
            if a <= delta {
                0.0
            } else {
                k * (0.5 * (a * a - delta * delta) + delta * (a - delta))
            }
        };
        let energy = |x: &State| 0.5 * x[5] * x[5] + potential(x[2]);
        let x0 = State::from([0.0, 0.0, 2e-3, 0.0, 0.0, 0.0]);
        let e0 = energy(&x0);
        let mut worst: f64 = 0.0;
        let opts = DopriOptions { rtol: 1e-10, atol: 1e-15, ..Default::default() };
        let stats = integrate(&sys, x0, 2.0, &opts, |d| {
            worst = worst.max((energy(&d.eval(d.t1())) - e0).abs() / e0);
            Flow::Continue
        })
        .unwrap();
        assert!(stats.events > 10);
        assert!(worst < 1e-8, "relative energy drift {worst:e}");
    }

    #[test]
    fn energy_of_a_freeplay_oscillation_without_aero_or_damping_is_conserved() {
        let mut cfg = WingConfig::default();
        cfg.aero.enabled = false;
        cfg.hinge = crate::config::HingeConfig {
            kind: crate::config::HingeKind::Freeplay,
            delta_rad: Some(1e-3),
            outer_stiffness_ratio: Some(2.0),
            ..Default::default()
        };
        let m = Model::from_config(&cfg.spec().unwrap());
        let c = RhsCoefficients::from_model(&m, 2000.0).unwrap();
        let energy = |x: &State| {
            let q = x.fixed_rows::<3>(0);
            let v = x.fixed_rows::<3>(3);
            let mut d = m.stiffness;
            d[(2, 2)] = 0.0;
            0.5 * (v.transpose() * m.inertia * v)[0]
                + 0.5 * (q.transpose() * d * q)[0]
                + c.hinge.potential(x[2]).unwrap()
        };
        let x0 = State::from([0.0005, -0.001, 0.02, 0.0, 0.0, 0.0]);
        let e0 = energy(&x0);
        let mut worst: f64 = 0.0;
        let opts = DopriOptions { rtol: 1e-10, atol: 1e-14, ..Default::default() };
        let stats = integrate(&c, x0, 2.0, &opts, |d| {
            worst = worst.max((energy(&d.eval(d.t1())) - e0).abs() / e0);
            Flow::Continue
        })
        .unwrap();
        assert!(stats.events > 50, "the oscillation crosses the kinks ({} events)", stats.events);
        assert!(worst < 1e-7, "relative energy drift {worst:e}");
    }

    #[test]
    fn a_model_too_stiff_to_verify_ends_with_an_error_instead_of_running_for_hours() {
        // A flap spring of 4.3 GHz: accepted by the config, far beyond any wing's modes.
        let mut cfg = crate::config::WingConfig::default();
        cfg.springs.flap = crate::config::SpringSpec::frequency(4294967295.0);
        let model = crate::model::Model::from_config(&cfg.spec().unwrap());
        let c = RhsCoefficients::from_model(&model, 2000.0).unwrap();
        let r = crate::analysis::ReducerOptions::from_durations(1e-4, 0.05, 0.05, 16);
        let x0 = [0.0, 0.0, 0.01, 0.0, 0.0, 0.0];
        let opts = DopriOptions { max_steps_per_s: 1e6, ..Default::default() };
        let e = crate::reference::run_reference(&c, x0, &r, &opts, |_, _, _| {}).unwrap_err().to_string();
        assert!(e.contains("too stiff") && e.contains("steps a simulated second"), "{e}");
    }

    #[test]
    fn a_collapsing_step_is_an_error_naming_the_time() {
        struct Blowup;
        impl PiecewiseSystem for Blowup {
            fn derivative(&self, x: &State, _: Region) -> State {
                let mut d = State::zeros();
                d[0] = x[0] * x[0];
                d
            }
            fn region_of(&self, _: &State) -> Region {
                0
            }
            fn kink_rad(&self) -> Option<f64> {
                None
            }
        }
        // y' = y^2, y(0) = 1 blows up at t = 1.
        let e = integrate(&Blowup, State::from([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 2.0, &DopriOptions::default(), |_| {
            Flow::Continue
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("at t = 0.99") || e.contains("at t = 1.0"), "{e}");
    }
}
