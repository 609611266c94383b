//! Thermal commands: `thermal-scan` (flutter speed over a blend of two temperature fields,
//! the paper's Fig 8) and `field` (the temperature over the planform with the expanded
//! outline, Figs 3-4).

use std::path::PathBuf;

use plotters::prelude::*;
use serde_json::json;

use super::ConfigSource;
use crate::config::FieldName;
use crate::error::{Error, Result};
use crate::linear::{self, ScanRange};
use crate::model::Model;
use crate::output::OutputSet;
use crate::plot::{self, Mark, Panel, Series};

/// Options of `wingsweep thermal-scan`.
#[derive(Debug, Clone)]
pub struct ThermalScanJob {
    pub source: ConfigSource,
    pub from: FieldName,
    pub to: FieldName,
    pub steps: usize,
    pub range: ScanRange,
    pub out_dir: PathBuf,
}

#[derive(serde::Serialize, Default)]
struct ScanRow {
    weight: f64,
    from: &'static str,
    to: &'static str,
    flutter_speed_m_s: Option<f64>,
    frequency_hz: Option<f64>,
}

impl ThermalScanJob {
    /// The job, checked: the blend and the speed range (its keys prefixed `speed-`).
    pub fn new(
        source: ConfigSource,
        (from, to, steps): (FieldName, FieldName, usize),
        range: ScanRange,
        out_dir: PathBuf,
    ) -> Result<Self> {
        let model = Model::cold(&source.load()?);
        range.validate(&model).map_err(|e| match e {
            Error::Invalid { key, reason } => Error::invalid(format!("speed-{key}"), reason),
            e => e,
        })?;
        let job = ThermalScanJob { source, from, to, steps, range, out_dir };
        job.validate()?;
        Ok(job)
    }

    pub fn validate(&self) -> Result<()> {
        if self.steps < 2 {
            return Err(Error::invalid("steps", format!("{} must be at least 2", self.steps)));
        }
        if self.steps > THERMAL_SCAN_STEPS_MAX {
            return Err(Error::invalid(
                "steps",
                format!(
                    "{} exceeds {THERMAL_SCAN_STEPS_MAX}: each weight is a whole flutter scan, and weights 1e-4 apart already resolve the blend",
                    self.steps
                ),
            ));
        }
        for (key, f) in [("from", self.from), ("to", self.to)] {
            if matches!(f, FieldName::Blend | FieldName::Table) {
                return Err(Error::invalid(
                    key,
                    format!("cannot blend \"{}\"; use none, hot1, hot2, spike1, spike2 or uniform", f.as_str()),
                ));
            }
        }
        Ok(())
    }
}

/// The most blend weights `thermal-scan` takes.
pub const THERMAL_SCAN_STEPS_MAX: usize = 10_001;

/// `wingsweep thermal-scan`: writes `thermal_scan.csv` and `thermal_scan.png`.
pub fn run_thermal_scan(job: &ThermalScanJob) -> Result<String> {
    job.validate()?;
    let base = job.source.load()?;
    let cold = Model::cold(&base);
    job.range.validate(&cold)?;
    let mut out = OutputSet::prepare(&job.out_dir)?;
    let cold_flutter = linear::scan(&cold, job.range)?.first_flutter().map(|c| c.speed_m_s);
    let rows: Vec<ScanRow> = linear::blend_scan(&base, &cold, (job.from, job.to), job.steps, job.range)?
        .into_iter()
        .map(|p| ScanRow {
            weight: p.weight,
            from: job.from.as_str(),
            to: job.to.as_str(),
            flutter_speed_m_s: p.flutter.as_ref().map(|c| c.speed_m_s),
            frequency_hz: p.flutter.map(|c| c.frequency_hz),
        })
        .collect();
    let pts: Vec<(f64, f64)> = rows.iter().filter_map(|r| r.flutter_speed_m_s.map(|u| (r.weight, u))).collect();
    let mut series = vec![Series {
        label: format!("{} -> {}", job.from.as_str(), job.to.as_str()),
        points: pts.clone(),
        mark: Mark::Line,
        colour: Some(1),
    }];
    series.push(Series { label: "blend points".into(), points: pts, mark: Mark::Dots, colour: Some(1) });
    if let Some(u) = cold_flutter {
        series.push(Series {
            label: format!("cold {u:.1} m/s"),
            points: vec![(0.0, u), (1.0, u)],
            mark: Mark::Dashed,
            colour: Some(0),
        });
    }
    let png = plot::render_panels(
        "Linear flutter speed over blended temperature fields",
        &[Panel {
            title: format!("weight 0 = {}, weight 1 = {}", job.from.as_str(), job.to.as_str()),
            x_label: "Blend weight (-)".into(),
            y_label: "Flutter speed (m/s)".into(),
            series,
            markers_x: vec![],
            reference_y: None,
        }],
        1000,
        560,
    );
    let lowest =
        rows.iter().filter_map(|r| r.flutter_speed_m_s.map(|u| (r.weight, u))).min_by(|a, b| a.1.total_cmp(&b.1));
    out.add_csv::<ScanRow>("thermal_scan.csv", rows)?;
    out.add_late("thermal_scan.png", png)?;
    out.commit()?;
    Ok(match lowest {
        Some((w, u)) => {
            format!(
                "{} -> {}: lowest flutter speed {u:.2} m/s at weight {w:.2}; wrote {}",
                job.from.as_str(),
                job.to.as_str(),
                job.out_dir.display()
            )
        }
        None => format!("no flutter in range for any weight; wrote {}", job.out_dir.display()),
    })
}

