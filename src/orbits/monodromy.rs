//! The monodromy of a piecewise-linear wing's trajectory: first-order aerodynamics and a
//! linear, free-play (either law) or bilinear hinge, where each hinge region obeys
//! `x' = S_r x + b_r`. The trajectory comes from the f64 Dormand-Prince reference with its
//! kink events; between two crossings the variational flow is exactly `expm(S_r dt)`, and
//! each crossing of `beta = +-delta` applies the saltation matrix
//! `I + (f+ - f-) n^T / (n^T f-)` with `n = e_beta` (the identity where the law is
//! continuous, not for the printed free-play law's jump).

use nalgebra::{Matrix6, Vector6};

use crate::error::{Error, Result};
use crate::model::rhs::{AeroOrder, HingeLawKind, Region, RhsCoefficients};
use crate::reference::dopri::{self, DopriOptions, PiecewiseSystem, State};

/// The index of beta in the state `[gamma, theta, beta, gamma', theta', beta']`.
const BETA: usize = 2;

/// `x' = S x + b` of one hinge region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AffineRegion {
    pub matrix: Matrix6<f64>,
    pub offset: Vector6<f64>,
}

impl AffineRegion {
    pub fn derivative(&self, x: &State) -> State {
        self.matrix * x + self.offset
    }
}

/// The affine form of each region of a piecewise-linear block (`[-1, 0, +1]`), or the
/// error naming the key that makes the wing nonlinear within a region.
pub fn affine_regions(c: &RhsCoefficients<f64>) -> Result<[AffineRegion; 3]> {
    match c.aero_order {
        AeroOrder::First => {}
        AeroOrder::Third => {
            return Err(Error::invalid(
                "aero.order",
                "periodic orbits are computed for piecewise-linear wings; third-order aerodynamics is not yet covered",
            ))
        }
    }
    match c.hinge.kind {
        HingeLawKind::Linear
        | HingeLawKind::FreeplayStandard
        | HingeLawKind::FreeplayAsPrinted
        | HingeLawKind::Bilinear => {}
        HingeLawKind::Cubic => {
            return Err(Error::invalid(
                "hinge.kind",
                "periodic orbits are computed for piecewise-linear wings; the cubic hinge is not yet covered",
            ))
        }
    }
    Ok([-1, 0, 1].map(|r| {
        let offset = State::from(c.derivative_in_region(&[0.0; 6], r));
        let mut matrix = Matrix6::zeros();
        for j in 0..6 {
            let mut e = [0.0; 6];
            e[j] = 1.0;
            let column = State::from(c.derivative_in_region(&e, r)) - offset;
            matrix.set_column(j, &column);
        }
        AffineRegion { matrix, offset }
    }))
}

/// A crossing of a switching surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    pub time_s: f64,
    pub state: State,
    pub from: Region,
    pub to: Region,
}

/// A trajectory over a span with its monodromy (the derivative of the end state with
/// respect to the start state).
#[derive(Debug, Clone, PartialEq)]
pub struct Propagated {
    pub end: State,
    pub monodromy: Matrix6<f64>,
    pub crossings: Vec<Crossing>,
    /// The largest |beta| along the way (sampled at nine points of every step), rad.
    pub beta_peak_rad: f64,
}

fn region_index(r: Region) -> usize {
    (r + 1) as usize
}

/// The saltation matrix of a crossing from region `from` to `to` at `x`.
pub fn saltation(regions: &[AffineRegion; 3], x: &State, from: Region, to: Region) -> Matrix6<f64> {
    let before = regions[region_index(from)].derivative(x);
    let after = regions[region_index(to)].derivative(x);
    let mut s = Matrix6::identity();
    // n^T f- is beta' at the crossing; a grazing crossing (beta' = 0) has no saltation.
    if before[BETA] != 0.0 {
        let jump = (after - before) / before[BETA];
        for i in 0..6 {
            s[(i, BETA)] += jump[i];
        }
    }
    s
}

