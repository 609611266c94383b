//! What every sweep writes once its store is complete, for one process (`super::sweep`) and
//! for a sharded sweep's `finalize` (`super::shard`): the verification, the CSV tables, the
//! traces, the figures and `summary.json`, then the commit, the table and the summary line;
//! and the store's root attributes and the progress bar's message they share.

use std::path::{Path, PathBuf};

use serde_json::json;

use crate::config::{OutputKind, WingConfig};
use crate::error::{Error, Result};
use crate::output::OutputSet;
use crate::report::figures;
use crate::sweep::{self, BackendUsed};
use crate::verify;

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

/// The store's root attributes: the resolved config as TOML, the version, the device and
/// the step and durations.
pub(super) fn store_attributes(
    config: &WingConfig,
    run: &sweep::SweepRun,
    source: &str,
) -> Result<serde_json::Map<String, serde_json::Value>> {
    let toml =
        toml::to_string(config).map_err(|e| Error::Numerical(format!("cannot write the config as TOML: {e}")))?;
    let r = &run.plan.reducer;
    let attrs = json!({
        "title": "wingsweep sweep",
        "config_source": source,
        "config_sha256": crate::shard::sha256_hex(toml.as_bytes()),
        "config_toml": toml,
        "wingsweep_version": env!("CARGO_PKG_VERSION"),
        "device": run.backend.device(),
        "backend": run.backend,
        "dt_s": r.dt_s,
        "transient_s": r.transient_steps as f64 * r.dt_s,
        "duration_s": r.total_steps() as f64 * r.dt_s,
        "record_window_s": r.record_steps as f64 * r.dt_s,
        "settle_max_duration_s": config.sweep.settle.max_duration_s,
    });
    Ok(attrs.as_object().cloned().unwrap_or_default())
}

/// The progress bar's message: the group, the pass, how far it is and how fast.
pub(super) fn progress_message(p: &sweep::groups::Progress, elapsed_s: f64) -> String {
    let group = if p.groups > 1 { format!("group {} of {}, ", p.group, p.groups) } else { String::new() };
    format!(
        "{group}pass {}{}: {} instances, t = {:.2} of {:.2} s, {:.3e} instance-steps/s",
        p.pass,
        if p.recount { " (the density's recount)" } else { "" },
        p.pass_instances,
        p.pass_fraction * p.pass_duration_s,
        p.pass_duration_s,
        p.instance_steps / elapsed_s.max(1e-9)
    )
}

/// Everything after the store is complete, for one process (`run_sweep`) and for a
/// sharded sweep's `finalize`: the verification (its instances read back from the store),
/// the CSV tables, the traces, the figures and `summary.json`; then the commit, the
/// table and the summary line.
pub(super) fn write_results(
    mut out: OutputSet,
    run: &sweep::SweepRun,
    store_dir: &Path,
    mut facts: RunFacts,
) -> Result<String> {
    let s = &run.plan.config.sweep;
    let n = run.plan.instance_count();
    let verification = verify::verify(run, s.verify_samples, s.verify_boundary_limit, &s.verify, |picks| {
        crate::store::engine_sides(store_dir, &run.plan, picks)
    })?;
    let writes = |kind| s.writes(kind, n);
    if writes(OutputKind::Csv) {
        super::export::add_store_tables(&mut out, store_dir, false)?;
    }
    // A sharded sweep keeps its store: it is where the shards met.
    if !writes(OutputKind::Zarr) && facts.sharded.is_none() {
        out.remove_dir(crate::store::STORE_NAME)?;
    }
    write_traces(&mut out, run)?;
    if writes(OutputKind::Figures) {
        write_figures(&mut out, run)?;
    }
    let t = &run.timing;
    let device = run.backend.device();
    facts.wall_s = facts.started.elapsed().as_secs_f64();
    out.add_json("summary.json", &summary(run, &facts, &verification))?;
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
        "{n} instances on {device}{}: {}; {onset}{}; {:.3e} instance-steps/s ({}), {:.1} s; verification {}; wrote {}",
        facts.sharded.as_ref().map_or(String::new(), |s| format!(" in {} shards", s["count"])),
        run.census(),
        run.design_report().map_or(String::new(), |d| format!("; {}", d.phrase())),
        t.instance_steps / t.kernel_s.max(1e-12),
        match (&run.backend, t.kernel_time_from_timestamps) {
            (BackendUsed::Gpu { .. }, true) => "kernel",
            (BackendUsed::Gpu { .. }, false) => "kernel with read-back",
            (BackendUsed::Cpu { .. }, _) => "CPU engine",
        },
        facts.wall_s,
        if verification.passed { "passed" } else { "FAILED" },
        facts.out_dir.display()
    );
    if facts.strict && !verification.passed {
        return Err(Error::Numerical(format!(
            "verification exceeded its tolerances (--strict); results are in {}",
            facts.out_dir.display()
        )));
    }
    Ok(line)
}

