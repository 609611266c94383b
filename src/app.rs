//! The commands the binary runs, as library functions over validated inputs: each returns
//! the one-line summary the binary prints, and writes its files through an `OutputSet`.

use std::path::{Path, PathBuf};

use nalgebra::Matrix3;
use serde_json::json;

use crate::config::WingConfig;
use crate::error::Result;
use crate::gpu::{self, GpuContext};
use crate::linear::{self, CrossingKind, ScanRange};
use crate::model::Model;
use crate::output::OutputSet;
use crate::plot::{self, Mark, Panel, Series};

/// Where the model config comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigSource {
    Embedded,
    File(PathBuf),
}

impl ConfigSource {
    pub fn load(&self) -> Result<WingConfig> {
        match self {
            ConfigSource::Embedded => Ok(WingConfig::embedded_default()),
            ConfigSource::File(p) => WingConfig::from_file(p),
        }
    }

    pub fn describe(&self) -> String {
        match self {
            ConfigSource::Embedded => "configs/default.toml (embedded)".into(),
            ConfigSource::File(p) => p.display().to_string(),
        }
    }
}

/// 3x3 as nested arrays, rows gamma, theta, beta.
pub fn matrix_rows(m: &Matrix3<f64>) -> Vec<Vec<f64>> {
    (0..3).map(|i| (0..3).map(|j| m[(i, j)]).collect()).collect()
}

/// The assembled model as JSON, for other tools to check.
pub fn model_json(model: &Model) -> Result<serde_json::Value> {
    Ok(json!({
        "inertia": matrix_rows(&model.inertia),
        "stiffness": matrix_rows(&model.stiffness),
        "damping": matrix_rows(&model.damping),
        "aero_damping_shape": matrix_rows(&model.aero_damping_shape),
        "aero_stiffness_shape": matrix_rows(&model.aero_stiffness_shape),
        "density_kg_m3": model.flow.density_kg_m3,
        "speed_of_sound_m_s": model.flow.speed_of_sound_m_s,
        "gamma_c": model.flow.gamma_c,
        "sweep_mode": model.flow.sweep_mode,
        "fixed_mach": model.flow.fixed_mach,
        "aero_enabled": model.aero_enabled,
        "aero_order": model.aero_order,
        "in_vacuo_frequencies_hz": model.in_vacuo_frequencies_hz()?,
        "panels": {"spanwise": model.grid.n_span(), "chordwise": model.grid.n_chord()},
        "nonlinearity": nonlinearity_json(model),
        "aero_order": model.aero_order,
    }))
}

/// The hinge law as `model --json` reports it: kind, law or mode, delta and slopes.
pub fn nonlinearity_json(model: &Model) -> serde_json::Value {
    use crate::config::{CubicMode, CubicSign, FreeplayLaw, HingeKind};
    let h = &model.hinge;
    let law = crate::model::rhs::hinge_law(model);
    match h.kind {
        HingeKind::Linear => json!({"kind": "linear", "stiffness_n_m_rad": law.linear_n_m_rad, "aero_order": model.aero_order}),
        HingeKind::Freeplay => json!({
            "kind": "freeplay",
            "law": h.freeplay_law.unwrap_or(FreeplayLaw::Standard),
            "delta_rad": law.delta_rad,
            "outer_stiffness_n_m_rad": law.outer_n_m_rad,
            "aero_order": model.aero_order,
        }),
        HingeKind::Bilinear => json!({
            "kind": "bilinear",
            "delta_rad": law.delta_rad,
            "inner_stiffness_n_m_rad": law.inner_n_m_rad,
            "outer_stiffness_n_m_rad": law.outer_n_m_rad,
            "aero_order": model.aero_order,
        }),
        HingeKind::Cubic => json!({
            "kind": "cubic",
            "mode": h.cubic_mode.unwrap_or(CubicMode::Added),
            "sign": h.cubic_sign.unwrap_or(CubicSign::Hardening),
            "delta_rad": 0.0,
            "linear_stiffness_n_m_rad": law.linear_n_m_rad,
            "cubic_stiffness_n_m_rad3": law.cubic_n_m_rad3.abs(),
            "aero_order": model.aero_order,
        }),
    }
}

