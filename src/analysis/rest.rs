//! When a motion is certain to come to rest: a bound the model gives, computed once per
//! coefficient block in f64 and evaluated on an instance's final state.
//!
//! A falling envelope far above the amplitude floor is not yet a decay: it may be landing
//! on a cycle below it. The class `decay` is therefore given only to a motion that reached
//! the floor, or that this certificate proves will reach rest.
//!
//! In each hinge region r (below -delta, inside, above +delta; the whole line for the
//! smooth laws) the first-order wing is affine, x' = S_r x + b_r, with its equilibrium
//! x*_r. Where S_r is stable (every mode decaying faster than `stationary_per_s`: a slower
//! one is indistinguishable from a neutral oscillation, and the classes call it
//! stationary) and diagonalisable, write x - x*_r = sum_k z_k v_k in its
//! eigenvectors: each |z_k| falls as e^(Re lambda_k t), so
//!
//! `|beta(t) - beta*_r| <= N_beta(x) = sum_k |z_k| |v_k,beta|` for all t >= 0.
//!
//! When beta*_r +- N_beta lies inside the region (and inside the divergence bound), the
//! motion never leaves it and converges to x*_r: rest is certain. For the linear hinge
//! the region is the whole line, so a stable wing certifies every state.
//!
//! With the cubic hinge or third-order aerodynamics the remainder g(x) is cubic. Scaling
//! the rates by the block's largest |lambda| and normalising each eigenvector to unit
//! largest entry, every scaled state is at most N(x) = sum_k |z_k|, and
//! `dN/dt <= -alpha N + Gamma N^3`, with alpha the slowest decay rate and Gamma a bound on
//! the cubic terms on that box (from the hinge's cubic coefficient and the Gauss points of
//! the cubic pressure). So N < sqrt(alpha / Gamma), with beta inside the region, is rest
//! for certain; only a region whose equilibrium is the origin is certified this way.
//!
//! The bound is exact arithmetic on the model; the engines' f32 rounding is far below its
//! `CERTIFICATE_MARGIN`.

use nalgebra::{Complex, Matrix6, Vector6};

use super::{Class, ClassifyThresholds, TrajectorySummary};
use crate::model::rhs::{AeroOrder, Region, RhsCoefficients};

/// The fraction of a region's room a certified state may use (the rest is margin for the
/// engines' rounding and the eigenvectors' own).
pub const CERTIFICATE_MARGIN: f64 = 0.98;

/// Largest condition number (|V| |V^-1|, 1-norms) of the eigenvectors a region is
/// certified with; beyond it the modes are nearly parallel and the bound means little.
const MAX_EIGENVECTOR_CONDITION: f64 = 1e8;

type C64 = Complex<f64>;

/// The certificate of one region.
#[derive(Debug, Clone, PartialEq)]
struct RegionCertificate {
    equilibrium: [f64; 6],
    /// V^-1 D^-1: the modal coordinates z of x - x* (D the state scaling).
    to_modes: Matrix6<C64>,
    /// Each mode's weight in N (|v_k,beta| for the linear bound, 1 for the cubic one).
    weights: [f64; 6],
    /// N below this is rest for certain.
    limit: f64,
}

impl RegionCertificate {
    fn norm(&self, x: &[f64; 6]) -> f64 {
        let d = Vector6::from_fn(|i, _| C64::new(x[i] - self.equilibrium[i], 0.0));
        let z = self.to_modes * d;
        z.iter().zip(&self.weights).map(|(z, w)| z.norm() * w).sum()
    }
}

/// The states of one coefficient block that are certain to come to rest (see the module).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RestCertificate {
    regions: Vec<RegionCertificate>,
}

/// A region's dynamics: x' = S x + b, beta confined to (lo, hi); certified only where every
/// mode decays faster than `min_rate_per_s`.
struct Affine {
    s: Matrix6<f64>,
    b: Vector6<f64>,
    lo: f64,
    hi: f64,
    min_rate_per_s: f64,
}

