//! Paper reproduction: every result of the paper (docs/reproduction.md) recomputed from the
//! configs in `configs/paper/`, compared with the paper's numbers in one table, with the
//! trends the paper states checked. `--quick` shrinks the grids and durations for CI.

use serde::Serialize;

use crate::analysis::{spectrum, Class, ReducerOptions, TrajectorySummary};
use crate::config::{FieldName, WingConfig, WingSpec};
use crate::error::Result;
use crate::gpu::GpuContext;
use crate::linear::{self, ScanRange};
use crate::model::rhs::RhsCoefficients;
use crate::model::Model;
use crate::paper;
use crate::plot::{self, Mark, Panel, Series};
use crate::reference::{run_reference, DopriOptions};
use crate::report::figures;
use crate::sweep::{self, SweepRun};

/// The configs, embedded so the reproduction runs from any folder.
pub const PAPER_CONFIGS: [(&str, &str); 13] = [
    ("fig06_flutter", include_str!("../../configs/paper/fig06_flutter.toml")),
    ("fig07_linear_response", include_str!("../../configs/paper/fig07_linear_response.toml")),
    ("fig08_blended_fields", include_str!("../../configs/paper/fig08_blended_fields.toml")),
    ("fig09_freeplay_bifurcation", include_str!("../../configs/paper/fig09_freeplay_bifurcation.toml")),
    ("fig10_12_freeplay_1920", include_str!("../../configs/paper/fig10_12_freeplay_1920.toml")),
    ("fig13_14_bilinear", include_str!("../../configs/paper/fig13_14_bilinear.toml")),
    ("fig15_16_cubic_hardening", include_str!("../../configs/paper/fig15_16_cubic_hardening.toml")),
    ("fig17_18_cubic_softening", include_str!("../../configs/paper/fig17_18_cubic_softening.toml")),
    ("fig20_21_third_order_aero", include_str!("../../configs/paper/fig20_21_third_order_aero.toml")),
    ("fig22_third_order_freeplay", include_str!("../../configs/paper/fig22_third_order_freeplay.toml")),
    ("fig23_26_sensitivity_cubic", include_str!("../../configs/paper/fig23_26_sensitivity_cubic.toml")),
    ("fig23_26_sensitivity_freeplay", include_str!("../../configs/paper/fig23_26_sensitivity_freeplay.toml")),
    ("fig23_26_sensitivity_bilinear", include_str!("../../configs/paper/fig23_26_sensitivity_bilinear.toml")),
];

/// One config by name.
pub fn paper_config(name: &str) -> Result<WingConfig> {
    paper_spec(name).map(WingSpec::into_config)
}

/// One config by name, checked (for a figure that builds its models from it unchanged).
fn paper_spec(name: &str) -> Result<WingSpec> {
    let (_, text) = PAPER_CONFIGS.iter().find(|(n, _)| *n == name).expect("known paper config");
    WingSpec::from_toml_str(text, &format!("configs/paper/{name}.toml"))
}

/// One row of the comparison table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub figure: String,
    pub item: String,
    pub paper: String,
    pub ours: String,
    pub difference: String,
    pub why: String,
}

/// The trends the paper states, as checked on our runs.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Trends {
    pub hot_flutter_below_cold: bool,
    pub spike1_worst_field: bool,
    pub freeplay_amplitude_proportional_to_delta: bool,
    pub bilinear_amplitude_proportional_to_delta: bool,
    pub softening_amplitude_grows_with_speed: bool,
    pub cubic_lco_later_than_linear_settles: bool,
}

/// The whole reproduction.
pub struct Report {
    pub rows: Vec<Row>,
    pub trends: Trends,
    /// Each figure, or why it could not be drawn (the rest of the report stands).
    pub figures: Vec<(String, Result<Vec<u8>>)>,
    pub device: String,
    pub quick: bool,
}

fn row(figure: &str, item: &str, paper: &str, ours: String, difference: String, why: &str) -> Row {
    Row { figure: figure.into(), item: item.into(), paper: paper.into(), ours, difference, why: why.into() }
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map(|v| format!("{v:.1} {unit}")).unwrap_or_else(|| "none in range".into())
}

fn diff(ours: Option<f64>, paper: f64, unit: &str) -> String {
    ours.map(|v| format!("{:+.1} {unit}", v - paper)).unwrap_or_else(|| "-".into())
}

struct Ctx<'a> {
    quick: bool,
    gpu: Option<&'a GpuContext>,
    log: &'a mut dyn FnMut(&str),
}

impl Ctx<'_> {
    /// Runs a paper sweep, shrunk in quick mode.
    fn sweep(&mut self, mut config: WingConfig) -> Result<SweepRun> {
        if self.quick {
            let s = &mut config.sweep;
            s.speed_count = s.speed_count.div_ceil(4).max(2);
            s.beta0_count = if s.beta0_count > 1 { 5 } else { 1 };
            let ratio = 0.5;
            s.transient_s *= ratio;
            s.duration_s *= ratio;
        }
        config.sweep.verify_samples = 0;
        let plan = sweep::plan(&config)?;
        (self.log)(&format!("  sweep: {} instances", plan.instance_count()));
        let reason = "reproduce: the engine chosen for the whole report".to_string();
        sweep::execute(plan, self.gpu, None, reason, |_| {})
    }

    /// The same sweep hot (as configured) and cold (no heating) over `cold_speeds_m_s`.
    fn hot_and_cold(&mut self, config: &WingConfig, cold_speeds_m_s: (f64, f64)) -> Result<(SweepRun, SweepRun)> {
        let hot = self.sweep(config.clone())?;
        let mut cold = config.clone();
        cold.thermal.field = FieldName::None;
        (cold.sweep.speed_from_m_s, cold.sweep.speed_to_m_s) = cold_speeds_m_s;
        Ok((hot, self.sweep(cold)?))
    }

    fn seconds(&self, full: f64) -> f64 {
        if self.quick {
            full * 0.3
        } else {
            full
        }
    }
}

/// The airspeeds of the report's linear flutter scans.
const FLUTTER_SCAN: ScanRange = ScanRange { from_m_s: 400.0, to_m_s: 4000.0, step_m_s: 5.0 };

