//! Classes against the truth, at any window: for each hinge law and both aerodynamic
//! orders, instances that land on a stable LCO from above and from below, that come to
//! rest slowly and that grow slowly, each swept (CPU engine, settling on) with the default
//! window, one half as long and one twice as long. Every sweep must give the class of the
//! truth: the f64 Dormand-Prince reference run `TRUTH_S` from the start, judged by its own
//! last 20 s (amplitudes measured here, not by the classifier under test).

use wingsweep::analysis::Class;
use wingsweep::config::WingConfig;
use wingsweep::model::rhs::RhsCoefficients;
use wingsweep::model::Model;
use wingsweep::reference::{run_reference, DopriOptions};
use wingsweep::sweep;

/// How long the truth runs (s): past the slowest case's settling (the bilinear wing at
/// 1900 m/s from 5 deg lands on its LCO after about 55 s).
const TRUTH_S: f64 = 150.0;

/// Two amplitudes of the truth's last two 10 s this close (relative) are a stationary cycle.
const CYCLE_RTOL: f64 = 1e-3;

/// A last-10-s amplitude below this is rest (rad).
const REST_RAD: f64 = 1e-7;

/// The sweep's LCO amplitude (half the beta range of its last window) against the truth's.
const AMPLITUDE_RTOL: f64 = 2e-2;

const FREEPLAY: &str =
    "kind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\nfreeplay_law = \"standard\"";
const PRINTED: &str =
    "kind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\nfreeplay_law = \"as_printed\"";
const BILINEAR: &str =
    "kind = \"bilinear\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 1.0\ninner_stiffness_ratio = 2.0";
const CUBIC: &str = "kind = \"cubic\"\ncubic_stiffness_n_m_rad3 = 4.0e5\ncubic_sign = \"hardening\"";
const LINEAR: &str = "kind = \"linear\"";

/// What a case is meant to show (checked against its truth).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Approach {
    /// Onto a stable LCO, from well above it (beta0 over twice its amplitude).
    FromAbove,
    /// Onto a stable LCO, from well below it (beta0 under half its amplitude).
    FromBelow,
    /// To rest, still moving after the half window's transient (3 s). The printed free-play
    /// law has no slower decay on this wing: its jump clips the motion into the dead zone,
    /// where it decays at about 4.9/s.
    SlowDecay,
    /// Growing, past the default window's first pass (8 s), until it diverges or reaches a
    /// cycle from far below (beta0 under a tenth of its amplitude).
    SlowGrowth,
}

struct Case {
    hinge: &'static str,
    order: u8,
    speed_m_s: f64,
    beta0_deg: f64,
    approach: Approach,
}

const fn case(hinge: &'static str, order: u8, speed_m_s: f64, beta0_deg: f64, approach: Approach) -> Case {
    Case { hinge, order, speed_m_s, beta0_deg, approach }
}

use Approach::*;

/// The hot (spike 1) wing, hot linear flutter 1901.6 m/s.
const CASES: &[Case] = &[
    case(FREEPLAY, 1, 1928.0, 5.0, FromAbove),
    case(FREEPLAY, 1, 1952.0, 0.01, FromBelow),
    case(FREEPLAY, 1, 1884.0, 5.0, SlowDecay),
    case(FREEPLAY, 3, 1928.0, 5.0, FromAbove),
    case(FREEPLAY, 3, 1952.0, 0.01, FromBelow),
    case(FREEPLAY, 3, 1884.0, 5.0, SlowDecay),
    case(PRINTED, 1, 1960.0, 5.0, FromAbove),
    case(PRINTED, 1, 1884.0, 5.0, SlowDecay),
    case(PRINTED, 3, 1960.0, 5.0, FromAbove),
    case(PRINTED, 3, 1884.0, 5.0, SlowDecay),
    case(BILINEAR, 1, 1898.0, 0.5, FromAbove),
    case(BILINEAR, 1, 1900.0, 5.0, FromAbove),
    case(BILINEAR, 1, 1884.0, 5.0, SlowDecay),
    case(BILINEAR, 1, 1904.0, 1.258, SlowGrowth),
    case(BILINEAR, 3, 1896.0, 1.258, FromAbove),
    case(BILINEAR, 3, 1960.0, 1.258, FromBelow),
    case(BILINEAR, 3, 1884.0, 1.258, SlowDecay),
    case(CUBIC, 1, 1904.0, 0.01, FromBelow),
    case(CUBIC, 1, 1900.0, 5.0, SlowDecay),
    case(CUBIC, 3, 1904.0, 0.01, FromBelow),
    case(CUBIC, 3, 1896.0, 1.258, SlowDecay),
    case(CUBIC, 1, 1904.0, 0.002, SlowGrowth),
    case(CUBIC, 3, 1904.0, 0.002, SlowGrowth),
    case(LINEAR, 1, 1890.0, 1.0, SlowDecay),
    case(LINEAR, 1, 1904.0, 0.1, SlowGrowth),
    case(LINEAR, 3, 1896.0, 1.0, SlowDecay),
    case(LINEAR, 3, 1904.0, 0.1, FromBelow),
    case(LINEAR, 3, 1904.0, 0.002, SlowGrowth),
];

fn config(c: &Case, window: Option<(f64, f64)>) -> WingConfig {
    let window = window.map(|(t, d)| format!("transient_s = {t}\nduration_s = {d}\n")).unwrap_or_default();
    let text = format!(
        "[thermal]\nfield = \"spike1\"\n[aero]\norder = {}\n[hinge]\n{}\n[sweep]\n\
         speed_from_m_s = {s}\nspeed_to_m_s = {s}\nspeed_count = 1\n\
         beta0_from_deg = {b}\nbeta0_to_deg = {b}\nbeta0_count = 1\n{window}\
         density_beta_bins = 0\nverify_samples = 0\nverify_boundary_limit = 0\n",
        c.order,
        c.hinge,
        s = c.speed_m_s,
        b = c.beta0_deg
    );
    WingConfig::from_toml_str(&text, "truth case").unwrap()
}