impl RestCertificate {
    /// The certificate of block `c` under the divergence bound of `th`.
    pub fn of_block(c: &RhsCoefficients<f64>, th: &ClassifyThresholds) -> Self {
        let bound = th.divergence_bound_rad;
        let law = &c.hinge;
        let regions: &[Region] = if law.is_piecewise() { &[-1, 0, 1] } else { &[0] };
        let cubic = c.aero_order == AeroOrder::Third || law.cubic_n_m_rad3 != 0.0;
        let certified = regions
            .iter()
            .filter_map(|&r| {
                let (lo, hi) = match (law.is_piecewise(), r) {
                    (false, _) => (-bound, bound),
                    (true, 0) => (-law.delta_rad, law.delta_rad),
                    (true, 1) => (law.delta_rad, bound),
                    _ => (-bound, -law.delta_rad),
                };
                let region = affine(c, r, lo, hi, th.stationary_per_s);
                if cubic {
                    certify_cubic(c, &region)
                } else {
                    certify_linear(&region)
                }
            })
            .collect();
        RestCertificate { regions: certified }
    }

    /// Whether the motion from `x` is certain to come to rest.
    pub fn certifies(&self, x: &[f64; 6]) -> bool {
        x.iter().all(|v| v.is_finite()) && self.regions.iter().any(|r| r.norm(x) < r.limit)
    }

    /// Whether no state is certified (an unstable rest, or one the bound cannot reach).
    pub fn is_empty(&self) -> bool {
        self.regions.is_empty()
    }
}

/// Region `r`'s linear part and constant term (the hinge law is affine there).
fn affine(c: &RhsCoefficients<f64>, r: Region, lo: f64, hi: f64, min_rate_per_s: f64) -> Affine {
    let offset = c.hinge.moment_in_region(0.0, r);
    let slope = c.hinge.moment_in_region(1.0, r) - offset;
    // The cubic law's linear part only (its cubic term is the remainder).
    let slope = if c.hinge.cubic_n_m_rad3 != 0.0 { c.hinge.linear_n_m_rad } else { slope };
    let mut s = Matrix6::zeros();
    let mut b = Vector6::zeros();
    for i in 0..3 {
        s[(i, i + 3)] = 1.0;
        for j in 0..3 {
            s[(i + 3, j)] = -c.minv_stiffness[i][j];
            s[(i + 3, j + 3)] = -c.minv_damping[i][j];
        }
        s[(i + 3, 2)] -= c.minv_hinge[i] * slope;
        b[i + 3] = -c.minv_hinge[i] * offset;
    }
    Affine { s, b, lo, hi, min_rate_per_s }
}

/// The eigen-decomposition of a stable, well-conditioned `s` whose every mode decays faster
/// than `min_rate_per_s`: (eigenvalues, eigenvectors as columns, each of unit largest
/// entry, and their inverse).
fn modes(s: &Matrix6<f64>, min_rate_per_s: f64) -> Option<([C64; 6], Matrix6<C64>, Matrix6<C64>)> {
    let lambdas = s.complex_eigenvalues();
    // A NaN eigenvalue counts as not decaying.
    if !lambdas.iter().all(|l| l.re < -min_rate_per_s) {
        return None;
    }
    let sc: Matrix6<C64> = s.map(|v| C64::new(v, 0.0));
    let mut v = Matrix6::<C64>::zeros();
    for (k, &l) in lambdas.iter().enumerate() {
        let m = sc - Matrix6::from_diagonal_element(l);
        let svd = m.svd(false, true);
        let v_t = svd.v_t?;
        let smallest = (0..6).min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))?;
        let col: Vector6<C64> = v_t.row(smallest).transpose().map(|c| c.conj());
        let peak = col.iter().map(|c| c.norm()).fold(0.0, f64::max);
        if peak.is_nan() || peak <= 0.0 {
            return None;
        }
        v.set_column(k, &(col / C64::new(peak, 0.0)));
    }
    let inverse = v.try_inverse()?;
    let norm1 =
        |m: &Matrix6<C64>| (0..6).map(|j| m.column(j).iter().map(|c| c.norm()).sum::<f64>()).fold(0.0, f64::max);
    let condition = norm1(&v) * norm1(&inverse);
    // The decomposition must reproduce s: S V = V Lambda.
    let lambda = Matrix6::from_diagonal(&lambdas);
    let residual = norm1(&(sc * v - v * lambda)) / norm1(&sc).max(f64::MIN_POSITIVE);
    (condition.is_finite() && condition < MAX_EIGENVECTOR_CONDITION && residual < 1e-9).then(|| {
        let l: [C64; 6] = std::array::from_fn(|k| lambdas[k]);
        (l, v, inverse)
    })
}

/// The equilibrium x* (S x* + b = 0), when it lies strictly inside the region.
fn equilibrium(region: &Affine) -> Option<Vector6<f64>> {
    let x = region.s.lu().solve(&(-region.b))?;
    (x.iter().all(|v| v.is_finite()) && region.lo < x[2] && x[2] < region.hi).then_some(x)
}

