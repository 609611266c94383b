//! The figures of a sweep: the bifurcation diagram (Poincare beta versus airspeed, one
//! colour per beta0, or the on-GPU density when dense), the sensitivity map (class over
//! airspeed x beta0), the amplitude map, the envelope growth map and the Lyapunov map.

use plotters::style::RGBColor;

use crate::analysis::Class;
use crate::config::AxisValue;
use crate::error::Result;
use crate::plot::{self, CellColours, HeatMap, Mark, Panel, Series};
use crate::sweep::cells::Cell;
use crate::sweep::SweepRun;

/// Class colours of the sensitivity map, from the Okabe-Ito palette (told apart with
/// each common colour-vision deficiency): blue, orange, reddish purple, vermillion, grey.
pub const CLASS_COLOURS: [(Class, RGBColor); 5] = [
    (Class::Decay, RGBColor(0, 114, 178)),
    (Class::Lco, RGBColor(230, 159, 0)),
    (Class::Growing, RGBColor(204, 121, 167)),
    (Class::Divergent, RGBColor(213, 94, 0)),
    (Class::Unsettled, RGBColor(153, 153, 153)),
];

/// The panels' points (`panel_points_of`).
pub fn panel_points(run: &SweepRun) -> Vec<usize> {
    run.cells.points.clone()
}

/// Whether a figure's panels are small multiples on a grid (more than a stacked column).
fn gridded(run: &SweepRun) -> bool {
    panel_points(run).len() > plot::SmallMultiples::STACKED
}

/// A panel's title: `what` with ", key = value, ..." of point `pi`; on a grid only the
/// values, in the axes' order (the figure's title names the keys: `figure_title`).
fn panel_title(run: &SweepRun, pi: usize, what: &str) -> String {
    let axes = &run.plan.axes;
    if gridded(run) {
        let short = |v: &AxisValue| match v {
            AxisValue::Number(x) => format!("{x}"),
            AxisValue::Text(t) => t.clone(),
            AxisValue::Index(i) => i.to_string(),
        };
        return axes.values(pi).into_iter().map(short).collect::<Vec<_>>().join(", ");
    }
    match axes.label(pi) {
        l if l.is_empty() => what.to_string(),
        l => format!("{what}, {l}"),
    }
}

/// A figure's title: `head`, and on a grid also what each panel shows and its keys.
fn figure_title(run: &SweepRun, head: &str, what: &str) -> String {
    if gridded(run) {
        format!("{head}: {what}; panels at {}", run.plan.axes.keys().join(", "))
    } else {
        head.to_string()
    }
}

/// `bifurcation.png`.
/// What the density map shows.
const DENSITY_WHAT: &str =
    "Poincare-point density of the lco instances (all beta0; grey strip at the top: growing, unsettled or divergent ones)";

/// Bifurcation diagrams draw attractors: the Poincare points of `lco` instances only.
pub fn drawn_on_branch(class: Class) -> bool {
    class == Class::Lco
}

/// Instances with no attractor to draw, shown apart along the top of a bifurcation panel:
/// `growing`, `unsettled` and `divergent` ones (a `decay` is at rest, drawn as nothing).
pub fn shown_apart(class: Class) -> bool {
    match class {
        Class::Growing | Class::Unsettled | Class::Divergent => true,
        Class::Decay | Class::Lco => false,
    }
}

/// The mark row of the instances at `speeds_m_s` shown apart, above the branch points of
/// `branches` (10 % above the largest |beta|); None without any.
pub fn no_attractor_strip(branches: &[Series], mut speeds_m_s: Vec<f64>) -> Option<Series> {
    if speeds_m_s.is_empty() {
        return None;
    }
    speeds_m_s.sort_by(f64::total_cmp);
    speeds_m_s.dedup();
    let top = branches.iter().flat_map(|s| s.points.iter().map(|p| p.1.abs())).fold(0.0, f64::max);
    let y = if top > 0.0 { 1.1 * top } else { 1e-3 };
    Some(Series {
        label: "growing, unsettled or divergent: no attractor (marked at the top)".into(),
        points: speeds_m_s.into_iter().map(|u| (u, y)).collect(),
        mark: Mark::Dots,
        colour: None,
    })
}

