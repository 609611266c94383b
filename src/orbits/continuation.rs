//! Pseudo-arclength continuation of a periodic orbit in airspeed: the unknowns are the
//! section state (beta' = 0 held), the period and the airspeed, scaled by the start
//! orbit's own sizes; a secant-free predictor along the null vector of the shooting
//! Jacobian `[M - I | f | d phi / dU]`, then Newton with the arclength condition, so the
//! branch continues through cyclic folds onto the unstable side.

use nalgebra::{SMatrix, SVector, Vector6};

use super::{orbit, PeriodicOrbit, ShootingOptions, BETA_RATE};
use crate::error::{Error, Result};
use crate::model::rhs::RhsCoefficients;
use crate::model::Model;
use crate::reference::dopri::{self, PiecewiseSystem, State};

type Unknowns = SVector<f64, 7>;
type Jacobian = SMatrix<f64, 6, 7>;

/// The airspeed's slot in the unknowns (the period's is `BETA_RATE`).
const SPEED: usize = 6;

/// A fold's airspeed is located to this, m/s.
pub const FOLD_SPEED_ATOL_M_S: f64 = 1e-6;

/// Step control of the continuation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuationOptions {
    /// First arclength step, in the scaled unknowns.
    pub step: f64,
    pub min_step: f64,
    pub max_step: f64,
    pub max_points: usize,
    /// Newton iterations of one corrector.
    pub max_corrections: usize,
    /// Half-width of the central difference in airspeed, relative to the airspeed.
    pub speed_difference_rel: f64,
    pub shooting: ShootingOptions,
}

impl Default for ContinuationOptions {
    fn default() -> Self {
        ContinuationOptions {
            step: 0.5,
            min_step: 1e-3,
            max_step: 2.0,
            max_points: 200,
            max_corrections: 10,
            speed_difference_rel: 1e-5,
            shooting: ShootingOptions::default(),
        }
    }
}

/// One point of a branch.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchPoint {
    pub speed_m_s: f64,
    pub orbit: PeriodicOrbit,
    /// d(speed)/d(arclength) of the branch's tangent: its sign flips at a fold.
    pub speed_tangent: f64,
}

/// A branch in airspeed, in the order it was traced.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    pub points: Vec<BranchPoint>,
    /// The cyclic folds, where the airspeed turns back, m/s (to `FOLD_SPEED_ATOL_M_S`).
    pub folds_m_s: Vec<f64>,
    /// Why the tracing stopped.
    pub ended: String,
}

struct Shooting<'a> {
    model: &'a Model,
    opts: &'a ContinuationOptions,
    scale: Unknowns,
}

