//! The nonlinear right-hand side shared by every integrator (f64 Dormand-Prince, the f32 RK4
//! mirror, and the WGSL shader, which follows `acceleration` operation by operation).
//!
//! Everything that depends on the airspeed or the structure is precomputed once into a
//! plain `#[repr(C)]` coefficient block, so evaluating the RHS is a few dot products, the
//! hinge law, and (third-order aero only) two cubic forms:
//!
//! `q'' = -A^-1 (D' + 2 rho a lambda U Kt) q - A^-1 (B + 2 rho a lambda Ct) q'
//!        - A^-1 e_beta M(beta) - c3 sum_p g_p w_p^3`
//!
//! where D' is D without K_beta (the hinge law M carries the whole control spring),
//! `c3 = ((gamma_c + 1)/6) rho lambda^3 / a`, `w_p` the downwash at Gauss point p and
//! `g_p = weight_p A^-1 phi(p)` (18 points, 3 x 3 Gauss-Legendre per region, exact for the
//! degree-4 integrand).
//!
//! On each region (wing ahead of the hinge, control surface) the downwash is affine in the
//! region's local chordwise coordinate xi and the span y: `w = c0 + c1 xi + c2 y` with
//! `c0 = U (theta + ctrl beta) + (x0 - x_f) theta'`, `c1 = theta' + ctrl beta'`,
//! `c2 = gamma'`. So the Gauss sum is, exactly, a cubic form in (c0, c1, c2): ten
//! monomials per region, each with a 3-vector moment `-c3 multinomial sum_p g_p xi^b y^c`
//! computed here once; the c2^3 moments of the two regions are summed into one, as c2 is
//! the same on both. That is under half the arithmetic of the 18-point sum per
//! evaluation; the point sum stays as the definition the moments are tested against.
//!
//! Twin of `shaders/model.wgsl` (every copy of the physics: `gpu::shaders::SHADER_TWINS`).

use num_traits::Float;

use crate::config::{CubicMode, CubicSign, FreeplayLaw, HingeSpec};
use crate::error::Result;
use crate::model::Model;

/// The hinge laws. Every Rust copy of the physics matches on this enum exhaustively, so a
/// new law fails to compile where it is missing; the shader's `HINGE_*` constants are
/// checked against `code()` by naga (`gpu::layout`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum HingeLawKind {
    Linear = 0,
    FreeplayStandard = 1,
    FreeplayAsPrinted = 2,
    Bilinear = 3,
    Cubic = 4,
}

impl HingeLawKind {
    /// Every law, in code order.
    pub const ALL: [HingeLawKind; 5] = [
        HingeLawKind::Linear,
        HingeLawKind::FreeplayStandard,
        HingeLawKind::FreeplayAsPrinted,
        HingeLawKind::Bilinear,
        HingeLawKind::Cubic,
    ];

    /// The code the shader and the lanes' const generics carry.
    pub const fn code(self) -> u32 {
        self as u32
    }

    /// The law of a code; a code that names no law is a programming error (the codes come
    /// only from `code()`), caught at compile time where the code is a constant.
    pub const fn from_code(code: u32) -> HingeLawKind {
        match code {
            0 => HingeLawKind::Linear,
            1 => HingeLawKind::FreeplayStandard,
            2 => HingeLawKind::FreeplayAsPrinted,
            3 => HingeLawKind::Bilinear,
            4 => HingeLawKind::Cubic,
            _ => panic!("not a hinge-law code"),
        }
    }
}

/// The hinge laws' codes as constants, for const generics (which cannot take an enum).
pub mod hinge_code {
    use super::HingeLawKind;
    pub const LINEAR: u32 = HingeLawKind::Linear.code();
    pub const FREEPLAY_STANDARD: u32 = HingeLawKind::FreeplayStandard.code();
    pub const FREEPLAY_AS_PRINTED: u32 = HingeLawKind::FreeplayAsPrinted.code();
    pub const BILINEAR: u32 = HingeLawKind::Bilinear.code();
    pub const CUBIC: u32 = HingeLawKind::Cubic.code();
}

/// The order of the piston theory: first (linear) or third (with the cubic pressure term).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum AeroOrder {
    First = 1,
    Third = 3,
}

