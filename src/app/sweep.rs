//! `wingsweep sweep`: the main job. Plans the grid, runs it on the GPU (or the CPU
//! mirror), verifies a sample against the f64 reference, and writes the tables and maps.

use std::path::PathBuf;

use serde_json::json;

use super::simulate::progress_bar;
use super::ConfigSource;
use crate::config::{Backend, FieldName};
use crate::error::{Error, Result};
use crate::output::OutputSet;
use crate::sweep::{self, figures, verify, BackendUsed};

/// Options of `wingsweep sweep`, with the validated plan.
#[derive(Debug, Clone)]
pub struct SweepJob {
    pub source: ConfigSource,
    pub plan: sweep::SweepPlan,
    /// Overrides `sweep.backend`.
    pub backend: Option<Backend>,
    /// Exit non-zero when the verification exceeds its tolerances.
    pub strict: bool,
    pub out_dir: PathBuf,
}

impl SweepJob {
    /// Loads the config (with `--thermal` applied) and plans the sweep: every check before any work.
    pub fn new(
        source: ConfigSource,
        thermal: Option<FieldName>,
        backend: Option<Backend>,
        strict: bool,
        out_dir: PathBuf,
    ) -> Result<Self> {
        let plan = sweep::plan(&source.load_with_thermal(thermal)?)?;
        Ok(SweepJob { source, plan, backend, strict, out_dir })
    }
}

#[derive(serde::Serialize, Default)]
struct InstanceRow {
    speed_m_s: f64,
    beta0_rad: f64,
    parameter: Option<f64>,
    class: &'static str,
    /// Simulated time at the end of the instance's last window (longer once settling ran it on).
    duration_s: f64,
    /// Empty when the instance diverged before the record window.
    beta_min_rad: Option<f64>,
    beta_max_rad: Option<f64>,
    beta_rms_rad: Option<f64>,
    fundamental_hz: Option<f64>,
    poincare_count: u64,
    poincare_distinct: usize,
    /// `period-n` or `aperiodic`, for LCOs.
    periodicity: Option<String>,
    /// The envelope growth rate sigma and its standard error (`analysis::envelope`).
    envelope_growth_per_s: Option<f64>,
    envelope_growth_stderr_per_s: Option<f64>,
    /// The largest Lyapunov exponent and its standard error (`analysis::lyapunov`; empty
    /// unless `lyapunov = true`).
    lyapunov_per_s: Option<f64>,
    lyapunov_stderr_per_s: Option<f64>,
    diverged_at_s: Option<f64>,
}

#[derive(serde::Serialize, Default)]
struct BifurcationRow {
    speed_m_s: f64,
    beta0_rad: f64,
    parameter: Option<f64>,
    beta_rad: f64,
    maximum: bool,
}

#[derive(serde::Serialize, Default)]
struct DensityRow {
    speed_m_s: f64,
    parameter: Option<f64>,
    beta_lo_rad: f64,
    beta_hi_rad: f64,
    count: u32,
}

#[derive(serde::Serialize, Default)]
struct TraceRow {
    instance: usize,
    t_s: f64,
    gamma_rad: f32,
    theta_rad: f32,
    beta_rad: f32,
    gamma_dot_rad_s: f32,
    theta_dot_rad_s: f32,
    beta_dot_rad_s: f32,
}

