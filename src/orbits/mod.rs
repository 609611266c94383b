//! Periodic orbits (LCOs) of piecewise-linear wings by shooting, in f64: Newton's method
//! on the state at the Poincare section `beta' = 0` and the period, with the Jacobian from
//! the monodromy (`monodromy`), and the orbit's Floquet multipliers (the monodromy's
//! eigenvalues). The trivial multiplier, 1 for an exact orbit, measures the orbit's
//! accuracy (`trivial_multiplier_defect`).

pub mod continuation;
pub mod monodromy;

use nalgebra::{Complex, Matrix6};

use crate::error::{Error, Result};
use crate::model::rhs::RhsCoefficients;
use crate::reference::dopri::{DopriOptions, PiecewiseSystem, State};
pub use monodromy::{propagate, Propagated};

/// The index of beta' in the state: the Poincare section is `x[BETA_RATE] = 0`.
const BETA_RATE: usize = 5;

/// Newton's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShootingOptions {
    /// Converged when the return's miss `|phi_T(x0) - x0|` (max norm, relative to the
    /// orbit's largest state component) is below this.
    pub miss_rtol: f64,
    pub max_iterations: usize,
    pub dopri: DopriOptions,
}

impl Default for ShootingOptions {
    fn default() -> Self {
        ShootingOptions {
            miss_rtol: 1e-11,
            max_iterations: 40,
            dopri: DopriOptions { rtol: 1e-12, atol: 1e-16, ..Default::default() },
        }
    }
}

/// A periodic orbit and its stability.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicOrbit {
    /// The state on the section `beta' = 0`.
    pub state: State,
    pub period_s: f64,
    pub monodromy: Matrix6<f64>,
    /// The monodromy's eigenvalues, by decreasing modulus.
    pub multipliers: Vec<Complex<f64>>,
    /// `|mu - 1|` of the multiplier nearest 1.
    pub trivial_multiplier_defect: f64,
    /// The largest modulus of the other five: below 1, the orbit is stable.
    pub largest_nontrivial_modulus: f64,
    /// The peak |beta| over one period, rad.
    pub beta_amplitude_rad: f64,
    pub iterations: usize,
}

impl PeriodicOrbit {
    pub fn is_stable(&self) -> bool {
        self.largest_nontrivial_modulus < 1.0
    }
}

/// Converges a guess (a state near the section and a period) onto a periodic orbit.
pub fn shoot(
    c: &RhsCoefficients<f64>,
    guess: State,
    guess_period_s: f64,
    opts: &ShootingOptions,
) -> Result<PeriodicOrbit> {
    let (mut x0, mut period_s) = (guess, guess_period_s);
    x0[BETA_RATE] = 0.0;
    for iteration in 1..=opts.max_iterations {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(Error::Numerical(format!("shooting: the period went to {period_s} s")));
        }
        let p = propagate(c, x0, period_s, &opts.dopri)?;
        let miss = p.end - x0;
        let scale = x0.amax().max(f64::MIN_POSITIVE);
        if miss.amax() <= opts.miss_rtol * scale {
            let speed = PiecewiseSystem::derivative(c, &x0, c.region_of(&x0)).amax();
            if speed * period_s <= 1e-8 * scale {
                return Err(Error::Numerical("shooting: the guess converged onto the equilibrium, not a cycle".into()));
            }
            return Ok(orbit(x0, period_s, p, iteration));
        }
        // Unknowns: x0 without beta' (held on the section) and the period.
        let mut jacobian = p.monodromy - Matrix6::identity();
        let rate = PiecewiseSystem::derivative(c, &p.end, c.region_of(&p.end));
        jacobian.set_column(BETA_RATE, &rate);
        let step = jacobian.lu().solve(&(-miss)).ok_or_else(|| {
            Error::Numerical("shooting: the Newton matrix is singular (a grazing or degenerate orbit)".into())
        })?;
        for i in 0..BETA_RATE {
            x0[i] += step[i];
        }
        period_s += step[BETA_RATE];
    }
    Err(Error::Numerical(format!("shooting: no periodic orbit within {} Newton iterations", opts.max_iterations)))
}

pub(crate) fn orbit(x0: State, period_s: f64, p: Propagated, iterations: usize) -> PeriodicOrbit {
    let mut multipliers: Vec<Complex<f64>> = p.monodromy.complex_eigenvalues().iter().copied().collect();
    multipliers.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    let trivial = (0..multipliers.len())
        .min_by(|&a, &b| (multipliers[a] - 1.0).norm().total_cmp(&(multipliers[b] - 1.0).norm()))
        .expect("six multipliers");
    let largest_nontrivial_modulus =
        multipliers.iter().enumerate().filter(|&(k, _)| k != trivial).map(|(_, m)| m.norm()).fold(0.0, f64::max);
    PeriodicOrbit {
        state: x0,
        period_s,
        monodromy: p.monodromy,
        trivial_multiplier_defect: (multipliers[trivial] - 1.0).norm(),
        multipliers,
        largest_nontrivial_modulus,
        beta_amplitude_rad: p.beta_peak_rad,
        iterations,
    }
}

