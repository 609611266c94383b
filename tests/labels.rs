//! Labels that do not depend on the window: for every hinge law and both aerodynamic
//! orders, the instances whose envelope growth rate is clear of the class thresholds keep
//! their class when the record window doubles. Runs the f32 RK4 mirror (the engines'
//! twin) on the paper's configs over a few airspeeds.

use wingsweep::analysis::{Class, ClassifyThresholds, ReducerOptions, TrajectorySummary};
use wingsweep::config::WingConfig;
use wingsweep::model::rhs::RhsCoefficients;
use wingsweep::model::Model;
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
            let model = Model::from_config(&cfg).unwrap();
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
