//! The commands the binary runs, as library functions over validated inputs: each returns
//! the one-line summary the binary prints, and writes its files through an `OutputSet`.

pub mod export;
pub mod flutter;
pub mod job;
pub mod results;
pub mod shard;
pub mod simulate;
pub mod slurm;
pub mod sweep;
pub mod thermal;

use std::path::PathBuf;

use nalgebra::Matrix3;
use serde_json::json;

use crate::config::{FieldName, WingSpec};
use crate::error::Result;
use crate::gpu::{self, GpuContext};
use crate::model::Model;

pub use export::{run_check_store, run_export, ExportJob};
pub use flutter::{run_flutter, FlutterJob, DEFAULT_SCAN};
pub use job::{ShardOptions, SweepJob};
pub use shard::{run_finalize, FinalizeJob};
pub use simulate::{run_simulate, SimulateJob, Start};
pub use sweep::run_sweep;
pub use thermal::{run_field, run_thermal_scan, FieldJob, ThermalScanJob};

/// Where the model config comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigSource {
    Embedded,
    /// `configs/sweep_default.toml`, embedded.
    EmbeddedSweep,
    File(PathBuf),
}

impl ConfigSource {
    pub fn load(&self) -> Result<WingSpec> {
        match self {
            ConfigSource::Embedded => Ok(WingSpec::embedded_default()),
            ConfigSource::EmbeddedSweep => Ok(WingSpec::embedded_sweep_default()),
            ConfigSource::File(p) => WingSpec::from_file(p),
        }
    }

    /// Loads the config with `thermal.field` replaced by a command-line `--thermal`.
    pub fn load_with_thermal(&self, thermal: Option<FieldName>) -> Result<WingSpec> {
        let spec = self.load()?;
        match thermal {
            None => Ok(spec),
            Some(field) => {
                let mut config = spec.into_config();
                config.thermal.field = field;
                WingSpec::new(config)
            }
        }
    }

    pub fn describe(&self) -> String {
        match self {
            ConfigSource::Embedded => "configs/default.toml (embedded)".into(),
            ConfigSource::EmbeddedSweep => "configs/sweep_default.toml (embedded)".into(),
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
        "panels": {"spanwise": model.grid.n_span, "chordwise": model.grid.n_chord},
        "nonlinearity": nonlinearity_json(model),
        "aero_order": model.aero_order,
        "thermal_field": config_field(model),
    }))
}

fn config_field(model: &Model) -> &'static str {
    model.thermal_field.as_str()
}

/// The hinge law as `model --json` reports it: kind, law or mode, delta and slopes.
pub fn nonlinearity_json(model: &Model) -> serde_json::Value {
    use crate::config::HingeSpec;
    let law = crate::model::rhs::hinge_law(model);
    match model.hinge {
        HingeSpec::Linear => {
            json!({"kind": "linear", "stiffness_n_m_rad": law.linear_n_m_rad, "aero_order": model.aero_order})
        }
        HingeSpec::Freeplay { law: printed, .. } => json!({
            "kind": "freeplay",
            "law": printed,
            "delta_rad": law.delta_rad,
            "outer_stiffness_n_m_rad": law.outer_n_m_rad,
            "aero_order": model.aero_order,
        }),
        HingeSpec::Bilinear { .. } => json!({
            "kind": "bilinear",
            "delta_rad": law.delta_rad,
            "inner_stiffness_n_m_rad": law.inner_n_m_rad,
            "outer_stiffness_n_m_rad": law.outer_n_m_rad,
            "aero_order": model.aero_order,
        }),
        HingeSpec::Cubic { mode, sign, .. } => json!({
            "kind": "cubic",
            "mode": mode,
            "sign": sign,
            "delta_rad": 0.0,
            "linear_stiffness_n_m_rad": law.linear_n_m_rad,
            "cubic_stiffness_n_m_rad3": law.cubic_n_m_rad3.abs(),
            "aero_order": model.aero_order,
        }),
    }
}