pub fn bifurcation(run: &SweepRun) -> Result<Vec<u8>> {
    let p = &run.plan;
    let scatter = run.cells.scatter;
    let head = format!(
        "Bifurcation diagram: beta at beta_dot = 0 after {} s",
        p.reducer.transient_steps as f64 * p.reducer.dt_s
    );
    if scatter || run.density.is_none() {
        let panels: Vec<Panel> = panel_points(run)
            .into_iter()
            .map(|pi| {
                let cells = |bi: usize| {
                    (0..p.speeds_m_s.len()).filter_map(move |si| Some((p.speeds_m_s[si], run.cells.get(pi, si, bi)?)))
                };
                let mut series: Vec<Series> = p
                    .beta0_rad
                    .iter()
                    .enumerate()
                    .map(|(bi, b)| Series {
                        label: format!("beta0 = {:.2} deg", b.to_degrees()),
                        points: cells(bi)
                            .filter(|(_, c)| drawn_on_branch(c.class))
                            .flat_map(|(u, c)| c.poincare_beta_rad.iter().map(move |&b| (u, b)))
                            .collect(),
                        mark: Mark::Dots,
                        colour: None,
                    })
                    .collect();
                let apart: Vec<f64> = (0..p.beta0_rad.len())
                    .flat_map(|bi| cells(bi).filter(|(_, c)| shown_apart(c.class)).map(|(u, _)| u))
                    .collect();
                series.extend(no_attractor_strip(&series, apart));
                Panel {
                    title: panel_title(run, pi, "Poincare points"),
                    x_label: "Airspeed (m/s)".into(),
                    y_label: "beta (rad)".into(),
                    series,
                    markers_x: vec![],
                    reference_y: None,
                }
            })
            .collect();
        return plot::render_panels(&figure_title(run, &head, "Poincare points"), &panels, 1200, 600);
    }
    let d = p.density.expect("density on");
    let counts = run.density.as_ref().expect("density read back");
    let bins = d.beta_bins as usize;
    // The bins, then a strip above them (a twentieth of the range) that marks in grey the
    // airspeeds with instances left out of the density (`shown_apart`).
    let mut y_edges: Vec<f64> = (0..=bins).map(|k| d.edge_rad(k)).collect();
    y_edges.push(d.beta_hi_rad + 0.05 * (d.beta_hi_rad - d.beta_lo_rad));
    let x_edges = plot::edges_from_centres(&p.speeds_m_s);
    let n_s = p.speeds_m_s.len();
    let maps: Vec<HeatMap> = panel_points(run)
        .into_iter()
        .map(|pi| {
            let apart: Vec<bool> = (0..n_s)
                .map(|si| {
                    (0..p.beta0_rad.len()).any(|bi| run.cells.get(pi, si, bi).is_some_and(|c| shown_apart(c.class)))
                })
                .collect();
            let mut greyed = vec![vec![false; n_s]; bins];
            greyed.push(apart);
            let mut values: Vec<Vec<f64>> = (0..bins)
                .map(|b| {
                    (0..n_s)
                        .map(|s| {
                            let c = counts[(pi * n_s + s) * bins + b];
                            if c > 0 {
                                f64::from(c).log10()
                            } else {
                                f64::NAN
                            }
                        })
                        .collect()
                })
                .collect();
            values.push(vec![f64::NAN; n_s]);
            HeatMap {
                title: panel_title(run, pi, DENSITY_WHAT),
                x_label: "Airspeed (m/s)".into(),
                y_label: "beta (rad)".into(),
                x_edges: x_edges.clone(),
                y_edges: y_edges.clone(),
                greyed,
                values,
            }
        })
        .collect();
    let head = figure_title(run, &head, DENSITY_WHAT);
    plot::render_heatmaps(&head, &maps, &CellColours::Continuous { label: "log10 count".into() }, 1200, 600)
}