impl AeroOrder {
    /// The order as the shader's `AERO_ORDER` constant carries it.
    pub const fn code(self) -> u32 {
        self as u32
    }
}

/// Number of Gauss points of the third-order aerodynamic quadrature (3 x 3 per region).
pub const GAUSS_POINTS: usize = 18;
/// Regions of the cubic-aero form: the wing ahead of the hinge line (where the control
/// rotation does not enter the downwash), then the control surface (where it does, with
/// factor 1). The evaluation relies on this order.
pub const CUBIC_REGIONS: usize = 2;
/// Monomials of one region: those with c0 or c1 (the first nine of `CUBIC_EXPONENTS`; the
/// last, c2^3, is shared by the regions).
pub const REGION_MONOMIALS: usize = 9;
/// Monomials c0^a c1^b c2^c with a + b + c = 3, in the order of `CUBIC_EXPONENTS`.
pub const CUBIC_MONOMIALS: usize = 10;
/// Exponents (a, b, c) and multinomial coefficient of each monomial; the shader and
/// `cubic_aero_acceleration` evaluate them in this order.
pub const CUBIC_EXPONENTS: [(i32, i32, i32, f64); CUBIC_MONOMIALS] = [
    (3, 0, 0, 1.0),
    (2, 1, 0, 3.0),
    (2, 0, 1, 3.0),
    (1, 2, 0, 3.0),
    (1, 1, 1, 6.0),
    (1, 0, 2, 3.0),
    (0, 3, 0, 1.0),
    (0, 2, 1, 3.0),
    (0, 1, 2, 3.0),
    (0, 0, 3, 1.0),
];

/// The restoring-moment law M(beta) of the control hinge, in N m.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HingeLaw<T> {
    pub kind: HingeLawKind,
    /// Dead-zone half-width / switch angle delta (rad); 0 for smooth laws.
    pub delta_rad: T,
    /// Linear slope (linear law, and the cubic law in `added` mode), N m/rad.
    pub linear_n_m_rad: T,
    /// Outer slope: K_h (free-play) or K_h1 (bilinear), N m/rad.
    pub outer_n_m_rad: T,
    /// Inner slope: K_h2 (bilinear), N m/rad.
    pub inner_n_m_rad: T,
    /// Signed cubic coefficient: +K_c hardening, -K_c softening, N m/rad^3.
    pub cubic_n_m_rad3: T,
}

/// Which piece of a piecewise law applies: -1 below -delta, 0 inside, +1 above +delta.
pub type Region = i8;

impl<T: Float> HingeLaw<T> {
    /// Whether the law has kinks (switching surfaces at beta = +-delta).
    pub fn is_piecewise(&self) -> bool {
        match self.kind {
            HingeLawKind::FreeplayStandard | HingeLawKind::FreeplayAsPrinted | HingeLawKind::Bilinear => true,
            HingeLawKind::Linear | HingeLawKind::Cubic => false,
        }
    }

    /// Whether M(beta) itself jumps at +-delta (the printed free-play law), so that
    /// fixed-step integrators split their steps there (`reference::rk4::kink_split_step`).
    pub fn has_jumps(&self) -> bool {
        self.kind == HingeLawKind::FreeplayAsPrinted
    }

    /// The region a deflection lies in (inside includes the boundaries).
    pub fn region_of(&self, beta: T) -> Region {
        if !self.is_piecewise() {
            0
        } else if beta > self.delta_rad {
            1
        } else if beta < -self.delta_rad {
            -1
        } else {
            0
        }
    }

    /// M(beta) using the formula of `region` (extended smoothly past its boundaries, so an
    /// integrator can hold the region fixed across a step that ends on a kink).
    pub fn moment_in_region(&self, beta: T, region: Region) -> T {
        let d = self.delta_rad;
        let s = T::from(region).expect("small integer");
        match self.kind {
            HingeLawKind::FreeplayStandard => {
                if region == 0 {
                    T::zero()
                } else {
                    self.outer_n_m_rad * (beta - s * d)
                }
            }
            HingeLawKind::FreeplayAsPrinted => {
                if region == 0 {
                    T::zero()
                } else {
                    self.outer_n_m_rad * (beta + s * d)
                }
            }
            HingeLawKind::Bilinear => {
                if region == 0 {
                    self.inner_n_m_rad * beta
                } else {
                    self.outer_n_m_rad * beta + s * (self.inner_n_m_rad - self.outer_n_m_rad) * d
                }
            }
            HingeLawKind::Cubic => self.linear_n_m_rad * beta + self.cubic_n_m_rad3 * beta * beta * beta,
            HingeLawKind::Linear => self.linear_n_m_rad * beta,
        }
    }