fn flutter_speed(model: &Model) -> Result<Option<(f64, f64)>> {
    Ok(linear::scan(model, FLUTTER_SCAN)?.first_flutter().map(|c| (c.speed_m_s, c.frequency_hz)))
}

/// A reference run with the samples of beta kept.
fn simulate(
    config: &WingConfig,
    u: f64,
    x0: [f64; 6],
    duration_s: f64,
    transient_s: f64,
) -> Result<(TrajectorySummary, Vec<(f64, f64)>)> {
    let model = Model::from_config(&config.spec()?);
    let c = RhsCoefficients::from_model(&model, u)?;
    let red = ReducerOptions::from_durations(1e-4, transient_s, duration_s - transient_s, 4096);
    let mut beta = Vec::with_capacity(red.total_steps() as usize + 1);
    let run = run_reference(&c, x0, &red, &DopriOptions::default(), |_, t, x| beta.push((t, x[2])))?;
    Ok((run.summary, beta))
}

/// At most ~4000 evenly spaced points of a long series, for plotting.
fn thin(v: &[(f64, f64)]) -> Vec<(f64, f64)> {
    v.iter().step_by((v.len() / 4000).max(1)).copied().collect()
}

/// beta versus time, one line per (label, samples).
fn beta_time_panel(title: &str, lines: &[(&str, &[(f64, f64)])]) -> Panel {
    Panel {
        title: title.into(),
        x_label: "Time (s)".into(),
        y_label: "beta (rad)".into(),
        series: lines
            .iter()
            .enumerate()
            .map(|(k, (label, b))| Series {
                label: (*label).into(),
                points: thin(b),
                mark: Mark::Line,
                colour: Some(k),
            })
            .collect(),
        markers_x: vec![],
        reference_y: None,
    }
}

/// The record-window states of a reference run, at most `keep` of them evenly spaced.
fn record_states(
    config: &WingConfig,
    u: f64,
    x0: [f64; 6],
    duration_s: f64,
    transient_s: f64,
    keep: usize,
) -> Result<Vec<[f64; 6]>> {
    let model = Model::from_config(&config.spec()?);
    let c = RhsCoefficients::from_model(&model, u)?;
    let red = ReducerOptions::from_durations(1e-4, transient_s, duration_s - transient_s, 16);
    let every = (red.record_steps as usize / keep.max(1)).max(1) as u64;
    let mut out = Vec::new();
    run_reference(&c, x0, &red, &DopriOptions::default(), |n, _, x| {
        if n > red.transient_steps && n % every == 0 {
            out.push(*x);
        }
    })?;
    Ok(out)
}

/// Three phase plots (each DOF against its rate), like the paper's Figs 11 and 14.
fn phase_panels(states: &[[f64; 6]], what: &str) -> Vec<Panel> {
    ["gamma", "theta", "beta"]
        .iter()
        .enumerate()
        .map(|(i, n)| Panel {
            title: format!("{what}: {n}"),
            x_label: format!("{n} (rad)"),
            y_label: format!("d{n}/dt (rad/s)"),
            series: vec![Series {
                label: "record window".into(),
                points: states.iter().map(|x| (x[i], x[i + 3])).collect(),
                mark: Mark::Line,
                colour: Some(i),
            }],
            markers_x: vec![],
            reference_y: None,
        })
        .collect()
}

fn lco_amplitude_ratio(name: &str, u: f64) -> Result<f64> {
    let mut amps = Vec::new();
    for scale in [1.0, 2.0] {
        let mut c = paper_config(name)?;
        c.hinge.freeplay_law = c.hinge.freeplay_law.map(|_| crate::config::FreeplayLaw::Standard);
        let delta = c.hinge.delta_rad.expect("piecewise") * scale;
        c.hinge.delta_rad = Some(delta);
        let (s, _) = simulate(&c, u, [0.0, 0.0, 5.0 * delta, 0.0, 0.0, 0.0], 4.0, 3.0)?;
        amps.push(s.q_max_rad[2]);
    }
    Ok(amps[1] / amps[0])
}

/// The Poincare points of the `lco` instances, one series per beta0, and the instances with
/// no attractor marked along the top (`crate::report::figures::shown_apart`).
fn bifurcation_panel(run: &SweepRun, title: &str) -> Panel {
    let mut series: Vec<Series> = run
        .plan
        .beta0_rad
        .iter()
        .enumerate()
        .map(|(bi, b)| Series {
            label: format!("beta0 = {:.3} deg", b.to_degrees()),
            points: run
                .held_summaries()
                .filter(|(m, s)| m.beta_index == bi && figures::drawn_on_branch(s.class))
                .flat_map(|(m, s)| s.poincare.iter().map(move |p| (m.speed_m_s, p.beta_rad)))
                .collect(),
            mark: Mark::Dots,
            colour: None,
        })
        .collect();
    let apart = run.held_summaries().filter(|(_, s)| figures::shown_apart(s.class)).map(|(m, _)| m.speed_m_s).collect();
    series.extend(figures::no_attractor_strip(&series, apart));
    Panel {
        title: title.into(),
        x_label: "Airspeed (m/s)".into(),
        y_label: "beta at beta_dot = 0 (rad)".into(),
        series,
        markers_x: vec![],
        reference_y: None,
    }
}

/// (lowest, highest) LCO speed of one beta0 row (decay pockets in between are counted by
/// `SweepRun::lco_ranges`).
fn lco_band(run: &SweepRun, beta_index: usize) -> (Option<f64>, Option<f64>) {
    run.lco_ranges().get(beta_index).map_or((None, None), |r| (r.onset_m_s, r.end_m_s))
}

/// What the report's figures add to as they run, in order: the rows, the trends, the
/// figures, and the two results a later figure starts from.
struct Study<'a> {
    cx: Ctx<'a>,
    rows: Vec<Row>,
    trends: Trends,
    figures: Vec<(String, Result<Vec<u8>>)>,
    /// Fig 6's hot linear flutter speed, where Fig 7's response is taken.
    hot_flutter_m_s: Option<f64>,
    /// Fig 9's hot free-play LCO onset, from which Figs 10-12 take their speed.
    freeplay_onset_m_s: Option<f64>,
}