/// `wingsweep model`: the JSON (when asked) or a readable summary.
pub fn run_model(source: &ConfigSource, as_json: bool) -> Result<String> {
    let model = Model::from_config(&source.load()?)?;
    let value = model_json(&model)?;
    if as_json {
        return Ok(serde_json::to_string_pretty(&value).expect("JSON of numbers"));
    }
    let f = model.in_vacuo_frequencies_hz()?;
    let mut s = format!("model from {}\n", source.describe());
    for (name, m) in [("inertia A", &model.inertia), ("stiffness D", &model.stiffness), ("Ct", &model.aero_damping_shape), ("Kt", &model.aero_stiffness_shape)] {
        s += &format!("{name}:\n");
        for i in 0..3 {
            s += &format!("  [{:>14.6e} {:>14.6e} {:>14.6e}]\n", m[(i, 0)], m[(i, 1)], m[(i, 2)]);
        }
    }
    s += &format!("in-vacuo frequencies: {:.3} Hz, {:.3} Hz, {:.3} Hz", f[0], f[1], f[2]);
    Ok(s)
}

/// Options of `wingsweep flutter`.
#[derive(Debug, Clone)]
pub struct FlutterJob {
    pub source: ConfigSource,
    pub range: ScanRange,
    pub out_dir: PathBuf,
}

/// The default flutter scan: just above M = 1 to well past the hump mode's recovery.
pub const DEFAULT_SCAN: ScanRange = ScanRange { from_m_s: 400.0, to_m_s: 4000.0, step_m_s: 5.0 };

fn frequency_damping_figure(scan: &linear::FlutterScan, title: &str) -> Result<Vec<u8>> {
    let points = scan.mode_points();
    let mut freq = Vec::new();
    let mut damp = Vec::new();
    for mode in 1..=3 {
        let pts: Vec<_> = points.iter().filter(|p| p.mode == mode).collect();
        freq.push(Series { label: format!("mode {mode}"), points: pts.iter().map(|p| (p.speed_m_s, p.frequency_hz)).collect(), mark: Mark::Line });
        damp.push(Series { label: format!("mode {mode}"), points: pts.iter().map(|p| (p.speed_m_s, p.damping_ratio)).collect(), mark: Mark::Line });
    }
    let markers: Vec<(f64, String)> = scan
        .crossings
        .iter()
        .filter(|c| c.kind != CrossingKind::Restabilisation)
        .take(3)
        .map(|c| (c.speed_m_s, format!("{:?} {:.1} m/s", c.kind, c.speed_m_s).to_lowercase()))
        .collect();
    plot::render_panels(
        title,
        &[
            Panel { title: "Frequency".into(), x_label: "Airspeed (m/s)".into(), y_label: "Frequency (Hz)".into(), series: freq, markers_x: markers.clone(), reference_y: None },
            Panel { title: "Damping".into(), x_label: "Airspeed (m/s)".into(), y_label: "Damping ratio (-)".into(), series: damp, markers_x: markers, reference_y: Some(0.0) },
        ],
        1100,
        420,
    )
}

/// `wingsweep flutter`: scan, write `flutter.json`, `modes.csv`, `frequency_damping.png`.
pub fn run_flutter(job: &FlutterJob) -> Result<String> {
    let config = job.source.load()?;
    let model = Model::from_config(&config)?;
    job.range.validate(&model)?;
    let mut out = OutputSet::prepare(&job.out_dir)?;
    let scan = linear::scan(&model, job.range)?;
    out.add_json(
        "flutter.json",
        &json!({
            "config": job.source.describe(),
            "range": job.range,
            "in_vacuo_frequencies_hz": model.in_vacuo_frequencies_hz()?,
            "first_flutter": scan.first_flutter(),
            "crossings": scan.crossings,
        }),
    )?;
    out.add_csv("modes.csv", scan.mode_points())?;
    out.add("frequency_damping.png", frequency_damping_figure(&scan, "Frequency and damping versus airspeed (linear, first-order piston theory)")?);
    out.commit()?;
    Ok(flutter_summary(&scan, &job.out_dir))
}