/// `value` of each drawn instance of point `pi` on the drawn beta0 x airspeed grid
/// (`[beta row][speed column]`), `fill` where there is none.
fn grid_values<T: Clone>(run: &SweepRun, pi: usize, fill: T, value: impl Fn(&Cell) -> T) -> Vec<Vec<T>> {
    let c = &run.cells;
    c.betas
        .iter()
        .map(|&bi| c.speeds.iter().map(|&si| c.get(pi, si, bi).map_or(fill.clone(), &value)).collect())
        .collect()
}

fn grid_map(run: &SweepRun, pi: usize, title: &str, value: impl Fn(&Cell) -> f64) -> HeatMap {
    let (p, c) = (&run.plan, &run.cells);
    let values = grid_values(run, pi, f64::NAN, value);
    let speeds: Vec<f64> = c.speeds.iter().map(|&s| p.speeds_m_s[s]).collect();
    let beta_deg: Vec<f64> = c.betas.iter().map(|&b| p.beta0_rad[b].to_degrees()).collect();
    HeatMap {
        title: panel_title(run, pi, title),
        x_label: "Airspeed (m/s)".into(),
        y_label: "Initial control deflection beta0 (deg)".into(),
        x_edges: plot::edges_from_centres(&speeds),
        y_edges: plot::edges_from_centres(&beta_deg),
        values,
        greyed: Vec::new(),
    }
}

/// `sensitivity.png`: the class of every instance.
pub fn sensitivity(run: &SweepRun) -> Result<Vec<u8>> {
    let maps: Vec<HeatMap> = panel_points(run)
        .into_iter()
        .map(|pi| {
            grid_map(run, pi, "Response class", |s| CLASS_COLOURS.iter().position(|c| c.0 == s.class).unwrap() as f64)
        })
        .collect();
    let cats = CellColours::Categories(CLASS_COLOURS.iter().map(|(c, col)| (c.as_str().to_string(), *col)).collect());
    let head = figure_title(run, "Sensitivity to the initial control deflection", "response class");
    plot::render_heatmaps(&head, &maps, &cats, 1200, 560)
}

/// `amplitude_map.png`: log10 of the late-window beta amplitude (divergent instances and
/// those that never left the equilibrium, amplitude 0, left blank).
// `!(a > 0)` is meant: a NaN amplitude is left blank too.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn amplitude(run: &SweepRun) -> Result<Vec<u8>> {
    let title = "Late-window amplitude of beta (grey: not settled; blank: divergent, or at rest)";
    let maps: Vec<HeatMap> = panel_points(run)
        .into_iter()
        .map(|pi| {
            let mut map = grid_map(run, pi, title, |s| {
                if s.class == Class::Divergent || !(s.beta_late_amplitude_rad > 0.0) {
                    f64::NAN
                } else {
                    s.beta_late_amplitude_rad.log10()
                }
            });
            // Growing or unsettled: an amplitude of the window, not of the motion's end.
            map.greyed = grid_values(run, pi, false, |s| crate::sweep::settle::needs_more(s.class));
            map
        })
        .collect();
    plot::render_heatmaps(
        &figure_title(run, "LCO amplitude map", title),
        &maps,
        &CellColours::Continuous { label: "log10 amp (rad)".into() },
        1200,
        560,
    )
}

/// The envelope map's colours reach their ends at this quantile of |sigma| among the
/// significant rates (|sigma| above `ENVELOPE_SIGNIFICANT_STDERRS` standard errors; all
/// rates when none is): larger ones are drawn at the ends. Scaled to every rate, the
/// scatter of the many stationary LCOs (1e-6/s) would set the scale and every decay would
/// be at its end; scaled to the largest, one noisy fit would wash every cell out.
pub const ENVELOPE_SCALE_QUANTILE: f64 = 0.95;

/// How many standard errors make a rate significant for the envelope map's scale.
pub const ENVELOPE_SIGNIFICANT_STDERRS: f64 = 3.0;