/// One figure (or group of figures) of the paper: what it runs, measures and draws.
type Figure = fn(&mut Study<'_>) -> Result<()>;

/// The paper's figures in the report's order, each with the line `log` hears.
const FIGURES: [(&str, Figure); 11] = [
    ("Fig 6: linear flutter, cold and hot", fig06_flutter),
    ("Fig 8: temperature fields", fig08_fields),
    ("Fig 7: linear response at the hot flutter speed", fig07_response),
    ("Fig 9: free-play bifurcation", fig09_freeplay),
    ("Figs 10-12: free-play response and spectrum", fig10_12_freeplay_response),
    ("Figs 13-14: bilinear", fig13_14_bilinear),
    ("Figs 15-16: cubic hardening", fig15_16_hardening),
    ("Figs 17-18: cubic softening", fig17_18_softening),
    ("Figs 20-21: third-order aero", fig20_21_third_order),
    ("Fig 22: third-order aero with free-play", fig22_third_order_freeplay),
    ("Figs 23-26: sensitivity to beta0", fig23_26_sensitivity),
];

/// Runs everything; `log` hears progress.
pub fn run(quick: bool, gpu: Option<&GpuContext>, log: &mut dyn FnMut(&str)) -> Result<Report> {
    let device = gpu
        .map(|g| g.summary.to_string())
        .unwrap_or_else(|| format!("CPU engine ({} threads)", rayon::current_num_threads()));
    let cx = Ctx { quick, gpu, log };
    let mut st = Study {
        cx,
        rows: Vec::new(),
        trends: Trends::default(),
        figures: Vec::new(),
        hot_flutter_m_s: None,
        freeplay_onset_m_s: None,
    };
    for (title, figure) in FIGURES {
        (st.cx.log)(title);
        figure(&mut st)?;
    }
    let Study { rows, trends, figures, .. } = st;
    Ok(Report { rows, trends, figures, device, quick })
}

/// Fig 6: cold and hot flutter.
fn fig06_flutter(st: &mut Study<'_>) -> Result<()> {
    let Study { rows, trends, figures, hot_flutter_m_s, .. } = st;
    let c6 = paper_spec("fig06_flutter")?;
    let cold = Model::cold(&c6);
    let hot = Model::from_config(&c6);
    let range = FLUTTER_SCAN;
    let (cold_scan, hot_scan) = (linear::scan(&cold, range)?, linear::scan(&hot, range)?);
    let uc = cold_scan.first_flutter().map(|c| c.speed_m_s);
    let uh = hot_scan.first_flutter().map(|c| c.speed_m_s);
    rows.push(row(
        "6",
        "cold linear flutter speed",
        paper::says::COLD_FLUTTER,
        opt(uc, "m/s"),
        diff(uc, paper::COLD_FLUTTER_M_S, "m/s"),
        "the default set is calibrated to it (docs/model.md, the calibrated default set)",
    ));
    rows.push(row(
        "6",
        "hot (spike1) linear flutter speed",
        paper::says::HOT_FLUTTER,
        opt(uh, "m/s"),
        diff(uh, paper::HOT_FLUTTER_M_S, "m/s"),
        "the spike1 amplitudes are calibrated to it (configs/thermal_calibration.md)",
    ));
    let drop = uc.zip(uh).map(|(c, h)| c - h);
    rows.push(row(
        "6",
        "flutter speed drop from heating",
        paper::says::HEATING_FLUTTER_DROP,
        opt(drop, "m/s"),
        diff(drop, paper::HEATING_FLUTTER_DROP_M_S, "m/s"),
        "follows from the two calibrated speeds",
    ));
    trends.hot_flutter_below_cold = matches!((uc, uh), (Some(c), Some(h)) if h < c);
    figures.push((
        "fig06_frequency_damping.png".to_string(),
        crate::plot::flutter::frequency_damping_figure(
            &[("cold", &cold_scan), ("spike1", &hot_scan)],
            "Fig 6: frequency and damping, cold (solid) and spike1 (dashed)",
        ),
    ));
    *hot_flutter_m_s = uh;
    Ok(())
}

/// Fig 8: the four fields and blends between them.
fn fig08_fields(st: &mut Study<'_>) -> Result<()> {
    let quick = st.cx.quick;
    let Study { rows, trends, figures, .. } = st;
    let c8 = paper_spec("fig08_blended_fields")?;
    let cold8 = Model::cold(&c8);
    let mut speeds = Vec::new();
    for f in [FieldName::Hot1, FieldName::Hot2, FieldName::Spike1, FieldName::Spike2] {
        speeds.push((f, flutter_speed(&Model::heated(&c8, &cold8, &c8.heating_with(f)?))?.map(|s| s.0)));
    }
    let worst = speeds.iter().filter_map(|(f, u)| u.map(|u| (*f, u))).min_by(|a, b| a.1.total_cmp(&b.1));
    trends.spike1_worst_field = worst.map(|w| w.0) == Some(FieldName::Spike1);
    let list = speeds.iter().map(|(f, u)| format!("{} {}", f.as_str(), opt(*u, "m/s"))).collect::<Vec<_>>().join(", ");
    rows.push(row(
        "8",
        "worst temperature field",
        paper::says::WORST_FIELD,
        worst.map(|w| w.0.as_str().to_string()).unwrap_or_default(),
        if trends.spike1_worst_field { "same".into() } else { "differs".into() },
        &format!("spike1 concentrates the heat where the modulus falls fastest; {list}"),
    ));
    let steps = if quick { 5 } else { 11 };
    let mut series = Vec::new();
    for (k, (a, b)) in [
        (FieldName::Hot2, FieldName::Hot1),
        (FieldName::Spike2, FieldName::Spike1),
        (FieldName::Hot1, FieldName::Spike1),
    ]
    .into_iter()
    .enumerate()
    {
        let pts: Vec<(f64, f64)> = linear::blend_scan(&c8, &cold8, (a, b), steps, FLUTTER_SCAN)?
            .into_iter()
            .filter_map(|p| p.flutter.map(|c| (p.weight, c.speed_m_s)))
            .collect();
        series.push(Series {
            label: format!("{} -> {}", a.as_str(), b.as_str()),
            points: pts,
            mark: Mark::Line,
            colour: Some(k),
        });
    }
    figures.push((
        "fig08_blended_fields.png".into(),
        plot::render_panels(
            "Fig 8: flutter speed over blended temperature fields",
            &[Panel {
                title: "linear blends".into(),
                x_label: "Blend weight (-)".into(),
                y_label: "Flutter speed (m/s)".into(),
                series,
                markers_x: vec![],
                reference_y: None,
            }],
            1000,
            520,
        ),
    ));
    Ok(())
}

/// Fig 7: linear response at the hot flutter speed.
fn fig07_response(st: &mut Study<'_>) -> Result<()> {
    let Study { cx, rows, figures, hot_flutter_m_s, .. } = st;
    let c7 = paper_config("fig07_linear_response")?;
    let u7 = hot_flutter_m_s.unwrap_or(paper::HOT_FLUTTER_M_S);
    let d7 = cx.seconds(10.0);
    let x0 = [0.0, 0.0, 1f64.to_radians(), 0.0, 0.0, 0.0];
    let (hot7, hot_beta) = simulate(&c7, u7, x0, d7, 0.5 * d7)?;
    let mut cold_cfg = c7.clone();
    cold_cfg.thermal.field = FieldName::None;
    let (cold7, cold_beta) = simulate(&cold_cfg, u7, x0, d7, 0.5 * d7)?;
    let ratio = |s: &TrajectorySummary| s.beta_late_amplitude_rad / s.beta_early_amplitude_rad;
    rows.push(row(
        "7",
        "hot structure at its flutter speed",
        paper::says::HOT_AT_ITS_FLUTTER_SPEED,
        format!("{} (late/early amplitude {:.3})", hot7.class.as_str(), ratio(&hot7)),
        "-".into(),
        "at the located crossing the flutter mode has zero damping",
    ));
    rows.push(row(
        "7",
        "cold structure at the hot flutter speed",
        paper::says::COLD_AT_HOT_FLUTTER_SPEED,
        format!("{} (late/early amplitude {:.3})", cold7.class.as_str(), ratio(&cold7)),
        "-".into(),
        "the cold flutter speed is 256 m/s higher",
    ));
    figures.push((
        "fig07_linear_response.png".into(),
        plot::render_panels(
            &format!("Fig 7: linear response at {u7:.1} m/s"),
            &[beta_time_panel("beta, hot and cold", &[("hot (spike1)", &hot_beta), ("cold", &cold_beta)])],
            1100,
            450,
        ),
    ));
    Ok(())
}

/// Fig 9: free-play bifurcation, hot and cold.
fn fig09_freeplay(st: &mut Study<'_>) -> Result<()> {
    let Study { cx, rows, figures, freeplay_onset_m_s, .. } = st;
    let c9 = paper_config("fig09_freeplay_bifurcation")?;
    let (hot9, cold9) = cx.hot_and_cold(&c9, (2140.0, 2400.0))?;
    let (on_h, end_h) = lco_band(&hot9, 0);
    let (on_c, end_c) = lco_band(&cold9, 0);
    let bound = hot9
        .held_summaries()
        .map(|(_, s)| s)
        .filter(|s| s.class == Class::Lco)
        .map(|s| s.q_max_rad[2])
        .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))));
    rows.push(row(
        "9",
        "free-play LCO onset (hot)",
        paper::says::FREEPLAY_LCO_ONSET,
        opt(on_h, "m/s"),
        diff(on_h, paper::FREEPLAY_LCO_ONSET_M_S, "m/s"),
        "Table 1 is missing: the calibrated set reproduces the linear speeds, not the nonlinear onsets",
    ));
    rows.push(row(
        "9",
        "free-play LCO region end (hot)",
        paper::says::FREEPLAY_LCO_END,
        opt(end_h, "m/s"),
        diff(end_h, paper::FREEPLAY_LCO_END_M_S, "m/s"),
        "the highest LCO speed; the scan end means LCOs persist to the end of the scan",
    ));
    rows.push(row(
        "9",
        "free-play LCO amplitude bound (hot)",
        paper::says::FREEPLAY_LCO_BOUND,
        bound.map(|b| format!("+-{b:.2e} rad")).unwrap_or_else(|| "no LCO".into()),
        bound
            .map(|b| format!("{:+.1} %", (b / paper::FREEPLAY_LCO_BOUND_RAD - 1.0) * 100.0))
            .unwrap_or_else(|| "-".into()),
        "the printed law's jump bounds the motion just outside delta, as docs/model.md predicts",
    ));
    let width = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| b - a);
    rows.push(row(
        "9",
        "LCO speed range, hot vs cold",
        paper::says::FREEPLAY_LCO_RANGES,
        format!("{} vs {}", opt(width(on_h, end_h), "m/s"), opt(width(on_c, end_c), "m/s")),
        "-".into(),
        "ranges are cut at the scan ends where the LCO persists",
    ));
    figures.push((
        "fig09_freeplay_bifurcation.png".into(),
        plot::render_panels(
            "Fig 9: free-play bifurcation (printed law), hot and cold",
            &[bifurcation_panel(&hot9, "hot (spike1)"), bifurcation_panel(&cold9, "cold")],
            1100,
            420,
        ),
    ));
    *freeplay_onset_m_s = on_h;
    Ok(())
}

