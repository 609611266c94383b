//! The CPU engine's vectorised kernel: `LANES` instances marched together, structure of
//! arrays, each quantity a `[f32; LANES]` with the lanes innermost, so the compiler turns
//! every operation into one vector instruction.
//!
//! Each lane performs the scalar mirror's operations (`reference::rk4`, `Reducer::push`)
//! in the same order: Rust never contracts a multiply and an add into an FMA, nor
//! reassociates, so a vectorised lane rounds as the scalar code does and its results are
//! the mirror's to the bit (a test checks it). Per-lane control flow becomes a select:
//! the hinge region, divergence (a lane that diverges keeps its last state and stops
//! reducing while the others go on). The rare per-lane events, turning points and level
//! crossings, go to the scalar `Events` of that lane, the same code the mirror runs.
//!
//! Runtime dispatch: the exact march is compiled once for each vector path (`path`:
//! AVX-512, AVX2 with FMA, AVX and the baseline; `exact_march!`), and `march` runs the one
//! it is given: the engine's `VectorPath::chosen`, the widest this CPU has unless
//! `WINGSWEEP_CPU_PATH` caps it. A binary built with default flags therefore still gets the
//! wide vectors, and a machine with AVX-512 can run (and test) the narrower paths. (FMA is
//! enabled on the AVX2 and AVX-512 paths but never used by the exact march: there is no
//! contraction to use it.)
//!
//! The `fast-math` variant (`Arithmetic::Fused`, `backend = "cpu-fast"`) replaces the RK4
//! step by `fused::avx512::step` or `fused::avx2::step` (intrinsics, every multiply-add
//! fused; with first-order aero on AVX-512 written in the accelerations) in its own kernel,
//! `march_fused` or `march_fused_avx2`; the reduction is the same, its tests on AVX-512 as
//! that set's compares (`LaneTests`, the same bits). It is not the mirror to the bit.
//!
//! What runs here: both aero orders, every hinge law (the printed free-play law's split
//! step with masks, `printed_step`), with the Lyapunov shadow where asked (marched as
//! lanes too). Only traced instances go through the scalar mirror, one by one.

#[cfg(target_arch = "x86_64")]
mod fused;
mod path;

pub use path::{FusedSet, VectorPath, CPU_PATH_VAR};

use crate::analysis::lyapunov::Lyapunov;
use crate::analysis::{Accumulated, Events, PoincarePoints, RawSummary, ReducerOptions};
use crate::model::rhs::{hinge_code, RhsCoefficients, CUBIC_REGIONS, REGION_MONOMIALS};

/// Instances per vector block: 16 ran twice as fast as 8 on AVX-512, 32 spilled; on AVX2
/// (two `ymm` per quantity) 8 is not measured (docs/performance.md).
pub const LANES: usize = 16;

type Lanes = [f32; LANES];

/// A state of the lanes: `x[i][l]` is component `i` of lane `l`.
type LaneState = [Lanes; 6];

/// A quantity of every lane (`f` must inline: see `rows`).
#[inline(always)]
fn lanes(mut f: impl FnMut(usize) -> f32) -> Lanes {
    let mut out = [0.0; LANES];
    for (l, o) in out.iter_mut().enumerate() {
        *o = f(l);
    }
    out
}

/// `N` rows of lanes (`std::array::from_fn` is not inlined into the paths' marches, and a
/// call out of them runs the baseline code).
#[inline(always)]
fn rows<const N: usize>(mut f: impl FnMut(usize) -> Lanes) -> [Lanes; N] {
    let mut out = [[0.0; LANES]; N];
    for (i, o) in out.iter_mut().enumerate() {
        *o = f(i);
    }
    out
}

/// A value on a cache line of its own: every row of lanes in it (64 bytes) then sits on
/// one line, and a vector load or store of it is never split across two.
#[repr(C, align(64))]
struct Aligned<T>(T);

/// The coefficient blocks of a vector block's lanes, structure of arrays (each row of
/// lanes on one cache line: see `Aligned`).
#[repr(C, align(64))]
struct LaneCoefficients {
    /// `minv_stiffness[i][j]` of each lane.
    k: [[Lanes; 3]; 3],
    c: [[Lanes; 3]; 3],
    h: [Lanes; 3],
    delta: Lanes,
    linear: Lanes,
    outer: Lanes,
    inner: Lanes,
    cubic: Lanes,
    /// The third-order aero's cubic forms (`RhsCoefficients::cubic_aero_acceleration`):
    /// airspeed, each region's x0 - x_f and moments (region, monomial, row), the shared c2^3.
    airspeed: Lanes,
    offset: [Lanes; CUBIC_REGIONS],
    moments: [[[Lanes; 3]; REGION_MONOMIALS]; CUBIC_REGIONS],
    c2_cubed: [Lanes; 3],
}

