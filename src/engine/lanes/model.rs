//! Twin of `shaders/model.wgsl` in lanes: a vector block's coefficients (`LaneCoefficients`,
//! one lane per instance, narrowed to f32 from the f64 blocks), the hinge moment of every
//! law, the cubic and third-order aerodynamic rows, and the accelerations.
//!
//! Every copy of the physics is on one map: `gpu::shaders::SHADER_TWINS`.

use super::*;
use crate::model::rhs::{HingeLawKind, RhsCoefficients, CUBIC_REGIONS, REGION_MONOMIALS};

/// The coefficient blocks of a vector block's lanes, structure of arrays (each row of
/// lanes on one cache line: see `Aligned`).
#[repr(C, align(64))]
pub(super) struct LaneCoefficients {
    /// `minv_stiffness[i][j]` of each lane.
    pub(super) k: [[Lanes; 3]; 3],
    pub(super) c: [[Lanes; 3]; 3],
    pub(super) h: [Lanes; 3],
    pub(super) delta: Lanes,
    pub(super) linear: Lanes,
    pub(super) outer: Lanes,
    pub(super) inner: Lanes,
    pub(super) cubic: Lanes,
    /// The third-order aero's cubic forms (`RhsCoefficients::cubic_aero_acceleration`):
    /// airspeed, each region's x0 - x_f and moments (region, monomial, row), the shared c2^3.
    pub(super) airspeed: Lanes,
    pub(super) offset: [Lanes; CUBIC_REGIONS],
    pub(super) moments: [[[Lanes; 3]; REGION_MONOMIALS]; CUBIC_REGIONS],
    pub(super) c2_cubed: [Lanes; 3],
}

impl LaneCoefficients {
    pub(super) fn new(blocks: &[&RhsCoefficients<f32>; LANES]) -> Self {
        let m = |f: &dyn Fn(&RhsCoefficients<f32>) -> f32| lanes(|l| f(blocks[l]));
        LaneCoefficients {
            k: std::array::from_fn(|i| std::array::from_fn(|j| m(&|b| b.minv_stiffness[i][j]))),
            c: std::array::from_fn(|i| std::array::from_fn(|j| m(&|b| b.minv_damping[i][j]))),
            h: std::array::from_fn(|i| m(&|b| b.minv_hinge[i])),
            delta: m(&|b| b.hinge.delta_rad),
            linear: m(&|b| b.hinge.linear_n_m_rad),
            outer: m(&|b| b.hinge.outer_n_m_rad),
            inner: m(&|b| b.hinge.inner_n_m_rad),
            cubic: m(&|b| b.hinge.cubic_n_m_rad3),
            airspeed: m(&|b| b.airspeed_m_s),
            offset: std::array::from_fn(|r| m(&|b| b.cubic[r].offset_m)),
            moments: std::array::from_fn(|r| {
                std::array::from_fn(|k| std::array::from_fn(|i| m(&|b| b.cubic[r].moments[k][i])))
            }),
            c2_cubed: std::array::from_fn(|i| m(&|b| b.cubic_c2_cubed[i])),
        }
    }
}

/// `HingeLaw::moment` of each lane (law `KIND`), in its operation order. The region is
/// computed without branches (a branch per lane would keep the lanes scalar): its sign
/// is exactly the `T::from(region)` of the scalar law, and the formula of each region is
/// computed and selected.
#[inline(always)]
pub(super) fn moment<const KIND: u32>(c: &LaneCoefficients, beta: &Lanes) -> Lanes {
    lanes(|l| {
        let (b, d) = (beta[l], c.delta[l]);
        let (above, below) = (b > d, b < -d);
        let s = (i32::from(above) - i32::from(below)) as f32;
        let outside = above | below;
        match const { HingeLawKind::from_code(KIND) } {
            HingeLawKind::FreeplayStandard => {
                let v = c.outer[l] * (b - s * d);
                if outside {
                    v
                } else {
                    0.0
                }
            }
            // The printed law steps by `printed_step` (split at its jumps); its value here is
            // the scalar law's, for completeness.
            HingeLawKind::FreeplayAsPrinted => {
                let v = c.outer[l] * (b + s * d);
                if outside {
                    v
                } else {
                    0.0
                }
            }
            HingeLawKind::Bilinear => {
                let v = c.outer[l] * b + s * (c.inner[l] - c.outer[l]) * d;
                if outside {
                    v
                } else {
                    c.inner[l] * b
                }
            }
            HingeLawKind::Cubic => c.linear[l] * b + c.cubic[l] * b * b * b,
            HingeLawKind::Linear => c.linear[l] * b,
        }
    })
}

