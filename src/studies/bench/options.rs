//! What `bench` measures: its options, checked, and how often a measurement repeats.

use serde::Serialize;

use crate::engine::plan::MAX_STEPS;
use crate::error::{Error, Result};

/// The most runs one measurement takes: a short GPU case repeats until it has run long
/// enough, and a probe spell until it has run its time, at most this often.
pub const MAX_REPEATS: u32 = 50;

/// What to measure.
#[derive(Debug, Clone, Serialize)]
pub struct BenchOptions {
    pub instance_counts: Vec<usize>,
    pub steps: u64,
    /// Instances timed on one CPU thread.
    pub cpu_single_instances: usize,
    /// Instances timed on all cores.
    pub cpu_rayon_instances: usize,
    /// Instances timed with the f64 reference.
    pub reference_instances: usize,
    pub dt_s: f64,
    /// Runs of each GPU measurement; the fastest is reported (short cases run more, see
    /// `SHORT_CASE_S`).
    pub repeats: u32,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            instance_counts: vec![1_000, 10_000, 100_000],
            steps: 2_000,
            cpu_single_instances: 32,
            cpu_rayon_instances: 1024,
            reference_instances: 4,
            dt_s: 1e-4,
            repeats: 3,
        }
    }
}

impl BenchOptions {
    /// The largest instance count asked for (an empty list is refused).
    pub fn largest_instances(&self) -> Result<usize> {
        self.instance_counts
            .iter()
            .copied()
            .max()
            .ok_or_else(|| Error::invalid("instances", "give one or more positive instance counts"))
    }

    /// Checks the counts before any work: steps within the engine's limit, and the largest
    /// instance count within the memory budget.
    pub fn validate(&self) -> Result<()> {
        if self.instance_counts.is_empty() || self.instance_counts.contains(&0) {
            return Err(Error::invalid("instances", "give one or more positive instance counts"));
        }
        if self.steps < 4 {
            return Err(Error::invalid("steps", format!("{} is fewer than 4", self.steps)));
        }
        if self.steps > MAX_STEPS {
            return Err(Error::invalid(
                "steps",
                format!("{} exceeds the engine's {MAX_STEPS} steps per instance", self.steps),
            ));
        }
        if self.repeats == 0 {
            return Err(Error::invalid("repeats", "must be at least 1"));
        }
        let largest = self.largest_instances()? as f64;
        if largest > crate::sweep::MAX_INSTANCES {
            return Err(Error::invalid(
                "instances",
                format!("{largest} exceeds the engine's limit of {}", crate::sweep::MAX_INSTANCES),
            ));
        }
        let config = crate::config::WingConfig::default();
        crate::budget::MemoryBudget::current()?.check(
            "bench",
            // `bench` runs each count in one engine run, not in groups.
            crate::sweep::HostBytes::of(&config, largest, 1.0, largest, false).total(),
            &format!("{} instances", crate::budget::human_count(largest)),
            "give smaller --instances",
        )
    }
}
