//! Linear flutter analysis: eigenvalues of the first-order state matrix versus airspeed,
//! modes followed continuously from speed to speed (by the cheapest assignment to a
//! predicted eigenvalue, never re-sorted by frequency), frequency and damping of each mode,
//! and every stability crossing located by bisection.

mod blend;

pub use blend::{blend_scan, BlendPoint};

use nalgebra::Complex;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::model::Model;

/// Bisection stops when the bracket is this narrow (the requirement is 0.01 m/s).
pub const CROSSING_TOLERANCE_M_S: f64 = 1e-5;

/// A root whose imaginary part is below this (rad/s) is treated as real.
const REAL_ROOT_TOLERANCE_RAD_S: f64 = 1e-7;

/// The scan `wingsweep flutter` runs by default, and a sweep's per-point flutter speed.
pub const DEFAULT_SCAN: ScanRange = ScanRange { from_m_s: 400.0, to_m_s: 4000.0, step_m_s: 5.0 };

/// The speed range of a flutter scan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScanRange {
    pub from_m_s: f64,
    pub to_m_s: f64,
    pub step_m_s: f64,
}

impl ScanRange {
    /// Checks the range against the model's flow: finite, ordered, supersonic, step > 0.
    pub fn validate(&self, model: &Model) -> Result<()> {
        for (key, v) in [("from", self.from_m_s), ("to", self.to_m_s), ("step", self.step_m_s)] {
            if !v.is_finite() {
                return Err(Error::invalid(key, format!("{v} is not a finite number")));
            }
        }
        model.flow.check_airspeed(self.from_m_s).map_err(|e| e.rekey("from"))?;
        if self.to_m_s <= self.from_m_s {
            return Err(Error::invalid("to", format!("{} m/s must exceed from = {} m/s", self.to_m_s, self.from_m_s)));
        }
        if self.step_m_s <= 0.0 {
            return Err(Error::invalid("step", format!("{} m/s must be positive", self.step_m_s)));
        }
        if (self.to_m_s - self.from_m_s) / self.step_m_s > 1e6 {
            return Err(Error::invalid("step", "more than a million speeds; use a coarser step"));
        }
        Ok(())
    }

    /// The scanned speeds, `to` included.
    pub fn speeds(&self) -> Vec<f64> {
        let n = ((self.to_m_s - self.from_m_s) / self.step_m_s + 1e-9).floor() as usize;
        let mut v: Vec<f64> = (0..=n).map(|k| self.from_m_s + k as f64 * self.step_m_s).collect();
        if self.to_m_s - v[n] > 1e-9 * self.step_m_s {
            v.push(self.to_m_s);
        }
        v
    }
}

/// What happens to the stability of a root at a crossing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CrossingKind {
    /// A complex pair becomes unstable.
    Flutter,
    /// A root becomes stable again (complex pair or real root).
    Restabilisation,
    /// A real root becomes unstable (static divergence).
    Divergence,
}

/// One located stability crossing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Crossing {
    pub kind: CrossingKind,
    pub speed_m_s: f64,
    /// |Im lambda| / 2 pi at the crossing (0 for a real root).
    pub frequency_hz: f64,
    /// The mode (1-based, numbered by frequency at the first speed) that crosses.
    pub mode: usize,
}

/// Frequency and damping of one eigenvalue.
pub fn frequency_damping(l: Complex<f64>) -> (f64, f64) {
    let modulus = l.norm();
    let zeta = if modulus > 0.0 { -l.re / modulus } else { 0.0 };
    (l.im.abs() / (2.0 * std::f64::consts::PI), zeta)
}

/// The eigenvalues of a mode at one speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModePoint {
    pub speed_m_s: f64,
    pub mode: usize,
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    pub eigenvalue_re_1_s: f64,
    pub eigenvalue_im_rad_s: f64,
}

/// The result of a flutter scan.
#[derive(Debug, Clone)]
pub struct FlutterScan {
    pub range: ScanRange,
    pub speeds_m_s: Vec<f64>,
    /// `tracks[k][n]`: eigenvalue k (of 6), followed continuously, at speed n.
    pub tracks: Vec<Vec<Complex<f64>>>,
    /// Mode number (1..=3) of each of the 6 tracks; conjugate partners share a number.
    pub track_mode: [usize; 6],
    pub crossings: Vec<Crossing>,
}

