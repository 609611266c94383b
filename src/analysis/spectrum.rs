//! Amplitude spectrum of a uniformly sampled signal (Hann window, rustfft) and its peaks.

use rustfft::{num_complex::Complex, FftPlanner};
use serde::Serialize;

/// One spectral line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SpectrumPoint {
    pub frequency_hz: f64,
    /// Single-sided amplitude, in the unit of the signal.
    pub amplitude: f64,
}

/// Single-sided amplitude spectrum; the mean is removed and a Hann window applied (the
/// amplitudes are corrected for the window's coherent gain).
pub fn amplitude_spectrum(samples: &[f64], dt_s: f64) -> Vec<SpectrumPoint> {
    let n = samples.len();
    if n < 4 {
        return Vec::new();
    }
    let mean = samples.iter().sum::<f64>() / n as f64;
    let window = |k: usize| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / (n - 1) as f64).cos();
    let mut buf: Vec<Complex<f64>> =
        samples.iter().enumerate().map(|(k, &v)| Complex::new((v - mean) * window(k), 0.0)).collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let gain: f64 = (0..n).map(window).sum::<f64>();
    (0..=n / 2)
        .map(|k| SpectrumPoint { frequency_hz: k as f64 / (n as f64 * dt_s), amplitude: 2.0 * buf[k].norm() / gain })
        .collect()
}

/// Local maxima above `fraction` of the largest line, strongest first, at most `max_peaks`;
/// frequency and amplitude refined by a parabola through the logarithms of the peak and its
/// neighbours (Gaussian interpolation, which removes most of the Hann window's scalloping).
pub fn peaks(spectrum: &[SpectrumPoint], fraction: f64, max_peaks: usize) -> Vec<SpectrumPoint> {
    let top = spectrum.iter().skip(1).map(|p| p.amplitude).fold(0.0, f64::max);
    let mut out = Vec::new();
    for k in 2..spectrum.len().saturating_sub(1) {
        let (a, b, c) = (spectrum[k - 1].amplitude, spectrum[k].amplitude, spectrum[k + 1].amplitude);
        if b > a && b >= c && b >= fraction * top && top > 0.0 {
            let (la, lb, lc) = (a.max(1e-300).ln(), b.ln(), c.max(1e-300).ln());
            let denom = la - 2.0 * lb + lc;
            let shift = if denom < 0.0 { (0.5 * (la - lc) / denom).clamp(-0.5, 0.5) } else { 0.0 };
            let df = spectrum[1].frequency_hz - spectrum[0].frequency_hz;
            let amplitude = (lb - 0.25 * (la - lc) * shift).exp();
            out.push(SpectrumPoint { frequency_hz: spectrum[k].frequency_hz + shift * df, amplitude });
        }
    }
    out.sort_by(|p, q| q.amplitude.total_cmp(&p.amplitude));
    out.truncate(max_peaks);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_two_tone_signal_shows_both_lines_with_their_amplitudes() {
        let dt = 1e-3;
        let s: Vec<f64> = (0..8192)
            .map(|k| {
                let t = k as f64 * dt;
                0.5 + 2.0 * (2.0 * std::f64::consts::PI * 49.5 * t).sin()
                    + 0.3 * (2.0 * std::f64::consts::PI * 148.5 * t).sin()
            })
            .collect();
        let p = peaks(&amplitude_spectrum(&s, dt), 0.05, 5);
        assert_eq!(p.len(), 2, "{p:?}");
        assert!((p[0].frequency_hz - 49.5).abs() < 0.05 && (p[0].amplitude - 2.0).abs() < 0.1, "{p:?}");
        assert!((p[1].frequency_hz - 148.5).abs() < 0.05 && (p[1].amplitude - 0.3).abs() < 0.02, "{p:?}");
    }
}