/// `wingsweep model`: the JSON (when asked) or a readable summary.
pub fn run_model(source: &ConfigSource, thermal: Option<FieldName>, as_json: bool) -> Result<String> {
    let config = source.load_with_thermal(thermal)?;
    let model = Model::from_config(&config);
    let value = model_json(&model)?;
    if as_json {
        return Ok(serde_json::to_string_pretty(&value).expect("JSON of numbers"));
    }
    let f = model.in_vacuo_frequencies_hz()?;
    let mut s = format!("model from {} (thermal field {})\n", source.describe(), config.thermal.field.as_str());
    for (name, m) in [
        ("inertia A", &model.inertia),
        ("stiffness D", &model.stiffness),
        ("Ct", &model.aero_damping_shape),
        ("Kt", &model.aero_stiffness_shape),
    ] {
        s += &format!("{name}:\n");
        for i in 0..3 {
            s += &format!("  [{:>14.6e} {:>14.6e} {:>14.6e}]\n", m[(i, 0)], m[(i, 1)], m[(i, 2)]);
        }
    }
    s += &format!("in-vacuo frequencies: {:.3} Hz, {:.3} Hz, {:.3} Hz", f[0], f[1], f[2]);
    Ok(s)
}

/// `wingsweep info`: the adapters found, and the checked smoke dispatch on the chosen one.
pub fn run_info() -> Result<String> {
    let mut s = cpu_info()?;
    s += "adapters:\n";
    let all = gpu::context::list_adapters();
    if all.is_empty() {
        s += "  (none)\n";
    }
    for a in &all {
        s += &format!("  {a}\n");
    }
    let ctx = GpuContext::new()?;
    let n = gpu::smoke::run_smoke(&ctx, 4099)?;
    s += &format!("chosen: {}\n", ctx.summary);
    s += if ctx.unified_memory {
        "memory: shared with the CPU (storage buffers mapped directly)\n"
    } else {
        "memory: separate (staging copies)\n"
    };
    s += &format!("smoke test: {n} values computed and checked on the GPU");
    Ok(s)
}

/// The CPU engine's lines of `wingsweep info`: its threads, the vector paths this CPU has,
/// the one it runs (`VectorPath::chosen`) and whether that one has the fused step.
fn cpu_info() -> Result<String> {
    use crate::engine::VectorPath;
    let path = VectorPath::chosen()?;
    let has: Vec<&str> = VectorPath::available_paths().iter().map(|p| p.name()).collect();
    let fused = path.fused_set().map_or("none (cpu-fast runs exact)".to_string(), |set| set.name().to_string());
    Ok(format!(
        "cpu: {} threads; vector paths {}\ncpu engine: {} (fused step: {fused})\n",
        rayon::current_num_threads(),
        has.join(", "),
        path.name()
    ))
}

/// `wingsweep bench`: writes `bench.json` and `bench.md`, prints the table.
pub fn run_bench(options: &crate::studies::bench::BenchOptions, out_dir: &std::path::Path) -> Result<String> {
    let mut out = crate::output::OutputSet::prepare(out_dir)?;
    let ctx = GpuContext::new()?;
    let report = crate::studies::bench::run(&ctx, options, crate::console::note)?;
    let md = report.markdown();
    out.add_json("bench.json", &report)?;
    out.add("bench.md", md.clone().into_bytes())?;
    out.commit()?;
    if let Some(e) = &report.tuning_error {
        return Err(crate::Error::Incomplete {
            dir: out_dir.to_path_buf(),
            failed: format!("the workgroup tuning record ({e})"),
        });
    }
    Ok(format!("{md}\nwrote {}", out_dir.display()))
}

/// Options of `wingsweep accuracy`.
#[derive(Debug, Clone)]
pub struct AccuracyJob {
    pub source: ConfigSource,
    pub transient_s: f64,
    pub record_s: f64,
    pub out_dir: std::path::PathBuf,
}

impl AccuracyJob {
    /// The job, with its config loaded once to check it and the windows checked.
    pub fn new(source: ConfigSource, transient_s: f64, record_s: f64, out_dir: std::path::PathBuf) -> Result<Self> {
        source.load()?;
        if !(transient_s.is_finite() && transient_s >= 0.0) {
            return Err(crate::Error::invalid("transient-s", format!("{transient_s} must be a non-negative number")));
        }
        if !(record_s.is_finite() && record_s >= 0.01) {
            return Err(crate::Error::invalid("record-s", format!("{record_s} must be at least 0.01 s")));
        }
        Ok(AccuracyJob { source, transient_s, record_s, out_dir })
    }
}

