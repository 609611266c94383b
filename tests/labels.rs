//! Labels that do not depend on the window: for every hinge law and both aerodynamic
//! orders, the instances whose envelope growth rate is clear of the class thresholds keep
//! their class when the record window doubles. Runs the f32 RK4 mirror (the engines'
//! twin) on the paper's configs over a few airspeeds. And the periodicity of a motion
//! known in closed form: the undamped linear wing's free motion, through the real binary.

mod common;

use wingsweep::analysis::{Class, ClassifyThresholds, ReducerOptions, TrajectorySummary};
use wingsweep::config::WingConfig;
use wingsweep::model::rhs::RhsCoefficients;
use wingsweep::model::{generalized_modes, Model};
use wingsweep::reference::rk4;

/// One hinge law each: free-play (standard and as printed), bilinear, cubic hardening and
/// softening, and the linear hinge.
const CONFIGS: [&str; 6] = [
    "fig10_12_freeplay_1920",
    "fig09_freeplay_bifurcation",
    "fig13_14_bilinear",
    "fig15_16_cubic_hardening",
    "fig17_18_cubic_softening",
    "fig20_21_third_order_aero",
];

const SPEEDS_M_S: [f64; 6] = [1850.0, 1890.0, 1902.0, 1930.0, 2000.0, 2080.0];

/// How far inside a class's region sigma must sit to be "clear": this many times its
/// threshold (or its margin, for decay and growth).
const CLEAR: f64 = 3.0;

fn config(name: &str) -> WingConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/paper/{name}.toml"));
    WingConfig::from_file(&path).unwrap()
}

/// The class, when the run's envelope is clear of every threshold its rules compare.
fn clear_class(s: &TrajectorySummary, th: &ClassifyThresholds) -> Option<Class> {
    if s.class == Class::Divergent {
        return Some(Class::Divergent);
    }
    if s.beta_late_amplitude_rad < th.amplitude_floor_rad / 100.0 {
        return Some(Class::Decay);
    }
    let g = &s.envelope;
    let (sigma, se, early, late) = (g.per_s?, g.stderr_per_s?, g.early_per_s?, g.late_per_s?);
    let margin = th.stationary_per_s + th.significance_stderrs * se;
    let clear = match s.class {
        Class::Lco => sigma.abs() < th.stationary_per_s / CLEAR && late.abs() < th.stationary_per_s / CLEAR,
        Class::Decay => sigma < -CLEAR * margin && late < early * (1.0 + th.decay_straightness) / 2.0,
        Class::Growing => sigma > CLEAR * margin,
        _ => false,
    };
    clear.then_some(s.class)
}

#[test]
fn clear_instances_keep_their_class_when_the_window_doubles() {
    let (transient_s, record_s) = (3.0, 3.0);
    let mut seen = std::collections::BTreeMap::<&str, usize>::new();
    for name in CONFIGS {
        for order in [1u8, 3] {
            let mut cfg = config(name);
            cfg.aero.order = order;
            let model = Model::from_config(&cfg.spec().unwrap());
            for u in SPEEDS_M_S {
                let c = RhsCoefficients::from_model(&model, u).unwrap().cast::<f32>();
                let x0 = [0.0, 0.0, 0.5f32.to_radians(), 0.0, 0.0, 0.0];
                let run = |record: f64| {
                    let r = ReducerOptions::from_durations(1e-4, transient_s, record, 64);
                    rk4::simulate_instance(&c, x0, &r)
                };
                let short = run(record_s);
                let Some(class) = clear_class(&short, &ClassifyThresholds::default()) else { continue };
                let long = run(2.0 * record_s);
                assert_eq!(
                    long.class,
                    class,
                    "{name}, order {order}, {u} m/s: {class:?} over {record_s} s, {:?} over {} s ({:?}, then {:?})",
                    long.class,
                    2.0 * record_s,
                    short.envelope,
                    long.envelope
                );
                *seen.entry(class.as_str()).or_default() += 1;
            }
        }
    }
    // The property is not vacuous: clear cases of decay, LCO and growth or divergence.
    for class in ["decay", "lco"] {
        assert!(seen.get(class).is_some_and(|&n| n > 0), "no clear {class}: {seen:?}");
    }
    assert!(seen.get("growing").or(seen.get("divergent")).is_some_and(|&n| n > 0), "{seen:?}");
}

