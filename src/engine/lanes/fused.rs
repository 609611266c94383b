//! The `fast-math` RK4 step of a vector block (`Arithmetic::Fused`) on AVX-512: the lanes
//! in one register per quantity, and every multiply-add fused (one rounding). The
//! accelerations are one chain of fused multiply-subtracts, `a3 - h m - K x - C v`, in
//! that order (the exact step sums the stiffness and damping terms first). The hinge laws
//! are the exact step's, with masks for the regions. The printed free-play law is not
//! here: its split steps stay exact.
//!
//! Every function is compiled with AVX-512 and FMA enabled (`#[target_feature]`), so the
//! intrinsics inline into each other; `step` is only called after `fused_instruction_set`
//! found them.

use std::arch::x86_64::*;

use super::{LaneCoefficients, LaneState, Lanes};
use crate::model::rhs::hinge_code;

type Z = __m512;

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

/// `HingeLaw::moment` of each lane for law `KIND`: the region by masks, each region's
/// formula computed and blended.
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
#[inline]
fn moment<const KIND: u32>(c: &LaneCoefficients, b: Z) -> Z {
    let d = ld(&c.delta);
    let zero = _mm512_setzero_ps();
    let above = _mm512_cmplt_ps_mask(d, b);
    let below = _mm512_cmplt_ps_mask(b, _mm512_sub_ps(zero, d));
    // s d: d above the gap, -d below it, 0 inside.
    let sd = _mm512_mask_blend_ps(above, _mm512_maskz_mov_ps(below, _mm512_sub_ps(zero, d)), d);
    let outside = above | below;
    match KIND {
        hinge_code::FREEPLAY_STANDARD => {
            _mm512_maskz_mov_ps(outside, _mm512_mul_ps(ld(&c.outer), _mm512_sub_ps(b, sd)))
        }
        hinge_code::BILINEAR => {
            let (outer, inner) = (ld(&c.outer), ld(&c.inner));
            let v = _mm512_fmadd_ps(sd, _mm512_sub_ps(inner, outer), _mm512_mul_ps(outer, b));
            _mm512_mask_blend_ps(outside, _mm512_mul_ps(inner, b), v)
        }
        hinge_code::CUBIC => {
            let cubic_b2 = _mm512_mul_ps(_mm512_mul_ps(ld(&c.cubic), b), b);
            _mm512_fmadd_ps(cubic_b2, b, _mm512_mul_ps(ld(&c.linear), b))
        }
        _ => _mm512_mul_ps(ld(&c.linear), b),
    }
}

/// Row `i` of the accelerations: `a3 - h m - K x - C v`, one fused chain.
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
#[inline]
fn acceleration(c: &LaneCoefficients, x: &[Z; 6], m: Z, a3: Z, i: usize) -> Z {
    let (k, d) = (&c.k[i], &c.c[i]);
    let mut acc = _mm512_fnmadd_ps(ld(&c.h[i]), m, a3);
    acc = _mm512_fnmadd_ps(ld(&k[0]), x[0], acc);
    acc = _mm512_fnmadd_ps(ld(&k[1]), x[1], acc);
    acc = _mm512_fnmadd_ps(ld(&k[2]), x[2], acc);
    acc = _mm512_fnmadd_ps(ld(&d[0]), x[3], acc);
    acc = _mm512_fnmadd_ps(ld(&d[1]), x[4], acc);
    _mm512_fnmadd_ps(ld(&d[2]), x[5], acc)
}

/// The c0, c1 monomials of one region, indexed as `lanes::monomials` indexes them.
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
#[inline]
fn monomials(c0: Z, c1: Z) -> [Z; 9] {
    let (c00, c01, c11) = (_mm512_mul_ps(c0, c0), _mm512_mul_ps(c0, c1), _mm512_mul_ps(c1, c1));
    let m = _mm512_mul_ps;
    [c0, c1, c00, c01, c11, m(c00, c0), m(c00, c1), m(c01, c1), m(c11, c1)]
}