/// Figs 10-12: the free-play response at 1920 m/s.
fn fig10_12_freeplay_response(st: &mut Study<'_>) -> Result<()> {
    let Study { cx, rows, figures, freeplay_onset_m_s, .. } = st;
    let c10 = paper_config("fig10_12_freeplay_1920")?;
    let u10 = match *freeplay_onset_m_s {
        Some(o) if o > paper::FREEPLAY_LCO_ONSET_M_S => {
            paper::FREEPLAY_RESPONSE_SPEED_M_S + (o - paper::FREEPLAY_LCO_ONSET_M_S)
        }
        _ => paper::FREEPLAY_RESPONSE_SPEED_M_S,
    };
    let d10 = cx.seconds(10.0);
    let (s10, beta10) = simulate(&c10, u10, [0.0, 0.0, 2e-4, 0.0, 0.0, 0.0], d10, 0.6 * d10)?;
    let rec: Vec<f64> = beta10.iter().filter(|(t, _)| *t > 0.6 * d10).map(|p| p.1).collect();
    let spec = spectrum::amplitude_spectrum(&rec, 1e-4);
    let peaks = spectrum::peaks(&spec, 1e-3, 8);
    let mut pk: Vec<f64> = peaks.iter().map(|p| p.frequency_hz).collect();
    pk.sort_by(f64::total_cmp);
    rows.push(row(
        "10-12",
        "free-play fundamental (hot)",
        paper::says::FREEPLAY_FUNDAMENTAL,
        format!("{} at {u10:.0} m/s ({})", opt(s10.fundamental_hz, "Hz"), s10.class.as_str()),
        s10.fundamental_hz
            .map(|f| format!("{:+.2} Hz", f - paper::FREEPLAY_FUNDAMENTAL_HZ))
            .unwrap_or_else(|| "-".into()),
        "run where our LCO region sits (our onset is later), so at 1920 m/s + the onset shift",
    ));
    rows.push(row(
        "10-12",
        "harmonics",
        paper::says::FREEPLAY_HARMONICS,
        pk.iter().map(|f| format!("{f:.0}")).collect::<Vec<_>>().join(", ") + " Hz",
        "-".into(),
        "a symmetric clipped oscillation has odd harmonics only",
    ));
    figures.push((
        "fig10_12_freeplay_response.png".into(),
        plot::render_panels(
            &format!("Figs 10-12: hot free-play at {u10:.0} m/s"),
            &[
                beta_time_panel("beta versus time", &[("beta", &beta10)]),
                Panel {
                    title: "spectrum of beta (record window)".into(),
                    x_label: "Frequency (Hz)".into(),
                    y_label: "log10 amplitude (rad)".into(),
                    series: vec![Series {
                        label: "beta".into(),
                        points: spec
                            .iter()
                            .skip(1)
                            .filter(|p| p.frequency_hz < 600.0)
                            .map(|p| (p.frequency_hz, p.amplitude.max(1e-14).log10()))
                            .collect(),
                        mark: Mark::Line,
                        colour: None,
                    }],
                    markers_x: vec![],
                    reference_y: None,
                },
            ],
            1100,
            420,
        ),
    ));

    let states11 = record_states(&c10, u10, [0.0, 0.0, 2e-4, 0.0, 0.0, 0.0], d10, 0.8 * d10, 4000)?;
    figures.push((
        "fig11_freeplay_phase.png".into(),
        plot::render_panels(
            &format!("Fig 11: phase plots, hot free-play at {u10:.0} m/s"),
            &phase_panels(&states11, "free-play"),
            900,
            330,
        ),
    ));
    Ok(())
}