/// The truth: the class of the reference's last 20 s, and its last 10 s amplitude.
#[derive(Debug, Clone, Copy)]
struct Truth {
    class: Class,
    amplitude_rad: f64,
    /// When the motion diverged, or when |beta| last exceeded 1.01 x the final amplitude.
    at_s: f64,
    /// When |beta| first reached 0.99 x the final amplitude (a cycle reached from below).
    reached_s: f64,
}

fn truth(c: &Case) -> Truth {
    let cfg = config(c, None);
    let block = RhsCoefficients::from_model(&Model::from_config(&cfg.spec().unwrap()), c.speed_m_s).unwrap();
    let red = wingsweep::analysis::ReducerOptions::from_durations(1e-4, TRUTH_S - 1.0, 1.0, 16);
    let dopri = DopriOptions { rtol: 1e-10, atol: 1e-14, ..Default::default() };
    let x0 = [0.0, 0.0, c.beta0_deg.to_radians(), 0.0, 0.0, 0.0];
    // (min, max) of beta over the last two 10 s, and |beta| at each grid time.
    let mut halves = [(f64::INFINITY, f64::NEG_INFINITY); 2];
    let mut trace: Vec<(f64, f64)> = Vec::new();
    let run = run_reference(&block, x0, &red, &dopri, |n, t, x| {
        if n % 10 == 0 {
            trace.push((t, x[2].abs()));
        }
        for (k, from) in [(0, TRUTH_S - 20.0), (1, TRUTH_S - 10.0)] {
            if t >= from && t < from + 10.0 {
                halves[k] = (halves[k].0.min(x[2]), halves[k].1.max(x[2]));
            }
        }
    })
    .unwrap();
    if let Some(at_s) = run.summary.diverged_at_s {
        return Truth { class: Class::Divergent, amplitude_rad: f64::NAN, at_s, reached_s: at_s };
    }
    let [a1, a2] = halves.map(|(lo, hi)| 0.5 * (hi - lo));
    let class = if a2 < REST_RAD {
        Class::Decay
    } else if (a2 - a1).abs() <= CYCLE_RTOL * a2 {
        Class::Lco
    } else {
        panic!("{}: the truth does not settle in {TRUTH_S} s ({a1:.4e}, {a2:.4e} rad)", name(c))
    };
    let at_s = trace.iter().rev().find(|p| p.1 > 1.01 * a2.max(REST_RAD)).map_or(0.0, |p| p.0);
    let reached_s = trace.iter().find(|p| p.1 >= 0.99 * a2).map_or(0.0, |p| p.0);
    Truth { class, amplitude_rad: a2, at_s, reached_s }
}

fn name(c: &Case) -> String {
    let hinge = c.hinge.lines().map(|l| l.split('=').nth(1).unwrap_or("").trim().trim_matches('"')).collect::<Vec<_>>();
    format!("{:?} order {} at {} m/s from {} deg ({:?})", hinge, c.order, c.speed_m_s, c.beta0_deg, c.approach)
}

/// The case is what it claims to be.
fn check_approach(c: &Case, t: &Truth) {
    let beta0 = c.beta0_deg.to_radians();
    let ok = match c.approach {
        FromAbove => t.class == Class::Lco && beta0 > 2.0 * t.amplitude_rad,
        FromBelow => t.class == Class::Lco && beta0 < 0.5 * t.amplitude_rad,
        SlowDecay => t.class == Class::Decay && t.at_s > 3.0,
        SlowGrowth => {
            (t.class == Class::Divergent && t.at_s > 8.0)
                || (t.class == Class::Lco && beta0 < 0.1 * t.amplitude_rad && t.reached_s > 8.0)
        }
    };
    assert!(ok, "{}: the truth is {t:?}", name(c));
}

#[test]
fn every_case_gets_its_true_class_from_the_default_window_half_of_it_and_twice_it() {
    // The windows: the default one (a [sweep] that leaves them out: 6 s, 8 s), half, twice.
    let windows = [None, Some((3.0, 4.0)), Some((12.0, 16.0))];
    let laws: std::collections::BTreeSet<(&str, u8)> = CASES.iter().map(|c| (c.hinge, c.order)).collect();
    assert_eq!(laws.len(), 10, "each of five hinge laws with both aero orders");
    let (mut wrong, mut table) = (Vec::new(), Vec::new());
    for c in CASES {
        let t = truth(c);
        check_approach(c, &t);
        for w in windows {
            let run = sweep::execute(sweep::plan(&config(c, w)).unwrap(), None, None, "test".into(), |_| {}).unwrap();
            let s = &run.held.as_ref().unwrap().summaries[0];
            let amplitude = 0.5 * (s.q_max_rad[2] - s.q_min_rad[2]);
            let amplitude_ok =
                t.class != Class::Lco || (amplitude - t.amplitude_rad).abs() <= AMPLITUDE_RTOL * t.amplitude_rad;
            let duration_s = run.held.as_ref().unwrap().durations_s[0];
            table.push(format!("{} window {w:?}: {:?} ({amplitude:.4e} rad after {duration_s} s)", name(c), s.class));
            if s.class != t.class || !amplitude_ok {
                wrong.push(format!("{} window {w:?}: {:?} {amplitude:.4e}, truth {t:?}", name(c), s.class));
            }
        }
    }
    assert!(wrong.is_empty(), "{}\n\nall runs:\n{}", wrong.join("\n"), table.join("\n"));
}