fn eigenvalues(model: &Model, airspeed_m_s: f64) -> Result<[Complex<f64>; 6]> {
    let ev = model.state_matrix(airspeed_m_s)?.complex_eigenvalues();
    let out: [Complex<f64>; 6] = std::array::from_fn(|k| ev[k]);
    if out.iter().any(|l| !l.re.is_finite() || !l.im.is_finite()) {
        return Err(Error::Numerical(format!("non-finite eigenvalue at {airspeed_m_s} m/s")));
    }
    Ok(out)
}

fn permutations6() -> Vec<[usize; 6]> {
    fn rec(prefix: &mut Vec<usize>, used: &mut [bool; 6], out: &mut Vec<[usize; 6]>) {
        if prefix.len() == 6 {
            out.push(std::array::from_fn(|k| prefix[k]));
            return;
        }
        for k in 0..6 {
            if !used[k] {
                used[k] = true;
                prefix.push(k);
                rec(prefix, used, out);
                prefix.pop();
                used[k] = false;
            }
        }
    }
    let mut out = Vec::with_capacity(720);
    rec(&mut Vec::new(), &mut [false; 6], &mut out);
    out
}

/// Orders `new` so that entry k is the eigenvalue nearest `predicted[k]`, minimising the
/// summed squared distance over all assignments.
fn assign(predicted: &[Complex<f64>; 6], new: &[Complex<f64>; 6], perms: &[[usize; 6]]) -> [Complex<f64>; 6] {
    let mut cost = [[0.0; 6]; 6];
    for (k, p) in predicted.iter().enumerate() {
        for (m, n) in new.iter().enumerate() {
            cost[k][m] = (p - n).norm_sqr();
        }
    }
    let best = perms
        .iter()
        .min_by(|a, b| {
            let ca: f64 = (0..6).map(|k| cost[k][a[k]]).sum();
            let cb: f64 = (0..6).map(|k| cost[k][b[k]]).sum();
            ca.total_cmp(&cb)
        })
        .expect("720 permutations");
    std::array::from_fn(|k| new[best[k]])
}

/// The eigenvalue at `speed` nearest to `guess`.
fn nearest(model: &Model, speed: f64, guess: Complex<f64>) -> Result<Complex<f64>> {
    let ev = eigenvalues(model, speed)?;
    Ok(*ev.iter().min_by(|a, b| (*a - guess).norm_sqr().total_cmp(&(*b - guess).norm_sqr())).expect("six eigenvalues"))
}

/// Locates the speed where the real part of a followed root changes sign inside
/// `[lo, hi]`, to `CROSSING_TOLERANCE_M_S`.
fn bisect(
    model: &Model,
    mut lo: f64,
    mut l_lo: Complex<f64>,
    mut hi: f64,
    mut l_hi: Complex<f64>,
) -> Result<(f64, Complex<f64>)> {
    while hi - lo > CROSSING_TOLERANCE_M_S {
        let mid = 0.5 * (lo + hi);
        let t = (mid - lo) / (hi - lo);
        let guess = l_lo + (l_hi - l_lo) * t;
        let l_mid = nearest(model, mid, guess)?;
        if (l_mid.re < 0.0) == (l_lo.re < 0.0) {
            lo = mid;
            l_lo = l_mid;
        } else {
            hi = mid;
            l_hi = l_mid;
        }
    }
    let t = 0.5;
    Ok((0.5 * (lo + hi), l_lo + (l_hi - l_lo) * t))
}

