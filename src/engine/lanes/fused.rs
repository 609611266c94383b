//! The `fast-math` RK4 step of a vector block (`Arithmetic::Fused`): the lanes in
//! registers, and every multiply-add fused (one rounding). With first-order aero on
//! AVX-512 the step is written in the accelerations (`ScaledMatrices`): the stages' states
//! are never formed, and each stage waits only on the last stage's accelerations. With
//! third-order aero, and on AVX2, it takes the stages as the exact step does (so the two
//! sets agree to the bit there, and within rounding with first-order aero), and the
//! accelerations are one chain
//! of fused multiply-subtracts, `a3 - h m - K x - C v`, in that order (the exact step sums
//! the stiffness and damping terms first). The hinge laws are the exact step's, with masks
//! for the regions, but for the standard free-play law: `outer (beta - clamp(beta, -delta,
//! delta))`, the same value for any finite beta in fewer operations. The printed
//! free-play law is not here: its split steps stay exact.
//!
//! The step is written once (`fused_kernel!`) over a few vector primitives and expanded
//! for two instruction sets: `avx512` (one `zmm` register per quantity, `k` masks) and
//! `avx2` (two `ymm` registers per quantity, vector masks), for CPUs without AVX-512.
//! Every function is compiled with its set enabled (`#[target_feature]`), so the
//! primitives and intrinsics inline into each other; a `step` is only called after
//! `FusedSet::available` found its set.
//!
//! Twin of `shaders/model.wgsl` and `shaders/rk4.wgsl` (every copy of the physics:
//! `gpu::shaders::SHADER_TWINS`).

use super::model::LaneCoefficients;
use super::Lanes;

/// The first-order step's matrices and factors, scaled by the step size once per block
/// (in f64, from the block's f32 coefficients, each product rounded once to f32).
///
/// With first-order aero the accelerations are `a = -K q - C v - h m(beta)`, and RK4's
/// stage states are the step's start plus earlier accelerations: stage 2 is at (q + dt/2 v,
/// v + dt/2 a1), stage 3 at (q + dt/2 v + dt^2/4 a1, v + dt/2 a2), stage 4 at (q + dt v +
/// dt^2/2 a2, v + dt a3). So
/// - a2 = -(K q + C v + dt/2 K v) - dt/2 C a1 - h m2,
/// - a3 = -(K q + C v + dt/2 K v) - dt^2/4 K a1 - dt/2 C a2 - h m3,
/// - a4 = -(K q + C v + dt K v) - dt^2/2 K a2 - dt C a3 - h m4,
///
/// and the step ends at q + dt v + dt^2/6 (a1 + a2 + a3), v + dt/6 (a1 + 2 a2 + 2 a3 + a4).
#[repr(C, align(64))]
pub(super) struct ScaledMatrices {
    /// dt/2 C.
    half_c: [[Lanes; 3]; 3],
    /// dt^2/4 K.
    quarter_k: [[Lanes; 3]; 3],
    /// dt^2/2 K.
    half_full_k: [[Lanes; 3]; 3],
    /// dt C.
    full_c: [[Lanes; 3]; 3],
    /// h times the standard free-play law's outer stiffness: the acceleration per unit of
    /// beta's excess over the gap.
    h_outer: [Lanes; 3],
    /// dt^2/4, dt^2/2 and dt^2/6.
    half_squared: f32,
    half_full: f32,
    sixth_squared: f32,
}

impl ScaledMatrices {
    pub(super) fn new(c: &LaneCoefficients, dt_s: f64) -> Self {
        let scaled = |m: &[[Lanes; 3]; 3], f: f64| m.map(|row| row.map(|v| v.map(|x| (f64::from(x) * f) as f32)));
        let half = dt_s / 2.0;
        ScaledMatrices {
            half_c: scaled(&c.c, half),
            quarter_k: scaled(&c.k, half * half),
            half_full_k: scaled(&c.k, dt_s * half),
            full_c: scaled(&c.c, dt_s),
            h_outer: c.h.map(|h| std::array::from_fn(|l| (f64::from(h[l]) * f64::from(c.outer[l])) as f32)),
            half_squared: (half * half) as f32,
            half_full: (dt_s * half) as f32,
            sixth_squared: (dt_s * dt_s / 6.0) as f32,
        }
    }
}

