//! Figures for people: line and scatter panels stacked in one PNG, each with a title,
//! axis labels with units and a legend, rendered by plotters into memory (so the output
//! set can write it atomically) and encoded with the png crate.

pub mod flutter;

use std::borrow::Cow;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    Line,
    Dashed,
    Dots,
    /// A line with a dot at each point (a lone point still shows).
    LinePoints,
}

/// One labelled data series.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub mark: Mark,
    /// Colour index (`series_colour`); the series' own index when absent.
    pub colour: Option<usize>,
}

/// One set of axes.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Vertical marker lines, each with its legend label.
    pub markers_x: Vec<(f64, String)>,
    /// A horizontal reference line (e.g. zero damping).
    pub reference_y: Option<f64>,
}

/// A colour per series index, distinct for the first ten.
pub fn series_colour(k: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[k % C.len()]
}

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::Output { path: "figure".into(), reason: e.to_string() }
}

fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
        // One value: 5 % of it either side (an enum axis's position 0 gets +-0.5).
        let pad = if hi == 0.0 { 0.5 } else { 0.05 * hi.abs() };
        return (lo - pad, hi + pad);
    }
    let pad = 0.05 * (hi - lo);
    if !pad.is_finite() {
        // A span past f64's range: no padding, and kept within half of it.
        return (lo.max(-f64::MAX / 4.0), hi.min(f64::MAX / 4.0));
    }
    (lo - pad, hi + pad)
}

/// An axis range plotters can lay out: finite and not empty. Anything else would make
/// its key-point search spin forever, so the figure fails instead.
fn axis(lo: f64, hi: f64) -> Result<std::ops::Range<f64>> {
    if lo.is_finite() && hi.is_finite() && hi > lo && (hi - lo).is_finite() {
        Ok(lo..hi)
    } else {
        Err(plot_error(format!("cannot draw an axis from {lo} to {hi}")))
    }
}

/// A tick label with as many digits as the axis span needs; scientific notation for very
/// small or very large spans.
pub fn tick_label(v: f64, span: f64) -> String {
    // A tick a rounding error away from zero is zero.
    if v == 0.0 || v.abs() < 1e-9 * span.abs() {
        return "0".into();
    }
    let mag = v.abs().max(span.abs());
    if !(1e-3..1e6).contains(&mag) {
        return format!("{v:.2e}");
    }
    let decimals = (-(span.abs() / 20.0).log10().floor()).clamp(0.0, 6.0) as usize;
    format!("{v:.decimals$}")
}

/// The points of a line that can show at `columns` pixel columns over [x0, x1]: in each
/// column its first, lowest, highest and last point, in their order (a line through them
/// covers the same pixels as the full line). Lines with few points, or whose x is not
/// ascending, come back whole.
pub fn envelope(points: &[(f64, f64)], x0: f64, x1: f64, columns: usize) -> Cow<'_, [(f64, f64)]> {
    let ascending = points.windows(2).all(|w| w[0].0 <= w[1].0);
    if points.len() <= 4 * columns || !ascending || x1.is_nan() || x0.is_nan() || x1 <= x0 {
        return Cow::Borrowed(points);
    }
    let column = |x: f64| (((x - x0) / (x1 - x0) * columns as f64).floor().max(0.0) as usize).min(columns - 1);
    let mut out = Vec::with_capacity(4 * columns);
    let mut start = 0;
    while start < points.len() {
        let c = column(points[start].0);
        let end = start + points[start..].iter().take_while(|p| column(p.0) == c).count();
        let run = &points[start..end];
        let lowest = (0..run.len()).min_by(|&a, &b| run[a].1.total_cmp(&run[b].1)).unwrap_or(0);
        let highest = (0..run.len()).max_by(|&a, &b| run[a].1.total_cmp(&run[b].1)).unwrap_or(0);
        let mut keep = [0, lowest, highest, run.len() - 1];
        keep.sort_unstable();
        let mut last = None;
        for k in keep {
            if last != Some(k) {
                out.push(run[k]);
                last = Some(k);
            }
        }
        start = end;
    }
    Cow::Owned(out)
}