/// Options of `wingsweep field`.
#[derive(Debug, Clone)]
pub struct FieldJob {
    pub source: ConfigSource,
    pub thermal: Option<FieldName>,
    /// Displacement magnification of the drawn expanded outline (automatic when absent).
    pub magnification: Option<f64>,
    pub out_dir: PathBuf,
}

#[derive(serde::Serialize, Default)]
struct FieldRow {
    span_index: usize,
    chord_index: usize,
    x0_m: f64,
    x1_m: f64,
    y0_m: f64,
    y1_m: f64,
    temperature_k: f64,
    expanded_x0_m: f64,
    expanded_x1_m: f64,
    expanded_y0_m: f64,
    expanded_y1_m: f64,
    expanded_thickness_m: f64,
}

impl FieldJob {
    /// The job, with its config loaded once to check it and the magnification checked.
    pub fn new(
        source: ConfigSource,
        thermal: Option<FieldName>,
        magnification: Option<f64>,
        out_dir: PathBuf,
    ) -> Result<Self> {
        source.load_with_thermal(thermal)?;
        if let Some(m) = magnification {
            if !(m.is_finite() && m > 0.0) {
                return Err(Error::invalid("magnification", format!("{m} must be a positive number")));
            }
        }
        Ok(FieldJob { source, thermal, magnification, out_dir })
    }
}

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Output { path: "field.png".into(), reason: e.to_string() }
}

/// `wingsweep field`: writes `field.png` and `field.csv`.
pub fn run_field(job: &FieldJob) -> Result<String> {
    let config = job.source.load_with_thermal(job.thermal)?;
    let field = config.thermal.field;
    let cold = Model::cold(&config);
    let mut out = OutputSet::prepare(&job.out_dir)?;
    let h = crate::model::thermal::heat(&config, &cold, &config.heating_with(field)?);
    let (t_min, t_max) =
        h.temperatures_k.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| (a.min(t), b.max(t)));
    let span = (t_max - t_min).max(1e-9);
    let g = &config.geometry;
    let max_disp = h
        .cold_grid
        .panels
        .iter()
        .zip(&h.expanded_grid.panels)
        .map(|(c, e)| (e.x1_m - c.x1_m).abs().max((e.y1_m - c.y1_m).abs()))
        .fold(0.0, f64::max);
    // Enlarged so the largest displacement is about 5 % of the planform's larger side.
    let mag = job.magnification.unwrap_or(if max_disp > 0.0 {
        (0.05 * g.chord_m.max(g.semi_span_m) / max_disp).round().max(1.0)
    } else {
        1.0
    });
    let figure = field_figure(&h, field, g, mag, (t_min, span));
    let rows: Vec<FieldRow> = (0..h.cold_grid.panels.len())
        .map(|k| {
            let (c, e) = (&h.cold_grid.panels[k], &h.expanded_grid.panels[k]);
            FieldRow {
                span_index: k / h.cold_grid.n_chord,
                chord_index: k % h.cold_grid.n_chord,
                x0_m: c.x0_m,
                x1_m: c.x1_m,
                y0_m: c.y0_m,
                y1_m: c.y1_m,
                temperature_k: h.temperatures_k[k],
                expanded_x0_m: e.x0_m,
                expanded_x1_m: e.x1_m,
                expanded_y0_m: e.y0_m,
                expanded_y1_m: e.y1_m,
                expanded_thickness_m: e.thickness_m,
            }
        })
        .collect();
    out.add_late("field.png", figure)?;
    out.add_csv::<FieldRow>("field.csv", rows)?;
    out.add_json(
        "field.json",
        &json!({
            "thermal_field": field.as_str(),
            "temperature_min_k": t_min,
            "temperature_max_k": t_max,
            "reference_modulus_gpa": h.reference_modulus_gpa,
            "wing_mean_modulus_gpa": h.wing_modulus_gpa,
            "control_mean_modulus_gpa": h.control_modulus_gpa,
            "stiffness_ratio_wing": h.wing_modulus_gpa / h.reference_modulus_gpa,
            "stiffness_ratio_control": h.control_modulus_gpa / h.reference_modulus_gpa,
        }),
    )?;
    out.commit()?;
    Ok(format!(
        "{}: T from {t_min:.1} to {t_max:.1} K; mean E {:.2} GPa (wing), {:.2} GPa (control) of {:.2}; wrote {}",
        field.as_str(),
        h.wing_modulus_gpa,
        h.control_modulus_gpa,
        h.reference_modulus_gpa,
        job.out_dir.display()
    ))
}