    /// M(beta) with the region taken from beta itself (what a fixed-step integrator uses).
    pub fn moment(&self, beta: T) -> T {
        self.moment_in_region(beta, self.region_of(beta))
    }

    /// The potential energy stored in the hinge for the continuous laws (for energy checks).
    pub fn potential(&self, beta: T) -> Option<T> {
        let half = T::from(0.5).unwrap();
        let d = self.delta_rad;
        Some(match self.kind {
            HingeLawKind::Linear => half * self.linear_n_m_rad * beta * beta,
            HingeLawKind::FreeplayStandard => {
                let e = (beta.abs() - d).max(T::zero());
                half * self.outer_n_m_rad * e * e
            }
            HingeLawKind::Bilinear => {
                let a = beta.abs();
                if a <= d {
                    half * self.inner_n_m_rad * a * a
                } else {
                    half * self.inner_n_m_rad * d * d
                        + half * self.outer_n_m_rad * (a * a - d * d)
                        + (self.inner_n_m_rad - self.outer_n_m_rad) * d * (a - d)
                }
            }
            HingeLawKind::Cubic => {
                half * self.linear_n_m_rad * beta * beta + T::from(0.25).unwrap() * self.cubic_n_m_rad3 * beta.powi(4)
            }
            HingeLawKind::FreeplayAsPrinted => return None,
        })
    }
}

/// One Gauss point of the cubic-aero quadrature.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussPoint<T> {
    /// Downwash per unit of the states: w = U (theta + ctrl beta) + y gamma' + (x - x_f) theta'
    /// + (x - x_h) ctrl beta'; stored as [y, x - x_f, ctrl, (x - x_h) ctrl].
    pub downwash: [T; 4],
    /// weight * A^-1 phi(p): the acceleration per unit of w^3 (before -c3).
    pub force: [T; 3],
}

/// One region of the cubic-aero form.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubicRegion<T> {
    /// x0 - x_f: the region's leading edge behind the flexural axis (m).
    pub offset_m: T,
    /// Acceleration per unit of each of the region's monomials, `-c3` included.
    pub moments: [[T; 3]; REGION_MONOMIALS],
}

/// The coefficient block of one airspeed (and one structure).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RhsCoefficients<T> {
    pub airspeed_m_s: T,
    /// c3 of the cubic piston term; 0 when `aero_order` is 1 or aerodynamics are off.
    pub cubic_pressure: T,
    /// A^-1 (D' + 2 rho a lambda U Kt), rows gamma, theta, beta.
    pub minv_stiffness: [[T; 3]; 3],
    /// A^-1 (B + 2 rho a lambda Ct).
    pub minv_damping: [[T; 3]; 3],
    /// A^-1 e_beta: the acceleration per N m of hinge moment.
    pub minv_hinge: [T; 3],
    pub hinge: HingeLaw<T>,
    pub aero_order: AeroOrder,
    /// The quadrature points (the definition of the cubic term; `cubic` is evaluated).
    pub gauss: [GaussPoint<T>; GAUSS_POINTS],
    /// The cubic term as two cubic forms (zero moments for order 1)...
    pub cubic: [CubicRegion<T>; CUBIC_REGIONS],
    /// ... and their common c2^3 moment, both regions' summed.
    pub cubic_c2_cubed: [T; 3],
}

/// Gauss-Legendre 3-point nodes and weights on [-1, 1].
const GL3: [(f64, f64); 3] =
    [(-0.774_596_669_241_483_4, 5.0 / 9.0), (0.0, 8.0 / 9.0), (0.774_596_669_241_483_4, 5.0 / 9.0)];