/// A guess from a trajectory that has settled onto a cycle: the state at the last
/// crossing of the section (`beta' = 0` with beta > 0, falling) of `span_s` and the time
/// since the crossing before it.
pub fn guess_from_transient(
    c: &RhsCoefficients<f64>,
    x0: State,
    span_s: f64,
    dopri: &DopriOptions,
) -> Result<(State, f64)> {
    let mut crossings: Vec<(f64, State)> = Vec::new();
    crate::reference::dopri::integrate(c, x0, span_s, dopri, |d| {
        let (a, b) = (d.eval(d.t0), d.eval(d.t1()));
        if a[BETA_RATE] > 0.0 && b[BETA_RATE] <= 0.0 && b[2] > 0.0 {
            let (mut lo, mut hi) = (d.t0, d.t1());
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if d.eval(mid)[BETA_RATE] > 0.0 {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            crossings.push((hi, d.eval(hi)));
        }
        crate::reference::dopri::Flow::Continue
    })?;
    match crossings.as_slice() {
        [.., (t1, _), (t2, x)] => Ok((*x, t2 - t1)),
        _ => Err(Error::Numerical(format!("no two section crossings in {span_s} s: no cycle to start from"))),
    }
}

/// The orbit tests' wing: the spike1 free-play wing at 1980 m/s, and its stable LCO.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::*;
    use crate::config::FreeplayLaw;
    use crate::model::Model;

    pub const SPEED_M_S: f64 = 1980.0;

    pub fn model(law: FreeplayLaw) -> Model {
        Model::from_config(&crate::zoo::spike1_freeplay_wing(law).spec().unwrap())
    }

    pub fn block(law: FreeplayLaw) -> RhsCoefficients<f64> {
        RhsCoefficients::from_model(&model(law), SPEED_M_S).unwrap()
    }

    /// The reference's settings for orbits (the shooting's).
    pub fn tight() -> DopriOptions {
        ShootingOptions::default().dopri
    }

    /// The LCO shot from where 6 s from beta = 3e-4 rad have settled.
    pub fn settled_lco(law: FreeplayLaw) -> PeriodicOrbit {
        let (c, opts) = (block(law), ShootingOptions::default());
        let start = State::from([0.0, 0.0, 3e-4, 0.0, 0.0, 0.0]);
        let (guess, period_s) = guess_from_transient(&c, start, 6.0, &opts.dopri).unwrap();
        shoot(&c, guess, period_s, &opts).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::{block, settled_lco};
    use super::*;
    use crate::config::FreeplayLaw;

    /// The trivial multiplier of a converged orbit is 1 within this (issue 40's bar).
    const TRIVIAL_MULTIPLIER_ATOL: f64 = 1e-8;

    #[test]
    fn a_settled_free_play_lco_converges_to_a_stable_orbit_with_a_trivial_multiplier_of_one() {
        for law in [FreeplayLaw::Standard, FreeplayLaw::AsPrinted] {
            let (c, opts) = (block(law), ShootingOptions::default());
            let o = settled_lco(law);
            assert!(
                o.trivial_multiplier_defect <= TRIVIAL_MULTIPLIER_ATOL,
                "{law:?}: {:e}",
                o.trivial_multiplier_defect
            );
            assert!(o.is_stable(), "{law:?}: the forward-reached LCO has |mu| = {}", o.largest_nontrivial_modulus);
            let f_hz = 1.0 / o.period_s;
            assert!((40.0..60.0).contains(&f_hz), "{law:?}: {f_hz} Hz");
            assert!(o.beta_amplitude_rad > 1e-4, "{law:?}: beyond the gap, {}", o.beta_amplitude_rad);
            // A second start from the converged orbit takes one iteration; a start 20 % off
            // in amplitude and 1 % off in period comes back to the same orbit.
            let again = shoot(&c, o.state, o.period_s, &opts).unwrap();
            assert_eq!(again.iterations, 1);
            let off = shoot(&c, o.state * 1.2, o.period_s * 1.01, &opts).unwrap();
            assert!(
                (off.period_s - o.period_s).abs() <= 1e-9 * o.period_s,
                "{law:?}: {} vs {}",
                off.period_s,
                o.period_s
            );
            assert!((off.beta_amplitude_rad - o.beta_amplitude_rad).abs() <= 1e-8 * o.beta_amplitude_rad);
        }
        let rest = shoot(&block(FreeplayLaw::Standard), State::zeros(), 0.02, &ShootingOptions::default());
        assert!(rest.unwrap_err().to_string().contains("equilibrium"));
    }
}