impl Shooting<'_> {
    fn block(&self, speed_m_s: f64) -> Result<RhsCoefficients<f64>> {
        RhsCoefficients::from_model(self.model, speed_m_s)
    }

    fn state(&self, y: &Unknowns) -> State {
        let mut x = State::zeros();
        for i in 0..BETA_RATE {
            x[i] = y[i];
        }
        x
    }

    /// The return's miss, the scaled Jacobian and the propagated period.
    fn residual(&self, z: &Unknowns) -> Result<(Vector6<f64>, Jacobian, super::Propagated)> {
        let y = z.component_mul(&self.scale);
        let (x0, period_s, speed_m_s) = (self.state(&y), y[BETA_RATE], y[SPEED]);
        if !(period_s > 0.0 && period_s.is_finite()) {
            return Err(Error::Numerical(format!("continuation: the period went to {period_s} s")));
        }
        let c = self.block(speed_m_s)?;
        let dopri = &self.opts.shooting.dopri;
        let p = super::propagate(&c, x0, period_s, dopri)?;
        let h = self.opts.speed_difference_rel * speed_m_s;
        let up = dopri::flow(&self.block(speed_m_s + h)?, x0, period_s, dopri)?;
        let down = dopri::flow(&self.block(speed_m_s - h)?, x0, period_s, dopri)?;
        let mut j = Jacobian::zeros();
        for i in 0..BETA_RATE {
            let mut col = p.monodromy.column(i).into_owned();
            col[i] -= 1.0;
            j.set_column(i, &col);
        }
        j.set_column(BETA_RATE, &PiecewiseSystem::derivative(&c, &p.end, c.region_of(&p.end)));
        j.set_column(SPEED, &((up - down) / (2.0 * h)));
        for k in 0..7 {
            let s = self.scale[k];
            j.column_mut(k).scale_mut(s);
        }
        Ok((p.end - x0, j, p))
    }

    /// The unit null vector of `j`, oriented along `previous`.
    fn tangent(j: &Jacobian, previous: &Unknowns) -> Result<Unknowns> {
        let mut a = SMatrix::<f64, 7, 7>::zeros();
        a.fixed_view_mut::<6, 7>(0, 0).copy_from(j);
        a.fixed_view_mut::<1, 7>(6, 0).copy_from(&previous.transpose());
        let mut rhs = Unknowns::zeros();
        rhs[6] = 1.0;
        let t = a.lu().solve(&rhs).ok_or_else(|| Error::Numerical("continuation: singular tangent system".into()))?;
        Ok(t.normalize())
    }

    /// Newton from the predictor `z`, held on the plane through it normal to `t`; `None`
    /// when it does not converge (or wanders off the model: a subsonic speed).
    fn correct(&self, mut z: Unknowns, t: &Unknowns) -> Option<(Unknowns, Jacobian, super::Propagated)> {
        let z_pred = z;
        for _ in 0..self.opts.max_corrections {
            let (miss, j, p) = self.residual(&z).ok()?;
            let x_scale = self.state(&z.component_mul(&self.scale)).amax();
            if miss.amax() <= self.opts.shooting.miss_rtol * x_scale {
                return Some((z, j, p));
            }
            let mut a = SMatrix::<f64, 7, 7>::zeros();
            a.fixed_view_mut::<6, 7>(0, 0).copy_from(&j);
            a.fixed_view_mut::<1, 7>(6, 0).copy_from(&t.transpose());
            let mut rhs = Unknowns::zeros();
            rhs.fixed_rows_mut::<6>(0).copy_from(&(-miss));
            rhs[6] = -t.dot(&(z - z_pred));
            z += a.lu().solve(&rhs)?;
        }
        None
    }

    /// The fold between `z` (tangent `t`) and the point `step` further along, where the
    /// tangent's speed component changes sign: bisection on the arclength until the speed
    /// is known to `FOLD_SPEED_ATOL_M_S`.
    fn locate_fold(&self, z: &Unknowns, t: &Unknowns, step: f64) -> Option<f64> {
        let (mut lo, mut hi) = (0.0, step);
        let speed_at = |s: f64| -> Option<(f64, f64)> {
            let (zs, js, _) = self.correct(z + t * s, t)?;
            let ts = Self::tangent(&js, t).ok()?;
            Some((zs[SPEED] * self.scale[SPEED], ts[SPEED]))
        };
        let (mut u_lo, mut u_hi) = (z[SPEED] * self.scale[SPEED], speed_at(hi)?.0);
        for _ in 0..60 {
            if (u_hi - u_lo).abs() <= FOLD_SPEED_ATOL_M_S && hi - lo <= 1e-6 * step {
                break;
            }
            let mid = 0.5 * (lo + hi);
            let (u, tu) = speed_at(mid)?;
            if tu.signum() == t[SPEED].signum() {
                (lo, u_lo) = (mid, u);
            } else {
                (hi, u_hi) = (mid, u);
            }
        }
        Some(0.5 * (u_lo + u_hi))
    }
}

