//! `wingsweep flutter`: the linear flutter scan of the cold structure and, when a
//! temperature field is chosen, of the heated one beside it.

use std::path::PathBuf;

use serde_json::json;

use super::ConfigSource;
use crate::config::FieldName;
use crate::error::Result;
use crate::linear::{self, CrossingKind, FlutterScan, ScanRange};
use crate::model::Model;
use crate::output::OutputSet;

/// Options of `wingsweep flutter`.
#[derive(Debug, Clone)]
pub struct FlutterJob {
    pub source: ConfigSource,
    /// Overrides `thermal.field` of the config.
    pub thermal: Option<FieldName>,
    pub range: ScanRange,
    pub out_dir: PathBuf,
}

impl FlutterJob {
    /// The job, with the scan range checked against the model's flow.
    pub fn new(source: ConfigSource, thermal: Option<FieldName>, range: ScanRange, out_dir: PathBuf) -> Result<Self> {
        let model = Model::from_config(&source.load_with_thermal(thermal)?);
        range.validate(&model)?;
        Ok(FlutterJob { source, thermal, range, out_dir })
    }
}

/// The default flutter scan: just above M = 1 to well past the hump mode's recovery.
pub use crate::linear::DEFAULT_SCAN;

#[derive(serde::Serialize, Default)]
struct ModeRow {
    speed_m_s: f64,
    mode: usize,
    frequency_hz: f64,
    damping_ratio: f64,
    eigenvalue_re_1_s: f64,
    eigenvalue_im_rad_s: f64,
    structure: &'static str,
}

fn scan_json(scan: &FlutterScan, model: &Model) -> Result<serde_json::Value> {
    Ok(json!({
        "thermal_field": model.thermal_field.as_str(),
        "in_vacuo_frequencies_hz": model.in_vacuo_frequencies_hz()?,
        "first_flutter": scan.first_flutter(),
        "crossings": scan.crossings,
    }))
}

/// `wingsweep flutter`: scan, write `flutter.json`, `modes.csv`, `frequency_damping.png`.
pub fn run_flutter(job: &FlutterJob) -> Result<String> {
    let config = job.source.load_with_thermal(job.thermal)?;
    let cold = Model::cold(&config);
    job.range.validate(&cold)?;
    let mut out = OutputSet::prepare(&job.out_dir)?;
    let cold_scan = linear::scan(&cold, job.range)?;
    let field = config.thermal.field;
    let hot = config.heating().map(|h| Model::heated(&config, &cold, h));
    let hot_scan = hot.as_ref().map(|m| linear::scan(m, job.range)).transpose()?;
    let mut rows = Vec::new();
    for (name, scan) in std::iter::once(("cold", &cold_scan)).chain(hot_scan.as_ref().map(|s| ("hot", s))) {
        rows.extend(scan.mode_points().into_iter().map(|p| ModeRow {
            speed_m_s: p.speed_m_s,
            mode: p.mode,
            frequency_hz: p.frequency_hz,
            damping_ratio: p.damping_ratio,
            eigenvalue_re_1_s: p.eigenvalue_re_1_s,
            eigenvalue_im_rad_s: p.eigenvalue_im_rad_s,
            structure: name,
        }));
    }
    let (main_scan, main_model) = match (&hot_scan, &hot) {
        (Some(s), Some(m)) => (s, m),
        _ => (&cold_scan, &cold),
    };
    let drop = match (cold_scan.first_flutter(), hot_scan.as_ref().and_then(|s| s.first_flutter())) {
        (Some(c), Some(h)) => Some(c.speed_m_s - h.speed_m_s),
        _ => None,
    };
    let mut doc = scan_json(main_scan, main_model)?;
    doc["config"] = json!(job.source.describe());
    doc["range"] = json!(job.range);
    if hot_scan.is_some() {
        doc["cold"] = scan_json(&cold_scan, &cold)?;
        doc["hot"] = scan_json(main_scan, main_model)?;
        doc["flutter_speed_drop_m_s"] = json!(drop);
    }
    out.add_json("flutter.json", &doc)?;
    out.add_csv::<ModeRow>("modes.csv", rows)?;
    let title = match field {
        FieldName::None => "Frequency and damping versus airspeed (cold, first-order piston theory)".to_string(),
        f => format!("Frequency and damping versus airspeed: cold (solid) and {} (dashed)", f.as_str()),
    };
    let mut scans = vec![("cold", &cold_scan)];
    if let Some(s) = &hot_scan {
        scans.push((field.as_str(), s));
    }
    out.add_late("frequency_damping.png", crate::plot::flutter::frequency_damping_figure(&scans, &title))?;
    out.commit()?;
    let describe = |s: &FlutterScan| match s.first_instability() {
        Some(c) if c.kind == CrossingKind::Flutter => {
            format!("flutter at {:.2} m/s, {:.2} Hz (mode {})", c.speed_m_s, c.frequency_hz, c.mode)
        }
        Some(c) => format!("divergence at {:.2} m/s (mode {})", c.speed_m_s, c.mode),
        None => format!("stable from {} to {} m/s", job.range.from_m_s, job.range.to_m_s),
    };
    let head = match &hot_scan {
        None => describe(&cold_scan),
        Some(h) => {
            format!(
                "{}: {}; cold: {}{}",
                field.as_str(),
                describe(h),
                describe(&cold_scan),
                drop.map(|d| format!("; drop {d:.2} m/s")).unwrap_or_default()
            )
        }
    };
    Ok(format!("{head}; {} stability crossings; wrote {}", main_scan.crossings.len(), job.out_dir.display()))
}