/// Row `i` of `RhsCoefficients::acceleration_in_region` (first-order aero) in each lane,
/// for the hinge moments `m`.
#[inline(always)]
pub(super) fn acceleration<const O3: bool>(
    c: &LaneCoefficients,
    x: &LaneState,
    m: &Lanes,
    aero3: &[[Lanes; 3]; 1],
    i: usize,
) -> Lanes {
    let (k, d, h) = (&c.k[i], &c.c[i], &c.h[i]);
    let a3 = &aero3[0][i];
    lanes(|l| {
        let stiff = k[0][l] * x[0][l] + k[1][l] * x[1][l] + k[2][l] * x[2][l];
        let damp = d[0][l] * x[3][l] + d[1][l] * x[4][l] + d[2][l] * x[5][l];
        let first = if O3 { a3[l] } else { 0.0 };
        first - stiff - damp - h[l] * m[l]
    })
}

/// The c0, c1 monomials of one region in each lane, by index: 0 c0, 1 c1, 2 c0^2, 3 c0 c1,
/// 4 c1^2, 5 c0^3, 6 c0^2 c1, 7 c0 c1^2, 8 c1^3 (as `cubic_aero_acceleration` forms them).
#[inline(always)]
pub(super) fn monomials(c0: Lanes, c1: Lanes) -> [Lanes; 9] {
    let c00 = lanes(|l| c0[l] * c0[l]);
    let c01 = lanes(|l| c0[l] * c1[l]);
    let c11 = lanes(|l| c1[l] * c1[l]);
    [
        c0,
        c1,
        c00,
        c01,
        c11,
        lanes(|l| c00[l] * c0[l]),
        lanes(|l| c00[l] * c1[l]),
        lanes(|l| c01[l] * c1[l]),
        lanes(|l| c11[l] * c1[l]),
    ]
}

/// Row `i` of the cubic forms in each lane (`cubic_aero`), from the regions' monomials. (A
/// loop: as a closure in `lanes` this body is too large to be inlined.)
#[inline(always)]
pub(super) fn cubic_row(
    c: &LaneCoefficients,
    x: &LaneState,
    wing: &[Lanes; 9],
    surface: &[Lanes; 9],
    i: usize,
) -> Lanes {
    let mut out = [0.0f32; LANES];
    for l in 0..LANES {
        let (w, v, mw, mv) = (wing, surface, &c.moments[0], &c.moments[1]);
        // The wing's terms, then the surface's, each in the scalar order.
        let mut p0 = 0.0f32 + mw[0][i][l] * w[5][l];
        let mut p1 = 0.0f32 + mw[2][i][l] * w[2][l];
        let mut p2 = 0.0f32 + mw[5][i][l] * w[0][l];
        p0 += mw[1][i][l] * w[6][l];
        p0 += mw[3][i][l] * w[7][l];
        p0 += mw[6][i][l] * w[8][l];
        p1 += mw[4][i][l] * w[3][l];
        p1 += mw[7][i][l] * w[4][l];
        p2 += mw[8][i][l] * w[1][l];
        p0 += mv[0][i][l] * v[5][l];
        p1 += mv[2][i][l] * v[2][l];
        p2 += mv[5][i][l] * v[0][l];
        p0 += mv[1][i][l] * v[6][l];
        p0 += mv[3][i][l] * v[7][l];
        p0 += mv[6][i][l] * v[8][l];
        p1 += mv[4][i][l] * v[3][l];
        p1 += mv[7][i][l] * v[4][l];
        p2 += mv[8][i][l] * v[1][l];
        let c2 = x[3][l];
        let c22 = c2 * c2;
        let q2 = p2 + c.c2_cubed[i][l] * c2;
        out[l] = p0 + p1 * c2 + q2 * c22;
    }
    out
}

/// `RhsCoefficients::cubic_aero_acceleration` in each lane, in its operation order (zeros
/// unless `O3`).
#[inline(always)]
pub(super) fn cubic_aero<const O3: bool>(c: &LaneCoefficients, x: &LaneState) -> [[Lanes; 3]; 1] {
    if !O3 {
        return [[[0.0; LANES]; 3]];
    }
    let u = &c.airspeed;
    let wing = monomials(lanes(|l| u[l] * x[1][l] + c.offset[0][l] * x[4][l]), x[4]);
    let surface =
        monomials(lanes(|l| u[l] * (x[1][l] + x[2][l]) + c.offset[1][l] * x[4][l]), lanes(|l| x[4][l] + x[5][l]));
    let row = |i: usize| cubic_row(c, x, &wing, &surface, i);
    [[row(0), row(1), row(2)]]
}

/// `HingeLaw::moment_in_region` of the printed free-play law in each lane, the region's
/// sign `s` held (-1, 0 or 1).
#[inline(always)]
pub(super) fn printed_moment_held(c: &LaneCoefficients, beta: &Lanes, s: &Lanes) -> Lanes {
    lanes(|l| {
        let v = c.outer[l] * (beta[l] + s[l] * c.delta[l]);
        if s[l] == 0.0 {
            0.0
        } else {
            v
        }
    })
}

/// The sign of `region_of` in each lane.
#[inline(always)]
pub(super) fn region_sign(c: &LaneCoefficients, beta: &Lanes) -> Lanes {
    lanes(|l| (i32::from(beta[l] > c.delta[l]) - i32::from(beta[l] < -c.delta[l])) as f32)
}
