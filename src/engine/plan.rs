//! The batch planner, pure and shared by the engines: every instance checked, grouped by the
//! kernel variant it needs (in their order within a group), and each group cut into
//! batches of at most the engine's batch size.

use crate::error::{Error, Result};
use crate::model::rhs::{AeroOrder, HingeLawKind, RhsCoefficients};

use super::EnsembleSpec;

/// What a pipeline is specialised for: the values of the override constants of
/// `shaders/ensemble.wgsl`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct KernelVariant {
    /// `HINGE_KIND`: the hinge law (its `code()` is the constant's value).
    pub hinge_kind: HingeLawKind,
    /// `AERO_ORDER`: the piston theory's order.
    pub aero_order: AeroOrder,
    /// `TRACES`: the batch holds traced instances.
    pub traces: bool,
    /// `DENSITY`: the run accumulates the bifurcation density.
    pub density: bool,
    /// `LYAPUNOV`: the run measures the largest Lyapunov exponent (a shadow per instance).
    pub lyapunov: bool,
}

impl KernelVariant {
    /// The variant an instance of coefficient block `c` needs.
    pub fn for_block(c: &RhsCoefficients<f64>, traced: bool, density: bool, lyapunov: bool) -> Self {
        KernelVariant { hinge_kind: c.hinge.kind, aero_order: c.aero_order, traces: traced, density, lyapunov }
    }
}

/// The most RK4 steps an instance may take (the engines count them in 32 bits).
pub const MAX_STEPS: u64 = u32::MAX as u64 - 1;

/// `steps` RK4 steps of `dt_s` within the engine's limit (`MAX_STEPS`), the one step limit: `sweep::spec` checks
/// a sweep's run and settling passes by it before any work, and a batch plan again.
pub fn check_steps(key: &str, steps: u64, dt_s: f64) -> Result<()> {
    if steps <= MAX_STEPS {
        return Ok(());
    }
    Err(Error::invalid(
        key,
        format!(
            "{steps} steps of dt_s = {dt_s} s per instance exceed the engine's {MAX_STEPS} (it counts them in 32 bits); use a shorter run or a larger dt_s"
        ),
    ))
}

/// A run cut into batches: the instances of each kernel variant, in their order, and the
/// traced instances. One pass over the instances builds it (a million take milliseconds).
#[derive(Debug, Clone, PartialEq)]
pub struct BatchPlan {
    /// Each variant's instances (indices into the spec's), in their order.
    pub groups: Vec<(KernelVariant, Vec<usize>)>,
    /// The traced instances: (trace slot, initial state).
    pub traced: Vec<(u32, [f64; 6])>,
    /// The most instances in one batch.
    pub batch_size: usize,
}

impl BatchPlan {
    /// Checks the spec and plans it for an engine whose batches hold at most `engine_batch`
    /// instances.
    pub fn new(spec: &EnsembleSpec<'_>, engine_batch: usize) -> Result<Self> {
        check_steps("sweep.duration_s", spec.reducer.total_steps(), spec.reducer.dt_s)?;
        if spec.coefficients.is_empty() || spec.instances.is_empty() {
            return Err(Error::invalid("sweep", "nothing to run: no instances"));
        }
        let batch_size = engine_batch.max(1);
        let block_variants: Vec<[KernelVariant; 2]> = spec
            .coefficients
            .iter()
            .map(|c| {
                [false, true].map(|traced| {
                    KernelVariant::for_block(c, traced, spec.density.is_some(), spec.reducer.lyapunov.is_some())
                })
            })
            .collect();
        let mut groups: Vec<(KernelVariant, Vec<usize>)> = Vec::new();
        let mut traced = Vec::new();
        for (i, inst) in spec.instances.iter().enumerate() {
            let Some(variants) = block_variants.get(inst.coefficient_index as usize) else {
                return Err(Error::invalid(
                    "sweep",
                    format!(
                        "instance refers to coefficient block {} of {}",
                        inst.coefficient_index,
                        spec.coefficients.len()
                    ),
                ));
            };
            if let Some(slot) = inst.trace_slot {
                traced.push((slot, inst.x0));
            }
            let v = variants[usize::from(inst.trace_slot.is_some())];
            if let Some(g) = groups.last_mut().filter(|g| g.0 == v) {
                g.1.push(i);
                continue;
            }
            match groups.iter_mut().find(|g| g.0 == v) {
                Some(g) => g.1.push(i),
                None => {
                    // Reserved, not touched: most runs have one group that takes them all.
                    let mut idx = Vec::with_capacity(spec.instances.len());
                    idx.push(i);
                    groups.push((v, idx));
                }
            }
        }
        Ok(BatchPlan { groups, traced, batch_size })
    }