fn flutter_summary(scan: &linear::FlutterScan, dir: &Path) -> String {
    let head = match scan.first_instability() {
        Some(c) if c.kind == CrossingKind::Flutter => {
            format!("flutter at {:.2} m/s, {:.2} Hz (mode {})", c.speed_m_s, c.frequency_hz, c.mode)
        }
        Some(c) => format!("divergence at {:.2} m/s (mode {})", c.speed_m_s, c.mode),
        None => format!("stable from {} to {} m/s", scan.range.from_m_s, scan.range.to_m_s),
    };
    format!("{head}; {} stability crossings; wrote {}", scan.crossings.len(), dir.display())
}

/// `wingsweep info`: adapters found, and the smoke dispatch on the chosen one.
pub fn run_info() -> Result<String> {
    let mut s = String::from("adapters:\n");
    let all = gpu::context::list_adapters();
    if all.is_empty() {
        s += "  (none)\n";
    }
    for a in &all {
        s += &format!("  {a}\n");
    }
    let ctx = GpuContext::new()?;
    let n = gpu::smoke::run_smoke(&ctx, 4099)?;
    s += &format!("chosen: {}\nsmoke test: {n} values computed and checked on the GPU", ctx.summary);
    Ok(s)
}

/// Options of `wingsweep simulate`.
#[derive(Debug, Clone)]
pub struct SimulateJob {
    pub source: ConfigSource,
    pub airspeed_m_s: f64,
    /// [gamma, theta, beta, gamma', theta', beta'] in rad and rad/s.
    pub initial_state: [f64; 6],
    pub duration_s: f64,
    pub transient_s: f64,
    /// The uniform grid the trajectory is sampled and reduced on.
    pub sample_dt_s: f64,
    pub dopri: crate::reference::DopriOptions,
    pub out_dir: PathBuf,
}

/// Most rows `timeseries.csv` gets (longer runs are decimated).
pub const TIMESERIES_MAX_ROWS: u64 = 20_000;

impl SimulateJob {
    /// Checks the numbers before any work.
    pub fn validate(&self, model: &Model) -> Result<()> {
        use crate::Error;
        model.flow.check_airspeed(self.airspeed_m_s).map_err(|e| e.rekey("speed"))?;
        if self.initial_state.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid("initial-state", "every component must be a finite number"));
        }
        for (key, v) in [("duration-s", self.duration_s), ("dt-s", self.sample_dt_s), ("rtol", self.dopri.rtol), ("atol", self.dopri.atol), ("max-step-s", self.dopri.max_step_s)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(key, format!("{v} must be a positive number")));
            }
        }
        if !(self.transient_s.is_finite() && self.transient_s >= 0.0 && self.transient_s < self.duration_s) {
            return Err(Error::invalid("transient-s", format!("{} s must lie in [0, duration-s = {} s)", self.transient_s, self.duration_s)));
        }
        if self.sample_dt_s * 4.0 > self.duration_s - self.transient_s {
            return Err(Error::invalid("dt-s", "the record window must hold at least 4 samples"));
        }
        if (self.duration_s / self.sample_dt_s) > 1e9 {
            return Err(Error::invalid("dt-s", "more than 1e9 samples; use a larger dt-s"));
        }
        Ok(())
    }
}

#[derive(serde::Serialize)]
struct TimeRow {
    t_s: f64,
    gamma_rad: f64,
    theta_rad: f64,
    beta_rad: f64,
    gamma_dot_rad_s: f64,
    theta_dot_rad_s: f64,
    beta_dot_rad_s: f64,
}

fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::with_draw_target(Some(len), indicatif::ProgressDrawTarget::stderr());
    pb.set_style(
        indicatif::ProgressStyle::with_template(&format!("{what} [{{bar:40}}] {{percent:>3}}% {{msg}} ({{elapsed}}, eta {{eta}})"))
            .expect("static template")
            .progress_chars("=> "),
    );
    pb
}

/// `wingsweep simulate`: one trajectory with the f64 reference and its analysis.
pub fn run_simulate(job: &SimulateJob) -> Result<String> {
    use crate::analysis::{spectrum, ReducerOptions};
    use crate::model::rhs::RhsCoefficients;
    let model = Model::from_config(&job.source.load()?)?;
    job.validate(&model)?;
    let mut out = OutputSet::prepare(&job.out_dir)?;
    let coefficients = RhsCoefficients::from_model(&model, job.airspeed_m_s)?;
    let reducer = ReducerOptions::from_durations(job.sample_dt_s, job.transient_s, job.duration_s - job.transient_s, 4096);
    let total = reducer.total_steps();
    let every = total.div_ceil(TIMESERIES_MAX_ROWS).max(1);
    let mut rows = Vec::new();
    let mut record_beta = Vec::with_capacity(reducer.record_steps as usize);
    let pb = progress_bar(total, "simulate");
    let run = crate::reference::run_reference(&coefficients, job.initial_state, &reducer, &job.dopri, |n, t, x| {
        if n % every == 0 {
            rows.push(TimeRow { t_s: t, gamma_rad: x[0], theta_rad: x[1], beta_rad: x[2], gamma_dot_rad_s: x[3], theta_dot_rad_s: x[4], beta_dot_rad_s: x[5] });
        }
        if n > reducer.transient_steps {
            record_beta.push(x[2]);
        }
        if n % 4096 == 0 {
            pb.set_position(n);
            pb.set_message(format!("t = {t:.2} s"));
        }
    })?;
    pb.finish_and_clear();
    let s = &run.summary;
    let spec = spectrum::amplitude_spectrum(&record_beta, job.sample_dt_s);
    let peaks = spectrum::peaks(&spec, 1e-4, 12);
    out.add_csv("timeseries.csv", rows.iter())?;
    let record_start = job.transient_s;
    let response = response_figure(&rows, job.airspeed_m_s)?;
    out.add("response.png", response);
    out.add("phase.png", phase_figure(&rows, record_start, job.airspeed_m_s)?);
    out.add_csv("spectrum.csv", spec.iter())?;
    out.add("spectrum.png", spectrum_figure(&spec, &peaks, job.airspeed_m_s)?);
    out.add_json(
        "summary.json",
        &json!({
            "config": job.source.describe(),
            "airspeed_m_s": job.airspeed_m_s,
            "initial_state": job.initial_state,
            "duration_s": job.duration_s,
            "transient_s": job.transient_s,
            "sample_dt_s": job.sample_dt_s,
            "class": s.class,
            "diverged_at_s": s.diverged_at_s,
            "beta_min_rad": s.q_min_rad[2],
            "beta_max_rad": s.q_max_rad[2],
            "q_min_rad": s.q_min_rad,
            "q_max_rad": s.q_max_rad,
            "q_rms_rad": s.q_rms_rad,
            "beta_early_amplitude_rad": s.beta_early_amplitude_rad,
            "beta_late_amplitude_rad": s.beta_late_amplitude_rad,
            "fundamental_hz": s.fundamental_hz,
            "spectrum_peaks": peaks,
            "poincare_beta_rad": s.poincare.iter().map(|p| p.beta_rad).collect::<Vec<_>>(),
            "poincare_count": s.poincare_count,
            "poincare_distinct": s.poincare_distinct,
            "steps_accepted": run.stats.steps_accepted,
            "steps_rejected": run.stats.steps_rejected,
            "events": run.stats.events,
            "rtol": job.dopri.rtol,
            "atol": job.dopri.atol,
            "max_step_s": job.dopri.max_step_s,
            "thresholds": reducer.thresholds,
        }),
    )?;
    out.commit()?;
    let f = s.fundamental_hz.map(|f| format!(", fundamental {f:.2} Hz")).unwrap_or_default();
    Ok(format!(
        "{} at {} m/s: beta in [{:.4e}, {:.4e}] rad{f}; {} steps, {} rejected, {} kink events; wrote {}",
        s.class.as_str(), job.airspeed_m_s, s.q_min_rad[2], s.q_max_rad[2], run.stats.steps_accepted, run.stats.steps_rejected, run.stats.events, job.out_dir.display()
    ))
}