fn draw_panel(area: &DrawingArea<BitMapBackend<'_>, Shift>, panel: &Panel) -> Result<()> {
    let xs = panel.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let (x0, x1) = padded_range(xs.chain(panel.markers_x.iter().map(|m| m.0)));
    let ys = panel.series.iter().flat_map(|s| s.points.iter().map(|p| p.1));
    let (y0, y1) = padded_range(ys.chain(panel.reference_y));
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(axis(x0, x1)?, axis(y0, y1)?)
        .map_err(plot_error)?;
    let (xspan, yspan) = (x1 - x0, y1 - y0);
    let fx = move |v: &f64| tick_label(*v, xspan);
    let fy = move |v: &f64| tick_label(*v, yspan);
    chart
        .configure_mesh()
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()
        .map_err(plot_error)?;
    if let Some(y) = panel.reference_y {
        chart.draw_series(LineSeries::new([(x0, y), (x1, y)], BLACK.mix(0.5).stroke_width(1))).map_err(plot_error)?;
    }
    let plot_columns = chart.plotting_area().dim_in_pixel().0.max(1) as usize;
    for (k, s) in panel.series.iter().enumerate() {
        let colour = series_colour(s.colour.unwrap_or(k));
        // A line denser than the pixels is drawn one pixel wide through its per-column
        // extrema: plotters joins thick segments with mitres, which at the sharp reversals
        // of a dense oscillation leave gaps and spikes far outside the axes.
        let dense = s.points.len() > plot_columns;
        let width = if dense { 1 } else { 2 };
        let line = if dense && s.mark != Mark::Dots {
            envelope(&s.points, x0, x1, plot_columns)
        } else {
            Cow::Borrowed(&s.points[..])
        };
        let drawn = match s.mark {
            Mark::Line => chart
                .draw_series(LineSeries::new(line.iter().copied(), colour.stroke_width(width)))
                .map_err(plot_error)?,
            Mark::LinePoints => {
                chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 4, colour.filled()))).map_err(plot_error)?;
                chart
                    .draw_series(LineSeries::new(line.iter().copied(), colour.stroke_width(width)))
                    .map_err(plot_error)?
            }
            Mark::Dashed => chart
                .draw_series(DashedLineSeries::new(line.iter().copied(), 8, 5, colour.stroke_width(width)))
                .map_err(plot_error)?,
            Mark::Dots => {
                chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 2, colour.filled()))).map_err(plot_error)?
            }
        };
        // The legend shows each series' own mark: a dot, a dashed or a solid line.
        let mark = s.mark;
        drawn.label(s.label.as_str()).legend(move |(x, y)| -> DynElement<'static, BitMapBackend<'_>, (i32, i32)> {
            match mark {
                Mark::Dots => Circle::new((x + 10, y), 3, colour.filled()).into_dyn(),
                Mark::Dashed => {
                    plotters::element::DashedPathElement::new(vec![(x, y), (x + 20, y)], 6, 3, colour.stroke_width(3))
                        .into_dyn()
                }
                Mark::Line | Mark::LinePoints => {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3)).into_dyn()
                }
            }
        });
    }
    for (x, label) in &panel.markers_x {
        let style = BLACK.mix(0.7).stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new([(*x, y0), (*x, y1)], 6, 4, style))
            .map_err(plot_error)?
            .label(label.as_str())
            .legend(move |(x, y)| {
                plotters::element::DashedPathElement::new(vec![(x, y), (x + 20, y)], 6, 4, BLACK.mix(0.7))
            });
    }
    if !panel.series.is_empty() {
        let corner = legend_corner(panel, (x0, x1), (y0, y1), chart.plotting_area().dim_in_pixel());
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 15))
            .position(corner)
            .draw()
            .map_err(plot_error)?;
    }
    Ok(())
}