/// `envelope_growth.png`: the envelope growth rate sigma (1/s) of every instance on a
/// diverging scale centred on 0 (blue decays, red grows; blank: divergent, or too few
/// turning points above the amplitude floor for a fit).
pub fn envelope_growth(run: &SweepRun) -> Result<Vec<u8>> {
    let rate = RateMap {
        figure: "Envelope growth rate over the record window",
        what: "sigma of beta (1/s)",
        label: "sigma (1/s)",
        blank: "no fit",
    };
    rate.render(run, |s| (s.envelope.per_s, s.envelope.stderr_per_s))
}

/// `lyapunov_map.png`: the largest Lyapunov exponent lambda (1/s) of every instance on the
/// same diverging scale (blue: neighbouring motions close in; red: they part).
pub fn lyapunov(run: &SweepRun) -> Result<Vec<u8>> {
    let rate = RateMap {
        figure: "Largest Lyapunov exponent over the record window",
        what: "lambda (1/s)",
        label: "lambda (1/s)",
        blank: "not measured",
    };
    rate.render(run, |s| s.lyapunov.map_or((None, None), |l| (l.per_s, l.stderr_per_s)))
}

/// A signed rate (1/s) with its standard error, mapped on a diverging scale centred on 0.
struct RateMap {
    figure: &'static str,
    what: &'static str,
    label: &'static str,
    /// What a blank cell means besides divergence.
    blank: &'static str,
}

type Summary = Cell;

impl RateMap {
    fn render(&self, run: &SweepRun, rate: impl Fn(&Summary) -> (Option<f64>, Option<f64>)) -> Result<Vec<u8>> {
        let value = |s: &Summary| if s.class == Class::Divergent { f64::NAN } else { rate(s).0.unwrap_or(f64::NAN) };
        let limit = scale_limit(run, &value, &rate);
        let shown = if (1e-2..1e3).contains(&limit) { format!("{limit:.3}") } else { format!("{limit:.2e}") };
        let title = format!("{}, colours at +-{shown} and beyond (blank: divergent, or {})", self.what, self.blank);
        let maps: Vec<HeatMap> = panel_points(run).into_iter().map(|pi| grid_map(run, pi, &title, value)).collect();
        plot::render_heatmaps(
            &figure_title(run, self.figure, &title),
            &maps,
            &CellColours::Diverging { label: self.label.into(), limit },
            1200,
            560,
        )
    }
}