/// How far from 0 the exponent of the undamped linear wing may come out over its window
/// (1/s): its motion neither grows nor decays, and a finite window's estimate wanders with
/// the beating of the modes (both cases below came out within 0.006).
const NEUTRAL_LAMBDA_TOLERANCE_PER_S: f64 = 0.02;

/// Runs the real binary on the undamped wing without aerodynamics from `q0` (rad, at rest)
/// with the Lyapunov exponent and a ring long enough to tell a period from none; returns
/// its instance's class, periodicity and exponent from `instances.csv`.
fn free_motion(q0: [f64; 3]) -> (String, String, f64) {
    let dir = tempfile::tempdir().unwrap();
    let toml = format!(
        "[aero]\nenabled = false\n\n[sweep]\nspeed_from_m_s = 1900.0\nspeed_to_m_s = 1900.0\nspeed_count = 1\n\
         beta0_from_deg = {b:?}\nbeta0_to_deg = {b:?}\nbeta0_count = 1\ninitial_state = [{:?}, {:?}, 0.0, 0.0, 0.0, 0.0]\n\
         transient_s = 2.0\nduration_s = 8.0\nlyapunov = true\npoincare_capacity = 64\noutputs = [\"csv\"]\n",
        q0[0],
        q0[1],
        b = q0[2].to_degrees(),
    );
    std::fs::write(dir.path().join("free.toml"), toml).unwrap();
    let o = common::wingsweep(dir.path(), &["sweep", "--config", "free.toml", "--backend", "cpu", "--out", "R"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let mut rows = csv::Reader::from_path(dir.path().join("R/instances.csv")).unwrap();
    let head = rows.headers().unwrap().clone();
    let row = rows.records().next().unwrap().unwrap();
    let field = |name: &str| row[head.iter().position(|h| h == name).unwrap()].to_string();
    (field("class"), field("periodicity"), field("lyapunov_per_s").parse().unwrap())
}

#[test]
fn an_undamped_linear_wing_is_period_1_from_one_mode_and_quasi_periodic_from_two() {
    let mut cfg = WingConfig::default();
    cfg.aero.enabled = false;
    let m = Model::from_config(&cfg.spec().unwrap());
    assert!(m.damping.iter().all(|&b| b == 0.0), "the default wing is undamped");
    let (w2, modes) = generalized_modes(&m.stiffness, &m.inertia).unwrap();
    let (f0, f1) = (w2[0].sqrt(), w2[1].sqrt());
    assert!((f1 / f0 - (f1 / f0).round()).abs() > 0.05, "the two modes' frequencies are far from commensurate");
    // Each mode scaled to 0.01 rad at its largest.
    let mode = |k: usize| {
        let v = modes.column(k);
        let s = 0.01 / v.amax();
        [v[0] * s, v[1] * s, v[2] * s]
    };
    let (one, two) = (mode(0), mode(1));
    let (class, periodicity, lambda) = free_motion(one);
    assert_eq!((class.as_str(), periodicity.as_str()), ("lco", "period-1"), "one mode");
    assert!(lambda.abs() < NEUTRAL_LAMBDA_TOLERANCE_PER_S, "one mode: lambda {lambda} 1/s");
    let (class, periodicity, lambda) = free_motion([0, 1, 2].map(|i| one[i] + two[i]));
    assert_eq!((class.as_str(), periodicity.as_str()), ("lco", "quasi-periodic"), "two modes");
    assert!(lambda.abs() < NEUTRAL_LAMBDA_TOLERANCE_PER_S, "two modes: lambda {lambda} 1/s");
}