/// The place for the legend (a corner, else the middle of a side) whose box would hide the
/// fewest data points (upper right first on a tie), the box sized from the entries and
/// their labels at the legend's font.
pub fn legend_corner(
    panel: &Panel,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (w_px, h_px): (u32, u32),
) -> SeriesLabelPosition {
    let labels =
        panel.series.iter().map(|s| s.label.chars().count()).chain(panel.markers_x.iter().map(|m| m.1.chars().count()));
    let (entries, longest) = labels.fold((0usize, 0usize), |(n, l), c| (n + 1, l.max(c)));
    // About 8.5 px per character at 15 px, a 20 px sample, padding; plus the margin.
    let fw = ((60.0 + 8.5 * longest as f64) / f64::from(w_px.max(1))).min(1.0);
    let fh = ((30.0 + 20.0 * entries as f64) / f64::from(h_px.max(1))).min(1.0);
    let span = |v: f64, lo: f64, hi: f64| if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
    // Vertical place: 0 low, 1 middle, 2 high.
    let under = |right: bool, level: u8| {
        let in_x = |fx: f64| if right { fx >= 1.0 - fw } else { fx <= fw };
        let in_y = |fy: f64| match level {
            2 => fy >= 1.0 - fh,
            1 => (fy - 0.5).abs() <= 0.5 * fh,
            _ => fy <= fh,
        };
        let points = panel
            .series
            .iter()
            .flat_map(|s| &s.points)
            .filter(|p| in_x(span(p.0, x0, x1)) && in_y(span(p.1, y0, y1)))
            .count();
        points + panel.markers_x.iter().filter(|m| in_x(span(m.0, x0, x1))).count()
    };
    let corners = [
        (SeriesLabelPosition::UpperRight, true, 2),
        (SeriesLabelPosition::UpperLeft, false, 2),
        (SeriesLabelPosition::LowerRight, true, 0),
        (SeriesLabelPosition::LowerLeft, false, 0),
        (SeriesLabelPosition::MiddleRight, true, 1),
        (SeriesLabelPosition::MiddleLeft, false, 1),
    ];
    let mut best = (SeriesLabelPosition::UpperRight, usize::MAX);
    for (corner, right, level) in corners {
        let n = under(right, level);
        if n < best.1 {
            best = (corner, n);
        }
    }
    best.0
}

/// The one font family the figures use.
pub const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans as `FONT` (once per process): the figures need no
/// font installed and read no font configuration.
fn register_fonts() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(plot_error("the embedded font could not be read"))
    }
}

/// A white canvas over an RGB8 buffer of `size` pixels, with the font registered.
pub fn canvas(rgb: &mut [u8], size: (u32, u32)) -> Result<DrawingArea<BitMapBackend<'_>, Shift>> {
    register_fonts()?;
    let root = BitMapBackend::with_buffer(rgb, size).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    Ok(root)
}

/// Renders panels stacked vertically under a figure title; returns PNG bytes.
pub fn render_panels(title: &str, panels: &[Panel], width: u32, panel_height: u32) -> Result<Vec<u8>> {
    let grid = SmallMultiples::of(panels.len(), width, panel_height);
    let (width, height) = grid.size(0);
    let mut rgb = vec![0u8; (width * height * 3) as usize];
    {
        let root = canvas(&mut rgb, (width, height))?;
        let root = root.titled(title, (FONT, 26)).map_err(plot_error)?;
        let areas = root.split_evenly((grid.rows, grid.columns));
        for (area, panel) in areas.iter().zip(panels) {
            draw_panel(area, panel)?;
        }
        root.present().map_err(plot_error)?;
    }
    encode_png(&rgb, width, height)
}

/// How a figure lays out its panels: stacked in one column up to
/// `SmallMultiples::STACKED`, else a grid of smaller panels about as wide as it is tall.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SmallMultiples {
    pub rows: usize,
    pub columns: usize,
    /// One panel's size (px).
    pub panel: (u32, u32),
}

impl SmallMultiples {
    /// Most panels stacked in one column at full width.
    pub const STACKED: usize = 3;
    /// One panel of a grid (px).
    pub const GRID_PANEL: (u32, u32) = (560, 420);

    pub fn of(panels: usize, width: u32, panel_height: u32) -> Self {
        let n = panels.max(1);
        if n <= Self::STACKED {
            return SmallMultiples { rows: n, columns: 1, panel: (width, panel_height) };
        }
        let columns = (n as f64).sqrt().ceil() as usize;
        SmallMultiples { rows: n.div_ceil(columns), columns, panel: Self::GRID_PANEL }
    }

    /// The figure's size with a key `key_width` wide beside the panels and the title above.
    pub fn size(&self, key_width: u32) -> (u32, u32) {
        if self.columns == 1 {
            return (self.panel.0, self.panel.1 * self.rows as u32 + 40);
        }
        (self.panel.0 * self.columns as u32 + key_width, self.panel.1 * self.rows as u32 + 40)
    }
}