/// The `ENVELOPE_SCALE_QUANTILE` of |value| among the significant rates (all where none is).
fn scale_limit(
    run: &SweepRun,
    value: &impl Fn(&Summary) -> f64,
    rate: &impl Fn(&Summary) -> (Option<f64>, Option<f64>),
) -> f64 {
    let sizes = |significant: bool| -> Vec<f64> {
        let mut v: Vec<f64> = run
            .cells
            .all()
            .filter(|s| {
                let (r, se) = rate(s);
                !significant || r.zip(se).is_some_and(|(v, se)| v.abs() > ENVELOPE_SIGNIFICANT_STDERRS * se)
            })
            .map(value)
            .filter(|v| v.is_finite())
            .map(f64::abs)
            .collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let significant = sizes(true);
    let sizes = if significant.is_empty() { sizes(false) } else { significant };
    match sizes.len() {
        0 => 1.0,
        n => sizes[((n - 1) as f64 * ENVELOPE_SCALE_QUANTILE).round() as usize].max(f64::MIN_POSITIVE),
    }
}

/// Most beta0 lines in the onset figure (evenly spread over the beta0 values).
const ONSET_LINES: usize = 12;

/// The beta0 indices the onset figure draws a line for.
fn onset_beta_indices(n: usize) -> Vec<usize> {
    if n <= ONSET_LINES {
        return (0..n).collect();
    }
    (0..ONSET_LINES).map(|k| k * (n - 1) / (ONSET_LINES - 1)).collect()
}

/// An axis's label: its key with its unit, or with its names' positions for an enum axis.
fn axis_label(axis: &crate::sweep::axes::Axis) -> String {
    let names: Vec<String> = axis
        .values
        .iter()
        .enumerate()
        .filter(|(_, v)| matches!(v, AxisValue::Text(_)))
        .map(|(i, v)| format!("{i} = {v}"))
        .collect();
    if names.is_empty() {
        key_label(&axis.key)
    } else {
        format!("{} ({})", axis.key, names.join(", "))
    }
}

/// A key as an axis label, with its unit where it has one.
fn key_label(key: &str) -> String {
    match crate::sweep::axes::unit_of(key) {
        "1" => key.to_string(),
        u => format!("{key} ({u})"),
    }
}

/// The onset against axis `k`, one line per beta0, the other axes at their first values.
fn onset_panel(run: &SweepRun, ranges: &[crate::sweep::LcoRange], k: usize) -> Panel {
    let p = &run.plan;
    let axis = &p.axes.axes[k];
    let nb = p.beta0_rad.len();
    let along: Vec<usize> = (0..p.axes.point_count())
        .filter(|&pt| p.axes.coords(pt).iter().enumerate().all(|(j, &c)| j == k || c == 0))
        .collect();
    let x_of = |i: usize| match &axis.values[i] {
        AxisValue::Number(v) => *v,
        AxisValue::Text(_) | AxisValue::Index(_) => i as f64,
    };
    let series = onset_beta_indices(nb)
        .into_iter()
        .map(|bi| Series {
            label: format!("beta0 = {:.2} deg", p.beta0_rad[bi].to_degrees()),
            points: along
                .iter()
                .filter_map(|&pt| Some((x_of(p.axes.coords(pt)[k]), ranges[pt * nb + bi].onset_m_s?)))
                .collect(),
            mark: Mark::LinePoints,
            colour: None,
        })
        .collect();
    let others: Vec<String> = (p.axes.axes.iter().enumerate())
        .filter(|&(j, _)| j != k)
        .map(|(_, a)| format!("{} = {}", a.key, a.values[0]))
        .collect();
    let title = match others.is_empty() {
        true => format!("LCO onset against {}", axis.key),
        false => format!("LCO onset against {} ({})", axis.key, others.join(", ")),
    };
    Panel {
        title,
        x_label: axis_label(axis),
        y_label: "LCO onset airspeed (m/s)".into(),
        series,
        markers_x: vec![],
        reference_y: None,
    }
}

/// `onset.png`, for sweeps with further axes: the LCO onset speed against each axis, one
/// line per beta0 (at most `ONSET_LINES`), the other axes at their first values (named in
/// the panel's title). An enum axis is drawn at its values' positions 0, 1, ...
pub fn onset(run: &SweepRun) -> Result<Vec<u8>> {
    let ranges = run.lco_ranges();
    let panels: Vec<Panel> = (0..run.plan.axes.axes.len()).map(|k| onset_panel(run, &ranges, k)).collect();
    plot::render_panels("LCO onset speed over the further axes (no point: no LCO on the grid)", &panels, 1200, 520)
}

/// The empirical CDF of the values present, as a step line (x ascending, y in (0, 1]).
fn ecdf(values: &[Option<f64>]) -> Vec<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().flatten().copied().collect();
    v.sort_by(f64::total_cmp);
    let n = values.len().max(1) as f64;
    let mut out = Vec::with_capacity(2 * v.len());
    for (k, &x) in v.iter().enumerate() {
        out.push((x, k as f64 / n));
        out.push((x, (k + 1) as f64 / n));
    }
    out
}

/// A histogram of the values present as a step outline over `bins` equal bins.
fn histogram(values: &[Option<f64>], bins: usize) -> Vec<(f64, f64)> {
    let v: Vec<f64> = values.iter().flatten().copied().collect();
    let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
    if v.is_empty() {
        return Vec::new();
    }
    let width = if hi > lo { (hi - lo) / bins as f64 } else { 1.0 };
    let mut counts = vec![0usize; bins];
    for x in &v {
        counts[(((x - lo) / width) as usize).min(bins - 1)] += 1;
    }
    let mut out = vec![(lo, 0.0)];
    for (b, &c) in counts.iter().enumerate() {
        let (a, z) = (lo + b as f64 * width, lo + (b + 1) as f64 * width);
        out.extend([(a, c as f64), (z, c as f64)]);
    }
    out.push((lo + bins as f64 * width, 0.0));
    out
}