/// The hinge law of a model, slopes in N m/rad.
pub fn hinge_law(model: &Model) -> HingeLaw<f64> {
    let h = &model.hinge;
    let k_beta = model.stiffness[(2, 2)];
    let mut law = HingeLaw {
        kind: HingeLawKind::Linear,
        delta_rad: 0.0,
        linear_n_m_rad: k_beta,
        outer_n_m_rad: 0.0,
        inner_n_m_rad: 0.0,
        cubic_n_m_rad3: 0.0,
    };
    match *h {
        HingeSpec::Linear => {}
        HingeSpec::Freeplay { delta_rad, outer_stiffness_ratio, law: printed } => {
            law.kind = match printed {
                FreeplayLaw::Standard => HingeLawKind::FreeplayStandard,
                FreeplayLaw::AsPrinted => HingeLawKind::FreeplayAsPrinted,
            };
            law.delta_rad = delta_rad;
            law.outer_n_m_rad = outer_stiffness_ratio * k_beta;
            law.linear_n_m_rad = 0.0;
        }
        HingeSpec::Bilinear { delta_rad, outer_stiffness_ratio, inner_stiffness_ratio } => {
            law.kind = HingeLawKind::Bilinear;
            law.delta_rad = delta_rad;
            law.outer_n_m_rad = outer_stiffness_ratio * k_beta;
            law.inner_n_m_rad = inner_stiffness_ratio * k_beta;
            law.linear_n_m_rad = 0.0;
        }
        HingeSpec::Cubic { cubic_stiffness_n_m_rad3: k_c, sign, mode } => {
            law.kind = HingeLawKind::Cubic;
            law.cubic_n_m_rad3 = match sign {
                CubicSign::Hardening => k_c,
                CubicSign::Softening => -k_c,
            };
            if mode == CubicMode::Replaces {
                law.linear_n_m_rad = 0.0;
            }
        }
    }
    law
}