/// Figs 13-14: bilinear.
fn fig13_14_bilinear(st: &mut Study<'_>) -> Result<()> {
    let Study { cx, rows, figures, .. } = st;
    let mut c13 = paper_config("fig13_14_bilinear")?;
    c13.sweep.beta0_from_deg = 0.5;
    c13.sweep.beta0_to_deg = 0.5;
    let bil = cx.sweep(c13)?;
    let (on_b, _) = lco_band(&bil, 0);
    let last_lco = bil
        .held_summaries()
        .filter(|(_, s)| s.class == Class::Lco)
        .map(|(m, _)| m.speed_m_s)
        .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))));
    let first_div = bil.held_summaries().find(|(_, s)| s.class == Class::Divergent).map(|(m, _)| m.speed_m_s);
    let peak = bil
        .held_summaries()
        .map(|(_, s)| s)
        .filter(|s| s.class == Class::Lco)
        .map(|s| (s.q_max_rad[2], s.poincare_distinct))
        .fold(None, |m: Option<(f64, usize)>, v| Some(m.map_or(v, |m| if v.0 > m.0 { v } else { m })));
    rows.push(row(
        "13",
        "bilinear LCO onset (hot)",
        paper::says::BILINEAR_LCO_ONSET,
        format!("{} ({})", opt(on_b, "m/s"), bil.census()),
        diff(on_b, paper::BILINEAR_LCO_ONSET_M_S, "m/s"),
        "from beta0 = 0.5 deg, classes after settling (8 s, then passes up to 300 s): below ~1900 m/s the envelope levels off slowly (unsettled over 8 s; at 1898 m/s an LCO of 3.39e-3 rad after ~30 s), above the hot linear flutter speed it grows (sigma = +0.09/s at 1902 m/s) until it diverges; the earlier 8 s window-ratio rule called those growing motions LCOs up to 1906 m/s; 1899 and 1900 m/s, `decay` before a decay needed rest to be certain, fall onto LCOs",
    ));
    rows.push(row(
        "13",
        "bilinear LCO end (hot)",
        paper::says::BILINEAR_LCO_END,
        format!("{} (divergent from {})", opt(last_lco, "m/s"), opt(first_div, "m/s")),
        diff(last_lco, paper::BILINEAR_LCO_END_M_S, "m/s"),
        "our band ends at the hot linear flutter speed (1901.6 m/s): beyond it the outer slope K_beta is linearly unstable and every motion grows until it diverges",
    ));
    rows.push(row(
        "13-14",
        "bilinear peak amplitude, periodicity",
        paper::says::BILINEAR_PEAK,
        peak.map(|(a, d)| format!("{a:.2e} rad, {d} distinct Poincare values")).unwrap_or_else(|| "no LCO".into()),
        peak.map(|p| format!("{:+.0} %", (p.0 / paper::BILINEAR_PEAK_AMPLITUDE_RAD - 1.0) * 100.0))
            .unwrap_or_else(|| "-".into()),
        "more than 2 distinct values means not a single loop; the peak is the cycle at 1901 m/s, 0.6 m/s below the hot linear flutter speed, which an LCO still drifting faster than 1e-3/s no longer stops short of (2.02e-2 rad before)",
    ));
    if let Some((u_peak, _)) = bil
        .held_summaries()
        .filter(|(_, s)| s.class != Class::Divergent)
        .map(|(m, s)| (m.speed_m_s, s.q_max_rad[2]))
        .min_by(|a, b| {
            (a.0 - paper::BILINEAR_PHASE_SPEED_M_S).abs().total_cmp(&(b.0 - paper::BILINEAR_PHASE_SPEED_M_S).abs())
        })
    {
        let d = cx.seconds(10.0);
        let st =
            record_states(&bil.plan.config, u_peak, [0.0, 0.0, 0.5f64.to_radians(), 0.0, 0.0, 0.0], d, 0.7 * d, 4000)?;
        figures.push((
            "fig14_bilinear_phase.png".into(),
            plot::render_panels(
                &format!("Fig 14: phase plots, hot bilinear at {u_peak:.0} m/s"),
                &phase_panels(&st, "bilinear"),
                900,
                330,
            ),
        ));
    }
    figures.push((
        "fig13_bilinear_bifurcation.png".into(),
        plot::render_panels(
            "Fig 13: bilinear bifurcation, hot",
            &[bifurcation_panel(&bil, "bilinear, beta0 = 0.5 deg")],
            1100,
            480,
        ),
    ));
    Ok(())
}