/// `traces.csv`, for `record_traces`.
fn write_traces(out: &mut OutputSet, run: &sweep::SweepRun) -> Result<()> {
    if run.traces.is_empty() {
        return Ok(());
    }
    let rows: Vec<TraceRow> = run
        .plan
        .config
        .sweep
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
    out.add_csv::<TraceRow>("traces.csv", rows)
}

/// The figures (each may fail alone: `add_late`).
fn write_figures(out: &mut OutputSet, run: &sweep::SweepRun) -> Result<()> {
    out.add_late("bifurcation.png", figures::bifurcation(run))?;
    out.add_late("sensitivity.png", figures::sensitivity(run))?;
    out.add_late("amplitude_map.png", figures::amplitude(run))?;
    out.add_late("envelope_growth.png", figures::envelope_growth(run))?;
    if run.plan.reducer.lyapunov.is_some() {
        out.add_late("lyapunov_map.png", figures::lyapunov(run))?;
    }
    if run.plan.axes.sampled().is_some() {
        out.add_late("onset_distribution.png", figures::onset_distribution(run))?;
        out.add_late("onset_scatter.png", figures::onset_scatter(run))?;
    } else if !run.plan.axes.axes.is_empty() {
        out.add_late("onset.png", figures::onset(run))?;
    }
    Ok(())
}

/// What `summary.json` says of the run besides the run itself.
pub(super) struct RunFacts {
    pub source: String,
    /// Set at the end from `started`.
    pub wall_s: f64,
    pub started: std::time::Instant,
    /// The store's writer thread's time on the groups, beside the engine's.
    pub store_write_s: f64,
    pub out_dir: PathBuf,
    pub strict: bool,
    /// A sharded sweep's shards (their records), for `summary.json`'s `shards`.
    pub sharded: Option<serde_json::Value>,
}

/// `summary.json`.
fn summary(run: &sweep::SweepRun, f: &RunFacts, verification: &verify::Verification) -> serde_json::Value {
    let (p, t) = (&run.plan, &run.timing);
    let driver = match &run.backend {
        BackendUsed::Gpu { adapter, .. } => format!("{} {}", adapter.driver, adapter.driver_info),
        BackendUsed::Cpu { .. } => String::new(),
    };
    let mut doc = json!({
        "config": f.source,
        "device": run.backend.device(),
        "driver": driver,
        "backend": run.backend,
        "instances": p.instance_count(),
        "speeds_m_s": p.speeds_m_s,
        "beta0_rad": p.beta0_rad,
        "axes": p.axes.axes.iter().map(|a| json!({"key": a.key, "values": a.values})).collect::<Vec<_>>(),
        "dt_s": p.reducer.dt_s,
        "transient_s": p.reducer.transient_steps as f64 * p.reducer.dt_s,
        "duration_s": p.reducer.total_steps() as f64 * p.reducer.dt_s,
        "steps": p.reducer.total_steps(),
        "wall_time_s": f.wall_s,
        "engine_wall_time_s": t.wall_s,
        "store_write_time_s": f.store_write_s,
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
        "flutter_speeds_m_s": p.flutter_speeds_m_s,
        "design": run.design_report(),
        "settle": run.settle,
        "thresholds": p.reducer.thresholds,
        "verification": verification,
    });
    if let Some(shards) = &f.sharded {
        doc["shards"] = shards.clone();
    }
    if p.density.is_some() {
        doc["density"] = density_census(run);
    }
    doc
}

/// Which instances the density counts (`sweep::settle::counted_in_density`) and which it
/// leaves out, by class.
fn density_census(run: &sweep::SweepRun) -> serde_json::Value {
    let (counted, left_out): (Vec<_>, Vec<_>) =
        run.class_counts().into_iter().partition(|(c, _)| sweep::settle::counted_in_density(*c));
    let total = |v: &[(crate::analysis::Class, usize)]| v.iter().map(|(_, k)| k).sum::<usize>();
    json!({
        "counted_instances": total(&counted),
        "left_out_instances": total(&left_out),
        "left_out_by_class": left_out.iter().map(|(c, k)| (c.as_str().to_string(), json!(k))).collect::<serde_json::Map<_, _>>(),
    })
}