/// Encodes an RGB8 buffer as PNG.
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(plot_error)?;
        w.write_image_data(rgb).map_err(plot_error)?;
    }
    Ok(out)
}

/// How heat-map cells get their colour.
#[derive(Debug, Clone)]
pub enum CellColours {
    /// Continuous values on the viridis scale (`ramp`), with a colour bar named `label`.
    Continuous { label: String },
    /// Signed values on the diverging scale (`diverging`), centred on 0 and symmetric:
    /// from -limit to +limit (values beyond drawn at the ends), with a colour bar.
    Diverging { label: String, limit: f64 },
    /// Integer categories with their legend names and colours.
    Categories(Vec<(String, RGBColor)>),
}

/// One heat map: cells between `x_edges` and `y_edges`, `values[iy][ix]` (NaN = empty).
#[derive(Debug, Clone)]
pub struct HeatMap {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_edges: Vec<f64>,
    pub y_edges: Vec<f64>,
    pub values: Vec<Vec<f64>>,
    /// Cells drawn in `GREYED` instead of their value's colour (`greyed[iy][ix]`; empty:
    /// none), e.g. instances whose value is not settled.
    pub greyed: Vec<Vec<bool>>,
}

/// The colour of a greyed-out cell.
pub const GREYED: RGBColor = RGBColor(190, 190, 190);

/// The continuous colour scale for magnitudes: viridis (perceptually uniform, from dark
/// blue through green to yellow, readable in grey and by colour-blind readers) for f in
/// [0, 1].
pub fn ramp(f: f64) -> RGBColor {
    use plotters::style::colors::colormaps::{ColorMap, ViridisRGB};
    ViridisRGB.get_color(f.clamp(0.0, 1.0))
}

/// A colour of CIELAB (D65) as sRGB, each channel clamped to the gamut.
fn lab_to_srgb(l: f64, a: f64, b: f64) -> RGBColor {
    let inv = |t: f64| if t > 6.0 / 29.0 { t * t * t } else { 3.0 * (6.0f64 / 29.0).powi(2) * (t - 4.0 / 29.0) };
    let fy = (l + 16.0) / 116.0;
    let (x, y, z) = (0.95047 * inv(fy + a / 500.0), inv(fy), 1.08883 * inv(fy - b / 200.0));
    let linear = [
        3.2406 * x - 1.5372 * y - 0.4986 * z,
        -0.9689 * x + 1.8758 * y + 0.0415 * z,
        0.0557 * x - 0.2040 * y + 1.0570 * z,
    ];
    let gamma = |c: f64| {
        let c = c.clamp(0.0, 1.0);
        let v = if c <= 0.0031308 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
        (v * 255.0).round() as u8
    };
    RGBColor(gamma(linear[0]), gamma(linear[1]), gamma(linear[2]))
}

/// The diverging colour scale for signed values, f in [0, 1] with 0.5 the zero: blue,
/// through a light neutral grey, to red. Interpolated in CIELAB, so the lightness rises
/// evenly from each end to the centre and is the same at f and 1 - f: the sign is read
/// from the hue, the size from the lightness.
pub fn diverging(f: f64) -> RGBColor {
    const COLD: [f64; 3] = [35.0, 15.0, -55.0];
    const CENTRE: [f64; 3] = [96.0, 0.0, 0.0];
    const WARM: [f64; 3] = [35.0, 55.0, 40.0];
    let f = f.clamp(0.0, 1.0);
    let (from, to, u) = if f < 0.5 { (COLD, CENTRE, 2.0 * f) } else { (CENTRE, WARM, 2.0 * f - 1.0) };
    let mix = |k: usize| from[k] + (to[k] - from[k]) * u;
    lab_to_srgb(mix(0), mix(1), mix(2))
}

/// Edges around cell centres (midpoints, extended by half a cell at the ends).
pub fn edges_from_centres(c: &[f64]) -> Vec<f64> {
    // One value, or the same value repeated, is drawn as one thin cell.
    if c.len() == 1 || c.iter().all(|&v| v == c[0]) {
        let h = 0.5 * c[0].abs().max(1e-9) * 0.01;
        return vec![c[0] - h, c[0] + h];
    }
    let mut e = Vec::with_capacity(c.len() + 1);
    e.push(c[0] - 0.5 * (c[1] - c[0]));
    for w in c.windows(2) {
        e.push(0.5 * (w[0] + w[1]));
    }
    e.push(c[c.len() - 1] + 0.5 * (c[c.len() - 1] - c[c.len() - 2]));
    e
}

