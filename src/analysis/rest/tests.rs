use super::*;
use crate::analysis::{EnvelopeGrowth, PoincarePoints};
use crate::config::{CubicSign, FreeplayLaw, WingConfig};
use crate::model::Model;
use crate::reference::rk4;
use crate::zoo;

fn block(cfg: &WingConfig, u: f64) -> RhsCoefficients<f64> {
    RhsCoefficients::from_model(&Model::from_config(&cfg.spec().unwrap()), u).unwrap()
}

fn certificate(c: &RhsCoefficients<f64>) -> RestCertificate {
    RestCertificate::of_block(c, &ClassifyThresholds::default())
}

/// Marches `x` on for `span_s` (f64 RK4 at 1e-4 s, split at the kinks), calling `each`.
fn march(c: &RhsCoefficients<f64>, x: [f64; 6], span_s: f64, mut each: impl FnMut(&[f64; 6])) -> [f64; 6] {
    let mut x = x;
    for _ in 0..(span_s / 1e-4).round() as u64 {
        x = rk4::step(c, &x, 1e-4);
        each(&x);
    }
    x
}

/// States along the motions from rest with beta0 = each of `beta0_rad`, every 0.173 s for
/// `span_s`: the states a sweep's instances pass through.
fn states(c: &RhsCoefficients<f64>, beta0_rad: &[f64], span_s: f64) -> Vec<[f64; 6]> {
    let mut out = Vec::new();
    for &b in beta0_rad {
        let mut n = 0;
        march(c, [0.0, 0.0, b, 0.0, 0.0, 0.0], span_s, |x| {
            n += 1;
            if n % 1730 == 0 && x.iter().all(|v| v.is_finite() && v.abs() < 10.0) {
                out.push(*x);
            }
        });
    }
    out
}

/// The state's size: the largest angle, or rate / 300 rad/s.
fn norm(x: &[f64; 6]) -> f64 {
    x.iter().enumerate().map(|(i, v)| if i < 3 { v.abs() } else { v.abs() / 300.0 }).fold(0.0, f64::max)
}

#[test]
fn a_stable_linear_wing_certifies_its_states_and_one_past_flutter_none() {
    // The cold linear wing flutters at 2157.7 m/s.
    let cfg = zoo::cold_linear_wing();
    let below = certificate(&block(&cfg, 2000.0));
    assert!(!below.is_empty());
    assert!(below.certifies(&[0.0, 0.0, 0.05, 0.0, 0.0, 0.0]));
    assert!(below.certifies(&[1e-3, -2e-3, 0.02, 0.5, -0.3, 4.0]));
    assert!(!below.certifies(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]));
    // Far enough that a bound of N_beta reaches past the divergence bound.
    assert!(!below.certifies(&[0.0, 0.0, 1.49, 0.0, 0.0, 0.0]));
    assert!(certificate(&block(&cfg, 2300.0)).is_empty());
    // At the flutter speed itself the flutter mode is neutral: no rest to be certain of.
    let flutter = crate::linear::scan(&Model::from_config(&cfg.spec().unwrap()), crate::linear::DEFAULT_SCAN)
        .unwrap()
        .first_flutter()
        .unwrap()
        .speed_m_s;
    assert!(certificate(&block(&cfg, flutter)).is_empty(), "at {flutter} m/s");
}

/// The piecewise-linear wings, with speeds where their rest is stable.
fn piecewise_wings() -> Vec<(&'static str, WingConfig, f64)> {
    let mut out = Vec::new();
    for &u in &[1850.0, 1898.0, 1950.0, 2050.0] {
        out.push(("free-play", zoo::spike1_freeplay_wing(FreeplayLaw::Standard), u));
        out.push(("printed free-play", zoo::spike1_freeplay_wing(FreeplayLaw::AsPrinted), u));
        out.push(("bilinear", zoo::spike1_bilinear_wing(), u));
    }
    out
}