/// The first-order step written in its accelerations (`ScaledMatrices`), over the same
/// primitives as `fused_kernel!` and compiled with `$features`. Expanded for AVX-512 only:
/// with AVX2's two registers per quantity (16 `ymm` in all) its live values spilled, and
/// it ran 0.70x the stage form there (docs/performance-log.md).
macro_rules! first_order_kernel {
    ($features:literal) => {
        /// One row of `K x`: `k` the row (three entries, each a row of lanes).
        #[target_feature(enable = $features)]
        #[inline]
        fn row(k: &[Lanes; 3], x: [Z; 3]) -> Z {
            fmadd(ld(&k[2]), x[2], fmadd(ld(&k[1]), x[1], mul(ld(&k[0]), x[0])))
        }

        /// `acc - K a` for one row `k` of a scaled matrix (`ScaledMatrices`), one fused chain.
        #[target_feature(enable = $features)]
        #[inline]
        fn minus_row(acc: Z, k: &[Lanes; 3], a: &[Z; 3]) -> Z {
            fnmadd(ld(&k[2]), a[2], fnmadd(ld(&k[1]), a[1], fnmadd(ld(&k[0]), a[0], acc)))
        }

        /// `-base - K a` for one row `k`, one fused chain.
        #[target_feature(enable = $features)]
        #[inline]
        fn negated_row(base: Z, k: &[Lanes; 3], a: &[Z; 3]) -> Z {
            fnmadd(ld(&k[2]), a[2], fnmadd(ld(&k[1]), a[1], fnmsub(ld(&k[0]), a[0], base)))
        }

        /// What the first-order step multiplies by its hinge row (`h`, or `h outer` for the
        /// standard free-play law): the moment, or for that law beta's excess over the gap
        /// (one multiply fewer on each stage's path).
        #[target_feature(enable = $features)]
        #[inline]
        fn hinge_factor<const KIND: u32>(c: &LaneCoefficients, b: Z) -> Z {
            if KIND == hinge_code::FREEPLAY_STANDARD {
                gap_excess(c, b)
            } else {
                moment::<KIND>(c, b)
            }
        }

        /// One RK4 step of every lane of law `KIND` with first-order aero, written in the
        /// accelerations (`ScaledMatrices`): each stage's state is the step's start plus
        /// the earlier accelerations, so a stage waits only on the last one's
        /// accelerations (three fused operations per row), not on a stage state and a
        /// whole derivative. Each chain takes the terms that are ready first: those of the
        /// older accelerations, then the hinge's, then the last stage's. The same RK4 step,
        /// rounded otherwise. (`SITE` as for `step`: one caller each, so that it inlines.)
        #[target_feature(enable = $features)]
        #[inline]
        fn first_order_step<const KIND: u32, const SITE: u8>(
            c: &LaneCoefficients,
            s: &ScaledMatrices,
            x: &LaneState,
            dt: f32,
        ) -> LaneState {
            let q = [ld(&x[0]), ld(&x[1]), ld(&x[2])];
            let v = [ld(&x[3]), ld(&x[4]), ld(&x[5])];
            let (half, full) = (set1(dt * 0.5), set1(dt));
            // Row i of K q + C v, and of K v.
            let kqcv: [Z; 3] = std::array::from_fn(|i| add(row(&c.k[i], q), row(&c.c[i], v)));
            let kv: [Z; 3] = std::array::from_fn(|i| row(&c.k[i], v));
            let h = |i: usize| ld(if KIND == hinge_code::FREEPLAY_STANDARD { &s.h_outer[i] } else { &c.h[i] });
            let moment = |b: Z| hinge_factor::<KIND>(c, b);
            // Stage 1 at x; stage 2 at (q + dt/2 v, v + dt/2 a1).
            let m1 = moment(q[2]);
            let a1: [Z; 3] = std::array::from_fn(|i| fnmsub(h(i), m1, kqcv[i]));
            let kqcv2: [Z; 3] = std::array::from_fn(|i| fmadd(half, kv[i], kqcv[i]));
            let m2 = moment(fmadd(half, v[2], q[2]));
            let a2: [Z; 3] = std::array::from_fn(|i| minus_row(fnmsub(h(i), m2, kqcv2[i]), &s.half_c[i], &a1));
            // Stage 3 at (q + dt/2 v + dt^2/4 a1, v + dt/2 a2).
            let m3 = moment(fmadd(set1(s.half_squared), a1[2], fmadd(half, v[2], q[2])));
            let a3: [Z; 3] = std::array::from_fn(|i| {
                let acc = fnmadd(h(i), m3, negated_row(kqcv2[i], &s.quarter_k[i], &a1));
                minus_row(acc, &s.half_c[i], &a2)
            });
            // Stage 4 at (q + dt v + dt^2/2 a2, v + dt a3).
            let kqcv4: [Z; 3] = std::array::from_fn(|i| fmadd(full, kv[i], kqcv[i]));
            let m4 = moment(fmadd(set1(s.half_full), a2[2], fmadd(full, v[2], q[2])));
            let a4: [Z; 3] = std::array::from_fn(|i| {
                let acc = fnmadd(h(i), m4, negated_row(kqcv4[i], &s.half_full_k[i], &a2));
                minus_row(acc, &s.full_c[i], &a3)
            });
            // q + dt v + dt^2/6 (a1 + a2 + a3), and v + dt/6 (a1 + 2 (a2 + a3) + a4).
            let (two, sixth, sixth_squared) = (set1(2.0), set1(dt / 6.0), set1(s.sixth_squared));
            let qn = |i: usize| st(fmadd(sixth_squared, add(add(a1[i], a2[i]), a3[i]), fmadd(full, v[i], q[i])));
            let vn = |i: usize| st(fmadd(sixth, add(fmadd(two, add(a2[i], a3[i]), a1[i]), a4[i]), v[i]));
            [qn(0), qn(1), qn(2), vn(0), vn(1), vn(2)]
        }
    };
}