/// Runs the sweep; returns the verification table and the summary line.
pub fn run_sweep(job: SweepJob) -> Result<String> {
    let plan = job.plan;
    let config = plan.config.clone();
    let mut out = OutputSet::prepare(&job.out_dir)?;
    let backend = job.backend.unwrap_or(config.sweep.backend);
    let choice = sweep::backend::choose(backend)?;
    if let Some(reason) = &choice.fallback {
        crate::console::note(&format!("warning: no GPU adapter ({reason}); running the CPU engine instead"));
    }
    let (ctx, fallback) = (choice.ctx, choice.fallback);
    let n = plan.instances.len();
    let duration = plan.reducer.total_steps() as f64 * plan.reducer.dt_s;
    let pb = progress_bar(1000, "sweep");
    let started = std::time::Instant::now();
    // (pass, instances, its duration): the settling passes change it.
    let pass = std::sync::Mutex::new((1usize, n, duration));
    let extend_s = config.sweep.settle.extend_s(config.sweep.duration_s - config.sweep.transient_s);
    let run = sweep::execute(
        plan,
        ctx.as_ref(),
        fallback,
        choice.reason,
        |done, total| {
            let f = done / total;
            pb.set_position((f * 1000.0) as u64);
            let (p, k, d) = *pass.lock().unwrap_or_else(|e| e.into_inner());
            let rate = done / started.elapsed().as_secs_f64().max(1e-9);
            pb.set_message(format!(
                "pass {p}: {k} instances, t = {:.2} of {d:.2} s, {rate:.3e} instance-steps/s",
                f * d
            ));
        },
        |p, k| *pass.lock().unwrap_or_else(|e| e.into_inner()) = (p, k, extend_s),
    )?;
    pb.finish_and_clear();
    let s = &config.sweep;
    let verification = verify::verify(&run, s.verify_samples, s.verify_boundary_limit, &s.verify)?;
    let p = &run.plan;
    // Both tables go to their files row by row, never whole in memory.
    let rows = p.meta.iter().zip(&run.summaries).zip(&run.durations_s).map(|((m, r), &duration_s)| InstanceRow {
        speed_m_s: m.speed_m_s,
        beta0_rad: m.beta0_rad,
        parameter: m.parameter,
        class: r.class.as_str(),
        duration_s,
        beta_min_rad: Some(r.q_min_rad[2]).filter(|v| v.is_finite()),
        beta_max_rad: Some(r.q_max_rad[2]).filter(|v| v.is_finite()),
        beta_rms_rad: Some(r.q_rms_rad[2]).filter(|v| v.is_finite()),
        fundamental_hz: r.fundamental_hz,
        poincare_count: r.poincare_count,
        poincare_distinct: r.poincare_distinct,
        periodicity: r.periodicity.map(|p| p.name()),
        envelope_growth_per_s: r.envelope.per_s,
        envelope_growth_stderr_per_s: r.envelope.stderr_per_s,
        lyapunov_per_s: r.lyapunov.and_then(|l| l.per_s),
        lyapunov_stderr_per_s: r.lyapunov.and_then(|l| l.stderr_per_s),
        diverged_at_s: r.diverged_at_s,
    });
    let bif = p.meta.iter().zip(&run.summaries).flat_map(|(m, r)| {
        r.poincare.iter().map(move |q| BifurcationRow {
            speed_m_s: m.speed_m_s,
            beta0_rad: m.beta0_rad,
            parameter: m.parameter,
            beta_rad: q.beta_rad,
            maximum: q.maximum,
        })
    });
    out.add_csv::<InstanceRow>("instances.csv", rows)?;
    out.add_csv::<BifurcationRow>("bifurcation.csv", bif)?;
    if let (Some(d), Some(counts)) = (p.density, &run.density) {
        let bins = d.beta_bins as usize;
        let bw = (d.beta_hi_rad - d.beta_lo_rad) / bins as f64;
        let n_s = p.speeds_m_s.len();
        let rows: Vec<DensityRow> = counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(k, &c)| {
                let (row, b) = (k / bins, k % bins);
                DensityRow {
                    speed_m_s: p.speeds_m_s[row % n_s],
                    parameter: p.parameter_values[row / n_s],
                    beta_lo_rad: d.beta_lo_rad + b as f64 * bw,
                    beta_hi_rad: d.beta_lo_rad + (b + 1) as f64 * bw,
                    count: c,
                }
            })
            .collect();
        out.add_csv::<DensityRow>("density.csv", rows)?;
    }
    if !run.traces.is_empty() {
        let rows: Vec<TraceRow> = s
            .record_traces
            .iter()
            .zip(&run.traces)
            .flat_map(|(&i, t)| {
                t.iter().map(move |(time, x)| TraceRow {
                    instance: i,
                    t_s: *time,
                    gamma_rad: x[0],
                    theta_rad: x[1],
                    beta_rad: x[2],
                    gamma_dot_rad_s: x[3],
                    theta_dot_rad_s: x[4],
                    beta_dot_rad_s: x[5],
                })
            })
            .collect();
        out.add_csv::<TraceRow>("traces.csv", rows)?;
    }
    out.add_late("bifurcation.png", figures::bifurcation(&run))?;
    out.add_late("sensitivity.png", figures::sensitivity(&run))?;
    out.add_late("amplitude_map.png", figures::amplitude(&run))?;
    out.add_late("envelope_growth.png", figures::envelope_growth(&run))?;
    if run.plan.reducer.lyapunov.is_some() {
        out.add_late("lyapunov_map.png", figures::lyapunov(&run))?;
    }
    let t = &run.timing;
    let (device, driver) = match &run.backend {
        BackendUsed::Gpu { adapter, .. } => {
            (adapter.name.clone(), format!("{} {}", adapter.driver, adapter.driver_info))
        }
        BackendUsed::Cpu { threads, .. } => (format!("CPU engine ({threads} threads)"), String::new()),
    };
    out.add_json(
        "summary.json",
        &json!({
            "config": job.source.describe(),
            "device": device,
            "driver": driver,
            "backend": run.backend,
            "instances": n,
            "speeds_m_s": p.speeds_m_s,
            "beta0_rad": p.beta0_rad,
            "parameter": s.parameter,
            "dt_s": p.reducer.dt_s,
            "transient_s": p.reducer.transient_steps as f64 * p.reducer.dt_s,
            "duration_s": duration,
            "steps": p.reducer.total_steps(),
            "wall_time_s": started.elapsed().as_secs_f64(),
            "engine_wall_time_s": t.wall_s,
            "kernel_time_s": t.kernel_s,
            "kernel_time_from_timestamps": t.kernel_time_from_timestamps,
            "batches": t.batches,
            "dispatches": t.dispatches,
            "instance_steps": t.instance_steps,
            "instance_steps_per_s": t.instance_steps / t.kernel_s.max(1e-12),
            "end_to_end_instance_steps_per_s": t.instance_steps / t.wall_s.max(1e-12),
            "classes": run
                .class_counts()
                .into_iter()
                .map(|(c, k)| (c.as_str().to_string(), json!(k)))
                .collect::<serde_json::Map<_, _>>(),
            "lco_ranges": run.lco_ranges(),
            "settle": run.settle,
            "thresholds": p.reducer.thresholds,
            "verification": verification,
        }),
    )?;
    out.commit()?;
    let table = verification.table();
    crate::console::print_stdout(&table)?;
    let onsets: Vec<f64> = run.lco_ranges().iter().filter_map(|r| r.onset_m_s).collect();
    let onset = if onsets.is_empty() {
        "no LCO".to_string()
    } else {
        format!(
            "LCO onset {:.1}-{:.1} m/s",
            onsets.iter().cloned().fold(f64::INFINITY, f64::min),
            onsets.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        )
    };
    let line = format!(
        "{n} instances on {device}: {}; {onset}; {:.3e} instance-steps/s ({}), {:.1} s; verification {}; wrote {}",
        run.census(),
        t.instance_steps / t.kernel_s.max(1e-12),
        match (&run.backend, t.kernel_time_from_timestamps) {
            (BackendUsed::Gpu { .. }, true) => "kernel",
            (BackendUsed::Gpu { .. }, false) => "kernel with read-back",
            (BackendUsed::Cpu { .. }, _) => "CPU engine",
        },
        started.elapsed().as_secs_f64(),
        if verification.passed { "passed" } else { "FAILED" },
        job.out_dir.display()
    );
    if job.strict && !verification.passed {
        return Err(Error::Numerical(format!(
            "verification exceeded its tolerances (--strict); results are in {}",
            job.out_dir.display()
        )));
    }
    Ok(line)
}