impl RhsCoefficients<f64> {
    /// Computes the block at one airspeed (f64; cast for f32 integrators).
    pub fn from_model(model: &Model, airspeed_m_s: f64) -> Result<Self> {
        let (b, k) = model.linear_matrices(airspeed_m_s)?;
        let mut k = k;
        k[(2, 2)] -= model.stiffness[(2, 2)];
        let minv = model.inertia_inverse();
        let mk = minv * k;
        let mc = minv * b;
        let rows = |m: &nalgebra::Matrix3<f64>| [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]);
        let cubic_pressure = if model.aero_enabled && model.aero_order == 3 {
            model.flow.cubic_pressure_coefficient(airspeed_m_s)?
        } else {
            0.0
        };
        let g = &model.aero_geometry;
        let (s, c, x_f, x_h) = (g.semi_span_m, g.chord_m, g.flexural_axis_m, g.hinge_m);
        let mut gauss = [GaussPoint { downwash: [0.0; 4], force: [0.0; 3] }; GAUSS_POINTS];
        let mut cubic = [CubicRegion { offset_m: 0.0, moments: [[0.0; 3]; REGION_MONOMIALS] }; CUBIC_REGIONS];
        let mut cubic_c2_cubed = [0.0; 3];
        let mut n = 0;
        for (r, (x0, x1, ctrl)) in [(0.0, x_h, 0.0), (x_h, c, 1.0)].into_iter().enumerate() {
            cubic[r].offset_m = x0 - x_f;
            for &(ex, wx) in &GL3 {
                // x is measured from the region's start so nothing large cancels.
                let half_x = 0.5 * (x1 - x0);
                let local_x = half_x * (1.0 + ex);
                let x_minus_xf = (x0 - x_f) + local_x;
                let x_minus_xh = if ctrl > 0.0 { local_x } else { 0.0 };
                for &(ey, wy) in &GL3 {
                    let y = 0.5 * s * (1.0 + ey);
                    let weight = wx * half_x * wy * 0.5 * s;
                    let phi = nalgebra::Vector3::new(y, x_minus_xf, x_minus_xh);
                    let f = minv * phi * weight;
                    gauss[n] = GaussPoint { downwash: [y, x_minus_xf, ctrl, x_minus_xh], force: [f[0], f[1], f[2]] };
                    n += 1;
                    for (m, &(_, b, e, multinomial)) in CUBIC_EXPONENTS.iter().enumerate() {
                        let scale = -cubic_pressure * multinomial * local_x.powi(b) * y.powi(e);
                        let moment = if m < REGION_MONOMIALS { &mut cubic[r].moments[m] } else { &mut cubic_c2_cubed };
                        for i in 0..3 {
                            moment[i] += scale * f[i];
                        }
                    }
                }
            }
        }
        let block = RhsCoefficients {
            airspeed_m_s,
            cubic_pressure,
            minv_stiffness: rows(&mk),
            minv_damping: rows(&mc),
            minv_hinge: [minv[(0, 2)], minv[(1, 2)], minv[(2, 2)]],
            hinge: hinge_law(model),
            aero_order: if model.aero_enabled && model.aero_order == 3 { AeroOrder::Third } else { AeroOrder::First },
            gauss,
            cubic,
            cubic_c2_cubed,
        };
        block.check_f32_range()?;
        Ok(block)
    }

    /// Every coefficient, in one list (the order is not the shader's).
    pub fn values(&self) -> Vec<f64> {
        let mut v = vec![self.airspeed_m_s, self.cubic_pressure];
        v.extend(self.minv_stiffness.iter().chain(&self.minv_damping).flatten());
        v.extend(self.minv_hinge);
        let h = &self.hinge;
        v.extend([h.delta_rad, h.linear_n_m_rad, h.outer_n_m_rad, h.inner_n_m_rad, h.cubic_n_m_rad3]);
        for p in &self.gauss {
            v.extend(p.downwash.iter().chain(&p.force));
        }
        for r in &self.cubic {
            v.push(r.offset_m);
            v.extend(r.moments.iter().flatten());
        }
        v.extend(self.cubic_c2_cubed);
        v
    }

    /// The engines integrate in f32: each coefficient must be finite there, with headroom
    /// for the products a step forms. Otherwise the config is refused before any work.
    fn check_f32_range(&self) -> Result<()> {
        match self.values().into_iter().find(|v| !(v.is_finite() && v.abs() <= F32_COEFFICIENT_MAX)) {
            None => Ok(()),
            Some(v) => Err(crate::Error::invalid(
                "springs, flow, geometry",
                format!(
                    "at {} m/s the equations of motion get a coefficient of {v:e}, beyond what the f32 engines can integrate (|c| <= {F32_COEFFICIENT_MAX:e})",
                    self.airspeed_m_s
                ),
            )),
        }
    }
}

/// The largest coefficient magnitude the f32 engines accept (f32 reaches 3.4e38; an RK4
/// stage multiplies coefficients by states and the step).
pub const F32_COEFFICIENT_MAX: f64 = 1e30;

impl<T: Float> RhsCoefficients<T> {
    /// The same block in another float type (f64 -> f32 rounds each coefficient once).
    pub fn cast<U: Float>(&self) -> RhsCoefficients<U> {
        let c = |v: T| U::from(v).expect("finite coefficient");
        let c3 = |v: [T; 3]| v.map(c);
        RhsCoefficients {
            airspeed_m_s: c(self.airspeed_m_s),
            cubic_pressure: c(self.cubic_pressure),
            minv_stiffness: self.minv_stiffness.map(c3),
            minv_damping: self.minv_damping.map(c3),
            minv_hinge: c3(self.minv_hinge),
            hinge: HingeLaw {
                kind: self.hinge.kind,
                delta_rad: c(self.hinge.delta_rad),
                linear_n_m_rad: c(self.hinge.linear_n_m_rad),
                outer_n_m_rad: c(self.hinge.outer_n_m_rad),
                inner_n_m_rad: c(self.hinge.inner_n_m_rad),
                cubic_n_m_rad3: c(self.hinge.cubic_n_m_rad3),
            },
            aero_order: self.aero_order,
            gauss: self.gauss.map(|p| GaussPoint { downwash: p.downwash.map(c), force: c3(p.force) }),
            cubic: self.cubic.map(|r| CubicRegion { offset_m: c(r.offset_m), moments: r.moments.map(c3) }),
            cubic_c2_cubed: c3(self.cubic_c2_cubed),
        }
    }