/// Runs the scan: eigenvalues at every speed, modes followed, crossings located.
pub fn scan(model: &Model, range: ScanRange) -> Result<FlutterScan> {
    range.validate(model)?;
    let speeds = range.speeds();
    let perms = permutations6();
    let mut rows: Vec<[Complex<f64>; 6]> = Vec::with_capacity(speeds.len());
    for (n, &u) in speeds.iter().enumerate() {
        let ev = eigenvalues(model, u)?;
        let row = match n {
            0 => {
                // Start ordered by frequency, each upper root followed by its conjugate.
                let mut v = ev;
                v.sort_by(|a, b| a.im.abs().total_cmp(&b.im.abs()).then(b.im.total_cmp(&a.im)));
                v
            }
            1 => assign(&rows[0], &ev, &perms),
            _ => {
                let predicted: [Complex<f64>; 6] = std::array::from_fn(|k| rows[n - 1][k] * 2.0 - rows[n - 2][k]);
                assign(&predicted, &ev, &perms)
            }
        };
        rows.push(row);
    }
    // Tracks sorted by |Im| at the first speed: pairs (0,1), (2,3), (4,5) are modes 1, 2, 3.
    let track_mode = [1, 1, 2, 2, 3, 3];
    let mut crossings = Vec::new();
    for k in 0..6 {
        for n in 0..speeds.len() - 1 {
            let (a, b) = (rows[n][k], rows[n + 1][k]);
            if (a.re < 0.0) == (b.re < 0.0) {
                continue;
            }
            let (speed, l) = bisect(model, speeds[n], a, speeds[n + 1], b)?;
            let real = l.im.abs() < REAL_ROOT_TOLERANCE_RAD_S.max(1e-9 * l.norm());
            if !real && l.im < 0.0 {
                continue; // the conjugate partner reports this crossing
            }
            let kind = match (a.re < 0.0, real) {
                (true, false) => CrossingKind::Flutter,
                (true, true) => CrossingKind::Divergence,
                (false, _) => CrossingKind::Restabilisation,
            };
            let (frequency_hz, _) = frequency_damping(l);
            crossings.push(Crossing {
                kind,
                speed_m_s: speed,
                frequency_hz: if real { 0.0 } else { frequency_hz },
                mode: track_mode[k],
            });
        }
    }
    crossings.sort_by(|a, b| a.speed_m_s.total_cmp(&b.speed_m_s));
    let tracks = (0..6).map(|k| rows.iter().map(|r| r[k]).collect()).collect();
    Ok(FlutterScan { range, speeds_m_s: speeds, tracks, track_mode, crossings })
}

impl FlutterScan {
    /// The first flutter onset, if any.
    pub fn first_flutter(&self) -> Option<&Crossing> {
        self.crossings.iter().find(|c| c.kind == CrossingKind::Flutter)
    }

    /// The first loss of stability of any kind (flutter or divergence).
    pub fn first_instability(&self) -> Option<&Crossing> {
        self.crossings.iter().find(|c| c.kind != CrossingKind::Restabilisation)
    }