/// `wingsweep accuracy`: writes `accuracy.csv` and `accuracy.png`, prints a table.
pub fn run_accuracy(job: &AccuracyJob) -> Result<String> {
    let AccuracyJob { source, transient_s, record_s, out_dir } = job;
    let (transient_s, record_s, out_dir) = (*transient_s, *record_s, out_dir.as_path());
    use crate::plot::{Mark, Panel, Series};
    let config = source.load()?;
    let mut out = crate::output::OutputSet::prepare(out_dir)?;
    let cases = crate::studies::accuracy::default_cases(&config)?;
    let path = crate::engine::VectorPath::chosen()?;
    let rows = crate::studies::accuracy::run(&cases, transient_s, record_s, path)?;
    let mut series = Vec::new();
    for (k, case) in cases.iter().enumerate() {
        for (precision, mark) in
            [("f32", Mark::Line), ("f64", Mark::Dashed), (crate::studies::accuracy::FUSED, Mark::Dots)]
        {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.case == case.name && r.precision == precision && r.beta_max_rel_err > 0.0)
                .map(|r| (r.dt_s.log10(), r.beta_max_rel_err.log10()))
                .collect();
            series.push(Series { label: format!("{} {precision}", case.name), points, mark, colour: Some(k) });
        }
    }
    let png = crate::plot::render_panels(
        "RK4 mirror against f64 Dormand-Prince: error of the beta bound versus step",
        &[Panel {
            title: "f32 (solid), f64 (dashed), f32-fused where this CPU has it (dots)".into(),
            x_label: "log10 dt (s)".into(),
            y_label: "log10 relative error of max beta".into(),
            series,
            markers_x: vec![],
            reference_y: Some(-3.0),
        }],
        1100,
        600,
    );
    let mut table = String::from("case                 dt_s      prec       class  ref    beta_max_err  beta_min_err  fundamental_err  inst-steps/s\n");
    for r in &rows {
        table += &format!(
            "{:<20} {:<9.2e} {:<10} {:<6} {:<6} {:>12.2e}  {:>12.2e}  {:>15}  {:.3e}\n",
            r.case,
            r.dt_s,
            r.precision,
            r.class.as_str(),
            r.reference_class.as_str(),
            r.beta_max_rel_err,
            r.beta_min_rel_err,
            r.fundamental_rel_err.map(|e| format!("{e:.2e}")).unwrap_or_else(|| "-".into()),
            r.instance_steps_per_s
        );
    }
    out.add_csv::<crate::studies::accuracy::AccuracyRow>("accuracy.csv", rows.iter())?;
    out.add_late("accuracy.png", png)?;
    out.commit()?;
    let fused = match path.fused_set() {
        Some(set) => format!("f32-fused: the CPU engine's fused step on {}", set.name()),
        None => format!("no f32-fused rows: the CPU engine's vector path ({}) has no fused step", path.name()),
    };
    Ok(format!("{table}{fused}\nwrote {}", out_dir.display()))
}

/// `wingsweep reproduce`: every paper result into `REPRODUCTION.md` and its figures.
pub fn run_reproduce(quick: bool, out_dir: &std::path::Path) -> Result<String> {
    let mut out = crate::output::OutputSet::prepare(out_dir)?;
    let choice = crate::sweep::backend::choose(crate::config::Backend::Auto)?;
    if let Some(reason) = &choice.fallback {
        crate::console::note(&format!("warning: no GPU adapter ({reason}); sweeps run on the CPU engine"));
    }
    let ctx = choice.ctx;
    let report = crate::studies::reproduce::run(quick, ctx.as_ref(), &mut crate::console::note)?;
    let date = report_date();
    out.add("REPRODUCTION.md", report.markdown(&date).into_bytes())?;
    out.add_json(
        "reproduction.json",
        &json!({"rows": report.rows, "trends": report.trends, "device": report.device, "quick": quick}),
    )?;
    for (name, png) in report.figures {
        out.add_late(&name, png)?;
    }
    out.commit()?;
    Ok(format!("{} rows; wrote {}", report.rows.len(), out_dir.join("REPRODUCTION.md").display()))
}

/// Today's UTC date in ISO 8601 (2026-12-15), for the report's heading.
fn report_date() -> String {
    time::OffsetDateTime::now_utc().date().to_string()
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_report_date_is_an_iso_date_of_this_century() {
        let d = super::report_date();
        let parts: Vec<u32> = d.split('-').map(|p| p.parse().unwrap()).collect();
        assert_eq!(d.len(), 10, "{d}");
        assert!(
            parts.len() == 3
                && (2024..2100).contains(&parts[0])
                && (1..=12).contains(&parts[1])
                && (1..=31).contains(&parts[2]),
            "{d}"
        );
    }
}