/// The colour scale `(lowest, span)` of values in [vmin, vmax]: a unit span when they are
/// equal, and [0, 1] when there is no finite value at all.
pub fn finite_scale(vmin: f64, vmax: f64) -> (f64, f64) {
    if !(vmin.is_finite() && vmax.is_finite()) {
        return (0.0, 1.0);
    }
    let span = vmax - vmin;
    if span > 0.0 && span.is_finite() {
        (vmin, span)
    } else {
        (vmin, 1.0)
    }
}

/// A vertical colour bar of `scale` from `vmin` to `vmin + span`, captioned `label`.
pub fn draw_colour_bar(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    (vmin, span): (f64, f64),
    label: &str,
    scale: fn(f64) -> RGBColor,
) -> Result<()> {
    let (vmin, span) = finite_scale(vmin, vmin + span);
    let mut cb = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(60)
        .margin_right(10)
        .y_label_area_size(70)
        .caption(label, (FONT, 15))
        .build_cartesian_2d(0.0..1.0, axis(vmin, vmin + span)?)
        .map_err(plot_error)?;
    let fy = move |v: &f64| tick_label(*v, span);
    cb.configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_label_formatter(&fy)
        .label_style((FONT, 13))
        .draw()
        .map_err(plot_error)?;
    let n = 100;
    cb.draw_series((0..n).map(|k| {
        let (a, b) = (vmin + span * k as f64 / n as f64, vmin + span * (k + 1) as f64 / n as f64);
        Rectangle::new([(0.0, a), (1.0, b)], scale((k as f64 + 0.5) / n as f64).filled())
    }))
    .map_err(plot_error)?;
    Ok(())
}

/// The key of categorical cells beside the maps: a swatch and the name of each category.
fn draw_category_key(area: &DrawingArea<BitMapBackend<'_>, Shift>, cats: &[(String, RGBColor)]) -> Result<()> {
    let (x, top) = (10, 52);
    let height = 24 * cats.len() as i32 + 12;
    area.draw(&Rectangle::new([(x - 6, top - 8), (x + 112, top + height - 8)], BLACK.stroke_width(1)))
        .map_err(plot_error)?;
    for (k, (name, c)) in cats.iter().enumerate() {
        let y = top + 24 * k as i32;
        area.draw(&Rectangle::new([(x, y), (x + 18, y + 14)], c.filled())).map_err(plot_error)?;
        area.draw(&Text::new(name.as_str(), (x + 26, y - 1), (FONT, 15))).map_err(plot_error)?;
    }
    Ok(())
}

