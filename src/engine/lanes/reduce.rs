//! Twin of `shaders/reduce.wgsl` in lanes: the on-line reductions of a vector block
//! (`LaneReducer`: extrema, RMS, the envelope halves, divergence), with the rare per-lane
//! events (turning points, level crossings) handed to the scalar `Events` of that lane.
//!
//! Every copy of the physics is on one map: `gpu::shaders::SHADER_TWINS`.

use super::*;
use crate::analysis::{Events, ReducerOptions};

/// The reducer's tests of a step in every lane, as bits (bit `l` for lane `l`): whether
/// the state diverged (`diverges`), whether beta_dot turned (`turns`) and whether beta
/// crossed the level upwards (`crosses`).
/// `ScalarTests` writes them per lane, for the compiler to vectorise; `Avx512Tests` as
/// AVX-512 compares (the compiler split the per-lane form into 8-, 4- and 2-lane pieces
/// and scalar branches; docs/performance-log.md).
pub(super) trait LaneTests: Copy {
    fn diverging(self, x: &LaneState, bound: f32) -> LaneBits;
    fn turning(self, v0: &Lanes, v1: &Lanes) -> LaneBits;
    fn crossing(self, level: &Lanes, b0: &Lanes, b1: &Lanes) -> LaneBits;
}

/// `LaneTests` lane by lane.
#[derive(Clone, Copy)]
pub(super) struct ScalarTests;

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
pub(super) struct Avx512Tests(());

#[cfg(target_arch = "x86_64")]
impl Avx512Tests {
    /// # Safety
    /// The CPU has AVX-512 F (`FusedSet::Avx512` is available).
    pub(super) unsafe fn new() -> Self {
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

/// `lo.min(v)` where `lo` is not NaN (the reducer's extremes: they start at -+infinity
/// and take only the values of live lanes, which are finite), in the same bits: `v` where
/// `v < lo`, else `lo` (ties and a NaN `v` keep `lo`), as `f32::min` compiles. Written so,
/// it is one vector instruction; `f32::min` adds two for a NaN `lo`.
#[inline(always)]
pub(super) fn lower(lo: f32, v: f32) -> f32 {
    if v < lo {
        v
    } else {
        lo
    }
}

/// `hi.max(v)` where `hi` is not NaN, in the same bits (see `lower`).
#[inline(always)]
pub(super) fn higher(hi: f32, v: f32) -> f32 {
    if v > hi {
        v
    } else {
        hi
    }
}

/// A (low, high) window's update by `beta` in the lanes `take`.
#[inline(always)]
pub(super) fn widen(window: &mut (Lanes, Lanes), beta: &Lanes, take: &[bool; LANES]) {
    for l in 0..LANES {
        let (lo, hi) = (lower(window.0[l], beta[l]), higher(window.1[l], beta[l]));
        window.0[l] = if take[l] { lo } else { window.0[l] };
        window.1[l] = if take[l] { hi } else { window.1[l] };
    }
}

/// A step's states: the one it started from, and the one it reached.
pub(super) type Steps<'a> = (&'a LaneState, &'a LaneState);

/// The per-step accumulators of `Reducer`, one lane each (the rows of lanes first, each
/// on one cache line: see `Aligned`).
#[repr(C, align(64))]
pub(super) struct LaneReducer<T> {
    pub(super) min: [Lanes; 3],
    pub(super) max: [Lanes; 3],
    pub(super) sumsq: [Lanes; 3],
    pub(super) sumsq_block: [Lanes; 3],
    pub(super) early: (Lanes, Lanes),
    pub(super) late: (Lanes, Lanes),
    /// Record steps of the live lanes...
    pub(super) count: u64,
    /// Record steps to the next flush of `sumsq_block` (a countdown: `k % flush_interval`
    /// is an integer division each step).
    pub(super) until_flush: u64,
    /// ...and of each lane where it diverged.
    pub(super) count_at_end: [u64; LANES],
    /// The live lanes' bits. (As a bit mask, not a `[bool; LANES]`: the compiler kept
    /// such an array as sixteen scalars and rebuilt a vector mask from them bit by bit at
    /// every use, the reducer's hottest lines in a profile; docs/performance-log.md.)
    pub(super) alive: LaneBits,
    pub(super) diverged_at_step: [Option<u64>; LANES],
    pub(super) tests: T,
}

impl<T: LaneTests> LaneReducer<T> {
    pub(super) fn new(opts: &ReducerOptions, tests: T) -> Self {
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

    pub(super) fn is_alive(&self, l: usize) -> bool {
        (self.alive >> l) & 1 != 0
    }

    /// `if alive { new } else { old }` for the whole state, lane by lane.
    #[inline(always)]
    pub(super) fn keep(&self, new: &LaneState, old: &LaneState) -> LaneState {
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
    pub(super) fn push(
        &mut self,
        opts: &ReducerOptions,
        events: &mut [Events<'_, f32>],
        n: u64,
        steps: Steps<'_>,
    ) -> bool {
        if self.alive == ALL_LANES {
            self.push_with::<true>(opts, events, n, steps)
        } else {
            self.push_with::<false>(opts, events, n, steps)
        }
    }

    /// `push`, every lane live when `ALL`.
    #[inline(always)]
    pub(super) fn push_with<const ALL: bool>(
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
    pub(super) fn diverged(&mut self, n: u64, x: &LaneState, bound: f32) {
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
    pub(super) fn record_step<const ALL: bool>(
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
    pub(super) fn record<const ALL: bool>(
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
pub(super) fn diverges(x: &LaneState, l: usize, bound: f32) -> bool {
    let sum = x[0][l] + x[1][l] + x[2][l] + x[3][l] + x[4][l] + x[5][l];
    !sum.is_finite() | (x[2][l].abs() > bound)
}

/// Whether beta_dot turned between `v0` and `v1` (`Reducer::record`'s test).
#[inline(always)]
pub(super) fn turns(v0: f32, v1: f32) -> bool {
    let down = (v0 > 0.0) & (v1 <= 0.0);
    let up = (v0 < 0.0) & (v1 >= 0.0);
    down | up
}

/// Whether beta crossed `level` upwards between `b0` and `b1`.
#[inline(always)]
pub(super) fn crosses(level: f32, b0: f32, b1: f32) -> bool {
    (b0 < level) & (b1 >= level)
}

/// The turning points of the live lanes (bits `alive`) of record step `k` (step `n`,
/// in the early half when `early`), between the states `prev` and `x`, to their events.
#[cold]
#[inline(never)]
pub(super) fn turned(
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
pub(super) fn crossed(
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
