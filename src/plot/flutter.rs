//! The linear flutter analysis drawn: frequency and damping of every mode against airspeed.

use crate::error::Result;
use crate::linear::FlutterScan;
use crate::plot::{self, Mark, Panel, Series};

/// Frequency and damping of every mode of each scan (solid for the first, dashed after).
pub fn frequency_damping_figure(scans: &[(&str, &FlutterScan)], title: &str) -> Result<Vec<u8>> {
    let mut freq = Vec::new();
    let mut damp = Vec::new();
    for (s, (name, scan)) in scans.iter().enumerate() {
        let points = scan.mode_points();
        let mark = if s == 0 { Mark::Line } else { Mark::Dashed };
        for mode in 1..=3 {
            let pts: Vec<_> = points.iter().filter(|p| p.mode == mode).collect();
            let label = if scans.len() > 1 { format!("mode {mode}, {name}") } else { format!("mode {mode}") };
            freq.push(Series {
                label: label.clone(),
                points: pts.iter().map(|p| (p.speed_m_s, p.frequency_hz)).collect(),
                mark,
                colour: Some(mode - 1),
            });
            damp.push(Series {
                label,
                points: pts.iter().map(|p| (p.speed_m_s, p.damping_ratio)).collect(),
                mark,
                colour: Some(mode - 1),
            });
        }
    }
    let markers: Vec<(f64, String)> = scans
        .iter()
        .filter_map(|(name, scan)| {
            scan.first_instability()
                .map(|c| (c.speed_m_s, format!("{name}: {:?} {:.1} m/s", c.kind, c.speed_m_s).to_lowercase()))
        })
        .collect();
    let panel = |title: &str, y: &str, series, reference_y| Panel {
        title: title.into(),
        x_label: "Airspeed (m/s)".into(),
        y_label: y.into(),
        series,
        markers_x: markers.clone(),
        reference_y,
    };
    plot::render_panels(
        title,
        &[panel("Frequency", "Frequency (Hz)", freq, None), panel("Damping", "Damping ratio (-)", damp, Some(0.0))],
        1100,
        440,
    )
}
