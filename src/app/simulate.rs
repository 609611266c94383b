//! `wingsweep simulate`: one trajectory with the f64 Dormand-Prince reference, its time
//! history, phase plots, spectrum and analysis summary.

use std::path::PathBuf;

use serde_json::json;

use super::ConfigSource;
use crate::analysis::ClassifyThresholds;
use crate::error::Result;
use crate::model::Model;
use crate::output::OutputSet;
use crate::plot::{self, Mark, Panel, Series};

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

/// Host memory per sample of the record window: the beta sample (8 B), its spectrum's
/// complex transform and scratch (32 B) and line (16 B), with room for the allocator.
pub const SIMULATE_BYTES_PER_RECORD_SAMPLE: f64 = 64.0;

/// Most rows `timeseries.csv` gets (longer runs are decimated).
pub const TIMESERIES_MAX_ROWS: u64 = 20_000;

/// Where `simulate` starts: from rest at an initial control deflection, or a full state.
#[derive(Debug, Clone)]
pub enum Start {
    Beta0Deg(f64),
    /// gamma, theta, beta, gamma', theta', beta' (rad, rad/s), as given (six are needed).
    State(Vec<f64>),
}

impl Start {
    /// The initial state, checked (the `beta0-deg` or `initial-state` key named).
    pub fn state(&self) -> Result<[f64; 6]> {
        use crate::Error;
        match self {
            Start::State(v) if v.len() != 6 => {
                let why = format!(
                    "{} values given; six are needed: gamma,theta,beta,gamma_dot,theta_dot,beta_dot (rad, rad/s)",
                    v.len()
                );
                Err(Error::invalid("initial-state", why))
            }
            Start::State(v) => Ok([v[0], v[1], v[2], v[3], v[4], v[5]]),
            Start::Beta0Deg(deg) if !deg.is_finite() => {
                Err(Error::invalid("beta0-deg", format!("{deg} is not a finite number")))
            }
            Start::Beta0Deg(deg) => {
                let beta0_rad = deg.to_radians();
                ClassifyThresholds::default().check_initial_beta("beta0-deg", beta0_rad)?;
                Ok([0.0, 0.0, beta0_rad, 0.0, 0.0, 0.0])
            }
        }
    }
}

impl SimulateJob {
    /// The job, checked against its model. The transient defaults to half the duration.
    pub fn new(
        source: ConfigSource,
        airspeed_m_s: f64,
        start: &Start,
        (duration_s, transient_s, sample_dt_s): (f64, Option<f64>, f64),
        dopri: crate::reference::DopriOptions,
        out_dir: PathBuf,
    ) -> Result<Self> {
        let model = Model::from_config(&source.load()?);
        let job = SimulateJob {
            source,
            airspeed_m_s,
            initial_state: start.state()?,
            duration_s,
            transient_s: transient_s.unwrap_or(0.5 * duration_s),
            sample_dt_s,
            dopri,
            out_dir,
        };
        job.validate(&model)?;
        Ok(job)
    }

    /// Checks the numbers before any work.
    pub fn validate(&self, model: &Model) -> Result<()> {
        use crate::Error;
        model.flow.check_airspeed(self.airspeed_m_s).map_err(|e| e.rekey("speed"))?;
        if self.initial_state.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid("initial-state", "every component must be a finite number"));
        }
        ClassifyThresholds::default().check_initial_beta("initial-state", self.initial_state[2])?;
        for (key, v) in [
            ("duration-s", self.duration_s),
            ("dt-s", self.sample_dt_s),
            ("rtol", self.dopri.rtol),
            ("atol", self.dopri.atol),
            ("max-step-s", self.dopri.max_step_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(key, format!("{v} must be a positive number")));
            }
        }
        if !(self.transient_s.is_finite() && self.transient_s >= 0.0 && self.transient_s < self.duration_s) {
            return Err(Error::invalid(
                "transient-s",
                format!("{} s must lie in [0, duration-s = {} s)", self.transient_s, self.duration_s),
            ));
        }
        if self.sample_dt_s * 4.0 > self.duration_s - self.transient_s {
            return Err(Error::invalid("dt-s", "the record window must hold at least 4 samples"));
        }
        let samples = self.duration_s / self.sample_dt_s;
        if samples > 1e9 {
            return Err(Error::invalid("dt-s", "more than 1e9 samples; use a larger dt-s"));
        }
        // The record window's beta samples, their spectrum (transform, scratch and lines)
        // and the reference's state per sample.
        let record = (self.duration_s - self.transient_s) / self.sample_dt_s;
        crate::budget::MemoryBudget::current()?.check(
            "simulate",
            record * SIMULATE_BYTES_PER_RECORD_SAMPLE,
            &format!("{} samples of the record window", crate::budget::human_count(record)),
            "give a shorter --duration-s, a longer --transient-s or a larger --dt-s",
        )?;
        Ok(())
    }
}