/// The step's functions over the primitives `Z` (16 lanes), `M` (a mask of them), `ld`,
/// `st`, `zero`, `set1`, `add`, `sub`, `mul`, `min`, `max` (x86's: the second operand where
/// either is NaN), `fmadd` (a b + c), `fnmadd` (c - a b), `fnmsub` (-a b - c), `lt`,
/// `or`, `blend` (`b` where the mask is set, else `a`) and `maskz` (`v` where set, else 0),
/// each compiled with `$features`. `$first_order` is `accelerations` (first-order aero by
/// `first_order_kernel!`'s step, which the module expands too) or `stages` (every step in
/// stages).
macro_rules! fused_kernel {
    (@first_order accelerations, $c:ident, $s:ident, $x:ident, $dt:ident) => {
        if !O3 {
            return first_order_step::<KIND, SITE>($c, $s, $x, $dt);
        }
    };
    (@first_order stages, $c:ident, $s:ident, $x:ident, $dt:ident) => {
        let _ = $s;
    };
    ($features:literal, $first_order:ident) => {
        /// `HingeLaw::moment` of each lane for law `KIND`: the standard free-play law as a
        /// clamp; the bilinear law's region by masks, each region's formula computed and
        /// blended.
        #[target_feature(enable = $features)]
        #[inline]
        fn moment<const KIND: u32>(c: &LaneCoefficients, b: Z) -> Z {
            let d = ld(&c.delta);
            let minus_d = sub(zero(), d);
            match const { HingeLawKind::from_code(KIND) } {
                // outer (b - clamp(b, -d, d)): b - d above the gap, b + d below it, and
                // b - b = 0 inside, each the exact law's value for any finite beta, in
                // five operations (the negated gap included) instead of the regions' eight.
                HingeLawKind::FreeplayStandard => mul(ld(&c.outer), gap_excess(c, b)),
                // The printed law is marched exactly (`march::march_on`), never fused; its
                // value here is the scalar law's, for completeness.
                HingeLawKind::FreeplayAsPrinted => {
                    let (above, below) = (lt(d, b), lt(b, minus_d));
                    let sd = blend(above, maskz(below, minus_d), d);
                    blend(or(above, below), zero(), mul(ld(&c.outer), add(b, sd)))
                }
                HingeLawKind::Bilinear => {
                    let (above, below) = (lt(d, b), lt(b, minus_d));
                    // s d: d above the gap, -d below it, 0 inside.
                    let sd = blend(above, maskz(below, minus_d), d);
                    let outside = or(above, below);
                    let (outer, inner) = (ld(&c.outer), ld(&c.inner));
                    let v = fmadd(sd, sub(inner, outer), mul(outer, b));
                    blend(outside, mul(inner, b), v)
                }
                HingeLawKind::Cubic => {
                    let cubic_b2 = mul(mul(ld(&c.cubic), b), b);
                    fmadd(cubic_b2, b, mul(ld(&c.linear), b))
                }
                HingeLawKind::Linear => mul(ld(&c.linear), b),
            }
        }

        /// beta's excess over the free-play gap, `b - clamp(b, -delta, delta)`.
        #[target_feature(enable = $features)]
        #[inline]
        fn gap_excess(c: &LaneCoefficients, b: Z) -> Z {
            let d = ld(&c.delta);
            sub(b, min(max(b, sub(zero(), d)), d))
        }

        /// `moment` of the lanes `b` in memory (for the tests).
        #[cfg(test)]
        #[target_feature(enable = $features)]
        pub(in crate::engine::lanes) fn moment_of<const KIND: u32>(c: &LaneCoefficients, b: &Lanes) -> Lanes {
            st(moment::<KIND>(c, ld(b)))
        }

        /// Row `i` of the accelerations: `a3 - h m - K x - C v`, one fused chain.
        #[target_feature(enable = $features)]
        #[inline]
        fn acceleration(c: &LaneCoefficients, x: &[Z; 6], m: Z, a3: Z, i: usize) -> Z {
            let (k, d) = (&c.k[i], &c.c[i]);
            let mut acc = fnmadd(ld(&c.h[i]), m, a3);
            acc = fnmadd(ld(&k[0]), x[0], acc);
            acc = fnmadd(ld(&k[1]), x[1], acc);
            acc = fnmadd(ld(&k[2]), x[2], acc);
            acc = fnmadd(ld(&d[0]), x[3], acc);
            acc = fnmadd(ld(&d[1]), x[4], acc);
            fnmadd(ld(&d[2]), x[5], acc)
        }

        /// The c0, c1 monomials of one region, indexed as `lanes::monomials` indexes them.
        #[target_feature(enable = $features)]
        #[inline]
        fn monomials(c0: Z, c1: Z) -> [Z; 9] {
            let (c00, c01, c11) = (mul(c0, c0), mul(c0, c1), mul(c1, c1));
            let m = |a: Z, b: Z| mul(a, b);
            [c0, c1, c00, c01, c11, m(c00, c0), m(c00, c1), m(c01, c1), m(c11, c1)]
        }

        /// Row `i` of the third-order aero's cubic forms (`lanes::cubic_row`'s terms, fused).
        #[target_feature(enable = $features)]
        #[inline]
        fn cubic_row(c: &LaneCoefficients, c2: Z, wing: &[Z; 9], surface: &[Z; 9], i: usize) -> Z {
            let zero = zero();
            let (mut p0, mut p1, mut p2) = (zero, zero, zero);
            for (m, v) in [(&c.moments[0], wing), (&c.moments[1], surface)] {
                p0 = fmadd(ld(&m[0][i]), v[5], p0);
                p0 = fmadd(ld(&m[1][i]), v[6], p0);
                p0 = fmadd(ld(&m[3][i]), v[7], p0);
                p0 = fmadd(ld(&m[6][i]), v[8], p0);
                p1 = fmadd(ld(&m[2][i]), v[2], p1);
                p1 = fmadd(ld(&m[4][i]), v[3], p1);
                p1 = fmadd(ld(&m[7][i]), v[4], p1);
                p2 = fmadd(ld(&m[5][i]), v[0], p2);
                p2 = fmadd(ld(&m[8][i]), v[1], p2);
            }
            let q2 = fmadd(ld(&c.c2_cubed[i]), c2, p2);
            fmadd(q2, mul(c2, c2), fmadd(p1, c2, p0))
        }

        /// The third-order aero's accelerations (zeros unless `O3`).
        #[target_feature(enable = $features)]
        #[inline]
        fn cubic_aero<const O3: bool>(c: &LaneCoefficients, x: &[Z; 6]) -> [Z; 3] {
            if !O3 {
                return [zero(); 3];
            }
            let u = ld(&c.airspeed);
            let wing = monomials(fmadd(ld(&c.offset[0]), x[4], mul(u, x[1])), x[4]);
            let surface = monomials(fmadd(ld(&c.offset[1]), x[4], mul(u, add(x[1], x[2]))), add(x[4], x[5]));
            [
                cubic_row(c, x[3], &wing, &surface, 0),
                cubic_row(c, x[3], &wing, &surface, 1),
                cubic_row(c, x[3], &wing, &surface, 2),
            ]
        }

        /// The derivative of each lane (law `KIND`).
        #[target_feature(enable = $features)]
        #[inline]
        fn derivative<const KIND: u32, const O3: bool>(c: &LaneCoefficients, x: &[Z; 6]) -> [Z; 6] {
            let m = moment::<KIND>(c, x[2]);
            let a3 = cubic_aero::<O3>(c, x);
            [
                x[3],
                x[4],
                x[5],
                acceleration(c, x, m, a3[0], 0),
                acceleration(c, x, m, a3[1], 1),
                acceleration(c, x, m, a3[2], 2),
            ]
        }

        /// `x + h k`, fused, for the whole state.
        #[target_feature(enable = $features)]
        #[inline]
        fn stage(x: &[Z; 6], h: Z, k: &[Z; 6]) -> [Z; 6] {
            let a = |i: usize| fmadd(h, k[i], x[i]);
            [a(0), a(1), a(2), a(3), a(4), a(5)]
        }

        /// One RK4 step of every lane of law `KIND` (not the printed free-play law).
        /// `SITE` tells the march's two callers apart (the state's step, the Lyapunov
        /// shadow's): each is then a function with one caller, which the compiler inlines
        /// whatever its size, so the state stays in registers between the step and the
        /// reducer. (One function with two callers stayed out of line: about 5 % slower,
        /// inside this machine's noise; docs/performance-log.md.)
        #[target_feature(enable = $features)]
        #[inline]
        pub(in crate::engine::lanes) fn step<const KIND: u32, const O3: bool, const SITE: u8>(
            c: &LaneCoefficients,
            s: &ScaledMatrices,
            x: &LaneState,
            dt: f32,
        ) -> LaneState {
            fused_kernel!(@first_order $first_order, c, s, x, dt);
            let x = [ld(&x[0]), ld(&x[1]), ld(&x[2]), ld(&x[3]), ld(&x[4]), ld(&x[5])];
            let (half, full) = (set1(dt * 0.5), set1(dt));
            let k1 = derivative::<KIND, O3>(c, &x);
            let k2 = derivative::<KIND, O3>(c, &stage(&x, half, &k1));
            let k3 = derivative::<KIND, O3>(c, &stage(&x, half, &k2));
            let k4 = derivative::<KIND, O3>(c, &stage(&x, full, &k3));
            let (two, sixth) = (set1(2.0), set1(dt / 6.0));
            let r = |i: usize| {
                let s = add(fmadd(two, add(k2[i], k3[i]), k1[i]), k4[i]);
                st(fmadd(sixth, s, x[i]))
            };
            [r(0), r(1), r(2), r(3), r(4), r(5)]
        }
    };
}

