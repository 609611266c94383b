//! `wingsweep sweep --shard I/N` and `wingsweep finalize DIR`: a sweep run as shards that
//! share one folder (`crate::shard` describes it), then merged into the result one process
//! would have written.

use std::path::{Path, PathBuf};

use serde_json::json;

use super::job::{choose_backend, ShardOptions, SweepJob};
use super::results::{progress_message, store_attributes, write_results, RunFacts};
use super::simulate::progress_bar;
use crate::analysis::Class;
use crate::config::WingConfig;
use crate::error::{Error, Result};
use crate::output::OutputSet;
use crate::shard::{self, ShardRecord, WorkFolder, WorkRecord};
use crate::store::{self, stream};
use crate::sweep::{self, groups};
use crate::verify;

/// The resolved config as TOML: what the folder records and compares.
fn config_toml(config: &WingConfig) -> Result<String> {
    toml::to_string(config).map_err(|e| Error::Numerical(format!("cannot write the config as TOML: {e}")))
}

/// Opens (or makes) the folder for `job`'s sweep split into `shards`.
pub fn work_folder(job: &SweepJob, shards: usize) -> Result<WorkFolder> {
    let record = WorkRecord::of(config_toml(&job.plan.config)?, &job.source.describe(), &job.plan, shards);
    WorkFolder::open_or_create(&job.out_dir, &record, |store_dir| {
        std::fs::create_dir_all(store_dir).map_err(|cause| Error::Io {
            action: "cannot create folder",
            path: store_dir.to_path_buf(),
            cause,
        })?;
        store::StoreWriter::create(&job.plan, store_dir).map(drop)
    })
}

/// One shard: its chunks into the shared store, a record per group of chunks, then its
/// own verification sample and record.
pub fn run_shard(job: SweepJob, options: &ShardOptions) -> Result<String> {
    let started = std::time::Instant::now();
    let s = options.shard;
    let folder = work_folder(&job, s.count)?;
    let _lock = folder.lock_shard(s.index)?;
    let plan = &job.plan;
    let store_dir = folder.store_dir();
    let all = plan.chunks();
    let range = s.chunk_range(all.len());
    let complete = folder.complete_chunks()?;
    let todo_index = shard::chunks_to_run(range.clone(), &complete, options.resume);
    folder.forget_records(&todo_index)?;
    let todo: Vec<sweep::layout::Chunk> = todo_index.iter().map(|&c| all[c].clone()).collect();
    let choice = choose_backend(job.backend, &plan.config)?;
    let (engine, used) = choice.engine(plan.config.sweep.steps_per_dispatch)?;
    let writer = store::StoreWriter::open(plan, &store_dir)?;
    let written = |g: &groups::Group| {
        let first = all.partition_point(|c| c.positions.start < g.positions.start);
        let end = all.partition_point(|c| c.positions.end <= g.positions.end);
        folder.write_group_record(&shard::GroupRecord::of(g, first..end, s.index))
    };
    let pb = progress_bar(1000, "shard");
    let (totals, writer) = stream::run_into(
        plan,
        engine.as_ref(),
        &todo,
        groups::group_instances(plan, &used),
        writer,
        &written,
        &mut |p| {
            pb.set_position((p.fraction * 1000.0) as u64);
            pb.set_message(progress_message(p, started.elapsed().as_secs_f64()));
        },
    )?;
    drop(engine);
    pb.finish_and_clear();
    let verification = verify_shard(plan, &store_dir, &all, range.clone(), s.count)?;
    let computed: usize = todo.iter().map(|c| c.positions.len()).sum();
    let record = ShardRecord {
        shard: s,
        first_chunk: range.start,
        end_chunk: range.end,
        computed_chunks: todo.len(),
        skipped_chunks: range.len() - todo.len(),
        instances_computed: computed,
        device: used.device(),
        backend: used,
        host: host_name(),
        wall_time_s: started.elapsed().as_secs_f64(),
        engine: *totals.timing(),
        store_write_time_s: writer.busy_s(),
        verification: serde_json::to_value(&verification).unwrap_or_default(),
    };
    shard::write_shard_record(&folder.shard_record_path(s.index), &record)?;
    crate::console::print_stdout(&verification.table())?;
    let line = format!(
        "shard {} of {}: chunks {} of {} ({} computed, {} already complete), {computed} instances on {} in {:.1} s; its verification {}; wrote {}",
        s.index,
        s.count,
        if range.is_empty() { "none".to_string() } else { format!("{}-{}", range.start, range.end - 1) },
        all.len(),
        record.computed_chunks,
        record.skipped_chunks,
        record.device,
        record.wall_time_s,
        if verification.passed { "passed" } else { "FAILED" },
        folder.dir.display()
    );
    if job.strict && !verification.passed {
        return Err(Error::Numerical(format!(
            "shard {}'s verification exceeded its tolerances (--strict); its chunks are in {}",
            s.index,
            folder.dir.display()
        )));
    }
    Ok(line)
}