/// Row `i` of the third-order aero's cubic forms (`lanes::cubic_row`'s terms, fused).
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
#[inline]
fn cubic_row(c: &LaneCoefficients, c2: Z, wing: &[Z; 9], surface: &[Z; 9], i: usize) -> Z {
    let zero = _mm512_setzero_ps();
    let (mut p0, mut p1, mut p2) = (zero, zero, zero);
    for (m, v) in [(&c.moments[0], wing), (&c.moments[1], surface)] {
        p0 = _mm512_fmadd_ps(ld(&m[0][i]), v[5], p0);
        p0 = _mm512_fmadd_ps(ld(&m[1][i]), v[6], p0);
        p0 = _mm512_fmadd_ps(ld(&m[3][i]), v[7], p0);
        p0 = _mm512_fmadd_ps(ld(&m[6][i]), v[8], p0);
        p1 = _mm512_fmadd_ps(ld(&m[2][i]), v[2], p1);
        p1 = _mm512_fmadd_ps(ld(&m[4][i]), v[3], p1);
        p1 = _mm512_fmadd_ps(ld(&m[7][i]), v[4], p1);
        p2 = _mm512_fmadd_ps(ld(&m[5][i]), v[0], p2);
        p2 = _mm512_fmadd_ps(ld(&m[8][i]), v[1], p2);
    }
    let q2 = _mm512_fmadd_ps(ld(&c.c2_cubed[i]), c2, p2);
    _mm512_fmadd_ps(q2, _mm512_mul_ps(c2, c2), _mm512_fmadd_ps(p1, c2, p0))
}

/// The third-order aero's accelerations (zeros unless `O3`).
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
#[inline]
fn cubic_aero<const O3: bool>(c: &LaneCoefficients, x: &[Z; 6]) -> [Z; 3] {
    if !O3 {
        return [_mm512_setzero_ps(); 3];
    }
    let u = ld(&c.airspeed);
    let wing = monomials(_mm512_fmadd_ps(ld(&c.offset[0]), x[4], _mm512_mul_ps(u, x[1])), x[4]);
    let surface = monomials(
        _mm512_fmadd_ps(ld(&c.offset[1]), x[4], _mm512_mul_ps(u, _mm512_add_ps(x[1], x[2]))),
        _mm512_add_ps(x[4], x[5]),
    );
    [
        cubic_row(c, x[3], &wing, &surface, 0),
        cubic_row(c, x[3], &wing, &surface, 1),
        cubic_row(c, x[3], &wing, &surface, 2),
    ]
}

/// The derivative of each lane (law `KIND`).
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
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
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
#[inline]
fn stage(x: &[Z; 6], h: Z, k: &[Z; 6]) -> [Z; 6] {
    let a = |i: usize| _mm512_fmadd_ps(h, k[i], x[i]);
    [a(0), a(1), a(2), a(3), a(4), a(5)]
}

/// One RK4 step of every lane of law `KIND` (not the printed free-play law).
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
#[inline]
pub(super) fn step<const KIND: u32, const O3: bool>(c: &LaneCoefficients, x: &LaneState, dt: f32) -> LaneState {
    let x = [ld(&x[0]), ld(&x[1]), ld(&x[2]), ld(&x[3]), ld(&x[4]), ld(&x[5])];
    let (half, full) = (_mm512_set1_ps(dt * 0.5), _mm512_set1_ps(dt));
    let k1 = derivative::<KIND, O3>(c, &x);
    let k2 = derivative::<KIND, O3>(c, &stage(&x, half, &k1));
    let k3 = derivative::<KIND, O3>(c, &stage(&x, half, &k2));
    let k4 = derivative::<KIND, O3>(c, &stage(&x, full, &k3));
    let (two, sixth) = (_mm512_set1_ps(2.0), _mm512_set1_ps(dt / 6.0));
    let r = |i: usize| {
        let s = _mm512_add_ps(_mm512_fmadd_ps(two, _mm512_add_ps(k2[i], k3[i]), k1[i]), k4[i]);
        st(_mm512_fmadd_ps(sixth, s, x[i]))
    };
    [r(0), r(1), r(2), r(3), r(4), r(5)]
}
