//! The engine a sweep runs on (`engine_for`), and the run of a whole plan held in memory
//! (`execute`: the paper's reproduction, tests); `crate::store::stream` streams one into a
//! store instead.

use super::groups;
use super::layout;
use super::{arithmetic_used, BackendUsed, Held, SweepPlan, SweepRun};
use crate::analysis::TrajectorySummary;
use crate::engine::lanes::VectorPath;
use crate::engine::{Arithmetic, CpuFusedEngine, CpuMirrorEngine, Engine};
use crate::error::Result;
use crate::gpu::ensemble::GpuEngine;
use crate::gpu::GpuContext;

impl super::backend::BackendChoice {
    /// The engine of this choice (`engine_for`), `steps_per_dispatch` steps a GPU dispatch.
    pub fn engine(&self, steps_per_dispatch: u32) -> Result<(Box<dyn Engine + '_>, BackendUsed)> {
        let (fallback, reason) = (self.fallback.clone(), self.reason.clone());
        engine_for(self.ctx.as_ref(), fallback, reason, self.arithmetic, steps_per_dispatch)
    }
}

/// The engine a sweep runs on: the GPU engine (`ctx` given) or the CPU engine, and what
/// `summary.json` says of it.
fn engine_for(
    ctx: Option<&GpuContext>,
    fallback_reason: Option<String>,
    reason: String,
    arithmetic: Arithmetic,
    steps_per_dispatch: u32,
) -> Result<(Box<dyn Engine + '_>, BackendUsed)> {
    Ok(match ctx {
        Some(ctx) => {
            let gpu = GpuEngine::new(ctx)?.dispatching(steps_per_dispatch);
            let backend = BackendUsed::Gpu {
                adapter: ctx.summary.clone(),
                workgroup_size: gpu.ensemble.workgroup_size(),
                workgroup_source: gpu.ensemble.workgroup_source().clone(),
                reason,
            };
            (Box::new(gpu), backend)
        }
        None => {
            let engine: Box<dyn Engine> = match arithmetic {
                Arithmetic::Exact => Box::new(CpuMirrorEngine),
                Arithmetic::Fused => Box::new(CpuFusedEngine),
            };
            let path = VectorPath::chosen()?;
            let (arithmetic, vector_path) = (arithmetic_used(arithmetic, path), path.name().to_string());
            let threads = rayon::current_num_threads();
            (engine, BackendUsed::Cpu { threads, fallback_reason, reason, arithmetic, vector_path })
        }
    })
}

/// Runs the plan on the GPU engine (`ctx` given) or on the CPU engine, settling passes
/// included, and keeps every instance's summary (`SweepRun::held`): for runs small enough
/// to hold (the paper's reproduction, tests). `wingsweep sweep` streams
/// (`crate::store::stream::run`).
pub fn execute(
    plan: SweepPlan,
    ctx: Option<&GpuContext>,
    fallback_reason: Option<String>,
    reason: String,
    mut progress: impl FnMut(&groups::Progress) + Send,
) -> Result<SweepRun> {
    let (engine, backend) =
        engine_for(ctx, fallback_reason, reason, Arithmetic::Exact, plan.config.sweep.steps_per_dispatch)?;
    let n = plan.instance_count();
    let mut parts: Vec<groups::Group> = Vec::new();
    let totals = groups::run_groups(
        &plan,
        engine.as_ref(),
        &plan.chunks(),
        if plan.config.sweep.group_instances > 0 { plan.config.sweep.group_instances } else { layout::GROUP_INSTANCES },
        &mut |g| {
            parts.push(g);
            Ok(())
        },
        &mut progress,
    )?;
    let mut summaries = Vec::with_capacity(n);
    let mut durations_s = Vec::with_capacity(n);
    let mut by_instance: Vec<(usize, TrajectorySummary, f64)> = parts
        .into_iter()
        .flat_map(|g| {
            let first = g.positions.start;
            g.summaries.into_iter().zip(g.durations_s).enumerate().map(move |(k, (s, d))| (first + k, s, d))
        })
        .map(|(k, s, d)| (plan.instance_at(k), s, d))
        .collect();
    by_instance.sort_unstable_by_key(|e| e.0);
    for (_, s, d) in by_instance {
        summaries.push(s);
        durations_s.push(d);
    }
    Ok(totals.into_run(plan, backend, Some(Held { summaries, durations_s })))
}