/// The shard's own sample, on its own device: the evenly spaced instances of the sweep
/// that fall in its chunks, and its share of the boundary budget among the class
/// boundaries inside them.
fn verify_shard(
    plan: &sweep::SweepPlan,
    store_dir: &Path,
    all: &[sweep::layout::Chunk],
    range: std::ops::Range<usize>,
    shards: usize,
) -> Result<verify::Verification> {
    let mut classes: Vec<Option<Class>> = vec![None; plan.instance_count()];
    store::classes_of_chunks(store_dir, plan, &all[range], |i, c| classes[i] = Some(c))?;
    let s = &plan.config.sweep;
    let (picks, candidates) =
        verify::select_among(plan, &classes, s.verify_samples, s.verify_boundary_limit.div_ceil(shards));
    verify::verify_picks(plan, &picks, candidates, &s.verify, |p| store::engine_sides(store_dir, plan, p))
}

fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map(|h| h.trim().to_string()).unwrap_or_default()
}

/// `wingsweep finalize DIR`.
#[derive(Debug, Clone)]
pub struct FinalizeJob {
    pub dir: PathBuf,
    pub strict: bool,
}

/// Checks that every shard finished, puts the sweep's totals back together from the
/// store and the records, completes the store, and writes what one process writes.
pub fn run_finalize(job: &FinalizeJob) -> Result<String> {
    let started = std::time::Instant::now();
    let folder = WorkFolder::open(&job.dir)?;
    let running = folder.running_shards()?;
    if !running.is_empty() {
        return Err(Error::Shards {
            dir: folder.dir.clone(),
            reason: format!(
                "shard{} {} {} still running; finalize once every shard has ended",
                if running.len() == 1 { "" } else { "s" },
                shard::list(&running),
                if running.len() == 1 { "is" } else { "are" }
            ),
        });
    }
    let groups = folder.group_records()?;
    let shards = folder.shard_records()?;
    let work = &folder.record;
    let config = WingConfig::from_toml_str(&work.config_toml, &format!("{}/shards/work.json", folder.dir.display()))?;
    let plan = sweep::plan(&config)?;
    let store_dir = folder.store_dir();
    store::remove_temporaries(&store_dir)?;
    // An already finalized store is read again only where its manifest vouches for it.
    if crate::store::integrity::has_manifest(&store_dir)? {
        crate::store::integrity::verify(&store_dir)?;
    }
    let (classes, cells) = store::classes_and_cells(&store_dir, &plan)?;
    let totals = shard::totals(&plan, classes, cells, &groups);
    let run = totals.into_run(plan, shards[0].backend.clone(), None);
    let out = OutputSet::prepare_into(&folder.dir, &[store::STORE_NAME, shard::SHARDS_DIR])?;
    let writer = store::StoreWriter::open(&run.plan, &store_dir)?;
    writer.finish(&run, store_attributes(&config, &run, &work.config_source)?)?;
    let edges = verify_edges(&run, &shards, &store_dir)?;
    let mut summary = shards_summary(&shards, &folder);
    summary["boundaries_across_shards"] = json!(edges.boundary_candidates);
    summary["edge_verification"] = json!({
        "samples": edges.samples,
        "class_agreement": edges.class_agreement,
        "class_mismatches_off_boundary": edges.class_mismatches_off_boundary,
        "max_amplitude_rel_err": edges.max_amplitude_rel_err,
        "passed": edges.passed,
        "rows": edges.rows,
    });
    crate::console::print_stdout(&format!(
        "class boundaries across shard edges: {} instances, {} verified, {} classes agree: {}",
        edges.boundary_candidates,
        edges.samples,
        edges.class_agreement,
        if edges.passed { "passed" } else { "FAILED" }
    ))?;
    let facts = RunFacts {
        source: work.config_source.clone(),
        wall_s: 0.0,
        started,
        store_write_s: shards.iter().map(|s| s.store_write_time_s).sum(),
        out_dir: folder.dir.clone(),
        strict: job.strict,
        sharded: Some(summary),
    };
    let line = write_results(out, &run, &store_dir, facts)?;
    if job.strict && !edges.passed {
        return Err(Error::Numerical(format!(
            "the verification of the class boundaries across shard edges exceeded its tolerances (--strict); results are in {}",
            folder.dir.display()
        )));
    }
    Ok(line)
}