/// Marches `x0` for `span_s` with the reference and composes the monodromy from the
/// regions' propagators and the crossings' saltation matrices.
pub fn propagate(c: &RhsCoefficients<f64>, x0: State, span_s: f64, opts: &DopriOptions) -> Result<Propagated> {
    let regions = affine_regions(c)?;
    let mut monodromy = Matrix6::identity();
    let mut crossings = Vec::new();
    let mut region = c.region_of(&x0);
    let (mut held_s, mut end, mut beta_peak_rad) = (0.0, x0, x0[BETA].abs());
    dopri::integrate(c, x0, span_s, opts, |d| {
        for k in 1..=8 {
            beta_peak_rad = beta_peak_rad.max(d.eval(d.t0 + d.h * k as f64 / 8.0)[BETA].abs());
        }
        let here = c.region_of(&d.eval(d.t0 + 0.5 * d.h));
        if here != region {
            let m = regions[region_index(region)].matrix * held_s;
            let x = d.eval(d.t0);
            monodromy = saltation(&regions, &x, region, here) * m.exp() * monodromy;
            crossings.push(Crossing { time_s: d.t0, state: x, from: region, to: here });
            (region, held_s) = (here, 0.0);
        }
        held_s += d.h;
        end = d.eval(d.t1());
        dopri::Flow::Continue
    })?;
    monodromy = (regions[region_index(region)].matrix * held_s).exp() * monodromy;
    Ok(Propagated { end, monodromy, crossings, beta_peak_rad })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::FreeplayLaw;
    use crate::model::Model;
    use crate::orbits::fixtures::{block, tight, SPEED_M_S};
    use approx::assert_relative_eq;

    /// The monodromy from the propagators against central differences of the reference's
    /// flow; the differences carry the reference's own error over their step.
    pub(crate) const FD_MONODROMY_RTOL: f64 = 2e-5;

    fn finite_difference(c: &RhsCoefficients<f64>, x0: State, span_s: f64) -> Matrix6<f64> {
        let scale = [1e-4, 1e-4, 1e-4, 1e-2, 1e-2, 1e-2];
        let mut m = Matrix6::zeros();
        for j in 0..6 {
            let eps = 1e-5 * scale[j];
            let (mut up, mut down) = (x0, x0);
            up[j] += eps;
            down[j] -= eps;
            let d = (dopri::flow(c, up, span_s, &tight()).unwrap() - dopri::flow(c, down, span_s, &tight()).unwrap())
                / (2.0 * eps);
            m.set_column(j, &d);
        }
        m
    }

    #[test]
    fn a_linear_hinge_s_monodromy_is_the_matrix_exponential_of_the_state_matrix() {
        let spec = crate::zoo::cold_linear_wing().spec().unwrap();
        let model = Model::from_config(&spec);
        let c = RhsCoefficients::from_model(&model, 1900.0).unwrap();
        let x0 = State::from([1e-3, -2e-3, 1e-2, 0.1, 0.0, -0.3]);
        let p = propagate(&c, x0, 0.05, &tight()).unwrap();
        let exact = (model.state_matrix(1900.0).unwrap() * 0.05).exp();
        assert!(p.crossings.is_empty());
        assert_relative_eq!(p.monodromy, exact, max_relative = 1e-9, epsilon = 1e-9);
        assert_relative_eq!(p.end, exact * x0, max_relative = 1e-8, epsilon = 1e-12);
    }

    #[test]
    fn the_monodromy_across_kinks_matches_finite_differences_for_every_piecewise_law() {
        let bilinear = crate::zoo::spike1_bilinear_wing().spec().unwrap();
        let bilinear = RhsCoefficients::from_model(&Model::from_config(&bilinear), SPEED_M_S).unwrap();
        let laws = [(Some(FreeplayLaw::Standard), block(FreeplayLaw::Standard))];
        let laws =
            laws.into_iter().chain([(Some(FreeplayLaw::AsPrinted), block(FreeplayLaw::AsPrinted)), (None, bilinear)]);
        for (law, c) in laws {
            let x0 = State::from([0.0, 0.0, 3e-4, 0.0, 0.0, 0.0]);
            let p = propagate(&c, x0, 0.04, &tight()).unwrap();
            assert!(p.crossings.len() >= 4, "{law:?}: {} crossings", p.crossings.len());
            let fd = finite_difference(&c, x0, 0.04);
            let err = (p.monodromy - fd).abs().max() / fd.abs().max();
            assert!(err <= FD_MONODROMY_RTOL, "{law:?}: relative error {err:e}");
            // The printed law's jump gives a saltation that is not the identity.
            let s = p.crossings.iter().map(|k| saltation(&affine_regions(&c).unwrap(), &k.state, k.from, k.to));
            let off = s.map(|s| (s - Matrix6::identity()).abs().max()).fold(0.0, f64::max);
            match law {
                Some(FreeplayLaw::AsPrinted) => assert!(off > 1.0, "jump law: saltation {off:e}"),
                Some(FreeplayLaw::Standard) | None => assert!(off <= 1e-9, "continuous law: saltation {off:e}"),
            }
        }
    }

    #[test]
    fn wings_nonlinear_within_a_region_are_refused_naming_the_key() {
        let spec = crate::zoo::large_lco_wing().spec().unwrap();
        let c = RhsCoefficients::from_model(&Model::from_config(&spec), 2010.0).unwrap();
        assert!(affine_regions(&c).unwrap_err().to_string().contains("aero.order"));
    }
}