#[derive(serde::Serialize, Default)]
struct TimeRow {
    t_s: f64,
    gamma_rad: f64,
    theta_rad: f64,
    beta_rad: f64,
    gamma_dot_rad_s: f64,
    theta_dot_rad_s: f64,
    beta_dot_rad_s: f64,
}

pub(crate) fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::with_draw_target(Some(len), indicatif::ProgressDrawTarget::stderr());
    pb.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what} [{{bar:40}}] {{percent:>3}}% {{msg}} ({{elapsed}}, eta {{eta}})"
        ))
        .expect("static template")
        .progress_chars("=> "),
    );
    pb
}

/// `wingsweep simulate`: one trajectory with the f64 reference and its analysis.
pub fn run_simulate(job: &SimulateJob) -> Result<String> {
    use crate::analysis::{spectrum, LyapunovOptions, ReducerOptions};
    use crate::model::rhs::RhsCoefficients;
    let model = Model::from_config(&job.source.load()?);
    job.validate(&model)?;
    let mut out = OutputSet::prepare(&job.out_dir)?;
    let coefficients = RhsCoefficients::from_model(&model, job.airspeed_m_s)?;
    // One instance: the Lyapunov exponent's shadow costs little, so it is always measured.
    let reducer = ReducerOptions {
        lyapunov: Some(LyapunovOptions::for_block(job.sample_dt_s, &coefficients)),
        ..ReducerOptions::from_durations(job.sample_dt_s, job.transient_s, job.duration_s - job.transient_s, 4096)
    };
    let total = reducer.total_steps();
    let every = total.div_ceil(TIMESERIES_MAX_ROWS).max(1);
    let mut rows = Vec::new();
    let mut record_beta = Vec::with_capacity(reducer.record_steps as usize);
    let pb = progress_bar(total, "simulate");
    let run = crate::reference::run_reference(&coefficients, job.initial_state, &reducer, &job.dopri, |n, t, x| {
        if n % every == 0 {
            rows.push(TimeRow {
                t_s: t,
                gamma_rad: x[0],
                theta_rad: x[1],
                beta_rad: x[2],
                gamma_dot_rad_s: x[3],
                theta_dot_rad_s: x[4],
                beta_dot_rad_s: x[5],
            });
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
    out.add_csv::<TimeRow>("timeseries.csv", rows.iter())?;
    let record_start = job.transient_s;
    out.add_late("response.png", response_figure(&rows, job.airspeed_m_s))?;
    out.add_late("phase.png", phase_figure(&rows, record_start, job.airspeed_m_s))?;
    out.add_csv::<spectrum::SpectrumPoint>("spectrum.csv", spec.iter())?;
    out.add_late("spectrum.png", spectrum_figure(&spec, &peaks, job.airspeed_m_s))?;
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
            "periodicity": s.periodicity,
            "envelope_growth_per_s": s.envelope.per_s,
            "envelope_growth_stderr_per_s": s.envelope.stderr_per_s,
            "envelope_growth_early_per_s": s.envelope.early_per_s,
            "envelope_growth_late_per_s": s.envelope.late_per_s,
            "lyapunov_per_s": s.lyapunov.and_then(|l| l.per_s),
            "lyapunov_stderr_per_s": s.lyapunov.and_then(|l| l.stderr_per_s),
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
    let mut f = s.fundamental_hz.map(|f| format!(", fundamental {f:.2} Hz")).unwrap_or_default();
    if let (Some(g), Some(se)) = (s.envelope.per_s, s.envelope.stderr_per_s) {
        f += &format!(", envelope growth {g:.3e} +- {se:.1e} 1/s");
    }
    if let Some((l, se)) = s.lyapunov.and_then(|l| l.per_s.zip(l.stderr_per_s)) {
        f += &format!(", Lyapunov exponent {l:.3e} +- {se:.1e} 1/s");
    }
    // A run that diverged has no bounds to quote if it never reached the record window.
    let (lo, hi) = (s.q_min_rad[2], s.q_max_rad[2]);
    let motion = match s.diverged_at_s {
        Some(t) if !(lo.is_finite() && hi.is_finite() && lo <= hi) => {
            format!("diverged at t = {t:.4} s, before the record window")
        }
        Some(t) => format!("beta in [{lo:.4e}, {hi:.4e}] rad until it diverged at t = {t:.4} s"),
        None => format!("beta in [{lo:.4e}, {hi:.4e}] rad{f}"),
    };
    Ok(format!(
        "{} at {} m/s: {motion}; {} steps, {} rejected, {} kink events; wrote {}",
        s.class.as_str(),
        job.airspeed_m_s,
        run.stats.steps_accepted,
        run.stats.steps_rejected,
        run.stats.events,
        job.out_dir.display()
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
            series: vec![Series {
                label: ["gamma", "theta", "beta"][i].into(),
                points: rows.iter().map(|r| (r.t_s, get(r, i))).collect(),
                mark: Mark::Line,
                colour: None,
            }],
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
            let pts = rec
                .iter()
                .map(|r| {
                    (
                        [r.gamma_rad, r.theta_rad, r.beta_rad][i],
                        [r.gamma_dot_rad_s, r.theta_dot_rad_s, r.beta_dot_rad_s][i],
                    )
                })
                .collect();
            let n = ["gamma", "theta", "beta"][i];
            Panel {
                title: format!("Phase plot, {}", DOF_NAMES[i]),
                x_label: format!("{n} (rad)"),
                y_label: format!("d{n}/dt (rad/s)"),
                series: vec![Series {
                    label: format!("t >= {record_start_s} s"),
                    points: pts,
                    mark: Mark::Line,
                    colour: None,
                }],
                markers_x: vec![],
                reference_y: None,
            }
        })
        .collect();
    plot::render_panels(&format!("Phase plots at {u} m/s (record window)"), &panels, 900, 380)
}

fn spectrum_figure(
    spec: &[crate::analysis::spectrum::SpectrumPoint],
    peaks: &[crate::analysis::spectrum::SpectrumPoint],
    u: f64,
) -> Result<Vec<u8>> {
    let floor = spec.iter().map(|p| p.amplitude).fold(0.0, f64::max) * 1e-8;
    let pts = spec
        .iter()
        .skip(1)
        .filter(|p| p.frequency_hz <= 1000.0)
        .map(|p| (p.frequency_hz, p.amplitude.max(floor).max(1e-300).log10()))
        .collect();
    let mut series = vec![Series { label: "beta".into(), points: pts, mark: Mark::Line, colour: None }];
    if !peaks.is_empty() {
        series.push(Series {
            label: "peaks".into(),
            points: peaks
                .iter()
                .filter(|p| p.frequency_hz <= 1000.0)
                .map(|p| (p.frequency_hz, p.amplitude.max(1e-300).log10()))
                .collect(),
            mark: Mark::Dots,
            colour: None,
        });
    }
    let peak_list: Vec<String> = peaks.iter().take(6).map(|p| format!("{:.1}", p.frequency_hz)).collect();
    plot::render_panels(
        &format!("Spectrum of beta at {u} m/s (record window)"),
        &[Panel {
            title: format!("peaks (Hz): {}", peak_list.join(", ")),
            x_label: "Frequency (Hz)".into(),
            y_label: "log10 amplitude (rad)".into(),
            series,
            markers_x: vec![],
            reference_y: None,
        }],
        1100,
        480,
    )
}
