//! The vector blocks against the scalar mirror, to the bit.

use super::march::*;
use super::model::*;
use super::reduce::*;
use super::*;
use crate::analysis::{Events, ReducerOptions};
use crate::config::{FreeplayLaw, HingeConfig, HingeKind, WingConfig};
use crate::model::rhs::{hinge_code, HingeLawKind, RhsCoefficients};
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
            let m = Model::from_config(&cfg.spec().unwrap());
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
        let printed = b32[law * 4].hinge.kind == HingeLawKind::FreeplayAsPrinted;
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
                assert!((a - b).abs() <= FUSED_BETA_BOUND_REL_TOL * scale, "{set:?} law {law} lane {l}: {a} vs {b}");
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
        if b32[law * 4].hinge.kind == HingeLawKind::FreeplayAsPrinted {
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
    let law = (0..10).find(|&k| b32[k * 4].hinge.kind == HingeLawKind::FreeplayStandard).unwrap();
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
