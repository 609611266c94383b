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
        "hinge": model.hinge,
    }))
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
