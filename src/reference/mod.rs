//! The CPU integrators: the f64 Dormand-Prince 5(4) reference with kink events, and the
//! fixed-step RK4 mirror of the GPU kernel. `run_reference` marches one instance with the
//! reference and reduces it exactly as the GPU does, on the same uniform time grid.

pub mod dopri;
pub mod rk4;

use crate::analysis::lyapunov::Lyapunov;
use crate::analysis::rest::{self, RestCertificate};
use crate::analysis::{Reducer, ReducerOptions, TrajectorySummary};
use crate::error::Result;
use crate::model::rhs::RhsCoefficients;
pub use dopri::{DopriOptions, DopriStats, State};

/// A reference run: the reduction and the integrator's counters.
#[derive(Debug, Clone)]
pub struct ReferenceRun {
    /// The window's summary, its class confirmed against the rest certificate
    /// (`analysis::rest::confirm`).
    pub summary: TrajectorySummary,
    /// The state at the run's last grid time (the last before it diverged).
    pub final_state: [f64; 6],
    pub stats: DopriStats,
}

/// Marches one instance with Dormand-Prince and feeds the reducer the dense-output state at
/// every grid time `n * dt` (so the reduction is the GPU's, on an accurate trajectory);
/// `on_sample(n, t, x)` sees every grid state too.
pub fn run_reference(
    c: &RhsCoefficients<f64>,
    x0: [f64; 6],
    reducer: &ReducerOptions,
    dopri: &DopriOptions,
    mut on_sample: impl FnMut(u64, f64, &[f64; 6]),
) -> Result<ReferenceRun> {
    let mut red = Reducer::<f64>::new(reducer, &x0);
    let mut shadow = reducer.lyapunov.map(|l| Lyapunov::<f64>::new(&l, &x0, reducer.dt_s, reducer.transient_steps));
    let mut failure = None;
    on_sample(0, 0.0, &x0);
    let dt = reducer.dt_s;
    let total = reducer.total_steps();
    let t_end = total as f64 * dt;
    let mut n: u64 = 1;
    let mut last = x0;
    let result = dopri::integrate(c, State::from(x0), t_end, dopri, |d| {
        // The last step ends on t_end up to rounding; allow that much.
        while n <= total && n as f64 * dt <= d.t1() + 1e-9 * dt {
            let t = n as f64 * dt;
            let x: [f64; 6] = d.eval(t).into();
            on_sample(n, t, &x);
            last = x;
            if !red.push(n, &x) {
                return dopri::Flow::Stop;
            }
            if let Some(l) = shadow.as_mut().filter(|l| l.due(n)) {
                if let Err(e) = shadow_to(c, l, l.renorm_steps() as f64 * dt, dopri) {
                    failure = Some(e);
                    return dopri::Flow::Stop;
                }
                l.renormalise(n, &x);
            }
            n += 1;
        }
        dopri::Flow::Continue
    });
    if let Some(e) = failure {
        return Err(e);
    }
    let stats = match result {
        Ok(s) => s,
        // A blow-up to non-finite values is divergence, as on the GPU.
        Err(crate::Error::Numerical(m)) if m.contains("non-finite") => {
            red.push(n, &[f64::NAN; 6]);
            DopriStats::default()
        }
        Err(e) => return Err(e),
    };
    let mut raw = red.finish_raw();
    raw.lyapunov = shadow.map(|l| l.fit());
    let th = reducer.thresholds;
    let mut summary = raw.classify(&th);
    rest::confirm(&mut summary, &RestCertificate::of_block(c, &th), &last, &th);
    Ok(ReferenceRun { summary, final_state: last, stats })
}