/// Bins of the onset histogram: about the square root of the samples, 5 to 40.
fn histogram_bins(samples: usize) -> usize {
    ((samples as f64).sqrt().round() as usize).clamp(5, 40)
}

/// `onset_distribution.png`, for sampled designs: the empirical CDF of the LCO onset and of
/// the linear flutter speed over the samples (each reaching the fraction of samples that
/// have one), and the onset's histogram.
pub fn onset_distribution(run: &SweepRun) -> Result<Vec<u8>> {
    let onset = run.lco_onset_min_m_s();
    let flutter = &run.plan.flutter_speeds_m_s;
    let n = onset.len();
    let with = onset.iter().flatten().count();
    let ecdfs = Panel {
        title: format!("Empirical CDF over {n} samples ({with} with an LCO on the grid)"),
        x_label: "Airspeed (m/s)".into(),
        y_label: "Fraction of samples".into(),
        series: vec![
            Series {
                label: "LCO onset (lowest over beta0)".into(),
                points: ecdf(&onset),
                mark: Mark::Line,
                colour: Some(0),
            },
            Series { label: "linear flutter speed".into(), points: ecdf(flutter), mark: Mark::Dashed, colour: Some(1) },
        ],
        markers_x: vec![],
        reference_y: None,
    };
    let hist = Panel {
        title: "Histogram of the LCO onset".into(),
        x_label: "LCO onset airspeed (m/s)".into(),
        y_label: "Samples".into(),
        series: vec![Series {
            label: "LCO onset (lowest over beta0)".into(),
            points: histogram(&onset, histogram_bins(with)),
            mark: Mark::Line,
            colour: Some(0),
        }],
        markers_x: vec![],
        reference_y: None,
    };
    plot::render_panels("LCO onset speed over the sampled design", &[ecdfs, hist], 1200, 520)
}

/// `onset_scatter.png`, for sampled designs: the LCO onset and the flutter speed against
/// each sampled key, with Spearman's rank correlation of each in the panel's title.
pub fn onset_scatter(run: &SweepRun) -> Result<Vec<u8>> {
    let p = &run.plan;
    let Some(keys) = p.axes.sampled() else { return plot::render_panels("no sampled design", &[], 1200, 520) };
    let onset = run.lco_onset_min_m_s();
    let report = run.design_report();
    let shown = |r: Option<f64>| r.map_or("-".to_string(), |r| format!("{r:.3}"));
    let panels: Vec<Panel> = keys
        .iter()
        .enumerate()
        .map(|(k, key)| {
            let x = |pt: usize| p.axes.sampled_value(key, pt);
            let pairs = |y: &[Option<f64>]| -> Vec<(f64, f64)> {
                y.iter().enumerate().filter_map(|(pt, v)| v.map(|v| (x(pt), v))).collect()
            };
            let r = report.as_ref().and_then(|r| r.spearman.get(k));
            Panel {
                title: format!(
                    "{}: Spearman rho {} (onset), {} (flutter)",
                    key.key,
                    shown(r.and_then(|r| r.lco_onset_min_m_s)),
                    shown(r.and_then(|r| r.flutter_speed_m_s))
                ),
                x_label: key_label(&key.key),
                y_label: "Airspeed (m/s)".into(),
                series: vec![
                    Series { label: "LCO onset".into(), points: pairs(&onset), mark: Mark::Dots, colour: Some(0) },
                    Series {
                        label: "linear flutter speed".into(),
                        points: pairs(&p.flutter_speeds_m_s),
                        mark: Mark::Dots,
                        colour: Some(1),
                    },
                ],
                markers_x: vec![],
                reference_y: None,
            }
        })
        .collect();
    plot::render_panels("LCO onset and flutter speed against each sampled key", &panels, 1200, 480)
}