    /// One point per mode and speed: the upper root of the pair, or, where the pair has
    /// split into two real roots, the less stable of them.
    pub fn mode_points(&self) -> Vec<ModePoint> {
        let mut out = Vec::with_capacity(self.speeds_m_s.len() * 3);
        for (n, &u) in self.speeds_m_s.iter().enumerate() {
            for mode in 1..=3 {
                let pair = [2 * (mode - 1), 2 * (mode - 1) + 1].map(|k| self.tracks[k][n]);
                let l = if pair[0].im > 0.0 {
                    pair[0]
                } else if pair[1].im > 0.0 {
                    pair[1]
                } else if pair[0].re >= pair[1].re {
                    pair[0]
                } else {
                    pair[1]
                };
                let (frequency_hz, damping_ratio) = frequency_damping(l);
                out.push(ModePoint {
                    speed_m_s: u,
                    mode,
                    eigenvalue_re_1_s: l.re,
                    eigenvalue_im_rad_s: l.im.abs(),
                    frequency_hz,
                    damping_ratio,
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WingConfig;

    fn first_flutter(config: &WingConfig, from: f64, to: f64) -> Crossing {
        let m = Model::from_config(&config.spec().unwrap());
        let s = scan(&m, ScanRange { from_m_s: from, to_m_s: to, step_m_s: 5.0 }).unwrap();
        s.first_flutter().cloned().expect("flutter in range")
    }

    #[test]
    fn default_set_flutters_at_the_calibrated_speed() {
        let c = first_flutter(&WingConfig::default(), 400.0, 4000.0);
        assert!((c.speed_m_s - crate::paper::COLD_FLUTTER_M_S).abs() <= 0.05, "{c:?}");
        assert!((c.frequency_hz - 52.87).abs() <= 0.02, "{c:?}");
    }

    #[test]
    fn scaled_springs_give_the_papers_hot_speed() {
        let c = first_flutter(&crate::zoo::scaled_hot_wing(), 1500.0, 2500.0);
        assert!((c.speed_m_s - crate::paper::HOT_FLUTTER_M_S).abs() <= 0.1, "{c:?}");
        assert!((c.frequency_hz - 49.69).abs() <= 0.02, "{c:?}");
    }

    #[test]
    fn hump_mode_restabilises_between_2900_and_3200() {
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let s = scan(&m, ScanRange { from_m_s: 400.0, to_m_s: 4000.0, step_m_s: 5.0 }).unwrap();
        let kinds: Vec<_> = s.crossings.iter().map(|c| c.kind).collect();
        assert_eq!(kinds, [CrossingKind::Flutter, CrossingKind::Restabilisation]);
        assert!(s.crossings[1].speed_m_s > 2900.0 && s.crossings[1].speed_m_s < 3200.0);
        assert_eq!(s.crossings[0].mode, s.crossings[1].mode, "the same mode recovers");
    }

    #[test]
    fn crossing_is_independent_of_the_scan_step() {
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let a = scan(&m, ScanRange { from_m_s: 2000.0, to_m_s: 2300.0, step_m_s: 7.0 }).unwrap();
        let b = scan(&m, ScanRange { from_m_s: 2000.0, to_m_s: 2300.0, step_m_s: 0.5 }).unwrap();
        let (a, b) = (a.first_flutter().unwrap(), b.first_flutter().unwrap());
        assert!((a.speed_m_s - b.speed_m_s).abs() < 0.01);
    }

    #[test]
    fn modes_are_followed_not_resorted() {
        // Above the hump the two coalesced branches separate again; a tracker that re-sorts
        // by frequency would swap labels there, making one mode's frequency jump.
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let s = scan(&m, ScanRange { from_m_s: 400.0, to_m_s: 4000.0, step_m_s: 5.0 }).unwrap();
        let pts = s.mode_points();
        for mode in 1..=3 {
            let f: Vec<f64> = pts.iter().filter(|p| p.mode == mode).map(|p| p.frequency_hz).collect();
            let max_jump = f.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max);
            assert!(max_jump < 2.0, "mode {mode} jumps {max_jump} Hz between speeds");
        }
    }

    #[test]
    fn divergence_is_found_for_a_soft_pitch_spring() {
        // A flexural axis far behind the aerodynamic centre with a weak pitch spring
        // diverges statically: a real root crosses zero.
        let mut cfg = WingConfig::default();
        cfg.geometry.flexural_axis_m = 1.9;
        cfg.springs.pitch = crate::config::SpringSpec { frequency_hz: None, stiffness_n_m_rad: Some(1.0e7) };
        let m = Model::from_config(&cfg.spec().unwrap());
        let s = scan(&m, ScanRange { from_m_s: 400.0, to_m_s: 3000.0, step_m_s: 5.0 }).unwrap();
        let d = s.crossings.iter().find(|c| c.kind == CrossingKind::Divergence).expect("divergence");
        // Static check: det(D + 2 rho a lambda U Kt) changes sign at the located speed.
        let det = |u: f64| m.linear_matrices(u).unwrap().1.determinant();
        assert!(det(d.speed_m_s - 0.01) * det(d.speed_m_s + 0.01) < 0.0, "{d:?}");
        assert_eq!(d.frequency_hz, 0.0);
    }

    #[test]
    fn bad_ranges_are_rejected() {
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let r = |a, b, c| ScanRange { from_m_s: a, to_m_s: b, step_m_s: c }.validate(&m).unwrap_err().to_string();
        assert!(r(300.0, 1000.0, 5.0).contains("speed of sound"));
        assert!(r(1000.0, 900.0, 5.0).contains("must exceed"));
        assert!(r(1000.0, 2000.0, 0.0).contains("must be positive"));
        assert!(r(f64::NAN, 2000.0, 1.0).contains("not a finite"));
    }
}