#[test]
fn what_a_piecewise_wing_certifies_stays_in_its_region_and_comes_to_rest() {
    let mut checked = 0;
    for (name, cfg, u) in piecewise_wings() {
        let c = block(&cfg, u);
        let cert = certificate(&c);
        let delta = c.hinge.delta_rad;
        let all = states(&c, &[0.5 * delta, 0.9 * delta, 3.0 * delta, 30.0 * delta], 20.0);
        let certified: Vec<[f64; 6]> = all.iter().copied().filter(|x| cert.certifies(x)).collect();
        assert!(!certified.is_empty(), "{name} at {u} m/s: none of {} states certified", all.len());
        for x in certified.iter().take(12) {
            let start = norm(x);
            let region = c.hinge.region_of(x[2]);
            let end = march(&c, *x, 30.0, |y| {
                assert_eq!(c.hinge.region_of(y[2]), region, "{name} at {u} m/s from {x:?}: left its region");
            });
            assert!(norm(&end) < 1e-2 * start, "{name} at {u} m/s from {x:?}: {end:?}");
            checked += 1;
        }
    }
    assert!(checked > 60, "only {checked} certified states checked");
}

#[test]
fn the_cubic_bound_certifies_near_rest_and_what_it_certifies_comes_to_rest() {
    let mut third_order = zoo::spike1_freeplay_wing(FreeplayLaw::Standard);
    third_order.aero.order = 3;
    let mut linear_third = zoo::cold_linear_wing();
    linear_third.aero.order = 3;
    let cases = [
        ("hardening cubic", zoo::spike1_cubic_wing(1e6, CubicSign::Hardening), 1850.0, 0.02),
        ("softening cubic", zoo::spike1_cubic_wing(1e6, CubicSign::Softening), 1850.0, 0.02),
        ("third-order free-play", third_order, 1950.0, 2e-4),
        ("third-order linear", linear_third, 2000.0, 0.05),
    ];
    for (name, cfg, u, reach) in cases {
        let c = block(&cfg, u);
        let cert = certificate(&c);
        let all = states(&c, &[0.1 * reach, 0.3 * reach, reach], 20.0);
        let certified: Vec<[f64; 6]> = all.iter().copied().filter(|x| cert.certifies(x)).collect();
        assert!(certified.len() >= 20, "{name}: {} certified", certified.len());
        for x in certified.iter().take(8) {
            let end = march(&c, *x, 30.0, |_| {});
            assert!(norm(&end) < 1e-2 * norm(x), "{name} from {x:?}: {end:?}");
        }
    }
}

fn summary(class: Class, late_amplitude_rad: f64) -> TrajectorySummary {
    TrajectorySummary {
        class,
        diverged_at_s: None,
        q_min_rad: [0.0; 3],
        q_max_rad: [0.0; 3],
        q_rms_rad: [0.0; 3],
        beta_early_amplitude_rad: late_amplitude_rad,
        beta_late_amplitude_rad: late_amplitude_rad,
        poincare: PoincarePoints::default(),
        poincare_count: 0,
        fundamental_hz: None,
        poincare_distinct: 0,
        periodicity: None,
        envelope: EnvelopeGrowth { per_s: None, stderr_per_s: None, early_per_s: None, late_per_s: None },
        lyapunov: None,
    }
}

#[test]
fn confirm_keeps_decay_for_rest_and_sends_a_fall_far_above_the_floor_on() {
    let th = ClassifyThresholds::default();
    let c = block(&zoo::spike1_bilinear_wing(), 1850.0);
    let cert = certificate(&c);
    let near = [0.0, 0.0, 1e-6, 0.0, 0.0, 0.0];
    let far = [0.0, 0.0, 5e-3, 0.0, 0.0, 0.0];
    assert!(cert.certifies(&near) && !cert.certifies(&far));
    let confirmed = |class, amp, x: &[f64; 6]| {
        let mut s = summary(class, amp);
        confirm(&mut s, &cert, x, &th);
        s.class
    };
    assert_eq!(confirmed(Class::Decay, 5e-3, &far), Class::Unsettled);
    assert_eq!(confirmed(Class::Decay, 1e-9, &far), Class::Decay, "below the floor: at rest");
    assert_eq!(confirmed(Class::Decay, 1e-6, &near), Class::Decay);
    assert_eq!(confirmed(Class::Unsettled, 1e-6, &near), Class::Decay);
    assert_eq!(confirmed(Class::Lco, 5e-3, &far), Class::Lco);
    assert_eq!(confirmed(Class::Divergent, 1e-6, &near), Class::Divergent);
    assert_eq!(confirmed(Class::Growing, 5e-3, &far), Class::Growing);
}