impl LaneCoefficients {
    fn new(blocks: &[&RhsCoefficients<f32>; LANES]) -> Self {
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
fn moment<const KIND: u32>(c: &LaneCoefficients, beta: &Lanes) -> Lanes {
    lanes(|l| {
        let (b, d) = (beta[l], c.delta[l]);
        let (above, below) = (b > d, b < -d);
        let s = (i32::from(above) - i32::from(below)) as f32;
        let outside = above | below;
        match KIND {
            hinge_code::FREEPLAY_STANDARD => {
                let v = c.outer[l] * (b - s * d);
                if outside {
                    v
                } else {
                    0.0
                }
            }
            hinge_code::BILINEAR => {
                let v = c.outer[l] * b + s * (c.inner[l] - c.outer[l]) * d;
                if outside {
                    v
                } else {
                    c.inner[l] * b
                }
            }
            hinge_code::CUBIC => c.linear[l] * b + c.cubic[l] * b * b * b,
            _ => c.linear[l] * b,
        }
    })
}

/// Row `i` of `RhsCoefficients::acceleration_in_region` (first-order aero) in each lane,
/// for the hinge moments `m`.
#[inline(always)]
fn acceleration<const O3: bool>(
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
fn monomials(c0: Lanes, c1: Lanes) -> [Lanes; 9] {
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
fn cubic_row(c: &LaneCoefficients, x: &LaneState, wing: &[Lanes; 9], surface: &[Lanes; 9], i: usize) -> Lanes {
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
fn cubic_aero<const O3: bool>(c: &LaneCoefficients, x: &LaneState) -> [[Lanes; 3]; 1] {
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

/// `RhsCoefficients::derivative` of each lane. (One level of closure only, in `lanes`:
/// a closure left out of line runs the baseline code, not the vector clone's.)
#[inline(always)]
fn derivative<const KIND: u32, const O3: bool>(c: &LaneCoefficients, x: &LaneState) -> LaneState {
    let m = moment::<KIND>(c, &x[2]);
    let a3 = cubic_aero::<O3>(c, x);
    let a = |i: usize| acceleration::<O3>(c, x, &m, &a3, i);
    [x[3], x[4], x[5], a(0), a(1), a(2)]
}

/// `x + h k` in each lane.
#[inline(always)]
fn axpy(x: &Lanes, h: f32, k: &Lanes) -> Lanes {
    lanes(|l| x[l] + h * k[l])
}

/// `x + h k` for the whole state.
#[inline(always)]
fn stage(x: &LaneState, h: f32, k: &LaneState) -> LaneState {
    [
        axpy(&x[0], h, &k[0]),
        axpy(&x[1], h, &k[1]),
        axpy(&x[2], h, &k[2]),
        axpy(&x[3], h, &k[3]),
        axpy(&x[4], h, &k[4]),
        axpy(&x[5], h, &k[5]),
    ]
}

/// The RK4 combination of one component in each lane.
#[inline(always)]
fn combined(x: &Lanes, sixth: f32, k1: &Lanes, k2: &Lanes, k3: &Lanes, k4: &Lanes) -> Lanes {
    lanes(|l| x[l] + sixth * (k1[l] + 2.0 * (k2[l] + k3[l]) + k4[l]))
}

/// `rk4_step` of each lane.
#[inline(always)]
fn rk4<const KIND: u32, const O3: bool>(c: &LaneCoefficients, x: &LaneState, dt: f32) -> LaneState {
    let half = dt * 0.5;
    let sixth = dt / 6.0;
    let k1 = derivative::<KIND, O3>(c, x);
    let k2 = derivative::<KIND, O3>(c, &stage(x, half, &k1));
    let k3 = derivative::<KIND, O3>(c, &stage(x, half, &k2));
    let k4 = derivative::<KIND, O3>(c, &stage(x, dt, &k3));
    let r = |i: usize| combined(&x[i], sixth, &k1[i], &k2[i], &k3[i], &k4[i]);
    [r(0), r(1), r(2), r(3), r(4), r(5)]
}

/// `HingeLaw::moment_in_region` of the printed free-play law in each lane, the region's
/// sign `s` held (-1, 0 or 1).
#[inline(always)]
fn printed_moment_held(c: &LaneCoefficients, beta: &Lanes, s: &Lanes) -> Lanes {
    lanes(|l| {
        let v = c.outer[l] * (beta[l] + s[l] * c.delta[l]);
        if s[l] == 0.0 {
            0.0
        } else {
            v
        }
    })
}

/// `derivative_in_region` of the printed law, the region held in each lane.
#[inline(always)]
fn printed_derivative_held<const O3: bool>(c: &LaneCoefficients, x: &LaneState, s: &Lanes) -> LaneState {
    let m = printed_moment_held(c, &x[2], s);
    let a3 = cubic_aero::<O3>(c, x);
    let a = |i: usize| acceleration::<O3>(c, x, &m, &a3, i);
    [x[3], x[4], x[5], a(0), a(1), a(2)]
}

/// `x + h k` for the whole state, `h` per lane.
#[inline(always)]
fn stage_per_lane(x: &LaneState, h: &Lanes, k: &LaneState) -> LaneState {
    let a = |i: usize| lanes(|l| x[i][l] + h[l] * k[i][l]);
    [a(0), a(1), a(2), a(3), a(4), a(5)]
}

/// `rk4_step_in_region` of the printed law in each lane: step `h` and region `s` per lane.
#[inline(always)]
fn printed_rk4_held<const O3: bool>(c: &LaneCoefficients, x: &LaneState, h: &Lanes, s: &Lanes) -> LaneState {
    let half = lanes(|l| h[l] * 0.5);
    let sixth = lanes(|l| h[l] / 6.0);
    let k1 = printed_derivative_held::<O3>(c, x, s);
    let k2 = printed_derivative_held::<O3>(c, &stage_per_lane(x, &half, &k1), s);
    let k3 = printed_derivative_held::<O3>(c, &stage_per_lane(x, &half, &k2), s);
    let k4 = printed_derivative_held::<O3>(c, &stage_per_lane(x, h, &k3), s);
    let r = |i: usize| lanes(|l| x[i][l] + sixth[l] * (k1[i][l] + 2.0 * (k2[i][l] + k3[i][l]) + k4[i][l]));
    [r(0), r(1), r(2), r(3), r(4), r(5)]
}

/// The sign of `region_of` in each lane.
#[inline(always)]
fn region_sign(c: &LaneCoefficients, beta: &Lanes) -> Lanes {
    lanes(|l| (i32::from(beta[l] > c.delta[l]) - i32::from(beta[l] < -c.delta[l])) as f32)
}

/// The bits of `f` in every lane (bit `l` for lane `l`): every lane is tested (a
/// short-circuit scan is a chain of branches the compiler cannot turn into one vector
/// test; `Iterator::fold` was left out of line, in baseline code).
#[inline(always)]
fn lane_bits(f: impl Fn(usize) -> bool) -> LaneBits {
    let mut bits: LaneBits = 0;
    for l in 0..LANES {
        bits |= LaneBits::from(f(l)) << l;
    }
    bits
}

/// The reducer's tests of a step in every lane, as bits (bit `l` for lane `l`): whether
/// the state diverged (`diverges`), whether beta_dot turned (`turns`) and whether beta
/// crossed the level upwards (`crosses`).
/// `ScalarTests` writes them per lane, for the compiler to vectorise; `Avx512Tests` as
/// AVX-512 compares (the compiler split the per-lane form into 8-, 4- and 2-lane pieces
/// and scalar branches; docs/performance.md).
trait LaneTests: Copy {
    fn diverging(self, x: &LaneState, bound: f32) -> LaneBits;
    fn turning(self, v0: &Lanes, v1: &Lanes) -> LaneBits;
    fn crossing(self, level: &Lanes, b0: &Lanes, b1: &Lanes) -> LaneBits;
}

/// `LaneTests` lane by lane.
#[derive(Clone, Copy)]
struct ScalarTests;

impl LaneTests for ScalarTests {
    #[inline(always)]
    fn diverging(self, x: &LaneState, bound: f32) -> LaneBits {
        lane_bits(|l| diverges(x, l, bound))
    }

    #[inline(always)]
    fn turning(self, v0: &Lanes, v1: &Lanes) -> LaneBits {
        lane_bits(|l| turns(v0[l], v1[l]))
    }

    #[inline(always)]
    fn crossing(self, level: &Lanes, b0: &Lanes, b1: &Lanes) -> LaneBits {
        lane_bits(|l| crosses(level[l], b0[l], b1[l]))
    }
}

/// `LaneTests` as AVX-512 compares (the same bits: ordered compares, false for NaN, as
/// Rust's). Made only where AVX-512 is available (`new`).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Avx512Tests(());

#[cfg(target_arch = "x86_64")]
impl Avx512Tests {
    /// # Safety
    /// The CPU has AVX-512 F (`FusedSet::Avx512` is available).
    unsafe fn new() -> Self {
        Avx512Tests(())
    }
}

#[cfg(target_arch = "x86_64")]
impl LaneTests for Avx512Tests {
    #[inline(always)]
    fn diverging(self, x: &LaneState, bound: f32) -> LaneBits {
        // SAFETY: an `Avx512Tests` exists only where AVX-512 F is available.
        unsafe { fused::avx512::diverging_bits(x, bound) }
    }

    #[inline(always)]
    fn turning(self, v0: &Lanes, v1: &Lanes) -> LaneBits {
        // SAFETY: an `Avx512Tests` exists only where AVX-512 F is available.
        unsafe { fused::avx512::turning_bits(v0, v1) }
    }

    #[inline(always)]
    fn crossing(self, level: &Lanes, b0: &Lanes, b1: &Lanes) -> LaneBits {
        // SAFETY: as for `turning`.
        unsafe { fused::avx512::crossing_bits(level, b0, b1) }
    }
}

/// `if mask { new } else { old }` for the whole state.
#[inline(always)]
fn select_state(mask: &[bool; LANES], new: &LaneState, old: &LaneState) -> LaneState {
    let a = |i: usize| lanes(|l| if mask[l] { new[i][l] } else { old[i][l] });
    [a(0), a(1), a(2), a(3), a(4), a(5)]
}

/// `kink_split_step` in each lane, as the shader does it: every lane takes the held-region
/// step; the lanes that left their region (the few near a jump) are split at it while the
/// others are done, so a block pays for the splits only when one of its lanes crosses.
#[inline(always)]
fn printed_step<const O3: bool>(c: &LaneCoefficients, x0: &LaneState, dt: f32) -> LaneState {
    let mut x = *x0;
    let mut left = [dt; LANES];
    let mut s = region_sign(c, &x[2]);
    let mut out = *x0;
    let mut open = [true; LANES];
    for _ in 0..crate::reference::rk4::MAX_KINK_SPLITS {
        let y = printed_rk4_held::<O3>(c, &x, &left, &s);
        let landed = region_sign(c, &y[2]);
        let mut done = [false; LANES];
        for l in 0..LANES {
            let finite = y.iter().all(|v| v[l].is_finite());
            done[l] = open[l] & ((landed[l] == s[l]) | !finite);
        }
        out = select_state(&done, &y, &out);
        for l in 0..LANES {
            open[l] &= !done[l];
        }
        if lane_bits(|l| open[l]) == 0 {
            return out;
        }
        // Out of the gap through the boundary on y's side, or from outside into the gap.
        let boundary = lanes(|l| {
            let d = c.delta[l];
            let side = if s[l] == 0.0 { landed[l] } else { s[l] };
            if side > 0.0 {
                d
            } else {
                -d
            }
        });
        let next = lanes(|l| if s[l] == 0.0 { landed[l] } else { 0.0 });
        let h0 = lanes(|l| left[l] * ((boundary[l] - x[2][l]) / (y[2][l] - x[2][l])));
        let m0 = printed_rk4_held::<O3>(c, &x, &h0, &s);
        let h = lanes(|l| {
            let newton = h0[l] - (m0[2][l] - boundary[l]) / m0[5][l];
            if newton.is_finite() {
                newton.max(0.0).min(left[l])
            } else {
                0.0
            }
        });
        let moved = printed_rk4_held::<O3>(c, &x, &h, &s);
        x = select_state(&open, &moved, &x);
        left = lanes(|l| if open[l] { left[l] - h[l] } else { left[l] });
        s = lanes(|l| if open[l] { next[l] } else { s[l] });
    }
    let last = printed_rk4_held::<O3>(c, &x, &left, &s);
    select_state(&open, &last, &out)
}

/// One bit per lane (bit `l` for lane `l`).
type LaneBits = u16;

const _: () = assert!(LaneBits::BITS as usize == LANES);

/// Every lane's bit set.
const ALL_LANES: LaneBits = LaneBits::MAX;

/// The lanes' flags from their bits; all set when `ALL` (then a constant the compiler
/// folds into the operations that read it).
#[inline(always)]
fn lane_flags<const ALL: bool>(bits: LaneBits) -> [bool; LANES] {
    let mut out = [true; LANES];
    if !ALL {
        for (l, o) in out.iter_mut().enumerate() {
            *o = (bits >> l) & 1 != 0;
        }
    }
    out
}

/// `lo.min(v)` where `lo` is not NaN (the reducer's extremes: they start at -+infinity
/// and take only the values of live lanes, which are finite), in the same bits: `v` where
/// `v < lo`, else `lo` (ties and a NaN `v` keep `lo`), as `f32::min` compiles. Written so,
/// it is one vector instruction; `f32::min` adds two for a NaN `lo`.
#[inline(always)]
fn lower(lo: f32, v: f32) -> f32 {
    if v < lo {
        v
    } else {
        lo
    }
}

/// `hi.max(v)` where `hi` is not NaN, in the same bits (see `lower`).
#[inline(always)]
fn higher(hi: f32, v: f32) -> f32 {
    if v > hi {
        v
    } else {
        hi
    }
}

/// A (low, high) window's update by `beta` in the lanes `take`.
#[inline(always)]
fn widen(window: &mut (Lanes, Lanes), beta: &Lanes, take: &[bool; LANES]) {
    for l in 0..LANES {
        let (lo, hi) = (lower(window.0[l], beta[l]), higher(window.1[l], beta[l]));
        window.0[l] = if take[l] { lo } else { window.0[l] };
        window.1[l] = if take[l] { hi } else { window.1[l] };
    }
}

/// A step's states: the one it started from, and the one it reached.
type Steps<'a> = (&'a LaneState, &'a LaneState);

/// The per-step accumulators of `Reducer`, one lane each (the rows of lanes first, each
/// on one cache line: see `Aligned`).
#[repr(C, align(64))]
struct LaneReducer<T> {
    min: [Lanes; 3],
    max: [Lanes; 3],
    sumsq: [Lanes; 3],
    sumsq_block: [Lanes; 3],
    early: (Lanes, Lanes),
    late: (Lanes, Lanes),
    /// Record steps of the live lanes...
    count: u64,
    /// Record steps to the next flush of `sumsq_block` (a countdown: `k % flush_interval`
    /// is an integer division each step).
    until_flush: u64,
    /// ...and of each lane where it diverged.
    count_at_end: [u64; LANES],
    /// The live lanes' bits. (As a bit mask, not a `[bool; LANES]`: the compiler kept
    /// such an array as sixteen scalars and rebuilt a vector mask from them bit by bit at
    /// every use, the reducer's hottest lines in a profile; docs/performance.md.)
    alive: LaneBits,
    diverged_at_step: [Option<u64>; LANES],
    tests: T,
}

impl<T: LaneTests> LaneReducer<T> {
    fn new(opts: &ReducerOptions, tests: T) -> Self {
        let inf = f32::INFINITY;
        LaneReducer {
            min: [[inf; LANES]; 3],
            max: [[-inf; LANES]; 3],
            sumsq: [[0.0; LANES]; 3],
            sumsq_block: [[0.0; LANES]; 3],
            count: 0,
            until_flush: opts.flush_interval,
            count_at_end: [0; LANES],
            early: ([inf; LANES], [-inf; LANES]),
            late: ([inf; LANES], [-inf; LANES]),
            alive: ALL_LANES,
            diverged_at_step: [None; LANES],
            tests,
        }
    }

    fn is_alive(&self, l: usize) -> bool {
        (self.alive >> l) & 1 != 0
    }

    /// `if alive { new } else { old }` for the whole state, lane by lane.
    #[inline(always)]
    fn keep(&self, new: &LaneState, old: &LaneState) -> LaneState {
        if self.alive == ALL_LANES {
            *new
        } else {
            select_state(&lane_flags::<false>(self.alive), new, old)
        }
    }

    /// `Reducer::push` of step `n` in each live lane: false once no lane is live. The
    /// common case (every lane live, none diverges, no turning point, no crossing) takes
    /// no branch per lane and no mask: masks are computed for all lanes, and only a lane
    /// whose mask is set is visited.
    #[inline(always)]
    fn push(&mut self, opts: &ReducerOptions, events: &mut [Events<'_, f32>], n: u64, steps: Steps<'_>) -> bool {
        if self.alive == ALL_LANES {
            self.push_with::<true>(opts, events, n, steps)
        } else {
            self.push_with::<false>(opts, events, n, steps)
        }
    }

    /// `push`, every lane live when `ALL`.
    #[inline(always)]
    fn push_with<const ALL: bool>(
        &mut self,
        opts: &ReducerOptions,
        events: &mut [Events<'_, f32>],
        n: u64,
        steps: Steps<'_>,
    ) -> bool {
        let x = steps.1;
        let bound = opts.thresholds.divergence_bound_rad as f32;
        if self.tests.diverging(x, bound) & self.alive != 0 {
            self.diverged(n, x, bound);
            if self.alive == 0 {
                return false;
            }
            // The live lanes changed: this step takes the masked path.
            self.record_step::<false>(opts, events, n, steps);
        } else {
            self.record_step::<ALL>(opts, events, n, steps);
        }
        true
    }

    /// The live lanes that diverge at step `n`, marked. (Out of line, as are the other
    /// per-lane events: the hot path only asks whether any lane has one, and a lane
    /// visited by index there would make the compiler keep its arrays as scalars.)
    #[cold]
    #[inline(never)]
    fn diverged(&mut self, n: u64, x: &LaneState, bound: f32) {
        for l in 0..LANES {
            if self.is_alive(l) && diverges(x, l, bound) {
                self.alive &= !(1 << l);
                self.diverged_at_step[l] = Some(n);
                self.count_at_end[l] = self.count;
            }
        }
    }

    /// The record of step `n` in the live lanes (all when `ALL`), once past the transient.
    #[inline(always)]
    fn record_step<const ALL: bool>(
        &mut self,
        opts: &ReducerOptions,
        events: &mut [Events<'_, f32>],
        n: u64,
        steps: Steps<'_>,
    ) {
        if n > opts.transient_steps {
            self.record::<ALL>(opts, events, n - opts.transient_steps, n, steps);
        }
    }

    /// `Reducer::record` in each live lane (all when `ALL`).
    #[inline(always)]
    fn record<const ALL: bool>(
        &mut self,
        opts: &ReducerOptions,
        events: &mut [Events<'_, f32>],
        k: u64,
        n: u64,
        (prev, x): Steps<'_>,
    ) {
        let alive = lane_flags::<ALL>(self.alive);
        for i in 0..3 {
            let (mn, mx, sq) = (&mut self.min[i], &mut self.max[i], &mut self.sumsq_block[i]);
            let v = &x[i];
            for l in 0..LANES {
                let (a, b, c) = (lower(mn[l], v[l]), higher(mx[l], v[l]), sq[l] + v[l] * v[l]);
                mn[l] = if alive[l] { a } else { mn[l] };
                mx[l] = if alive[l] { b } else { mx[l] };
                sq[l] = if alive[l] { c } else { sq[l] };
            }
        }
        self.until_flush = self.until_flush.wrapping_sub(1);
        if self.until_flush == 0 {
            self.until_flush = opts.flush_interval;
            for i in 0..3 {
                let (s, b) = (&mut self.sumsq[i], &mut self.sumsq_block[i]);
                for l in 0..LANES {
                    let total = s[l] + b[l];
                    s[l] = if alive[l] { total } else { s[l] };
                    b[l] = if alive[l] { 0.0 } else { b[l] };
                }
            }
        }
        // Every live lane records this step: one count for them all.
        self.count += 1;
        let beta = &x[2];
        let early = k <= opts.record_steps / 2;
        if early {
            widen(&mut self.early, beta, &alive);
        } else {
            widen(&mut self.late, beta, &alive);
        }
        let (b0, v0, v1) = (&prev[2], &prev[5], &x[5]);
        if self.tests.turning(v0, v1) & self.alive != 0 {
            turned(opts, events, self.alive, (k, n, early), prev, x);
        }
        if !early {
            let level = lanes(|l| (self.early.0[l] + self.early.1[l]) / 2.0);
            if self.tests.crossing(&level, b0, beta) & self.alive != 0 {
                crossed(opts, events, self.alive, n, &level, b0, beta);
            }
        }
    }
}

/// Whether lane `l` of the step `x` diverges (`Reducer::push`'s test).
#[inline(always)]
fn diverges(x: &LaneState, l: usize, bound: f32) -> bool {
    let sum = x[0][l] + x[1][l] + x[2][l] + x[3][l] + x[4][l] + x[5][l];
    !sum.is_finite() | (x[2][l].abs() > bound)
}

/// Whether beta_dot turned between `v0` and `v1` (`Reducer::record`'s test).
#[inline(always)]
fn turns(v0: f32, v1: f32) -> bool {
    let down = (v0 > 0.0) & (v1 <= 0.0);
    let up = (v0 < 0.0) & (v1 >= 0.0);
    down | up
}

/// Whether beta crossed `level` upwards between `b0` and `b1`.
#[inline(always)]
fn crosses(level: f32, b0: f32, b1: f32) -> bool {
    (b0 < level) & (b1 >= level)
}

/// The turning points of the live lanes (bits `alive`) of record step `k` (step `n`,
/// in the early half when `early`), between the states `prev` and `x`, to their events.
#[cold]
#[inline(never)]
fn turned(
    opts: &ReducerOptions,
    events: &mut [Events<'_, f32>],
    alive: LaneBits,
    (k, n, early): (u64, u64, bool),
    prev: &LaneState,
    x: &LaneState,
) {
    let (b0, v0, b1, v1) = (&prev[2], &prev[5], &x[2], &x[5]);
    for (l, e) in events.iter_mut().enumerate() {
        if (alive >> l) & 1 != 0 && turns(v0[l], v1[l]) {
            e.turned(opts, k, n, b0[l], v0[l], b1[l], v1[l], early);
        }
    }
}

/// The upward crossings of `level` by beta (from `b0` to `b1`) in the live lanes (bits
/// `alive`) at step `n`, to their events.
#[cold]
#[inline(never)]
fn crossed(
    opts: &ReducerOptions,
    events: &mut [Events<'_, f32>],
    alive: LaneBits,
    n: u64,
    level: &Lanes,
    b0: &Lanes,
    b1: &Lanes,
) {
    for (l, e) in events.iter_mut().enumerate() {
        if (alive >> l) & 1 != 0 && crosses(level[l], b0[l], b1[l]) {
            e.crossed(opts, n, level[l], b0[l], b1[l]);
        }
    }
}

/// One vector block's results: each lane's raw reduction and final state.
pub type LaneResults = Vec<(RawSummary, [f32; 6])>;

/// How a block's RK4 step rounds: `Exact` (each operation rounded as the scalar mirror
/// rounds it: the mirror to the bit) or `Fused` (the `fast-math` variant, `fused`: every
/// multiply-add one fused operation; the printed free-play law and CPUs with neither
/// AVX-512 nor AVX2 with FMA stay exact).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arithmetic {
    Exact,
    Fused,
}

/// The fused step's set for `arithmetic` on `path`, if it has one (`Arithmetic::Fused` on a
/// path without a fused step runs exact).
pub fn fused_set_on(path: VectorPath, arithmetic: Arithmetic) -> Option<FusedSet> {
    match arithmetic {
        Arithmetic::Exact => None,
        Arithmetic::Fused => path.fused_set(),
    }
}

/// Marches `LANES` instances (the blocks `blocks[l]`, all of hinge law `kind`, from
/// `x0[l]`) through `opts` on `path` with `arithmetic`, each lane's events into
/// `events[l]`. `path` must be this CPU's (`VectorPath::available`).
pub fn march(
    kind: u32,
    blocks: &[&RhsCoefficients<f32>; LANES],
    x0: &[[f32; 6]; LANES],
    opts: &ReducerOptions,
    events: Vec<Events<'_, f32>>,
    path: VectorPath,
    arithmetic: Arithmetic,
) -> LaneResults {
    let kernel = match fused_set_on(path, arithmetic) {
        Some(set) => Kernel::Fused(set),
        None => Kernel::Exact(path),
    };
    march_on(kind, blocks, x0, opts, events, kernel)
}

/// The kernel a block is marched by: the exact march on a path, or the fused one of a set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kernel {
    Exact(VectorPath),
    Fused(FusedSet),
}

/// `march` by `kernel`, whose instructions this CPU must have (asserted).
fn march_on(
    kind: u32,
    blocks: &[&RhsCoefficients<f32>; LANES],
    x0: &[[f32; 6]; LANES],
    opts: &ReducerOptions,
    events: Vec<Events<'_, f32>>,
    kernel: Kernel,
) -> LaneResults {
    let path = match kernel {
        Kernel::Exact(path) => path,
        Kernel::Fused(set) => set.path(),
    };
    assert!(path.available(), "the kernel's vector path ({}) must be this CPU's", path.name());
    let c = LaneCoefficients::new(blocks);
    let third = blocks[0].aero_order == 3;
    // SAFETY (every arm of both): the path is available (asserted above), and each kernel
    // is compiled with exactly its path's instructions.
    macro_rules! exact {
        ($kind:expr, $o3:expr) => {
            match path {
                #[cfg(target_arch = "x86_64")]
                VectorPath::Avx512 => unsafe { march_exact_avx512::<{ $kind }, $o3>(&c, x0, opts, events) },
                #[cfg(target_arch = "x86_64")]
                VectorPath::Avx2 => unsafe { march_exact_avx2::<{ $kind }, $o3>(&c, x0, opts, events) },
                #[cfg(target_arch = "x86_64")]
                VectorPath::Avx => unsafe { march_exact_avx::<{ $kind }, $o3>(&c, x0, opts, events) },
                _ => march_exact_baseline::<{ $kind }, $o3>(&c, x0, opts, events),
            }
        };
    }
    macro_rules! order {
        ($kind:expr, $o3:expr) => {
            match kernel {
                #[cfg(target_arch = "x86_64")]
                Kernel::Fused(FusedSet::Avx512) => unsafe { march_fused::<{ $kind }, $o3>(&c, x0, opts, events) },
                #[cfg(target_arch = "x86_64")]
                Kernel::Fused(FusedSet::Avx2) => unsafe { march_fused_avx2::<{ $kind }, $o3>(&c, x0, opts, events) },
                _ => exact!($kind, $o3),
            }
        };
    }
    macro_rules! law {
        ($kind:expr) => {
            if third {
                order!($kind, true)
            } else {
                order!($kind, false)
            }
        };
    }
    match kind {
        hinge_code::FREEPLAY_STANDARD => law!(hinge_code::FREEPLAY_STANDARD),
        // The printed law's split steps stay exact, on the kernel's path.
        hinge_code::FREEPLAY_AS_PRINTED => {
            if third {
                exact!(hinge_code::FREEPLAY_AS_PRINTED, true)
            } else {
                exact!(hinge_code::FREEPLAY_AS_PRINTED, false)
            }
        }
        hinge_code::BILINEAR => law!(hinge_code::BILINEAR),
        hinge_code::CUBIC => law!(hinge_code::CUBIC),
        _ => law!(hinge_code::LINEAR),
    }
}

/// The march of a block (`$x0`, `$opts`, `$events` as `march` takes them), each
/// step by `$step(&state)` and the Lyapunov shadow's by `$shadow_step(&shadow)` (the same
/// arithmetic; see `fused`'s `step` for why it may be a second copy). A macro, not a
/// function: each kernel below expands it in its own body, so its closures are that
/// kernel's and compiled with its instruction set (a closure of a shared
/// `#[inline(always)]` function is compiled without them; the exact kernel ran 20-35 %
/// slower so).
macro_rules! march_body {
    ($x0:ident, $opts:ident, $events:ident, $tests:expr, $step:expr, $shadow_step:expr) => {{
        let (x0, opts, mut events, step, shadow_step) = ($x0, $opts, $events, $step, $shadow_step);
        // The state and the next one, in two buffers that change roles each step; the
        // reducer reads the state a step started from here (it kept a copy of its own).
        let (mut a, mut b) = (Aligned::<LaneState>(rows(|i| lanes(|l| x0[l][i]))), Aligned([[0.0; LANES]; 6]));
        let (mut x, mut y) = (&mut a.0, &mut b.0);
        let mut red = LaneReducer::new(opts, $tests);
        // The Lyapunov shadows (`Lyapunov::after_step`): marched as lanes, renormalised lane by
        // lane by the scalar code when due.
        let mut shadows: Option<(Vec<Lyapunov<f32>>, Aligned<LaneState>)> = opts.lyapunov.map(|lo| {
            let per_lane: Vec<Lyapunov<f32>> =
                (0..LANES).map(|l| Lyapunov::new(&lo, &x0[l], opts.dt_s, opts.transient_steps)).collect();
            let s = rows(|i| lanes(|l| per_lane[l].shadow[i]));
            (per_lane, Aligned(s))
        });
        for n in 1..=opts.total_steps() {
            *y = step(x);
            if !red.push(opts, &mut events, n, (x, y)) {
                break;
            }
            // A lane that diverged keeps its last state (the mirror's `last`).
            if red.alive != ALL_LANES {
                *y = red.keep(y, x);
            }
            std::mem::swap(&mut x, &mut y);
            if let Some((per_lane, Aligned(s))) = shadows.as_mut() {
                let moved = shadow_step(s);
                *s = red.keep(&moved, s);
                if per_lane[0].due(n) {
                    for l in (0..LANES).filter(|&l| red.is_alive(l)) {
                        per_lane[l].shadow = std::array::from_fn(|i| s[i][l]);
                        per_lane[l].renormalise(n, &std::array::from_fn(|i| x[i][l]));
                        for (i, row) in s.iter_mut().enumerate() {
                            row[l] = per_lane[l].shadow[i];
                        }
                    }
                }
            }
        }
        let fits: Vec<Option<_>> = match &shadows {
            Some((per_lane, _)) => per_lane.iter().map(|l| Some(l.fit())).collect(),
            None => vec![None; LANES],
        };
        // The lanes' points in one block: one allocation (and one to free) for the block,
        // not one per lane.
        let points: Vec<Vec<_>> = events.iter_mut().map(|e| e.take_points(opts)).collect();
        events
            .into_iter()
            .zip(fits)
            .zip(PoincarePoints::in_one_block(&points))
            .enumerate()
            .map(|(l, ((e, fit), poincare))| {
                let pick = |v: &[Lanes; 3]| [v[0][l], v[1][l], v[2][l]];
                let acc = Accumulated {
                    diverged_at_step: red.diverged_at_step[l],
                    min: pick(&red.min),
                    max: pick(&red.max),
                    sumsq: pick(&red.sumsq),
                    sumsq_block: pick(&red.sumsq_block),
                    count: if red.is_alive(l) { red.count } else { red.count_at_end[l] },
                    early: (red.early.0[l], red.early.1[l]),
                    late: (red.late.0[l], red.late.1[l]),
                };
                let mut raw = acc.raw_with(opts, &e, poincare);
                raw.lyapunov = fit;
                (raw, std::array::from_fn(|i| x[i][l]))
            })
            .collect()
    }};
}

/// An exact march, `$name`, compiled with `$features` (the path's; none for the
/// baseline). A macro, so that each path's march is its own function, its closures
/// compiled with its instructions (`march_body!`).
macro_rules! exact_march {
    ($(#[$doc:meta])* $name:ident $(, $features:literal)?) => {
        $(#[$doc])*
        $(#[target_feature(enable = $features)])?
        fn $name<const KIND: u32, const O3: bool>(
            c: &LaneCoefficients,
            x0: &[[f32; 6]; LANES],
            opts: &ReducerOptions,
            events: Vec<Events<'_, f32>>,
        ) -> LaneResults {
            let dt = opts.dt_s as f32;
            let step = |x: &LaneState| {
                if KIND == hinge_code::FREEPLAY_AS_PRINTED {
                    printed_step::<O3>(c, x, dt)
                } else {
                    rk4::<KIND, O3>(c, x, dt)
                }
            };
            march_body!(x0, opts, events, ScalarTests, step, step)
        }
    };
}

exact_march!(
    /// The exact march on the baseline.
    march_exact_baseline
);
#[cfg(target_arch = "x86_64")]
exact_march!(
    /// The exact march on AVX.
    march_exact_avx,
    "avx"
);
#[cfg(target_arch = "x86_64")]
exact_march!(
    /// The exact march on AVX2 (FMA enabled and unused: nothing is contracted).
    march_exact_avx2,
    "avx,avx2,fma"
);
#[cfg(target_arch = "x86_64")]
exact_march!(
    /// The exact march on AVX-512.
    march_exact_avx512,
    "avx,avx2,fma,avx512f,avx512vl,avx512bw,avx512dq"
);

/// A fused march, `$name`: each block stepped by `fused::$set::step`, the whole march
/// compiled with `$features` (the set's, so that its step inlines).
macro_rules! fused_march {
    ($(#[$doc:meta])* $name:ident, $features:literal, $set:ident, $tests:expr) => {
        $(#[$doc])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        fn $name<const KIND: u32, const O3: bool>(
            c: &LaneCoefficients,
            x0: &[[f32; 6]; LANES],
            opts: &ReducerOptions,
            events: Vec<Events<'_, f32>>,
        ) -> LaneResults {
            let dt = opts.dt_s as f32;
            let s = &fused::ScaledMatrices::new(c, opts.dt_s);
            march_body!(
                x0,
                opts,
                events,
                $tests,
                |x: &LaneState| fused::$set::step::<KIND, O3, 0>(c, s, x, dt),
                |x: &LaneState| fused::$set::step::<KIND, O3, 1>(c, s, x, dt)
            )
        }
    };
}

fused_march!(
    /// The fused march on AVX-512.
    march_fused,
    "avx512f,avx512vl,avx2,fma",
    avx512,
    // SAFETY: this march runs only where its set, AVX-512 F included, is available.
    unsafe { Avx512Tests::new() }
);
fused_march!(
    /// The fused march on AVX2 with FMA.
    march_fused_avx2,
    "avx2,fma",
    avx2,
    ScalarTests
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{FreeplayLaw, HingeConfig, HingeKind, WingConfig};
    use crate::model::Model;
    use crate::reference::rk4;

    /// Blocks of every law the kernel takes, at speeds that decay, cycle and diverge.
    fn blocks() -> Vec<RhsCoefficients<f64>> {
        let piece = |kind: HingeKind| HingeConfig {
            kind,
            delta_rad: Some(1e-3),
            outer_stiffness_ratio: Some(2.0),
            inner_stiffness_ratio: (kind == HingeKind::Bilinear).then_some(0.5),
            ..Default::default()
        };
        let hinges = [
            HingeConfig::default(),
            HingeConfig { freeplay_law: Some(FreeplayLaw::Standard), ..piece(HingeKind::Freeplay) },
            HingeConfig { freeplay_law: Some(FreeplayLaw::AsPrinted), ..piece(HingeKind::Freeplay) },
            piece(HingeKind::Bilinear),
            HingeConfig { kind: HingeKind::Cubic, cubic_stiffness_n_m_rad3: Some(1e6), ..Default::default() },
        ];
        let mut out = Vec::new();
        for order in [1, 3] {
            for hinge in hinges.clone() {
                let mut cfg = WingConfig { hinge, ..crate::zoo::scaled_hot_wing() };
                cfg.aero.order = order;
                let m = Model::from_config(&cfg).unwrap();
                for u in [1850.0, 1950.0, 2150.0, 4000.0] {
                    out.push(RhsCoefficients::from_model(&m, u).unwrap());
                }
            }
        }
        out
    }

    /// How far the fused step's beta bounds may lie from the exact step's over the test's
    /// 0.4 s, relative to the larger bound: a few thousand steps' rounding (both are f32).
    const FUSED_BETA_BOUND_REL_TOL: f64 = 1e-3;

    /// Says that (a part of) `test` was skipped, and why, where the test log shows it:
    /// libtest keeps a passing test's `eprintln!` to itself, not a write to the process's
    /// standard error.
    fn say_skipped(test: &str, why: &str) {
        use std::io::Write;
        let _ = writeln!(std::io::stderr(), "SKIPPED: {test}: {why}");
    }

    /// The fused step's sets this CPU has, the widest first; where it has none, `test`
    /// says it skipped.
    fn fused_sets_or_skip(test: &str) -> Vec<FusedSet> {
        let sets: Vec<FusedSet> = FusedSet::ALL.into_iter().filter(|s| s.available()).collect();
        if sets.is_empty() {
            say_skipped(test, "this CPU has neither AVX-512 nor AVX2 with FMA");
        }
        sets
    }

    #[test]
    fn the_fused_step_stays_within_rounding_of_the_exact_one() {
        let b32: Vec<RhsCoefficients<f32>> = blocks().iter().map(|c| c.cast()).collect();
        let r = ReducerOptions::from_durations(1e-4, 0.1, 0.3, 8);
        let shadow = crate::analysis::LyapunovOptions {
            renorm_steps: 50,
            separation: 1e-5,
            relative_separation: 1e-3,
            rate_weight_s: 2e-3,
        };
        let with_shadow = ReducerOptions { lyapunov: Some(shadow), ..r };
        let run_with = |r: &ReducerOptions, law: usize, kernel: Kernel| {
            let lane_blocks: [&RhsCoefficients<f32>; LANES] = std::array::from_fn(|l| &b32[law * 4 + l % 4]);
            let x0: [[f32; 6]; LANES] =
                std::array::from_fn(|l| [0.0, 0.002 * (l as f32 - 3.0), 0.02 + 0.01 * (l / 4) as f32, 0.0, 0.0, 0.0]);
            let events = (0..LANES).map(|_| Events::new(r)).collect();
            march_on(b32[law * 4].hinge.kind, &lane_blocks, &x0, r, events, kernel)
        };
        let run = |law: usize, kernel: Kernel| run_with(&r, law, kernel);
        let sets = fused_sets_or_skip("the_fused_step_stays_within_rounding_of_the_exact_one");
        let mut differing = vec![0; sets.len()];
        for (law, (k, &set)) in (0..10).flat_map(|law| sets.iter().enumerate().map(move |s| (law, s))) {
            let printed = b32[law * 4].hinge.kind == hinge_code::FREEPLAY_AS_PRINTED;
            let (exact, fused) = (run(law, Kernel::Exact(set.path())), run(law, Kernel::Fused(set)));
            for (l, ((e, xe), (f, xf))) in exact.iter().zip(&fused).enumerate() {
                let same = xe.map(f32::to_bits) == xf.map(f32::to_bits);
                if printed {
                    assert!(same && format!("{e:?}") == format!("{f:?}"), "law {law} lane {l}: exact expected");
                    continue;
                }
                differing[k] += usize::from(!same);
                assert_eq!(e.diverged_at_s.is_some(), f.diverged_at_s.is_some(), "{set:?} law {law} lane {l}");
                if e.diverged_at_s.is_some() {
                    continue;
                }
                let scale = e.q_max_rad[2].abs().max(e.q_min_rad[2].abs());
                for (a, b) in [(e.q_max_rad[2], f.q_max_rad[2]), (e.q_min_rad[2], f.q_min_rad[2])] {
                    assert!(
                        (a - b).abs() <= FUSED_BETA_BOUND_REL_TOL * scale,
                        "{set:?} law {law} lane {l}: {a} vs {b}"
                    );
                }
            }
        }
        // The two sets are the same arithmetic, to the bit, the Lyapunov shadow's too, where
        // both take the stages: third-order aero (first-order aero takes the accelerations
        // on AVX-512 only; both are checked against the exact step above).
        if sets.len() == 2 {
            for (law, r) in (5..10).flat_map(|law| [(law, r), (law, with_shadow)]) {
                let (a, b) = (run_with(&r, law, Kernel::Fused(sets[0])), run_with(&r, law, Kernel::Fused(sets[1])));
                assert_eq!(format!("{a:?}"), format!("{b:?}"), "law {law}: AVX-512 and AVX2 differ");
            }
        } else if !sets.is_empty() {
            say_skipped(
                "the_fused_step_stays_within_rounding_of_the_exact_one (AVX-512 against AVX2, to the bit)",
                "this CPU has no AVX-512",
            );
        }
        // The fused shadow (stepped by its own copy of the step) leaves the trajectory as it
        // was and gives each lane a fit.
        for (law, &set) in (0..10).flat_map(|law| sets.iter().map(move |s| (law, s))) {
            let (plain, shadowed) = (run(law, Kernel::Fused(set)), run_with(&with_shadow, law, Kernel::Fused(set)));
            for (l, ((p, xp), (s, xs))) in plain.iter().zip(&shadowed).enumerate() {
                assert_eq!(xp.map(f32::to_bits), xs.map(f32::to_bits), "{set:?} law {law} lane {l}: final state");
                assert_eq!(format!("{:?}", p.poincare), format!("{:?}", s.poincare), "{set:?} law {law} lane {l}");
                assert!(p.lyapunov.is_none() && s.lyapunov.is_some(), "{set:?} law {law} lane {l}: the shadow's fit");
            }
        }
        // Where the fused step runs, it is not the exact one: the multiply-adds are fused.
        for (set, n) in sets.iter().zip(differing) {
            assert!(n >= 64, "{set:?}: only {n} lanes differ from the exact step");
        }
    }

    /// How far one fused step may lie from the f64 RK4 step, relative to the largest
    /// component of the same kind (angle or rate) of the step's start: f32 rounding of a
    /// handful of operations per term. A wrong term of the written-out stages would
    /// miss by about 1 at the test's step, where (omega dt) is of order one.
    const FUSED_ONE_STEP_REL_TOL: f64 = 1e-5;

    /// One fused step (`fused::ScaledMatrices`, the first-order step written in the
    /// accelerations) is classical RK4: each lane's step equals the f64 `rk4_step` of its
    /// block, for every law the step takes, on both sides of the free-play gap and inside
    /// it, at a step large enough that every stage's term counts.
    #[test]
    fn one_fused_first_order_step_is_the_f64_rk4_step() {
        let b64 = blocks();
        let b32: Vec<RhsCoefficients<f32>> = b64.iter().map(|c| c.cast()).collect();
        let dt_s = 2e-3;
        let one_step =
            ReducerOptions { transient_steps: 1, record_steps: 0, ..ReducerOptions::from_durations(dt_s, 0.0, 0.0, 0) };
        let x0: [[f32; 6]; LANES] = std::array::from_fn(|l| {
            let s = l as f32 - 7.5;
            [1e-3 * s, -4e-4 * s, 4e-4 * s, 0.3 * s, -0.5, 2.0 * s]
        });
        let sets = fused_sets_or_skip("one_fused_first_order_step_is_the_f64_rk4_step");
        for (law, &set) in (0..5).flat_map(|law| sets.iter().map(move |s| (law, s))) {
            if b32[law * 4].hinge.kind == hinge_code::FREEPLAY_AS_PRINTED {
                continue;
            }
            let lane_blocks: [&RhsCoefficients<f32>; LANES] = std::array::from_fn(|l| &b32[law * 4 + l % 4]);
            let events = (0..LANES).map(|_| Events::new(&one_step)).collect();
            let fused = march_on(b32[law * 4].hinge.kind, &lane_blocks, &x0, &one_step, events, Kernel::Fused(set));
            for (l, (_, x)) in fused.iter().enumerate() {
                let start = x0[l].map(f64::from);
                let want = rk4::rk4_step(&b64[law * 4 + l % 4], &start, dt_s);
                for (i, (&got, want)) in x.iter().zip(want).enumerate() {
                    let kind = if i < 3 { 0..3 } else { 3..6 };
                    let scale = start[kind].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let err = (f64::from(got) - want).abs();
                    assert!(err <= FUSED_ONE_STEP_REL_TOL * scale, "{set:?} law {law} lane {l} [{i}]: {got} vs {want}");
                }
            }
        }
    }

    /// The fused step's standard free-play moment (a clamp) is the exact law's (its
    /// regions) to the bit for any finite beta: at and next to the gap's edges, at zero of
    /// either sign, tiny and large.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_fused_free_play_moment_is_the_exact_law_s_to_the_bit() {
        let b32: Vec<RhsCoefficients<f32>> = blocks().iter().map(|c| c.cast()).collect();
        let law = (0..10).find(|&k| b32[k * 4].hinge.kind == hinge_code::FREEPLAY_STANDARD).unwrap();
        let lane_blocks: [&RhsCoefficients<f32>; LANES] = std::array::from_fn(|l| &b32[law * 4 + l % 4]);
        let c = LaneCoefficients::new(&lane_blocks);
        let d = c.delta[0];
        let next = |v: f32, up: bool| f32::from_bits(if up == (v >= 0.0) { v.to_bits() + 1 } else { v.to_bits() - 1 });
        let mut betas = vec![0.0, -0.0, 1e-30, -1e-30, 0.5 * d, 3.0, -3.0, 1e30, -1e30, f32::MAX, f32::MIN];
        for e in [d, -d] {
            betas.extend([e, next(e, true), next(e, false)]);
        }
        let sets = fused_sets_or_skip("the_fused_free_play_moment_is_the_exact_law_s_to_the_bit");
        for chunk in betas.chunks(4) {
            // Each beta in the four lanes of every coefficient block.
            let beta: Lanes = lanes(|l| chunk[(l / 4) % chunk.len()]);
            let exact = moment::<{ hinge_code::FREEPLAY_STANDARD }>(&c, &beta);
            for &set in &sets {
                // SAFETY: the set is available (filtered above).
                let fused = unsafe {
                    match set {
                        FusedSet::Avx512 => fused::avx512::moment_of::<{ hinge_code::FREEPLAY_STANDARD }>(&c, &beta),
                        FusedSet::Avx2 => fused::avx2::moment_of::<{ hinge_code::FREEPLAY_STANDARD }>(&c, &beta),
                    }
                };
                assert_eq!(fused.map(f32::to_bits), exact.map(f32::to_bits), "{set:?}: beta {beta:?}");
            }
        }
    }

    /// The AVX-512 compares of the divergence, turning and crossing tests give the
    /// per-lane tests' bits for every pair and triple of signed zeros, subnormals, ones,
    /// the largest float, infinities and NaN. (On a CPU without AVX-512 the fused march
    /// takes `ScalarTests`, and this test says it skipped, under CI too: CI machines differ.)
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_avx512_lane_tests_are_the_per_lane_ones() {
        if !FusedSet::Avx512.available() {
            say_skipped("the_avx512_lane_tests_are_the_per_lane_ones", "this CPU has no AVX-512");
            return;
        }
        let tiny = f32::from_bits(1);
        let values = [0.0, -0.0, tiny, -tiny, 1.0, -1.0, f32::MAX, f32::INFINITY, f32::NEG_INFINITY, f32::NAN];
        let n = values.len();
        // SAFETY: AVX-512 is available (checked above).
        let tests = unsafe { Avx512Tests::new() };
        let pick = |first: usize, stride: usize| lanes(|l| values[((first + l) / stride) % n]);
        for first in (0..n * n * n).step_by(LANES) {
            let (a, b, c) = (pick(first, n * n), pick(first, n), pick(first, 1));
            assert_eq!(tests.turning(&a, &b), ScalarTests.turning(&a, &b), "{a:?} -> {b:?}");
            assert_eq!(tests.crossing(&a, &b, &c), ScalarTests.crossing(&a, &b, &c), "{a:?} {b:?} {c:?}");
            // A state whose sum overflows (MAX + MAX) or is NaN, beta beyond the bound or not.
            let x = [a, b, c, c, b, a];
            assert_eq!(tests.diverging(&x, 1.0), ScalarTests.diverging(&x, 1.0), "{x:?}");
        }
    }

    /// Each lane of the exact march is the scalar mirror to the bit, on every vector path
    /// this CPU has (the narrower ones included: they are what other CPUs run).
    #[test]
    fn every_lane_is_the_scalar_mirror_to_the_bit() {
        let blocks = blocks();
        let b32: Vec<RhsCoefficients<f32>> = blocks.iter().map(|c| c.cast()).collect();
        let mut plain = ReducerOptions::from_durations(1e-4, 0.1, 0.3, 8);
        plain.flush_interval = 64;
        // And with the Lyapunov shadow, renormalised every 50 steps.
        let shadow = crate::analysis::LyapunovOptions {
            renorm_steps: 50,
            separation: 1e-5,
            relative_separation: 1e-3,
            rate_weight_s: 2e-3,
        };
        let with_shadow = ReducerOptions { lyapunov: Some(shadow), ..plain };
        let (lo, scale) = (-0.05f32, 20.0f32 / 0.1);
        let mut diverged = 0;
        let paths = VectorPath::available_paths();
        // Each hinge law at both aero orders, with and without the shadow.
        for (law, r) in (0..10).flat_map(|law| [(law, plain), (law, with_shadow)]) {
            // The lanes cycle through four speeds with different initial states; lanes 3
            // and 7 are kicked past the divergence bound while the others go on.
            let ids: Vec<(usize, [f32; 6])> = (0..LANES)
                .map(|l| {
                    let kick = match l {
                        3 => 5000.0,
                        7 => 600.0,
                        _ => 0.0,
                    };
                    let x0 = [0.0, 0.002 * (l as f32 - 3.0), 0.02 + 0.01 * (l / 4) as f32, 0.0, 0.0, kick];
                    (law * 4 + l % 4, x0)
                })
                .collect();
            let lane_blocks: [&RhsCoefficients<f32>; LANES] = std::array::from_fn(|l| &b32[ids[l].0]);
            let x0: [[f32; 6]; LANES] = std::array::from_fn(|l| ids[l].1);
            let mirror: Vec<_> = (0..LANES)
                .map(|l| {
                    let mut want_counts = vec![0u32; 20];
                    let (last, raw) =
                        rk4::simulate_instance_raw(lane_blocks[l], x0[l], &r, Some((lo, scale, &mut want_counts)));
                    (format!("{raw:?}"), last.map(f32::to_bits), want_counts)
                })
                .collect();
            // On every vector path this CPU has: each is the mirror to the bit.
            for &path in &paths {
                let mut counts = vec![vec![0u32; 20]; LANES];
                let events =
                    counts.iter_mut().map(|c| Events::new(&r).with_density((lo, scale, c.as_mut_slice()))).collect();
                let out = march(b32[ids[0].0].hinge.kind, &lane_blocks, &x0, &r, events, path, Arithmetic::Exact);
                for (l, ((raw, last), (want, want_last, want_counts))) in out.iter().zip(&mirror).enumerate() {
                    let at = format!("{} law {law} lane {l}", path.name());
                    assert_eq!(&format!("{raw:?}"), want, "{at}");
                    assert_eq!(&last.map(f32::to_bits), want_last, "{at}: final state");
                    assert_eq!(&counts[l], want_counts, "{at}: density");
                    assert_eq!(raw.lyapunov.is_some(), r.lyapunov.is_some(), "{at}: the shadow's fit");
                    diverged += usize::from(raw.diverged_at_s.is_some());
                    assert!(raw.poincare_count > 8 || raw.diverged_at_s.is_some(), "the rings should wrap: {raw:?}");
                }
            }
        }
        let want = 20 * paths.len();
        assert!(diverged >= want, "the kicked lanes diverge while their neighbours go on: {diverged} of {want}");
    }
}