/// AVX-512: a quantity's 16 lanes in one `zmm` register.
#[cfg(target_arch = "x86_64")]
pub(super) mod avx512 {
    use std::arch::x86_64::*;

    use super::super::model::LaneCoefficients;
    use super::super::{LaneState, Lanes};
    use super::ScaledMatrices;
    use crate::model::rhs::{hinge_code, HingeLawKind};

    type Z = __m512;
    type M = __mmask16;

    /// The lanes of a quantity in a register.
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    #[inline]
    fn ld(v: &Lanes) -> Z {
        // SAFETY: `v` holds 16 f32 (an unaligned load).
        unsafe { _mm512_loadu_ps(v.as_ptr()) }
    }

    /// A register's lanes in memory.
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    #[inline]
    fn st(v: Z) -> Lanes {
        let mut out = [0.0; 16];
        // SAFETY: `out` holds 16 f32 (an unaligned store).
        unsafe { _mm512_storeu_ps(out.as_mut_ptr(), v) };
        out
    }

    macro_rules! primitives {
        ($($name:ident($($a:ident: $t:ty),*) -> $r:ty = $e:expr;)*) => {$(
            #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
            #[inline]
            fn $name($($a: $t),*) -> $r {
                $e
            }
        )*};
    }

    primitives! {
        zero() -> Z = _mm512_setzero_ps();
        set1(v: f32) -> Z = _mm512_set1_ps(v);
        add(a: Z, b: Z) -> Z = _mm512_add_ps(a, b);
        sub(a: Z, b: Z) -> Z = _mm512_sub_ps(a, b);
        mul(a: Z, b: Z) -> Z = _mm512_mul_ps(a, b);
        min(a: Z, b: Z) -> Z = _mm512_min_ps(a, b);
        max(a: Z, b: Z) -> Z = _mm512_max_ps(a, b);
        fmadd(a: Z, b: Z, c: Z) -> Z = _mm512_fmadd_ps(a, b, c);
        fnmadd(a: Z, b: Z, c: Z) -> Z = _mm512_fnmadd_ps(a, b, c);
        fnmsub(a: Z, b: Z, c: Z) -> Z = _mm512_fnmsub_ps(a, b, c);
        lt(a: Z, b: Z) -> M = _mm512_cmplt_ps_mask(a, b);
        or(a: M, b: M) -> M = a | b;
        blend(m: M, a: Z, b: Z) -> Z = _mm512_mask_blend_ps(m, a, b);
        maskz(m: M, v: Z) -> Z = _mm512_maskz_mov_ps(m, v);
    }