    /// The generalised cubic-aero acceleration `-c3 sum_p g_p w_p^3` (zero for order 1),
    /// evaluated as the two cubic forms (the shader follows this operation by operation).
    pub fn cubic_aero_acceleration(&self, x: &[T; 6]) -> [T; 3] {
        let mut a = [T::zero(); 3];
        if self.aero_order != AeroOrder::Third {
            return a;
        }
        let u = self.airspeed_m_s;
        let c2 = x[3];
        let [wing, surface] = &self.cubic;
        // By powers of c2 (the same on both regions): p0 + c2 p1 + c2^2 p2, three
        // independent sums; see `CUBIC_EXPONENTS` for the monomial of each moment.
        let mut p0 = [T::zero(); 3];
        let mut p1 = [T::zero(); 3];
        let mut p2 = [T::zero(); 3];
        // c0 and c1 of the wing (no control rotation) and of the control surface.
        let regions = [
            (wing, u * x[1] + wing.offset_m * x[4], x[4]),
            (surface, u * (x[1] + x[2]) + surface.offset_m * x[4], x[4] + x[5]),
        ];
        for (r, c0, c1) in regions {
            let c00 = c0 * c0;
            let c01 = c0 * c1;
            let c11 = c1 * c1;
            let (c000, c001, c011, c111) = (c00 * c0, c00 * c1, c01 * c1, c11 * c1);
            let m = &r.moments;
            for i in 0..3 {
                p0[i] = p0[i] + m[0][i] * c000;
                p1[i] = p1[i] + m[2][i] * c00;
                p2[i] = p2[i] + m[5][i] * c0;
                p0[i] = p0[i] + m[1][i] * c001;
                p0[i] = p0[i] + m[3][i] * c011;
                p0[i] = p0[i] + m[6][i] * c111;
                p1[i] = p1[i] + m[4][i] * c01;
                p1[i] = p1[i] + m[7][i] * c11;
                p2[i] = p2[i] + m[8][i] * c1;
            }
        }
        let c22 = c2 * c2;
        for i in 0..3 {
            let q2 = p2[i] + self.cubic_c2_cubed[i] * c2;
            a[i] = p0[i] + p1[i] * c2 + q2 * c22;
        }
        a
    }

    /// The same term as the Gauss-point sum it is defined by (for tests and checks).
    pub fn cubic_aero_acceleration_by_quadrature(&self, x: &[T; 6]) -> [T; 3] {
        let mut a = [T::zero(); 3];
        if self.aero_order != AeroOrder::Third {
            return a;
        }
        let u = self.airspeed_m_s;
        for p in &self.gauss {
            let d = p.downwash;
            let w = u * (x[1] + d[2] * x[2]) + d[0] * x[3] + d[1] * x[4] + d[3] * x[5];
            let w3 = w * w * w;
            for i in 0..3 {
                a[i] = a[i] - self.cubic_pressure * w3 * p.force[i];
            }
        }
        a
    }

    /// q'' for state `x = [q, q']`, with the hinge law evaluated in `region`.
    pub fn acceleration_in_region(&self, x: &[T; 6], region: Region) -> [T; 3] {
        let m = self.hinge.moment_in_region(x[2], region);
        let aero3 = self.cubic_aero_acceleration(x);
        let mut a = [T::zero(); 3];
        for i in 0..3 {
            let k = self.minv_stiffness[i];
            let c = self.minv_damping[i];
            let stiff = k[0] * x[0] + k[1] * x[1] + k[2] * x[2];
            let damp = c[0] * x[3] + c[1] * x[4] + c[2] * x[5];
            a[i] = aero3[i] - stiff - damp - self.minv_hinge[i] * m;
        }
        a
    }

    /// The state derivative with the region taken from the state (fixed-step integrators).
    pub fn derivative(&self, x: &[T; 6]) -> [T; 6] {
        let a = self.acceleration_in_region(x, self.hinge.region_of(x[2]));
        [x[3], x[4], x[5], a[0], a[1], a[2]]
    }

    /// The state derivative with the region held fixed (event-locating integrators).
    pub fn derivative_in_region(&self, x: &[T; 6], region: Region) -> [T; 6] {
        let a = self.acceleration_in_region(x, region);
        [x[3], x[4], x[5], a[0], a[1], a[2]]
    }
}