const DOF_NAMES: [&str; 3] = ["gamma (flap)", "theta (pitch)", "beta (control)"];

fn response_figure(rows: &[TimeRow], u: f64) -> Result<Vec<u8>> {
    let get = |r: &TimeRow, i: usize| [r.gamma_rad, r.theta_rad, r.beta_rad][i];
    let panels: Vec<Panel> = (0..3)
        .map(|i| Panel {
            title: DOF_NAMES[i].to_string(),
            x_label: "Time (s)".into(),
            y_label: format!("{} (rad)", ["gamma", "theta", "beta"][i]),
            series: vec![Series { label: ["gamma", "theta", "beta"][i].into(), points: rows.iter().map(|r| (r.t_s, get(r, i))).collect(), mark: Mark::Line }],
            markers_x: vec![],
            reference_y: None,
        })
        .collect();
    plot::render_panels(&format!("Time response at {u} m/s"), &panels, 1100, 330)
}

fn phase_figure(rows: &[TimeRow], record_start_s: f64, u: f64) -> Result<Vec<u8>> {
    let rec: Vec<&TimeRow> = rows.iter().filter(|r| r.t_s >= record_start_s).collect();
    let panels: Vec<Panel> = (0..3)
        .map(|i| {
            let pts = rec.iter().map(|r| ([r.gamma_rad, r.theta_rad, r.beta_rad][i], [r.gamma_dot_rad_s, r.theta_dot_rad_s, r.beta_dot_rad_s][i])).collect();
            let n = ["gamma", "theta", "beta"][i];
            Panel {
                title: format!("Phase plot, {}", DOF_NAMES[i]),
                x_label: format!("{n} (rad)"),
                y_label: format!("d{n}/dt (rad/s)"),
                series: vec![Series { label: format!("t >= {record_start_s} s"), points: pts, mark: Mark::Line }],
                markers_x: vec![],
                reference_y: None,
            }
        })
        .collect();
    plot::render_panels(&format!("Phase plots at {u} m/s (record window)"), &panels, 900, 380)
}

fn spectrum_figure(spec: &[crate::analysis::spectrum::SpectrumPoint], peaks: &[crate::analysis::spectrum::SpectrumPoint], u: f64) -> Result<Vec<u8>> {
    let floor = spec.iter().map(|p| p.amplitude).fold(0.0, f64::max) * 1e-8;
    let pts = spec.iter().skip(1).filter(|p| p.frequency_hz <= 1000.0).map(|p| (p.frequency_hz, p.amplitude.max(floor).max(1e-300).log10())).collect();
    let mut series = vec![Series { label: "beta".into(), points: pts, mark: Mark::Line }];
    if !peaks.is_empty() {
        series.push(Series { label: "peaks".into(), points: peaks.iter().filter(|p| p.frequency_hz <= 1000.0).map(|p| (p.frequency_hz, p.amplitude.max(1e-300).log10())).collect(), mark: Mark::Dots });
    }
    let peak_list: Vec<String> = peaks.iter().take(6).map(|p| format!("{:.1}", p.frequency_hz)).collect();
    plot::render_panels(
        &format!("Spectrum of beta at {u} m/s (record window)"),
        &[Panel { title: format!("peaks (Hz): {}", peak_list.join(", ")), x_label: "Frequency (Hz)".into(), y_label: "log10 amplitude (rad)".into(), series, markers_x: vec![], reference_y: None }],
        1100,
        480,
    )
}
