//! `wingsweep sweep`: the main job. Plans the grid, runs it on the GPU (or the CPU
//! mirror), verifies a sample against the f64 reference, and writes the tables and maps.

use super::job::{choose_backend, SweepJob};
use super::results::{progress_message, store_attributes, write_results, RunFacts};
use super::simulate::progress_bar;
use crate::error::Result;
use crate::output::OutputSet;
use crate::sweep;

/// Runs the sweep; returns the verification table and the summary line.
///
/// The results stream into the store (`crate::store::stream`) as the groups finish; the
/// verification reads its instances back from it and the CSV tables are exported from it,
/// so no stage holds every instance's results. Without `zarr` in `outputs` the store is
/// made all the same, and deleted before the results are put in place.
pub fn run_sweep(job: SweepJob) -> Result<String> {
    if let Some(shard) = job.shard.clone() {
        return super::shard::run_shard(job, &shard);
    }
    let plan = job.plan;
    let config = plan.config.clone();
    let source_name = job.source.describe();
    let mut out = OutputSet::prepare(&job.out_dir)?;
    let choice = choose_backend(job.backend, &config)?;
    let pb = progress_bar(1000, "sweep");
    let started = std::time::Instant::now();
    let (engine, used) = choice.engine(plan.config.sweep.steps_per_dispatch)?;
    let store_dir = out.add_dir(crate::store::STORE_NAME)?;
    let group = sweep::groups::group_instances(&plan, &used);
    let (run, writer) = crate::store::stream::run(plan, engine.as_ref(), group, used, &store_dir, &mut |p| {
        pb.set_position((p.fraction * 1000.0) as u64);
        pb.set_message(progress_message(p, started.elapsed().as_secs_f64()));
    })?;
    drop(engine);
    pb.finish_and_clear();
    let store_write_s = writer.busy_s();
    writer.finish(&run, store_attributes(&config, &run, &source_name)?)?;
    let facts = RunFacts {
        source: source_name,
        wall_s: 0.0,
        started,
        store_write_s,
        out_dir: job.out_dir,
        strict: job.strict,
        sharded: None,
    };
    write_results(out, &run, &store_dir, facts)
}