/// The linear bound: N_beta = sum |z_k| |v_k,beta| within the room beta* has in the region.
fn certify_linear(region: &Affine) -> Option<RegionCertificate> {
    let x = equilibrium(region)?;
    let (_, v, to_modes) = modes(&region.s, region.min_rate_per_s)?;
    let room = (x[2] - region.lo).min(region.hi - x[2]);
    Some(RegionCertificate {
        equilibrium: std::array::from_fn(|i| x[i]),
        to_modes,
        weights: std::array::from_fn(|k| v[(2, k)].norm()),
        limit: CERTIFICATE_MARGIN * room,
    })
}

/// The cubic bound (module docs), for a region whose equilibrium is the origin.
fn certify_cubic(c: &RhsCoefficients<f64>, region: &Affine) -> Option<RegionCertificate> {
    if region.b.iter().any(|&v| v != 0.0) || !(region.lo < 0.0 && 0.0 < region.hi) {
        return None;
    }
    let rate_scale = region.s.complex_eigenvalues().iter().map(|l| l.norm()).fold(0.0, f64::max);
    if rate_scale.is_nan() || rate_scale <= 0.0 {
        return None;
    }
    let scale: [f64; 6] = std::array::from_fn(|i| if i < 3 { 1.0 } else { rate_scale });
    let d = Matrix6::from_diagonal(&Vector6::from_column_slice(&scale));
    let d_inv = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| 1.0 / scale[i]));
    let (lambdas, _, inverse) = modes(&(d_inv * region.s * d), region.min_rate_per_s)?;
    let alpha = lambdas.iter().map(|l| -l.re).fold(f64::INFINITY, f64::min);
    // The cubic terms on the box |x_i| <= scale_i N, per unit N^3, scaled as the state.
    let g = cubic_bound(c, &scale);
    let gamma: f64 = (0..6).map(|j| inverse.column(j).iter().map(|z| z.norm()).sum::<f64>() * g[j]).sum();
    let reach = if gamma > 0.0 { (alpha / gamma).sqrt() } else { f64::INFINITY };
    let room = region.hi.min(-region.lo) / scale[2];
    Some(RegionCertificate {
        equilibrium: [0.0; 6],
        to_modes: inverse * d_inv.map(|v| C64::new(v, 0.0)),
        weights: [1.0; 6],
        limit: CERTIFICATE_MARGIN * reach.min(room),
    })
}

/// Bounds on |g_j(x)| / N^3 for the scaled state derivative's components, where every
/// |x_i| <= scale_i N: the hinge's cubic term and the cubic piston term.
fn cubic_bound(c: &RhsCoefficients<f64>, scale: &[f64; 6]) -> [f64; 6] {
    let mut a = [0.0; 3];
    let kc = c.hinge.cubic_n_m_rad3.abs() * scale[2].powi(3);
    for (i, a) in a.iter_mut().enumerate() {
        *a += c.minv_hinge[i].abs() * kc;
    }
    if c.aero_order == AeroOrder::Third {
        let u = c.airspeed_m_s.abs();
        for p in &c.gauss {
            let w = p.downwash;
            let reach = u * (scale[1] + w[2].abs() * scale[2])
                + w[0].abs() * scale[3]
                + w[1].abs() * scale[4]
                + w[3].abs() * scale[5];
            for (i, a) in a.iter_mut().enumerate() {
                *a += c.cubic_pressure.abs() * p.force[i].abs() * reach.powi(3);
            }
        }
    }
    std::array::from_fn(|j| if j < 3 { 0.0 } else { a[j - 3] / scale[j] })
}

/// Makes `decay` mean rest: a motion the certificate sends to rest from its final state
/// `x` is `decay` whatever its window's envelope did (unless it diverged); a `decay` of
/// the window's envelope that is neither below the amplitude floor nor certified is
/// `unsettled`, so that it runs on.
pub fn confirm(summary: &mut TrajectorySummary, certificate: &RestCertificate, x: &[f64; 6], th: &ClassifyThresholds) {
    if summary.class == Class::Divergent {
        return;
    }
    if certificate.certifies(x) || th.below_floor(summary.beta_late_amplitude_rad) {
        summary.class = Class::Decay;
        summary.periodicity = None;
    } else if summary.class == Class::Decay {
        summary.class = Class::Unsettled;
    }
}

#[cfg(test)]
mod tests;