/// Traces the branch of `start` (an orbit at `speed_m_s`) towards `towards_m_s`, until the
/// airspeed leaves the range between `speed_m_s` and `towards_m_s` widened by `beyond_m_s`
/// on both sides, the branch ends, or `max_points`.
pub fn continue_in_speed(
    model: &Model,
    start: &PeriodicOrbit,
    speed_m_s: f64,
    towards_m_s: f64,
    beyond_m_s: f64,
    opts: &ContinuationOptions,
) -> Result<Branch> {
    let mut scale = Unknowns::zeros();
    let positions = start.state.fixed_rows::<3>(0).amax().max(f64::MIN_POSITIVE);
    let rates = start.state.fixed_rows::<2>(3).amax().max(positions);
    for i in 0..3 {
        scale[i] = positions;
    }
    scale[3] = rates;
    scale[4] = rates;
    scale[BETA_RATE] = start.period_s;
    scale[SPEED] = 0.01 * speed_m_s;
    let shooting = Shooting { model, opts, scale };
    let mut y = Unknowns::zeros();
    for i in 0..BETA_RATE {
        y[i] = start.state[i];
    }
    y[BETA_RATE] = start.period_s;
    y[SPEED] = speed_m_s;
    let mut z = y.component_div(&scale);
    let (_, j, _) = shooting.residual(&z)?;
    let mut direction = Unknowns::zeros();
    direction[SPEED] = (towards_m_s - speed_m_s).signum();
    let mut t = Shooting::tangent(&j, &direction)?;
    let (lo, hi) = (speed_m_s.min(towards_m_s) - beyond_m_s, speed_m_s.max(towards_m_s) + beyond_m_s);
    let mut points = vec![BranchPoint { speed_m_s, orbit: start.clone(), speed_tangent: t[SPEED] }];
    let mut folds_m_s = Vec::new();
    let mut step = opts.step;
    let ended = loop {
        if points.len() >= opts.max_points {
            break format!("{} points", opts.max_points);
        }
        let Some((z_new, j_new, p)) = shooting.correct(z + t * step, &t) else {
            step *= 0.5;
            if step < opts.min_step {
                break format!("no corrector converged down to step {}", opts.min_step);
            }
            continue;
        };
        let t_new = Shooting::tangent(&j_new, &t)?;
        let y_new = z_new.component_mul(&scale);
        let orbit = orbit(shooting.state(&y_new), y_new[BETA_RATE], p, 0);
        if t_new[SPEED].signum() != t[SPEED].signum() {
            let fold = shooting.locate_fold(&z, &t, step).ok_or_else(|| {
                Error::Numerical(format!("continuation: a fold near {} m/s could not be located", y_new[SPEED]))
            })?;
            folds_m_s.push(fold);
        }
        points.push(BranchPoint { speed_m_s: y_new[SPEED], orbit, speed_tangent: t_new[SPEED] });
        (z, t) = (z_new, t_new);
        step = (step * 1.5).min(opts.max_step);
        if !(lo..=hi).contains(&y_new[SPEED]) {
            break format!("left the speed range [{lo}, {hi}] m/s");
        }
        if points.last().unwrap().orbit.beta_amplitude_rad <= 0.0 {
            break "the orbit shrank to rest".into();
        }
    };
    Ok(Branch { points, folds_m_s, ended })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::FreeplayLaw;
    use crate::orbits::{fixtures, guess_from_transient, shoot};

    /// The trivial multiplier's defect along a branch: issue 40's bar for the continuous
    /// law; the printed law's jump is located less tightly by the reference (measured up to
    /// 4.7e-8).
    fn defect_atol(law: FreeplayLaw) -> f64 {
        match law {
            FreeplayLaw::Standard => 1e-8,
            FreeplayLaw::AsPrinted => 1e-7,
        }
    }

    fn lco_at_fixture_speed(law: FreeplayLaw) -> (Model, PeriodicOrbit) {
        (fixtures::model(law), fixtures::settled_lco(law))
    }

    #[test]
    fn the_free_play_lco_branch_folds_once_onto_an_unstable_branch() {
        for law in [FreeplayLaw::Standard, FreeplayLaw::AsPrinted] {
            let (model, start) = lco_at_fixture_speed(law);
            let b =
                continue_in_speed(&model, &start, fixtures::SPEED_M_S, 1850.0, 0.0, &ContinuationOptions::default())
                    .unwrap();
            assert_eq!(b.folds_m_s.len(), 1, "{law:?}: folds {:?}", b.folds_m_s);
            let fold = b.folds_m_s[0];
            assert!((1870.0..1900.0).contains(&fold), "{law:?}: fold at {fold} m/s");
            let lowest = b.points.iter().map(|p| p.speed_m_s).fold(f64::INFINITY, f64::min);
            assert!(fold <= lowest + FOLD_SPEED_ATOL_M_S, "{law:?}: fold {fold} above the lowest point {lowest}");
            for p in &b.points {
                let o = &p.orbit;
                assert!(
                    o.trivial_multiplier_defect <= defect_atol(law),
                    "{law:?} at {}: {:e}",
                    p.speed_m_s,
                    o.trivial_multiplier_defect
                );
                // Before the fold (speed falling) stable, after it unstable: a multiplier
                // leaves the unit circle through +1 at the fold.
                if (o.largest_nontrivial_modulus - 1.0).abs() > 1e-3 {
                    assert_eq!(o.is_stable(), p.speed_tangent < 0.0, "{law:?} at {} m/s", p.speed_m_s);
                }
            }
            assert!(b.points.iter().any(|p| !p.orbit.is_stable()), "{law:?}: no unstable side");
        }
    }

    /// max |beta| over the last 0.1 s of `span_s` from `x0`.
    fn settled_amplitude(c: &RhsCoefficients<f64>, x0: State, span_s: f64) -> f64 {
        let mut peak: f64 = 0.0;
        dopri::integrate(c, x0, span_s, &ShootingOptions::default().dopri, |d| {
            if d.t0 >= span_s - 0.1 {
                peak = peak.max(d.eval(d.t0)[2].abs());
            }
            dopri::Flow::Continue
        })
        .unwrap();
        peak
    }

    #[test]
    fn the_unstable_lco_divides_the_starts_that_come_to_rest_from_those_that_find_the_stable_one() {
        let (model, start) = lco_at_fixture_speed(FreeplayLaw::Standard);
        let b = continue_in_speed(&model, &start, fixtures::SPEED_M_S, 1850.0, 0.0, &ContinuationOptions::default())
            .unwrap();
        let unstable = b
            .points
            .iter()
            .filter(|p| !p.orbit.is_stable() && p.speed_m_s > 1900.0)
            .min_by(|a, b| (a.speed_m_s - 1930.0).abs().total_cmp(&(b.speed_m_s - 1930.0).abs()))
            .expect("an unstable orbit above 1900 m/s");
        let c = RhsCoefficients::from_model(&model, unstable.speed_m_s).unwrap();
        let a_u = unstable.orbit.beta_amplitude_rad;
        let above = settled_amplitude(&c, unstable.orbit.state * 1.1, 8.0);
        let below = settled_amplitude(&c, unstable.orbit.state * 0.9, 8.0);
        assert!(above > 2.0 * a_u, "from 1.1x the unstable orbit ({a_u:e} rad): {above:e} rad");
        assert!(below < a_u, "from 0.9x the unstable orbit ({a_u:e} rad): {below:e} rad");
        // Where the start above settles is a stable orbit at the same speed, on the branch.
        let opts = ShootingOptions::default();
        let (guess, period_s) = guess_from_transient(&c, unstable.orbit.state * 1.1, 8.0, &opts.dopri).unwrap();
        let landed = shoot(&c, guess, period_s, &opts).unwrap();
        assert!(landed.is_stable() && (landed.beta_amplitude_rad - above).abs() <= 0.01 * above);
        let on_branch = b.points.iter().filter(|p| p.orbit.is_stable()).any(|p| {
            (p.speed_m_s - unstable.speed_m_s).abs() < 30.0
                && (p.orbit.beta_amplitude_rad - landed.beta_amplitude_rad).abs() < 0.2 * landed.beta_amplitude_rad
        });
        assert!(on_branch, "the stable LCO at {} m/s ({above:e} rad) lies on the traced branch", unstable.speed_m_s);
    }
}