    fused_kernel!("avx512f,avx512vl,avx2,fma", accelerations);
    first_order_kernel!("avx512f,avx512vl,avx2,fma");

    /// `LaneTests::diverging` (`diverges` in each lane): the state's sum, in the same order,
    /// not finite, or |beta| above `bound`.
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    #[inline]
    pub(in crate::engine::lanes) fn diverging_bits(x: &LaneState, bound: f32) -> u16 {
        let sum = add(add(add(add(add(ld(&x[0]), ld(&x[1])), ld(&x[2])), ld(&x[3])), ld(&x[4])), ld(&x[5]));
        let not_finite = _mm512_cmp_ps_mask::<_CMP_NLT_UQ>(_mm512_abs_ps(sum), set1(f32::INFINITY));
        not_finite | _mm512_cmp_ps_mask::<_CMP_GT_OQ>(_mm512_abs_ps(ld(&x[2])), set1(bound))
    }

    /// `LaneTests::turning` (`turns` in each lane): beta_dot from above 0 to at most 0, or
    /// from below 0 to at least 0.
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    #[inline]
    pub(in crate::engine::lanes) fn turning_bits(v0: &Lanes, v1: &Lanes) -> u16 {
        let (a, b, z) = (ld(v0), ld(v1), zero());
        let down = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, z) & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(b, z);
        let up = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, z) & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(b, z);
        down | up
    }

    /// `LaneTests::crossing` (`crosses` in each lane): `b0 < level <= b1`.
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    #[inline]
    pub(in crate::engine::lanes) fn crossing_bits(level: &Lanes, b0: &Lanes, b1: &Lanes) -> u16 {
        let level = ld(level);
        _mm512_cmp_ps_mask::<_CMP_LT_OQ>(ld(b0), level) & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(ld(b1), level)
    }
}