/// Figs 15-16: cubic hardening, long transient.
fn fig15_16_hardening(st: &mut Study<'_>) -> Result<()> {
    let c15 = paper_config("fig15_16_cubic_hardening")?;
    fig15_hardening_response(st, &c15)?;
    fig16_hardening_bifurcation(st, &c15)
}

/// Fig 15: the hardening response, against the linear structure's settling.
fn fig15_hardening_response(st: &mut Study<'_>, c15: &WingConfig) -> Result<()> {
    let quick = st.cx.quick;
    let Study { rows, trends, figures, .. } = st;
    let d15 = if quick { 60.0 } else { 300.0 };
    let x15 = [0.0, 0.0, 0.01, 0.0, 0.0, 0.0];
    let (s15, beta15) = simulate(c15, paper::HARDENING_RESPONSE_SPEED_M_S, x15, d15, 0.8 * d15)?;
    let amp15 = s15.q_max_rad[2];
    let t_lco = beta15.iter().find(|(_, b)| b.abs() >= 0.9 * amp15).map(|p| p.0);
    let mut lin15 = c15.clone();
    lin15.hinge = crate::config::HingeConfig::default();
    lin15.thermal.field = FieldName::None;
    let (_, beta_lin) = simulate(&lin15, paper::HARDENING_RESPONSE_SPEED_M_S, x15, d15.min(60.0), 0.5 * d15.min(60.0))?;
    let t_settle = beta_lin.iter().rev().find(|(_, b)| b.abs() > 0.05 * x15[2]).map(|p| p.0);
    trends.cubic_lco_later_than_linear_settles =
        matches!((t_lco, t_settle), (Some(a), Some(b)) if a > b) && s15.class == Class::Lco;
    rows.push(row(
        "15",
        "cubic hardening: time to the LCO",
        paper::says::HARDENING_TIME_TO_LCO,
        opt(t_lco, "s"),
        diff(t_lco, paper::HARDENING_TIME_TO_LCO_S, "s"),
        "K_c is not given; growth time depends on the speed above flutter and beta0",
    ));
    rows.push(row(
        "15",
        "linear settling time",
        paper::says::LINEAR_SETTLING,
        opt(t_settle, "s"),
        "-".into(),
        "cold linear structure at the same speed, beta within 5 % of beta0",
    ));
    rows.push(row(
        "15-16",
        "cubic hardening LCO amplitude",
        paper::says::HARDENING_LCO_AMPLITUDE,
        format!("{amp15:.3} rad ({})", s15.class.as_str()),
        format!("{:+.0} %", (amp15 / paper::HARDENING_LCO_AMPLITUDE_RAD - 1.0) * 100.0),
        "K_c = 4e5 N m/rad^3 chosen for ~1 rad (configs/paper/fig15_16_cubic_hardening.toml)",
    ));
    figures.push((
        "fig15_cubic_hardening_response.png".into(),
        plot::render_panels(
            &format!("Fig 15: cubic hardening response at {:.0} m/s (hot)", paper::HARDENING_RESPONSE_SPEED_M_S),
            &[beta_time_panel("beta", &[("hardening", &beta15)])],
            1100,
            450,
        ),
    ));
    Ok(())
}

/// Fig 16: the hardening bifurcation, hot and cold (the long transient excluded).
fn fig16_hardening_bifurcation(st: &mut Study<'_>, c15: &WingConfig) -> Result<()> {
    let quick = st.cx.quick;
    let Study { cx, rows, figures, .. } = st;
    let mut c16 = c15.clone();
    c16.sweep.speed_from_m_s = 1890.0;
    c16.sweep.speed_to_m_s = 2010.0;
    c16.sweep.speed_count = 25;
    c16.sweep.beta0_from_deg = 0.573;
    c16.sweep.beta0_to_deg = 0.573;
    c16.sweep.beta0_count = 1;
    c16.sweep.transient_s = if quick { 20.0 } else { 60.0 };
    c16.sweep.duration_s = c16.sweep.transient_s + 2.0;
    c16.sweep.density_beta_limit_rad = 1.5;
    let (hot16, cold16) = cx.hot_and_cold(&c16, (2140.0, 2260.0))?;
    let (on16h, _) = lco_band(&hot16, 0);
    let (on16c, _) = lco_band(&cold16, 0);
    rows.push(row(
        "16",
        "cubic hardening LCO onset, hot and cold",
        paper::says::HARDENING_ONSET_HOT_COLD,
        format!("{} hot, {} cold", opt(on16h, "m/s"), opt(on16c, "m/s")),
        on16h.zip(on16c).map(|(h, c)| format!("{:+.1} m/s", h - c)).unwrap_or_else(|| "-".into()),
        "the hardening LCO starts at each structure's linear flutter speed",
    ));
    figures.push((
        "fig16_cubic_hardening_bifurcation.png".into(),
        plot::render_panels(
            "Fig 16: cubic hardening bifurcation, hot (top) and cold (bottom)",
            &[bifurcation_panel(&hot16, "hot (spike1)"), bifurcation_panel(&cold16, "cold")],
            1100,
            420,
        ),
    ));
    Ok(())
}