    /// The batches: each variant's instances in chunks of at most `batch_size`.
    pub fn batches(&self) -> impl Iterator<Item = (KernelVariant, &[usize])> + '_ {
        self.groups.iter().flat_map(move |(v, idx)| idx.chunks(self.batch_size).map(move |c| (*v, c)))
    }

    /// With one group the batches come in the instances' order (no reordering after).
    pub fn in_order(&self) -> bool {
        self.groups.len() == 1
    }

    /// Trace slots in use: one more than the largest.
    pub fn trace_slots(&self) -> u32 {
        self.traced.iter().map(|t| t.0 + 1).max().unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::ReducerOptions;
    use crate::config::{FreeplayLaw, HingeConfig, WingConfig};
    use crate::engine::EnsembleInstance;
    use crate::model::Model;

    fn block(hinge: Option<HingeConfig>) -> RhsCoefficients<f64> {
        let mut c = WingConfig::default();
        if let Some(h) = hinge {
            c.hinge = h;
        }
        RhsCoefficients::from_model(&Model::from_config(&c.spec().unwrap()), 2000.0).unwrap()
    }

    fn spec<'a>(blocks: &'a [RhsCoefficients<f64>], instances: &'a [EnsembleInstance]) -> EnsembleSpec<'a> {
        EnsembleSpec {
            coefficients: blocks,
            instances,
            reducer: ReducerOptions::from_durations(1e-4, 0.01, 0.01, 4),
            density: None,
            trace_every: 1,
            keep_raw: false,
        }
    }

    fn at(block: u32, traced: Option<u32>) -> EnsembleInstance {
        EnsembleInstance {
            coefficient_index: block,
            x0: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
            density_row: 0,
            trace_slot: traced,
        }
    }

    #[test]
    fn instances_are_grouped_by_variant_in_their_order_and_traced_ones_apart() {
        let blocks = [block(None), block(Some(crate::zoo::paper_freeplay(FreeplayLaw::Standard)))];
        let instances = [at(0, None), at(1, None), at(0, Some(1)), at(0, None), at(1, None), at(0, Some(0))];
        let plan = BatchPlan::new(&spec(&blocks, &instances), 2).unwrap();
        let groups: Vec<&[usize]> = plan.groups.iter().map(|g| g.1.as_slice()).collect();
        assert_eq!(groups, [&[0, 3][..], &[1, 4], &[2, 5]]);
        assert!(!plan.groups[0].0.traces && plan.groups[2].0.traces);
        assert_ne!(plan.groups[0].0.hinge_kind, plan.groups[1].0.hinge_kind);
        assert_eq!(plan.traced.iter().map(|t| t.0).collect::<Vec<_>>(), [1, 0]);
        assert_eq!(plan.trace_slots(), 2);
        assert!(!plan.in_order());
        // Every instance is in exactly one batch, none larger than the batch size.
        let mut seen: Vec<usize> = plan.batches().flat_map(|(_, b)| b.to_vec()).collect();
        assert!(plan.batches().all(|(_, b)| b.len() <= 2));
        seen.sort_unstable();
        assert_eq!(seen, (0..instances.len()).collect::<Vec<_>>());
    }

    #[test]
    fn one_variant_is_one_group_in_order_cut_into_batches_of_the_engine_s_size() {
        let blocks = [block(None)];
        let instances: Vec<EnsembleInstance> = (0..10).map(|_| at(0, None)).collect();
        let plan = BatchPlan::new(&spec(&blocks, &instances), 4).unwrap();
        assert!(plan.in_order());
        assert_eq!(plan.batches().map(|(_, b)| b.len()).collect::<Vec<_>>(), [4, 4, 2]);
        assert_eq!(plan.trace_slots(), 0);
    }

    #[test]
    fn a_bad_block_index_an_empty_run_and_too_many_steps_are_refused_before_any_work() {
        let blocks = [block(None)];
        let bad = [at(3, None)];
        assert!(BatchPlan::new(&spec(&blocks, &bad), 8).unwrap_err().to_string().contains("coefficient block 3 of 1"));
        assert!(BatchPlan::new(&spec(&blocks, &[]), 8).unwrap_err().to_string().contains("no instances"));
        let one = [at(0, None)];
        let mut s = spec(&blocks, &one);
        s.reducer = ReducerOptions::from_durations(1e-4, 0.0, 5e5, 4);
        assert!(BatchPlan::new(&s, 8).unwrap_err().to_string().contains("sweep.duration_s"));
    }
}
