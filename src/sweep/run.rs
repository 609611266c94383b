//! A finished sweep run: the engine it ran on (`BackendUsed`) and what it keeps
//! (`SweepRun`): every class, the figures' cells, the density, the traces and the timing.

use serde::Serialize;

use super::{cells, settle, InstanceMeta, SweepPlan};
use crate::analysis::{Class, ReducerOptions, TrajectorySummary};
use crate::engine::lanes::{VectorPath, CPU_PATH_VAR};
use crate::engine::{Arithmetic, EnsembleTiming, TraceSample};
use crate::gpu::AdapterSummary;

/// Which engine ran.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum BackendUsed {
    Gpu {
        adapter: AdapterSummary,
        workgroup_size: u32,
        workgroup_source: crate::gpu::tuning::WorkgroupSource,
        /// Why this engine (`backend::choose`).
        reason: String,
    },
    Cpu {
        threads: usize,
        fallback_reason: Option<String>,
        reason: String,
        /// How the vector blocks' step rounds: "exact" (the scalar mirror to the bit), or
        /// "fused (AVX-512)" or "fused (AVX2)" for `cpu-fast` (`engine::lanes::Arithmetic`).
        #[serde(default = "exact_arithmetic")]
        arithmetic: String,
        /// The vector path the blocks ran on ("AVX-512", "AVX2 + FMA", "AVX", "baseline":
        /// `engine::lanes::VectorPath`); empty in a record from before it was kept.
        #[serde(default)]
        vector_path: String,
    },
}

/// What a CPU run recorded before `arithmetic` existed ran.
fn exact_arithmetic() -> String {
    "exact".into()
}

/// How the CPU engine with `arithmetic` rounds on `path`, in words.
pub fn arithmetic_used(arithmetic: Arithmetic, path: VectorPath) -> String {
    match (arithmetic, path.fused_set()) {
        (Arithmetic::Exact, _) => exact_arithmetic(),
        (Arithmetic::Fused, Some(set)) => format!("fused ({})", set.name()),
        (Arithmetic::Fused, None) if path == VectorPath::detected() => {
            "exact (cpu-fast asked, but this CPU has neither AVX-512 nor AVX2 with FMA)".into()
        }
        (Arithmetic::Fused, None) => format!("exact (cpu-fast asked, but {CPU_PATH_VAR} = {})", path.key()),
    }
}

impl BackendUsed {
    /// The device in words: the adapter's name, or "CPU engine (N threads)".
    pub fn device(&self) -> String {
        match self {
            BackendUsed::Gpu { adapter, .. } => adapter.name.clone(),
            BackendUsed::Cpu { threads, .. } => format!("CPU engine ({threads} threads)"),
        }
    }
}

/// A finished sweep.
#[derive(Debug, Clone)]
pub struct SweepRun {
    pub plan: SweepPlan,
    /// Every instance's class, in instance order (one byte an instance).
    pub classes: Vec<Class>,
    /// Every instance's summary and duration, where the run kept them (`execute`); None
    /// where they went into a store as the run went (`crate::store::stream::run`).
    pub held: Option<Held>,
    /// What the figures draw, gathered as the run went.
    pub cells: cells::Cells,
    pub density: Option<Vec<u32>>,
    pub traces: Vec<Vec<TraceSample>>,
    pub timing: EnsembleTiming,
    pub backend: BackendUsed,
    /// The settling passes, when `[sweep.settle]` asked for any.
    pub settle: Option<settle::SettleReport>,
}

/// Every instance's summary and the simulated time at the end of its last window (s).
#[derive(Debug, Clone)]
pub struct Held {
    pub summaries: Vec<TrajectorySummary>,
    pub durations_s: Vec<f64>,
}

/// LCO onset (lowest LCO speed) and end (highest LCO speed) for one beta0 row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LcoRange {
    pub beta0_rad: f64,
    /// The grid point over the further axes (`SweepPlan::axes`).
    pub point: usize,
    pub onset_m_s: Option<f64>,
    pub end_m_s: Option<f64>,
    /// Speeds above the onset that decay again (pockets of decay).
    pub decay_pockets: usize,
}

impl SweepRun {
    /// Each held instance's place and summary, in instance order (none when the run was
    /// streamed: `held`).
    pub fn held_summaries(&self) -> impl Iterator<Item = (InstanceMeta, &TrajectorySummary)> + '_ {
        let summaries = self.held.as_ref().map_or(&[][..], |h| &h.summaries[..]);
        summaries.iter().enumerate().map(|(i, s)| (self.plan.meta(i), s))
    }

    /// How many instances fall in each class, in `Class::ALL`'s order.
    pub fn class_counts(&self) -> Vec<(crate::analysis::Class, usize)> {
        let mut counts = [0usize; Class::ALL.len()];
        for c in &self.classes {
            counts[*c as usize] += 1;
        }
        let count = |c: Class| counts[c as usize];
        crate::analysis::Class::ALL.iter().map(|&c| (c, count(c))).collect()
    }

    /// The class counts as one phrase: "12 decay, 0 lco, ...".
    pub fn census(&self) -> String {
        self.class_counts().iter().map(|(c, n)| format!("{n} {}", c.as_str())).collect::<Vec<_>>().join(", ")
    }

    /// The reduction that gives the last window of an instance that ran `duration_s` in
    /// all, from its start: the first pass's, with the transient lengthened by the settling
    /// passes it ran.
    pub fn reducer_after(&self, duration_s: f64) -> ReducerOptions {
        self.plan.reducer_after(duration_s)
    }

    /// LCO onset and end per beta0 (and point of the further axes).
    pub fn lco_ranges(&self) -> Vec<LcoRange> {
        let p = &self.plan;
        let mut out = Vec::new();
        let (ns, nb) = (p.speeds_m_s.len(), p.beta0_rad.len());
        for pi in 0..p.axes.point_count() {
            for (bi, &b) in p.beta0_rad.iter().enumerate() {
                // Instances run (point, speed, beta0): this row's are nb apart.
                let classes: Vec<(f64, crate::analysis::Class)> =
                    (0..ns).map(|si| (p.speeds_m_s[si], self.classes[(pi * ns + si) * nb + bi])).collect();
                let lco: Vec<f64> =
                    classes.iter().filter(|c| c.1 == crate::analysis::Class::Lco).map(|c| c.0).collect();
                let onset = lco.first().copied();
                let end = lco.last().copied();
                let pockets = match (onset, end) {
                    (Some(a), Some(z)) => {
                        classes.iter().filter(|c| c.0 > a && c.0 < z && c.1 == crate::analysis::Class::Decay).count()
                    }
                    _ => 0,
                };
                out.push(LcoRange { beta0_rad: b, point: pi, onset_m_s: onset, end_m_s: end, decay_pockets: pockets });
            }
        }
        out
    }
}