/// `field.png`: the temperature over the cold planform, the expanded outline (displacement
/// enlarged `mag` times) and the hinge line, with the colour bar.
fn field_figure(
    h: &crate::model::thermal::HeatedStructure,
    field: FieldName,
    g: &crate::config::GeometryConfig,
    mag: f64,
    (t_min, span): (f64, f64),
) -> Result<Vec<u8>> {
    let (w, hgt) = (1200u32, 760u32);
    let mut rgb = vec![0u8; (w * hgt * 3) as usize];
    {
        let root = plot::canvas(&mut rgb, (w, hgt))?;
        let root = root
            .titled(
                &format!("Temperature field {} over the planform, expanded outline x{mag}", field.as_str()),
                (plot::FONT, 24),
            )
            .map_err(plot_err)?;
        let (main, bar) = root.split_horizontally(1040);
        let pad = 0.08 * g.chord_m.max(g.semi_span_m);
        let mut chart = ChartBuilder::on(&main)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(-pad..g.semi_span_m + pad, -pad..g.chord_m + pad)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("Span y (m)")
            .y_desc("Chord x (m), leading edge at 0")
            .label_style((plot::FONT, 15))
            .axis_desc_style((plot::FONT, 17))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(h.cold_grid.panels.iter().zip(&h.temperatures_k).map(|(p, &t)| {
                Rectangle::new([(p.y0_m, p.x0_m), (p.y1_m, p.x1_m)], plot::ramp((t - t_min) / span).filled())
            }))
            .map_err(plot_err)?;
        let m = |c: f64, e: f64| c + mag * (e - c);
        let (n_s, n_c) = (h.cold_grid.n_span, h.cold_grid.n_chord);
        let cp = |i: usize, j: usize| h.cold_grid.panel(i, j);
        let ep = |i: usize, j: usize| h.expanded_grid.panel(i, j);
        // Leading edge root to tip, tip edge, trailing edge tip to root, root edge.
        let mut outline: Vec<(f64, f64)> = Vec::new();
        for i in 0..n_s {
            outline.push((m(cp(i, 0).y0_m, ep(i, 0).y0_m), m(cp(i, 0).x0_m, ep(i, 0).x0_m)));
        }
        for j in 0..n_c {
            let (c, e) = (cp(n_s - 1, j), ep(n_s - 1, j));
            outline.push((m(c.y1_m, e.y1_m), m(c.x0_m, e.x0_m)));
            outline.push((m(c.y1_m, e.y1_m), m(c.x1_m, e.x1_m)));
        }
        for i in (0..n_s).rev() {
            let (c, e) = (cp(i, n_c - 1), ep(i, n_c - 1));
            outline.push((m(c.y1_m, e.y1_m), m(c.x1_m, e.x1_m)));
            outline.push((m(c.y0_m, e.y0_m), m(c.x1_m, e.x1_m)));
        }
        for j in (0..n_c).rev() {
            let (c, e) = (cp(0, j), ep(0, j));
            outline.push((m(c.y0_m, e.y0_m), m(c.x1_m, e.x1_m)));
            outline.push((m(c.y0_m, e.y0_m), m(c.x0_m, e.x0_m)));
        }
        outline.push(outline[0]);
        chart
            .draw_series(std::iter::once(PathElement::new(outline, BLACK.stroke_width(2))))
            .map_err(plot_err)?
            .label(format!("expanded outline (displacement x{mag})"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        let hinge: Vec<(f64, f64)> = (0..n_s)
            .flat_map(|i| {
                let (c, e) = (cp(i, h.cold_grid.hinge_column), ep(i, h.cold_grid.hinge_column));
                [(m(c.y0_m, e.y0_m), m(c.hinge_m, e.hinge_m)), (m(c.y1_m, e.y1_m), m(c.hinge_m, e.hinge_m))]
            })
            .collect();
        chart
            .draw_series(std::iter::once(PathElement::new(hinge, BLACK.mix(0.6).stroke_width(1))))
            .map_err(plot_err)?
            .label("hinge line (expanded)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.6)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((plot::FONT, 15))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(plot_err)?;
        plot::draw_colour_bar(&bar, (t_min, span), "T (K)", plot::ramp)?;
        root.present().map_err(plot_err)?;
    }
    plot::encode_png(&rgb, w, hgt)
}