#[cfg(test)]
mod tests {
    /// Agreement of the exact Gauss rule and the cubic forms with a 200 x 200 midpoint sum.
    const CUBIC_QUADRATURE_RTOL: f64 = 1e-11;
    use super::*;
    use crate::config::WingConfig;
    use proptest::prelude::*;

    /// int_0^s int_a^b f(x, y) dx dy by composite Simpson on n and 2n intervals each way,
    /// Richardson-extrapolated (Simpson's h^4 error term removed).
    fn fine2(a: f64, b: f64, s: f64, n: usize, f: impl Fn(f64, f64) -> f64) -> f64 {
        let coarse = simpson2(a, b, s, n, &f);
        let fine = simpson2(a, b, s, 2 * n, &f);
        (16.0 * fine - coarse) / 15.0
    }

    /// int_0^s int_a^b f(x, y) dx dy by composite Simpson with n intervals each way.
    fn simpson2(a: f64, b: f64, s: f64, n: usize, f: impl Fn(f64, f64) -> f64) -> f64 {
        let w = |k: usize| {
            if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            }
        };
        let (hx, hy) = ((b - a) / n as f64, s / n as f64);
        let mut sum = 0.0;
        for i in 0..=n {
            for j in 0..=n {
                sum += w(i) * w(j) * f(a + i as f64 * hx, j as f64 * hy);
            }
        }
        sum * hx * hy / 9.0
    }

    fn third_order_model() -> Model {
        let mut cfg = WingConfig::default();
        cfg.aero.order = 3;
        Model::from_config(&cfg.spec().unwrap())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(6))]
        #[test]
        fn gauss_rule_and_cubic_forms_equal_fine_quadrature_of_the_cubic_pressure(
            x in proptest::array::uniform6(-1.0f64..1.0)
        ) {
            let m = third_order_model();
            let u = 2000.0;
            let c = RhsCoefficients::from_model(&m, u).unwrap();
            let x = [x[0] * 0.01, x[1] * 0.02, x[2] * 0.1, x[3], x[4] * 2.0, x[5] * 20.0];
            // Generalised force by the Gauss rule and by the cubic forms the integrators
            // evaluate: A times the block's acceleration.
            let gauss = m.inertia * nalgebra::Vector3::from(c.cubic_aero_acceleration_by_quadrature(&x));
            let forms = m.inertia * nalgebra::Vector3::from(c.cubic_aero_acceleration(&x));
            let g = &m.aero_geometry;
            let (xf, xh, s, ch) = (g.flexural_axis_m, g.hinge_m, g.semi_span_m, g.chord_m);
            // Each region with its own law: the integrand jumps at the hinge line.
            let w = |ctrl: f64, px: f64, py: f64| {
                u * (x[1] + ctrl * x[2]) + py * x[3] + (px - xf) * x[4] + ctrl * (px - xh) * x[5]
            };
            let c3 = m.flow.cubic_pressure_coefficient(u).unwrap();
            let phi = |i: usize, ctrl: f64, px: f64, py: f64| match i { 0 => py, 1 => px - xf, _ => ctrl * (px - xh) };
            for i in 0..3 {
                let brute = -c3 * (fine2(0.0, xh, s, 200, |px, py| phi(i, 0.0, px, py) * w(0.0, px, py).powi(3))
                    + fine2(xh, ch, s, 200, |px, py| phi(i, 1.0, px, py) * w(1.0, px, py).powi(3)));
                let scale = brute.abs().max(1e-300);
                // The brute sum of 40 000 terms carries its own rounding: 1.3e-12 relative
                // was seen in the optimised (bench) build, so 1e-11; an error in the forms
                // would be many orders larger.
                let tol = CUBIC_QUADRATURE_RTOL * scale;
                prop_assert!((gauss[i] - brute).abs() <= tol, "component {}: gauss {} brute {}", i, gauss[i], brute);
                prop_assert!((forms[i] - brute).abs() <= tol, "component {}: cubic forms {} brute {}", i, forms[i], brute);
            }
        }
    }

    #[test]
    fn cubic_aero_force_of_a_static_rotation_is_the_linear_one_scaled_by_the_piston_series() {
        // A static pitch (or control rotation) gives a uniform downwash w = U x on the
        // surface it turns, so dp = 2 rho a lambda w (1 + (c3 / (2 rho a lambda)) w^2): the
        // cubic generalised force is the linear one (from Kt, assembled by another path)
        // times c3 U^2 x^2 / (2 rho a lambda), component by component, with the same sign.
        let m = third_order_model();
        let u = 2000.0;
        let c = RhsCoefficients::from_model(&m, u).unwrap();
        let (q_lin, c3) =
            (m.flow.linear_pressure_coefficient(u).unwrap(), m.flow.cubic_pressure_coefficient(u).unwrap());
        for (dof, angle) in [(1, 0.01), (2, 0.02), (2, -0.03)] {
            let mut x = [0.0; 6];
            x[dof] = angle;
            let cubic = m.inertia * nalgebra::Vector3::from(c.cubic_aero_acceleration(&x));
            let linear = -(m.aero_stiffness_shape * nalgebra::Vector3::new(x[0], x[1], x[2])) * (q_lin * u);
            let scale = c3 * u * u * angle * angle / q_lin;
            for i in 0..3 {
                let expected = linear[i] * scale;
                assert!(
                    (cubic[i] - expected).abs() <= 1e-9 * linear.norm() * scale,
                    "dof {dof}, component {i}: {} vs {expected}",
                    cubic[i]
                );
            }
            assert!(linear.norm() > 0.0);
        }
    }

    #[test]
    fn hinge_laws_have_the_specified_shapes() {
        let k = 100.0;
        let d = 0.01;
        let law = |kind, inner| HingeLaw {
            kind,
            delta_rad: d,
            linear_n_m_rad: 0.0,
            outer_n_m_rad: 2.0 * k,
            inner_n_m_rad: inner,
            cubic_n_m_rad3: 0.0,
        };
        let std = law(HingeLawKind::FreeplayStandard, 0.0);
        assert_eq!(std.moment(0.005), 0.0);
        assert!((std.moment(0.03) - 2.0 * k * 0.02).abs() < 1e-12);
        assert!((std.moment(-0.03) + 2.0 * k * 0.02).abs() < 1e-12);
        let printed = law(HingeLawKind::FreeplayAsPrinted, 0.0);
        assert!((printed.moment(0.03) - 2.0 * k * 0.04).abs() < 1e-12);
        assert!((printed.moment_in_region(d, 1) - 4.0 * k * d).abs() < 1e-12, "jump of 2 K_h delta at the kink");
        let bil = law(HingeLawKind::Bilinear, 2.0 * k);
        assert!((bil.moment(0.005) - 2.0 * k * 0.005).abs() < 1e-12);
        for b in [d, -d] {
            let gap = bil.moment_in_region(b, 0) - bil.moment_in_region(b, if b > 0.0 { 1 } else { -1 });
            assert!(gap.abs() < 1e-12, "bilinear is continuous");
        }
        let cfg = WingConfig {
            hinge: crate::config::HingeConfig {
                kind: crate::config::HingeKind::Cubic,
                cubic_stiffness_n_m_rad3: Some(5.0),
                cubic_sign: Some(crate::config::CubicSign::Softening),
                ..Default::default()
            },
            ..Default::default()
        };
        let m = Model::from_config(&cfg.spec().unwrap());
        let cubic = hinge_law(&m);
        let kb = m.stiffness[(2, 2)];
        assert!((cubic.moment(0.5) - (kb * 0.5 - 5.0 * 0.125)).abs() < 1e-9 * kb);
    }

    #[test]
    fn linear_hinge_block_reproduces_the_state_matrix() {
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let c = RhsCoefficients::from_model(&m, 2100.0).unwrap();
        let a = m.state_matrix(2100.0).unwrap();
        for j in 0..6 {
            let mut x = [0.0; 6];
            x[j] = 1.0;
            let d = c.derivative(&x);
            for i in 0..6 {
                assert!((d[i] - a[(i, j)]).abs() <= 1e-12 * a.abs().max(), "entry ({i}, {j})");
            }
        }
    }
}