/// The instances beside a class change along airspeed whose neighbour lies in another
/// shard: no shard could see these boundaries, so finalize verifies them (all up to
/// `verify_boundary_limit`, else that many spread evenly), beside the whole sweep's sample.
fn verify_edges(run: &sweep::SweepRun, shards: &[ShardRecord], store_dir: &Path) -> Result<verify::Verification> {
    let all = run.plan.chunks();
    let shard_of = |i: usize| {
        let pos = run.plan.position_of(i);
        let c = all.partition_point(|c| c.positions.end <= pos);
        shards.iter().position(|s| (s.first_chunk..s.end_chunk).contains(&c)).unwrap_or(0)
    };
    let (nb, ns) = (run.plan.beta0_rad.len(), run.plan.speeds_m_s.len());
    let edge = verify::boundary_instances(run.classes.len(), nb, ns, |i, j| {
        run.classes[i] != run.classes[j] && shard_of(i) != shard_of(j)
    });
    let s = &run.plan.config.sweep;
    let n = edge.len();
    let kept: Vec<(usize, bool)> =
        verify::thin_evenly(edge, s.verify_boundary_limit).into_iter().map(|i| (i, true)).collect();
    verify::verify_picks(&run.plan, &kept, n, &s.verify, |p| store::engine_sides(store_dir, &run.plan, p))
}

/// `summary.json`'s `shards`: each shard's device, time, chunks and verification (the
/// class boundaries across shard edges are added by `run_finalize`).
fn shards_summary(shards: &[ShardRecord], folder: &WorkFolder) -> serde_json::Value {
    json!({
        "count": folder.record.shards,
        "chunks": folder.record.chunks,
        "records": shards.iter().map(|s| json!({
            "shard": s.shard.index,
            "chunks": [s.first_chunk, s.end_chunk],
            "computed_chunks": s.computed_chunks,
            "skipped_chunks": s.skipped_chunks,
            "instances_computed": s.instances_computed,
            "device": s.device,
            "host": s.host,
            "wall_time_s": s.wall_time_s,
            "kernel_time_s": s.engine.kernel_s,
            "store_write_time_s": s.store_write_time_s,
            "verification": {
                "samples": s.verification.get("samples"),
                "boundary_samples": s.verification.get("boundary_samples"),
                "passed": s.verification.get("passed"),
                "max_amplitude_rel_err": s.verification.get("max_amplitude_rel_err"),
                "class_mismatches_off_boundary": s.verification.get("class_mismatches_off_boundary"),
            },
        })).collect::<Vec<_>>(),
    })
}