/// AVX2 with FMA: a quantity's 16 lanes in two `ymm` registers, masks as vectors.
#[cfg(target_arch = "x86_64")]
pub(super) mod avx2 {
    use std::arch::x86_64::*;

    use super::super::model::LaneCoefficients;
    use super::super::{LaneState, Lanes};
    use super::ScaledMatrices;
    use crate::model::rhs::HingeLawKind;

    type Z = [__m256; 2];
    type M = [__m256; 2];

    /// The lanes of a quantity in two registers.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn ld(v: &Lanes) -> Z {
        // SAFETY: `v` holds 16 f32: two unaligned loads of 8.
        unsafe { [_mm256_loadu_ps(v.as_ptr()), _mm256_loadu_ps(v.as_ptr().add(8))] }
    }

    /// Two registers' lanes in memory.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn st(v: Z) -> Lanes {
        let mut out = [0.0; 16];
        // SAFETY: `out` holds 16 f32: two unaligned stores of 8.
        unsafe {
            _mm256_storeu_ps(out.as_mut_ptr(), v[0]);
            _mm256_storeu_ps(out.as_mut_ptr().add(8), v[1]);
        }
        out
    }

    macro_rules! primitives {
        ($($name:ident($($a:ident: $t:ty),*) = $e:expr;)*) => {$(
            #[target_feature(enable = "avx2,fma")]
            #[inline]
            fn $name($($a: $t),*) -> Z {
                [
                    {
                        $(let $a = pick($a, 0);)*
                        $e
                    },
                    {
                        $(let $a = pick($a, 1);)*
                        $e
                    },
                ]
            }
        )*};
    }

    /// Half `h` of a pair (the halves of the primitives' arguments; `f32` stays as it is).
    trait Half {
        type Out;
        fn half(self, h: usize) -> Self::Out;
    }
    impl Half for Z {
        type Out = __m256;
        #[inline(always)]
        fn half(self, h: usize) -> __m256 {
            self[h]
        }
    }
    impl Half for f32 {
        type Out = f32;
        #[inline(always)]
        fn half(self, _: usize) -> f32 {
            self
        }
    }
    #[inline(always)]
    fn pick<T: Half>(v: T, h: usize) -> T::Out {
        v.half(h)
    }

    primitives! {
        set1(v: f32) = _mm256_set1_ps(v);
        add(a: Z, b: Z) = _mm256_add_ps(a, b);
        sub(a: Z, b: Z) = _mm256_sub_ps(a, b);
        mul(a: Z, b: Z) = _mm256_mul_ps(a, b);
        min(a: Z, b: Z) = _mm256_min_ps(a, b);
        max(a: Z, b: Z) = _mm256_max_ps(a, b);
        fmadd(a: Z, b: Z, c: Z) = _mm256_fmadd_ps(a, b, c);
        fnmadd(a: Z, b: Z, c: Z) = _mm256_fnmadd_ps(a, b, c);
        lt(a: Z, b: Z) = _mm256_cmp_ps::<_CMP_LT_OQ>(a, b);
        or(a: M, b: M) = _mm256_or_ps(a, b);
        blend(m: M, a: Z, b: Z) = _mm256_blendv_ps(a, b, m);
        maskz(m: M, v: Z) = _mm256_and_ps(m, v);
    }

    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn zero() -> Z {
        [_mm256_setzero_ps(); 2]
    }

    fused_kernel!("avx2,fma", stages);
}