/// Renders heat maps stacked vertically, sharing one colour scheme; returns PNG bytes.
pub fn render_heatmaps(
    title: &str,
    maps: &[HeatMap],
    colours: &CellColours,
    width: u32,
    map_height: u32,
) -> Result<Vec<u8>> {
    let grid = SmallMultiples::of(maps.len(), width, map_height);
    let (width, height) = grid.size(130);
    let mut rgb = vec![0u8; (width * height * 3) as usize];
    let (vmin, vmax) = maps
        .iter()
        .flat_map(|m| m.values.iter().flatten())
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    // A map with no finite value (every instance divergent or at rest) is drawn blank
    // over a unit scale: plotters' key points never end on an infinite range.
    let vmin_found = vmin;
    let (vmin, span) = match colours {
        CellColours::Diverging { limit, .. } => finite_scale(-limit.abs(), limit.abs()),
        _ => finite_scale(vmin, vmax),
    };
    let colour_of = |v: f64| -> Option<RGBColor> {
        if !v.is_finite() {
            return None;
        }
        match colours {
            CellColours::Continuous { .. } => Some(ramp((v - vmin) / span)),
            CellColours::Diverging { .. } => Some(diverging((v - vmin) / span)),
            CellColours::Categories(c) => c.get(v as usize).map(|c| c.1),
        }
    };
    {
        let root = canvas(&mut rgb, (width, height))?;
        let root = root.titled(title, (FONT, 24)).map_err(plot_error)?;
        // The colour bar or the category key sits beside the maps, never over their cells.
        let bar_w = 130;
        let (main, bar) = root.split_horizontally(width - bar_w);
        for (area, m) in main.split_evenly((grid.rows, grid.columns)).iter().zip(maps) {
            let (x0, x1) = (m.x_edges[0], m.x_edges[m.x_edges.len() - 1]);
            let (y0, y1) = (m.y_edges[0], m.y_edges[m.y_edges.len() - 1]);
            let caption = if grid.columns > 1 { 16 } else { 19 };
            let mut chart = ChartBuilder::on(area)
                .caption(&m.title, (FONT, caption))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(80)
                .build_cartesian_2d(axis(x0, x1)?, axis(y0, y1)?)
                .map_err(plot_error)?;
            let (xs, ys) = (x1 - x0, y1 - y0);
            let fx = move |v: &f64| tick_label(*v, xs);
            let fy = move |v: &f64| tick_label(*v, ys);
            chart
                .configure_mesh()
                .disable_mesh()
                .x_label_formatter(&fx)
                .y_label_formatter(&fy)
                .x_desc(m.x_label.as_str())
                .y_desc(m.y_label.as_str())
                .label_style((FONT, 15))
                .axis_desc_style((FONT, 17))
                .draw()
                .map_err(plot_error)?;
            let mut cells = Vec::new();
            for (iy, row) in m.values.iter().enumerate() {
                for (ix, &v) in row.iter().enumerate() {
                    let grey = m.greyed.get(iy).and_then(|g| g.get(ix)).copied().unwrap_or(false);
                    if let Some(c) = if grey { Some(GREYED) } else { colour_of(v) } {
                        cells.push(Rectangle::new(
                            [(m.x_edges[ix], m.y_edges[iy]), (m.x_edges[ix + 1], m.y_edges[iy + 1])],
                            c.filled(),
                        ));
                    }
                }
            }
            chart.draw_series(cells).map_err(plot_error)?;
        }
        match colours {
            CellColours::Continuous { label } if vmin_found.is_finite() => {
                draw_colour_bar(&bar, (vmin, span), label, ramp)?
            }
            CellColours::Diverging { label, .. } if vmin_found.is_finite() => {
                draw_colour_bar(&bar, (vmin, span), label, diverging)?
            }
            CellColours::Continuous { label } | CellColours::Diverging { label, .. } => {
                for (k, line) in [label.as_str(), "no cell has", "a value"].iter().enumerate() {
                    bar.draw(&Text::new(*line, (8, 52 + 20 * k as i32), (FONT, 15))).map_err(plot_error)?;
                }
            }
            CellColours::Categories(cats) => draw_category_key(&bar, cats)?,
        }
        root.present().map_err(plot_error)?;
    }
    encode_png(&rgb, width, height)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column_of(x: f64, columns: usize) -> usize {
        ((x * columns as f64).floor() as usize).min(columns - 1)
    }

    #[test]
    fn a_dense_line_keeps_each_column_s_extrema_and_ends_in_order() {
        let columns = 50;
        // 40 points per column of a fast sine, x over [0, 1].
        let points: Vec<(f64, f64)> =
            (0..2000).map(|k| k as f64 / 1999.0).map(|x| (x, (97.0 * x).sin() * (1.0 - x))).collect();
        let e = envelope(&points, 0.0, 1.0, columns);
        assert!(e.len() <= 4 * columns && e.len() >= 2 * columns, "{} points", e.len());
        // A subsequence of the line, in its order.
        let mut rest = points.iter();
        assert!(e.iter().all(|p| rest.any(|q| q == p)), "not a subsequence");
        assert_eq!((e[0], e[e.len() - 1]), (points[0], points[points.len() - 1]));
        for c in 0..columns {
            let ys =
                |v: &[(f64, f64)]| v.iter().filter(|p| column_of(p.0, columns) == c).map(|p| p.1).collect::<Vec<_>>();
            let (full, kept) = (ys(&points), ys(&e));
            let lo = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert!(kept.len() <= 4 && lo(&kept) == lo(&full) && hi(&kept) == hi(&full), "column {c}");
        }
    }

    #[test]
    fn the_legend_goes_to_the_corner_that_hides_the_fewest_points() {
        let panel = |points: Vec<(f64, f64)>| Panel {
            series: vec![Series { label: "beta0 = 1 deg".into(), points, mark: Mark::Dots, colour: None }],
            ..Default::default()
        };
        let corner = |p: &Panel| format!("{:?}", legend_corner(p, (0.0, 1.0), (0.0, 1.0), (1000, 400)));
        // A branch along the top: the legend goes below it.
        let top: Vec<(f64, f64)> = (0..100).map(|k| (k as f64 / 99.0, 0.97)).collect();
        assert_eq!(corner(&panel(top)), "LowerRight");
        // A rising line leaves the upper left and the lower right free: upper first.
        let rising: Vec<(f64, f64)> = (0..100).map(|k| (k as f64 / 99.0, k as f64 / 99.0)).collect();
        assert_eq!(corner(&panel(rising)), "UpperLeft");
        assert_eq!(corner(&panel(Vec::new())), "UpperRight");
        // Two branches along the top and the bottom (a bifurcation diagram): between them.
        let branches: Vec<(f64, f64)> =
            (0..100).flat_map(|k| [(k as f64 / 99.0, 0.97), (k as f64 / 99.0, 0.03)]).collect();
        assert_eq!(corner(&panel(branches)), "MiddleRight");
    }

    /// Relative luminance (sRGB, Rec. 709 weights on the linearised channels).
    fn luminance(c: RGBColor) -> f64 {
        let lin = |v: u8| {
            let v = f64::from(v) / 255.0;
            if v <= 0.04045 {
                v / 12.92
            } else {
                ((v + 0.055) / 1.055).powf(2.4)
            }
        };
        0.2126 * lin(c.0) + 0.7152 * lin(c.1) + 0.0722 * lin(c.2)
    }

    #[test]
    fn the_magnitude_scale_grows_lighter_steadily_from_end_to_end() {
        // Perceptual ordering: every step of the value is a step of lightness, so the
        // scale reads in grey too (a rainbow's lightness peaks in the middle).
        let l: Vec<f64> = (0..=20).map(|k| luminance(ramp(k as f64 / 20.0))).collect();
        assert!(l.windows(2).all(|w| w[1] > w[0]), "{l:?}");
        assert!(l[0] < 0.02 && l[20] > 0.7, "dark to light: {} .. {}", l[0], l[20]);
        assert_eq!(ramp(-1.0), ramp(0.0));
        assert_eq!(ramp(2.0), ramp(1.0));
    }

    #[test]
    fn the_signed_scale_is_light_at_zero_and_equally_dark_at_both_ends() {
        // Lightness rises steadily from each end to the centre, the same at f and 1 - f;
        // the negative side is blue, the positive side red.
        let l: Vec<f64> = (0..=20).map(|k| luminance(diverging(k as f64 / 20.0))).collect();
        assert!(l[..=10].windows(2).all(|w| w[1] > w[0]) && l[10..].windows(2).all(|w| w[1] < w[0]), "{l:?}");
        for k in 0..=10 {
            assert!((l[k] - l[20 - k]).abs() < 0.01, "f = {}: {} vs {}", k as f64 / 20.0, l[k], l[20 - k]);
        }
        assert!(l[10] > 0.85 && l[0] < 0.15, "{} .. {}", l[0], l[10]);
        let (cold, warm) = (diverging(0.0), diverging(1.0));
        assert!(cold.2 > cold.0 && warm.0 > warm.2, "{cold:?} {warm:?}");
        let grey = diverging(0.5);
        assert!(grey.0.abs_diff(grey.1) <= 2 && grey.1.abs_diff(grey.2) <= 2, "{grey:?}");
    }

    #[test]
    fn short_or_unordered_lines_are_drawn_whole() {
        let short: Vec<(f64, f64)> = (0..100).map(|k| (k as f64, (k as f64).sin())).collect();
        assert_eq!(envelope(&short, 0.0, 99.0, 50), short);
        let spiral: Vec<(f64, f64)> =
            (0..1000).map(|k| k as f64 * 0.05).map(|t| (t.cos() / (1.0 + t), -t.sin() / (1.0 + t))).collect();
        assert_eq!(envelope(&spiral, -1.0, 1.0, 50), spiral);
    }
}
