//! Twin of `shaders/ensemble.wgsl` in lanes: the march of a vector block (step, reduce,
//! the Lyapunov shadow), compiled once for each vector path (`exact_march!`) and once for
//! each fused set (`fused_march!`), and `march`, which runs the one it is given.
//!
//! Every copy of the physics is on one map: `gpu::shaders::SHADER_TWINS`.

use super::model::*;
use super::reduce::*;
use super::rk4::*;
use super::*;
use crate::analysis::lyapunov::Lyapunov;
use crate::analysis::{Accumulated, Events, PoincarePoints, RawSummary, ReducerOptions};
use crate::model::rhs::{hinge_code, AeroOrder, HingeLawKind, RhsCoefficients};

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
    kind: HingeLawKind,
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
pub(super) enum Kernel {
    Exact(VectorPath),
    Fused(FusedSet),
}

/// `march` by `kernel`, whose instructions this CPU must have (asserted).
pub(super) fn march_on(
    kind: HingeLawKind,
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
    let third = match blocks[0].aero_order {
        AeroOrder::First => false,
        AeroOrder::Third => true,
    };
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
        HingeLawKind::FreeplayStandard => law!(hinge_code::FREEPLAY_STANDARD),
        // The printed law's split steps stay exact, on the kernel's path.
        HingeLawKind::FreeplayAsPrinted => {
            if third {
                exact!(hinge_code::FREEPLAY_AS_PRINTED, true)
            } else {
                exact!(hinge_code::FREEPLAY_AS_PRINTED, false)
            }
        }
        HingeLawKind::Bilinear => law!(hinge_code::BILINEAR),
        HingeLawKind::Cubic => law!(hinge_code::CUBIC),
        HingeLawKind::Linear => law!(hinge_code::LINEAR),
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
