//! A sweep streamed into a store: each group (`crate::sweep::groups`) is handed to a writer
//! thread that puts it into the Zarr store while the engine marches the next group, so the
//! host holds about two groups' results however large the sweep.

use std::path::Path;

use super::writer::StoreWriter;
use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::sweep::groups::{run_groups, Group, Progress, Totals};
use crate::sweep::layout;
use crate::sweep::{BackendUsed, SweepPlan, SweepRun};

/// Runs the plan into a new store at `dir` in groups of about `group_instances`, writing
/// each group while the next marches. The store's root attributes and its per-point
/// arrays are written by `StoreWriter::finish`.
pub fn run(
    plan: SweepPlan,
    engine: &dyn Engine,
    group_instances: usize,
    backend: BackendUsed,
    dir: &Path,
    progress: &mut (dyn FnMut(&Progress) + Send),
) -> Result<(SweepRun, StoreWriter)> {
    let writer = StoreWriter::create(&plan, dir)?;
    let chunks = plan.chunks();
    let (totals, writer) = run_into(&plan, engine, &chunks, group_instances, writer, &|_| Ok(()), progress)?;
    Ok((totals.into_run(plan, backend, None), writer))
}

/// Runs `chunks` of the plan into `writer`'s store, writing each group while the next
/// marches; `written(g)` runs on the writer's thread once a group's chunks are in the store.
pub fn run_into(
    plan: &SweepPlan,
    engine: &dyn Engine,
    chunks: &[layout::Chunk],
    group_instances: usize,
    mut writer: StoreWriter,
    written: &(dyn Fn(&Group) -> Result<()> + Sync),
    progress: &mut (dyn FnMut(&Progress) + Send),
) -> Result<(Totals, StoreWriter)> {
    // Handed over as the writer takes it: one group is written while the next marches,
    // and the engine waits on the disk only where the disk is the slower.
    let (tx, rx) = std::sync::mpsc::sync_channel::<Group>(0);
    std::thread::scope(|scope| {
        let handle = scope.spawn(move || -> Result<StoreWriter> {
            for g in rx {
                writer.write_group(&g)?;
                written(&g)?;
            }
            Ok(writer)
        });
        let mut sink = |g: Group| tx.send(g).map_err(|_| Error::Numerical("the store's writer stopped".into()));
        let totals = run_groups(plan, engine, chunks, group_instances, &mut sink, progress);
        drop(tx);
        let written = handle.join().unwrap_or_else(|_| Err(Error::Numerical("the store's writer panicked".into())));
        // The writer's own error says more than "it stopped".
        match (totals, written) {
            (_, Err(e)) => Err(e),
            (Err(e), _) => Err(e),
            (Ok(t), Ok(w)) => Ok((t, w)),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{SettleConfig, WingConfig};
    use crate::engine::CpuMirrorEngine;
    use crate::store;
    use crate::store::tables::InstanceRow;
    use crate::verify::EngineSide;

    /// 150 000 instances (three chunks, the last one short) over a short window, with
    /// settling passes: enough to make groups, little enough to run in seconds.
    fn three_chunks() -> WingConfig {
        let mut c = WingConfig::embedded_sweep_default();
        let s = &mut c.sweep;
        (s.speed_count, s.beta0_count) = (300, 500);
        (s.duration_s, s.transient_s) = (0.02, 0.01);
        s.settle = SettleConfig { max_duration_s: 0.04, extend_s: Some(0.01), ..Default::default() };
        s.record_traces = vec![7, 149_999];
        s.density_beta_bins = 40;
        c
    }

    fn cpu() -> BackendUsed {
        BackendUsed::Cpu {
            threads: 1,
            fallback_reason: None,
            reason: "test".into(),
            arithmetic: "exact".into(),
            vector_path: "baseline".into(),
        }
    }

    #[test]
    fn a_sweep_streamed_in_groups_stores_what_the_whole_run_holds() {
        streamed_equals_whole(None, &CpuMirrorEngine);
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn the_gpu_streamed_in_groups_stores_what_its_whole_run_holds() {
        let ctx = crate::gpu::GpuContext::new().expect("a GPU adapter");
        let gpu = crate::gpu::ensemble::GpuEngine::new(&ctx).unwrap();
        streamed_equals_whole(Some(&ctx), &gpu);
    }

    /// The plan run whole on `ctx`'s engine (the CPU engine without one) against the same
    /// run streamed in groups of one chunk on `engine`, the same engine.
    fn streamed_equals_whole(ctx: Option<&crate::gpu::GpuContext>, engine: &dyn Engine) {
        let plan = crate::sweep::plan(&three_chunks()).unwrap();
        assert_eq!(layout::groups(&plan.chunks(), store::INSTANCES_PER_CHUNK as usize).len(), 3);
        let whole = crate::sweep::execute(plan.clone(), ctx, None, "test".into(), |_| {}).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.zarr");
        std::fs::create_dir(&path).unwrap();
        let (mut groups, mut steps, mut fraction) = (0, 0.0f64, 0.0f64);
        let (streamed, writer) = run(plan, engine, store::INSTANCES_PER_CHUNK as usize, cpu(), &path, &mut |p| {
            (groups, steps, fraction) = (groups.max(p.group), steps.max(p.instance_steps), fraction.max(p.fraction))
        })
        .unwrap();
        assert_eq!(groups, 3);
        // The progress counts every pass's instance-steps, and ends at the whole sweep.
        let ext = streamed.settle.as_ref().unwrap().extension_timing.instance_steps;
        assert_eq!(steps, streamed.timing.instance_steps + ext);
        assert_eq!(fraction, 1.0);
        writer.finish(&streamed, Default::default()).unwrap();
        let held = whole.held.as_ref().unwrap();
        assert!(streamed.held.is_none());
        // What outlives the groups is what the whole run has.
        assert_eq!(streamed.classes, whole.classes);
        assert_eq!(streamed.classes, held.summaries.iter().map(|s| s.class).collect::<Vec<_>>());
        assert!(streamed.density == whole.density, "the densities differ");
        let trace_lengths = |r: &SweepRun| r.traces.iter().map(Vec::len).collect::<Vec<_>>();
        assert_eq!(trace_lengths(&streamed), trace_lengths(&whole));
        for (slot, (a, b)) in streamed.traces.iter().zip(&whole.traces).enumerate() {
            let first = a.iter().zip(b).position(|(x, y)| x != y);
            assert!(
                first.is_none(),
                "trace {slot} differs from sample {first:?}: {:?} vs {:?}",
                first.map(|k| a[k]),
                first.map(|k| b[k])
            );
        }
        assert_eq!(streamed.traces.iter().filter(|t| !t.is_empty()).count(), 2);
        let (a, b) = (streamed.settle.as_ref().unwrap(), whole.settle.as_ref().unwrap());
        assert!(a.extended > 0 && a.passes > 1, "{a:?}");
        assert_eq!((a.passes, a.extended, a.unsettled_left), (b.passes, b.extended, b.unsettled_left));
        assert_eq!(a.settling_time_histogram, b.settling_time_histogram);
        assert_eq!(streamed.lco_ranges(), whole.lco_ranges());
        assert!(streamed.cells.all().eq(whole.cells.all()));
        // The store holds every instance's row, as the whole run's summaries give it.
        let t = store::read_tables(&path, false).unwrap();
        assert_eq!(t.instances.len(), held.summaries.len());
        for (i, (_, _, row)) in t.instances.iter().enumerate() {
            assert_eq!(row, &InstanceRow::of(&held.summaries[i], held.durations_s[i]), "instance {i}");
        }
        let points: usize = held.summaries.iter().map(|s| s.poincare.len()).sum();
        assert_eq!(t.bifurcation.len(), points);
        // Read a chunk at a time (the store has no further axes), the rows are the same.
        let chunked = store::ChunkRows::open(&path, false).unwrap().expect("a store without further axes");
        assert_eq!(chunked.chunk_count(), 3);
        let rows: Vec<_> = (0..3).flat_map(|c| chunked.instances(c).unwrap()).collect();
        assert!(rows == t.instances, "instance rows differ");
        let points: Vec<_> = (0..3).flat_map(|c| chunked.bifurcation(c).unwrap()).collect();
        assert!(points == t.bifurcation, "bifurcation rows differ");
        // The verification reads the store back as the held summaries say.
        let picks = [0, 1, 65_535, 65_536, 100_000, 149_999];
        let sides = store::engine_sides(&path, &streamed.plan, &picks).unwrap();
        for (&i, side) in picks.iter().zip(&sides) {
            let mut expected = EngineSide::of(&held.summaries[i], held.durations_s[i]);
            expected.beta_max_rad = if expected.beta_max_rad.is_finite() { expected.beta_max_rad } else { f64::NAN };
            assert_eq!(format!("{side:?}"), format!("{expected:?}"), "instance {i}");
        }
        // And the whole verification, from the store, is the held run's.
        let (n, limit, tol) = (16, 64, crate::config::VerifyTolerances::default());
        let from_store =
            crate::verify::verify(&streamed, n, limit, &tol, |picks| store::engine_sides(&path, &streamed.plan, picks))
                .unwrap();
        let held_verification = crate::verify::verify_held(&whole, n, limit, &tol).unwrap();
        assert!(from_store.samples >= n);
        let json = |v| serde_json::to_value(v).unwrap();
        assert_eq!(json(&from_store), json(&held_verification));
    }
}