/// Figs 17-18: cubic softening.
fn fig17_18_softening(st: &mut Study<'_>) -> Result<()> {
    let Study { cx, rows, trends, figures, .. } = st;
    let soft = cx.sweep(paper_config("fig17_18_cubic_softening")?)?;
    let lco_amps: Vec<(f64, f64, f64)> = soft
        .held_summaries()
        .filter(|(_, s)| s.class == Class::Lco)
        .map(|(m, s)| (m.speed_m_s, s.q_max_rad[2], -s.q_min_rad[2]))
        .collect();
    trends.softening_amplitude_grows_with_speed = lco_amps.len() >= 2
        && lco_amps.windows(2).all(|w| w[1].1 >= w[0].1 * 0.999)
        && lco_amps.last().unwrap().1 > lco_amps[0].1;
    rows.push(row(
        "17",
        "softening: LCO branch",
        paper::says::SOFTENING_BRANCH,
        match (lco_amps.first(), lco_amps.last()) {
            (Some(a), Some(z)) => format!("{:.3} rad at {:.0} m/s to {:.3} rad at {:.0} m/s", a.1, a.0, z.1, z.0),
            _ => "no LCO".into(),
        },
        "-".into(),
        &format!(
            "the softening spring lets the amplitude grow until the effective stiffness balances (classes after settling: {})",
            soft.census()
        ),
    ));
    let asym = lco_amps.iter().map(|a| (a.1 - a.2).abs() / a.1).fold(0.0, f64::max);
    rows.push(row(
        "17-18",
        paper::says::SOFTENING_TWO_BRANCHES_ITEM,
        paper::says::SOFTENING_TWO_BRANCHES,
        format!("largest asymmetry of max and -min: {:.1} %", asym * 100.0),
        "-".into(),
        "our model's laws are odd in beta, so a branch and its mirror coexist; asymmetric bounds did not appear",
    ));
    figures.push((
        "fig17_softening_bifurcation.png".into(),
        plot::render_panels(
            "Fig 17: cubic softening bifurcation, hot",
            &[bifurcation_panel(&soft, "softening, beta0 = 1 deg")],
            1100,
            480,
        ),
    ));

    let mut resp18 = Vec::new();
    for u in paper::SOFTENING_RESPONSE_SPEEDS_M_S {
        let d = cx.seconds(10.0);
        let (_, b) = simulate(&soft.plan.config, u, [0.0, 0.0, 1f64.to_radians(), 0.0, 0.0, 0.0], d, 0.5 * d)?;
        resp18.push(beta_time_panel(&format!("{u:.0} m/s"), &[("beta", &b)]));
    }
    figures.push((
        "fig18_softening_response.png".into(),
        plot::render_panels("Fig 18: hot cubic softening response", &resp18, 1100, 380),
    ));
    Ok(())
}

/// Figs 20-21: third-order aero.
fn fig20_21_third_order(st: &mut Study<'_>) -> Result<()> {
    let Study { cx, rows, figures, .. } = st;
    let aero3 = cx.sweep(paper_config("fig20_21_third_order_aero")?)?;
    let a3: Vec<(f64, f64)> = aero3
        .held_summaries()
        .filter(|(_, s)| s.class == Class::Lco)
        .map(|(m, s)| (m.speed_m_s, s.q_max_rad[2]))
        .collect();
    rows.push(row("20", "third-order aero: amplitude versus speed", paper::says::THIRD_ORDER_AMPLITUDE, match (a3.first(), a3.last()) { (Some(a), Some(z)) => format!("{:.3} rad at {:.0} m/s to {:.3} rad at {:.0} m/s", a.1, a.0, z.1, z.0), _ => "no LCO".into() }, "-".into(), "differs: here the amplitude falls with speed; the cubic pressure term grows like (U theta)^3, so a smaller motion balances the linear instability at higher speed (our reading). The cubic term's sign and size are tested against the linear Kt force for static rotations and against brute-force quadrature, so a sign error is ruled out; whether the paper's own parameters (Table 1, missing) give its rising trend is open"));
    figures.push((
        "fig20_third_order_bifurcation.png".into(),
        plot::render_panels(
            "Fig 20: third-order aero bifurcation, hot, linear hinge",
            &[bifurcation_panel(&aero3, "third-order aero")],
            1100,
            480,
        ),
    ));

    {
        let d = cx.seconds(10.0);
        let u = paper::THIRD_ORDER_RESPONSE_SPEED_M_S;
        let (_, b) = simulate(&aero3.plan.config, u, [0.0, 0.0, 1f64.to_radians(), 0.0, 0.0, 0.0], d, 0.5 * d)?;
        figures.push((
            "fig21_third_order_response.png".into(),
            plot::render_panels(
                &format!("Fig 21: third-order aero response at {u:.0} m/s (hot, linear hinge)"),
                &[beta_time_panel("beta", &[("beta", &b)])],
                1100,
                420,
            ),
        ));
    }
    Ok(())
}

/// Fig 22: third-order aero with free-play.
fn fig22_third_order_freeplay(st: &mut Study<'_>) -> Result<()> {
    let Study { cx, rows, trends, freeplay_onset_m_s, .. } = st;
    let mut c22 = paper_config("fig22_third_order_freeplay")?;
    c22.sweep.speed_to_m_s = 2100.0;
    c22.sweep.speed_count = 111;
    let fp3 = cx.sweep(c22)?;
    let on_h = *freeplay_onset_m_s;
    let (on_22, _) = lco_band(&fp3, 0);
    rows.push(row(
        "22",
        "free-play onset shift with third-order aero",
        paper::says::THIRD_ORDER_FREEPLAY_SHIFT,
        format!("{} -> {}", opt(on_h, "m/s"), opt(on_22, "m/s")),
        on_h.zip(on_22).map(|(a, b)| format!("{:+.1} m/s", b - a)).unwrap_or_else(|| "-".into()),
        "same grid as Fig 9 with order = 3",
    ));

    // Amplitude proportional to delta (first-order aero), free-play and bilinear.
    (cx.log)("amplitude versus delta");
    let r_fp = lco_amplitude_ratio("fig10_12_freeplay_1920", 2000.0)?;
    let r_bl = lco_amplitude_ratio("fig13_14_bilinear", 1890.0)?;
    trends.freeplay_amplitude_proportional_to_delta = (r_fp - 2.0).abs() < 1e-3;
    trends.bilinear_amplitude_proportional_to_delta = (r_bl - 2.0).abs() < 1e-3;
    rows.push(row(
        "9, 13",
        "LCO amplitude when delta doubles (free-play, bilinear)",
        paper::says::AMPLITUDE_WITH_DELTA,
        format!("x{r_fp:.5}, x{r_bl:.5}"),
        "-".into(),
        "piecewise-linear and homogeneous with first-order aero",
    ));
    Ok(())
}