/// The shadow of the Lyapunov exponent marched `span_s` on by the reference; one that
/// blows up becomes non-finite, and `renormalise` starts it afresh.
fn shadow_to(c: &RhsCoefficients<f64>, l: &mut Lyapunov<f64>, span_s: f64, opts: &DopriOptions) -> Result<()> {
    l.shadow = match dopri::flow(c, State::from(l.shadow), span_s, opts) {
        Ok(x) => x.into(),
        Err(crate::Error::Numerical(m)) if m.contains("non-finite") => [f64::NAN; 6],
        Err(e) => return Err(e),
    };
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::{Class, ReducerOptions};
    use crate::config::{FreeplayLaw, HingeConfig};
    use crate::model::Model;

    fn freeplay_block(delta: f64, law: FreeplayLaw, u: f64) -> RhsCoefficients<f64> {
        let mut cfg = crate::zoo::scaled_hot_wing();
        cfg.hinge = HingeConfig::freeplay(delta, crate::paper::FREEPLAY_OUTER_STIFFNESS_RATIO, law);
        RhsCoefficients::from_model(&Model::from_config(&cfg.spec().unwrap()), u).unwrap()
    }

    #[test]
    fn freeplay_lco_amplitude_scales_linearly_with_delta() {
        // With first-order aero the system is piecewise linear and homogeneous in
        // (delta, state): doubling delta and the initial state doubles the motion.
        let red = ReducerOptions::from_durations(1e-4, 3.0, 1.0, 64);
        let opts = DopriOptions { rtol: 1e-10, atol: 1e-18, ..Default::default() };
        for law in [FreeplayLaw::Standard, FreeplayLaw::AsPrinted] {
            let mut amps = Vec::new();
            for scale in [1.0, 2.0, 5.0] {
                let delta = 1e-4 * scale;
                let c = freeplay_block(delta, law, 2000.0);
                let x0 = [0.0, 0.0, 3.0 * delta, 0.0, 0.0, 0.0];
                let run = run_reference(&c, x0, &red, &opts, |_, _, _| {}).unwrap();
                assert_eq!(run.summary.class, Class::Lco, "{law:?} at delta = {delta}");
                assert!(run.stats.events > 100);
                amps.push((scale, run.summary.q_max_rad[2]));
            }
            for &(scale, a) in &amps[1..] {
                let ratio = a / amps[0].1;
                assert!(
                    (ratio - scale).abs() < 1e-5 * scale,
                    "{law:?}: amplitude ratio {ratio} for delta ratio {scale}"
                );
            }
        }
    }

    #[test]
    fn splitting_steps_at_the_printed_laws_jumps_restores_rk4_accuracy() {
        // The printed law's moment jumps by 2 K delta at +-delta: plain RK4 across the jump
        // is first order; the mirror's split step lands on the jump and is not.
        let c = freeplay_block(1e-4, FreeplayLaw::AsPrinted, 2000.0);
        let red = ReducerOptions::from_durations(1e-4, 1.0, 0.5, 64);
        let x0 = [0.0, 0.0, 3e-4, 0.0, 0.0, 0.0];
        let opts = DopriOptions { rtol: 1e-11, atol: 1e-18, ..Default::default() };
        // The bound is the largest sample, so each dt has its reference on its own grid.
        let reference = |red: &ReducerOptions| run_reference(&c, x0, red, &opts, |_, _, _| {}).unwrap().summary;
        let r = reference(&red);
        assert_eq!(r.class, Class::Lco);
        let rel = |amp: f64, r: f64| (amp - r).abs() / r;
        let split = |dt: f64| {
            let red = ReducerOptions::from_durations(dt, 1.0, 0.5, 64);
            rel(rk4::simulate_instance(&c, x0, &red).q_max_rad[2], reference(&red).q_max_rad[2])
        };
        let plain = {
            let mut m = crate::analysis::Reducer::<f64>::new(&red, &x0);
            rk4::march_plain(&c, x0, 1e-4, red.total_steps(), |n, x| m.push(n, x));
            rel(m.finish().q_max_rad[2], r.q_max_rad[2])
        };
        let (e1, e2) = (split(1e-4), split(5e-5));
        assert!(e1 < 1e-5 && plain > 100.0 * e1, "LCO bound error: split {e1:e}, plain RK4 {plain:e}");
        assert!(e2 < e1 || e2 < 1e-7, "no convergence: {e1:e} at 1e-4 s, {e2:e} at 5e-5 s");
        // f32 (the GPU's arithmetic) keeps it.
        let f = rk4::simulate_instance(&c.cast::<f32>(), x0.map(|v| v as f32), &red);
        let ef = rel(f.q_max_rad[2], r.q_max_rad[2]);
        assert!(ef < 1e-4, "f32 split step: {ef:e}");
    }

    #[test]
    fn reference_reduction_matches_the_f32_mirror_on_an_lco() {
        let c = freeplay_block(1e-4, FreeplayLaw::Standard, 2000.0);
        let red = ReducerOptions::from_durations(1e-4, 3.0, 1.0, 64);
        let x0 = [0.0, 0.0, 3e-4, 0.0, 0.0, 0.0];
        let r = run_reference(&c, x0, &red, &DopriOptions::default(), |_, _, _| {}).unwrap().summary;
        let m = rk4::simulate_instance(&c.cast::<f32>(), x0.map(|v| v as f32), &red);
        assert_eq!(r.class, m.class);
        let rel = (r.q_max_rad[2] - m.q_max_rad[2]).abs() / r.q_max_rad[2];
        assert!(rel < 1e-2, "LCO amplitude: reference {} mirror {} ({rel:e})", r.q_max_rad[2], m.q_max_rad[2]);
        let df = (r.fundamental_hz.unwrap() - m.fundamental_hz.unwrap()).abs();
        assert!(df < 0.05, "fundamental differs by {df} Hz");
    }
}
