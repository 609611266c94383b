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
mod march;
mod model;
mod path;
mod reduce;
mod rk4;

pub use march::{march, Arithmetic, LaneResults};
pub use path::{FusedSet, VectorPath, CPU_PATH_VAR};

/// Instances per vector block: 16 ran twice as fast as 8 on AVX-512, 32 spilled; on AVX2
/// (two `ymm` per quantity) 8 is not measured (docs/performance-log.md).
pub const LANES: usize = 16;

pub(super) type Lanes = [f32; LANES];

/// A state of the lanes: `x[i][l]` is component `i` of lane `l`.
pub(super) type LaneState = [Lanes; 6];

/// A quantity of every lane (`f` must inline: see `rows`).
#[inline(always)]
pub(super) fn lanes(mut f: impl FnMut(usize) -> f32) -> Lanes {
    let mut out = [0.0; LANES];
    for (l, o) in out.iter_mut().enumerate() {
        *o = f(l);
    }
    out
}

/// `N` rows of lanes (`std::array::from_fn` is not inlined into the paths' marches, and a
/// call out of them runs the baseline code).
#[inline(always)]
pub(super) fn rows<const N: usize>(mut f: impl FnMut(usize) -> Lanes) -> [Lanes; N] {
    let mut out = [[0.0; LANES]; N];
    for (i, o) in out.iter_mut().enumerate() {
        *o = f(i);
    }
    out
}

/// A value on a cache line of its own: every row of lanes in it (64 bytes) then sits on
/// one line, and a vector load or store of it is never split across two.
#[repr(C, align(64))]
pub(super) struct Aligned<T>(T);

/// One bit per lane (bit `l` for lane `l`).
pub(super) type LaneBits = u16;

const _: () = assert!(LaneBits::BITS as usize == LANES);

/// Every lane's bit set.
pub(super) const ALL_LANES: LaneBits = LaneBits::MAX;

/// The bits of `f` in every lane (bit `l` for lane `l`): every lane is tested (a
/// short-circuit scan is a chain of branches the compiler cannot turn into one vector
/// test; `Iterator::fold` was left out of line, in baseline code).
#[inline(always)]
pub(super) fn lane_bits(f: impl Fn(usize) -> bool) -> LaneBits {
    let mut bits: LaneBits = 0;
    for l in 0..LANES {
        bits |= LaneBits::from(f(l)) << l;
    }
    bits
}

/// `if mask { new } else { old }` for the whole state.
#[inline(always)]
pub(super) fn select_state(mask: &[bool; LANES], new: &LaneState, old: &LaneState) -> LaneState {
    let a = |i: usize| lanes(|l| if mask[l] { new[i][l] } else { old[i][l] });
    [a(0), a(1), a(2), a(3), a(4), a(5)]
}

/// The lanes' flags from their bits; all set when `ALL` (then a constant the compiler
/// folds into the operations that read it).
#[inline(always)]
pub(super) fn lane_flags<const ALL: bool>(bits: LaneBits) -> [bool; LANES] {
    let mut out = [true; LANES];
    if !ALL {
        for (l, o) in out.iter_mut().enumerate() {
            *o = (bits >> l) & 1 != 0;
        }
    }
    out
}

#[cfg(test)]
mod tests;