/// Figs 23-26: sensitivity to the initial deflection.
fn fig23_26_sensitivity(st: &mut Study<'_>) -> Result<()> {
    let Study { cx, rows, figures, .. } = st;
    let mut maps = Vec::new();
    for (name, fig) in [
        ("fig23_26_sensitivity_cubic", "23"),
        ("fig23_26_sensitivity_freeplay", "24, 26"),
        ("fig23_26_sensitivity_bilinear", "25"),
    ] {
        let run = cx.sweep(paper_config(name)?)?;
        let ranges = run.lco_ranges();
        // Nearest beta0 to the target, skipping beta0 = 0 (nothing moves from rest).
        let onset_at = |target_deg: f64| {
            ranges
                .iter()
                .filter(|r| r.beta0_rad != 0.0)
                .min_by(|a, b| {
                    (a.beta0_rad.to_degrees() - target_deg)
                        .abs()
                        .total_cmp(&(b.beta0_rad.to_degrees() - target_deg).abs())
                })
                .and_then(|r| r.onset_m_s)
        };
        let pockets: usize = ranges.iter().map(|r| r.decay_pockets).sum();
        let (paper, why) = match fig {
            "23" => (paper::says::SENSITIVITY_CUBIC, "the hardening transient forgets beta0"),
            "25" => (
                paper::says::SENSITIVITY_BILINEAR,
                "onset from the smallest and the largest |beta0|; the 10 decay pockets of the earlier rule, between 1896 and 1901 m/s, were falls onto LCOs of a few 1e-3 rad (120 s f64 runs agree), and are LCOs now that a decay needs rest to be certain",
            ),
            _ => (
                paper::says::SENSITIVITY_FREEPLAY,
                "onsets at -5, 0(ish), +5 deg; pockets = decaying speeds inside the LCO range",
            ),
        };
        rows.push(row(
            fig,
            &format!("sensitivity ({})", name.trim_start_matches("fig23_26_sensitivity_")),
            paper,
            format!(
                "onset {} at -5 deg, {} at the smallest beta0 > 0, {} at +5 deg; {pockets} decay pockets; {}",
                opt(onset_at(-5.0), "m/s"),
                opt(onset_at(0.0), "m/s"),
                opt(onset_at(5.0), "m/s"),
                run.census()
            ),
            "-".into(),
            why,
        ));
        maps.push((name, crate::report::figures::sensitivity(&run)));
    }
    for (name, png) in maps {
        figures.push((format!("{name}.png"), png));
    }
    Ok(())
}

impl Report {
    /// `REPRODUCTION.md`.
    pub fn markdown(&self, date: &str) -> String {
        let mut s = format!(
            "# Reproduction of the paper's results\n\nRun {date} on {}{}. Produced by `wingsweep reproduce{}` from `configs/paper/`.\n\n\
             The paper's Table 1 is missing, so the default set is calibrated to the paper's linear flutter speeds (cold and hot); nonlinear \
             onsets and amplitudes are targets for that calibrated set, and only the trends must hold (docs/model.md, the calibrated default set).\n\n",
            self.device,
            if self.quick { " (quick: reduced grids and durations)" } else { "" },
            if self.quick { " --quick" } else { "" }
        );
        s += "| Fig | item | paper | ours | difference | why |\n|---|---|---|---|---|---|\n";
        for r in &self.rows {
            let cell = |t: &str| t.replace('|', "\\|");
            s += &format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                cell(&r.figure),
                cell(&r.item),
                cell(&r.paper),
                cell(&r.ours),
                cell(&r.difference),
                cell(&r.why)
            );
        }
        s += "\n## Trends the paper states\n\n";
        let t = &self.trends;
        for (name, ok) in [
            ("hot flutter speed below cold", t.hot_flutter_below_cold),
            ("spike1 the worst field", t.spike1_worst_field),
            ("free-play LCO amplitude proportional to delta", t.freeplay_amplitude_proportional_to_delta),
            ("bilinear LCO amplitude proportional to delta", t.bilinear_amplitude_proportional_to_delta),
            ("softening amplitude grows with speed", t.softening_amplitude_grows_with_speed),
            (
                "cubic hardening reaches its LCO later than the linear case settles",
                t.cubic_lco_later_than_linear_settles,
            ),
        ] {
            s += &format!("- {}: {}\n", name, if ok { "holds" } else { "does NOT hold" });
        }
        s += "\n## Figures\n\n";
        for (name, _) in &self.figures {
            s += &format!("![{name}]({name})\n\n");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quick reproduction: every item of the paper is in the report, and every trend
    /// the paper states holds on the calibrated set.
    #[test]
    fn quick_reproduction_has_every_item_and_the_papers_trends_hold() {
        // On the GPU where there is one, else on the CPU mirror: not a GPU test.
        let ctx = crate::gpu::context::shared_test_context();
        let report = run(true, ctx, &mut |_| {}).unwrap();
        let md = report.markdown("test");
        for item in [
            "cold linear flutter speed",
            "hot (spike1) linear flutter speed",
            "flutter speed drop",
            "worst temperature field",
            "free-play LCO onset",
            "free-play LCO region end",
            "free-play LCO amplitude bound",
            "free-play fundamental",
            "harmonics",
            "bilinear LCO onset",
            "bilinear LCO end",
            "bilinear peak amplitude",
            "cubic hardening: time to the LCO",
            "cubic hardening LCO amplitude",
            "softening: LCO branch",
            "softening: two coexisting branches",
            "third-order aero: amplitude versus speed",
            "onset shift with third-order aero",
            "sensitivity (cubic)",
            "sensitivity (freeplay)",
            "sensitivity (bilinear)",
            "cubic hardening LCO onset, hot and cold",
        ] {
            assert!(md.contains(item), "report lacks {item}");
        }
        let t = &report.trends;
        assert!(t.hot_flutter_below_cold, "hot flutter below cold");
        assert!(t.spike1_worst_field, "spike1 the worst field");
        assert!(t.freeplay_amplitude_proportional_to_delta, "free-play amplitude proportional to delta");
        assert!(t.bilinear_amplitude_proportional_to_delta, "bilinear amplitude proportional to delta");
        assert!(t.softening_amplitude_grows_with_speed, "softening amplitude grows with speed");
        assert!(t.cubic_lco_later_than_linear_settles, "cubic hardening reaches its LCO later than linear settles");
        assert!(report.figures.len() >= 17, "{} figures", report.figures.len());
    }
}
