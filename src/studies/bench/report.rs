//! What `bench` measured, as `bench.json` (serde) and `bench.md` (`BenchReport::markdown`):
//! the types the measuring fills in, and the report drawn from them, apart from the
//! measuring so that it can be tested on numbers of its own.

use serde::Serialize;

use super::options::BenchOptions;
use super::probe::ProbeRow;

/// GPU rates at one instance count.
#[derive(Debug, Clone, Serialize)]
pub struct GpuRow {
    pub instances: usize,
    /// The fastest kernel run's kernel time (timestamp queries where the adapter has them).
    pub kernel_s: f64,
    /// The fastest end-to-end run (without timestamp queries, as a sweep runs).
    pub end_to_end_s: f64,
    pub gpu_instance_steps_per_s: f64,
    pub end_to_end_instance_steps_per_s: f64,
    /// How many pairs of runs the row is the best (and the median ratio) of: `repeats`, or
    /// more for a short case. A pair is one run timing the kernel (timestamp queries) and
    /// one end to end as a sweep runs (without them), one right after the other.
    pub runs: u32,
    /// The median over the pairs of the kernel run's own wall time over its own kernel time:
    /// one run, so no drift of the machine between two runs (a shared machine's runs differ
    /// by 10-20 % from minute to minute), but the timestamp queries' own cost in it; so an
    /// upper bound for a sweep, which runs without them.
    pub end_to_end_over_kernel: f64,
    /// The median over the pairs of the end-to-end run's wall time (without timestamp
    /// queries, as a sweep runs) over the kernel run's kernel time: free of the instrument,
    /// but two runs, so the machine's drift between them shows in it where runs are long.
    pub end_to_end_over_kernel_paired: f64,
    pub kernel_flop_per_s: f64,
    /// Where the kernel run's host time beyond its kernel went, medians over the pairs (one
    /// run, so the phases add up exactly; see `EnsembleTiming`): before the first
    /// submission...
    pub host_setup_s: f64,
    /// ...between the first submission and the mapped results, less the kernel's own time
    /// (submitting, the driver's latency, the timestamp queries, mapping)...
    pub host_wait_beyond_kernel_s: f64,
    /// ...decoding and classifying...
    pub host_decode_s: f64,
    /// ...and the rest (the timestamps' read-back, the error scope, releasing the batch).
    pub host_finish_s: f64,
    /// The end-to-end run's wait from its first submission to its mapped results, less the
    /// pair's kernel time: the wait without the timestamp queries (two runs, so the
    /// machine's drift between them shows in it where runs are long).
    pub host_wait_beyond_kernel_untimed_s: f64,
}

/// One case (aero order and hinge).
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    pub case: String,
    pub kernel_flop_per_step: f64,
    pub gpu: Vec<GpuRow>,
    pub cpu_single_instance_steps_per_s: f64,
    pub cpu_rayon_instance_steps_per_s: f64,
    /// The CPU engine (`engine::CpuMirrorEngine`: the vector kernel) on
    /// all cores, the fastest of `repeats` runs (see `cpu_engine_rates`).
    pub cpu_engine_instance_steps_per_s: f64,
    /// Its fast-math variant (`engine::CpuFusedEngine`, `backend = "cpu-fast"`), timed in
    /// the same runs, alternating with it; None where this CPU has no fused step.
    pub cpu_engine_fused_instance_steps_per_s: Option<f64>,
    pub reference_instance_steps_per_s: f64,
    /// At the largest instance count.
    pub gpu_over_cpu_single: f64,
    pub gpu_over_cpu_rayon: f64,
    pub gpu_over_reference: f64,
    pub kernel_fraction_of_fma_peak: f64,
}

/// The whole benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub adapter: String,
    pub driver: String,
    pub cpu_threads: usize,
    /// The CPU engine's vector path (`engine::VectorPath::chosen`: "AVX-512", "AVX2 + FMA", ...).
    pub cpu_vector_path: String,
    pub kernel_time_from_timestamps: bool,
    /// Instance states and results mapped directly (unified memory) instead of staged.
    pub direct_mapping: bool,
    pub options: BenchOptions,
    /// The FMA probe's ceiling: the best of its entry points over the bench's spells.
    pub fma_probe_flop_per_s: f64,
    /// The chains per invocation of the entry point that set the ceiling.
    pub fma_probe_chains: u32,
    pub fma_probe: Vec<ProbeRow>,
    // The first-order free-play case, flat, for scripts:
    pub gpu_instance_steps_per_s: f64,
    pub cpu_single_instance_steps_per_s: f64,
    pub cpu_rayon_instance_steps_per_s: f64,
    pub cpu_engine_instance_steps_per_s: f64,
    pub cpu_engine_fused_instance_steps_per_s: Option<f64>,
    pub kernel_flop_per_step: f64,
    pub kernel_fraction_of_fma_peak: f64,
    /// Third-order over first-order kernel time per step: the fastest third-order run of
    /// `third_order_cost_ratio_pairs_s` over the fastest first-order one (see
    /// `cost_ratio_pairs`).
    pub third_order_cost_ratio: f64,
    /// Kernel seconds of each interleaved pair (first order, third order), in the order
    /// they ran.
    pub third_order_cost_ratio_pairs_s: Vec<[f64; 2]>,
    /// The instance count `third_order_cost_ratio` (and `lyapunov_cost_ratio`) was measured at.
    pub third_order_cost_ratio_instances: usize,
    /// The first-order kernel with the Lyapunov shadow (`lyapunov = true`) over the plain
    /// one, per step, measured as `third_order_cost_ratio`...
    pub lyapunov_cost_ratio: f64,
    /// ...from these pairs (plain, with the shadow).
    pub lyapunov_cost_ratio_pairs_s: Vec<[f64; 2]>,
    /// The workgroup size the cases ran with (see `workgroup_source`).
    pub workgroup_size: u32,
    /// The first-order kernel at each candidate workgroup size the adapter allows.
    pub workgroup_scan: Vec<WorkgroupRow>,
    /// Where `workgroup_size` came from (environment, an earlier bench's record, default).
    pub workgroup_source: String,
    /// The fastest of the scan, recorded for this adapter in `tuning_file`.
    pub best_workgroup_size: u32,
    /// The tuning file the scan was recorded in (none when disabled or homeless).
    pub tuning_file: Option<String>,
    /// Why the scan could not be recorded in the tuning file (the measurements stand).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tuning_error: Option<String>,
    pub cases: Vec<CaseResult>,
}

/// The first-order kernel rate at one workgroup size.
#[derive(Debug, Clone, Serialize)]
pub struct WorkgroupRow {
    pub workgroup_size: u32,
    pub instances: usize,
    pub steps: u64,
    pub gpu_instance_steps_per_s: f64,
}

/// A fused rate in words ("none" where this CPU has no fused step).
pub(super) fn fused_rate(rate: Option<f64>) -> String {
    rate.map_or("none".into(), |r| format!("{r:.3e}"))
}

impl BenchReport {
    /// The markdown table of the report.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "Device: {} (driver {}), {} CPU threads (vector path {}); FMA probe {:.3e} FLOP/s ({}); kernel time from {}; end to end timed on runs without timestamp queries, as a sweep runs, each paired with a kernel run; states and results {}.\n\n",
            self.adapter,
            self.driver,
            self.cpu_threads,
            self.cpu_vector_path,
            self.fma_probe_flop_per_s,
            self.fma_probe.iter().map(|r| format!("{} chains {:.3e}", r.chains, r.flop_per_s)).collect::<Vec<_>>().join(", "),
            if self.kernel_time_from_timestamps { "timestamp queries" } else { "submit/wait wall time" },
            if self.direct_mapping { "mapped directly (unified memory)" } else { "through staging copies" }
        );
        s += "| case | instances | pairs of runs | GPU kernel (inst-steps/s) | GPU end to end | end-to-end / kernel (one run) | same, without timestamps (paired runs) | kernel FLOP/s | fraction of FMA peak |\n|---|---|---|---|---|---|---|---|---|\n";
        for c in &self.cases {
            for r in &c.gpu {
                s += &format!(
                    "| {} | {} | {} | {:.3e} | {:.3e} | {:.3} | {:.3} | {:.3e} | {:.3} |\n",
                    c.case,
                    r.instances,
                    r.runs,
                    r.gpu_instance_steps_per_s,
                    r.end_to_end_instance_steps_per_s,
                    r.end_to_end_over_kernel,
                    r.end_to_end_over_kernel_paired,
                    r.kernel_flop_per_s,
                    r.kernel_flop_per_s / self.fma_probe_flop_per_s
                );
            }
        }
        s += "\nHost time of the kernel run beyond its kernel (medians over the pairs, ms): before the first submission, between it and the mapped results less the kernel (with the timestamp queries), decoding and classifying, the rest; and the end-to-end run's wait less the pair's kernel (without them).\n\n| case | instances | setup | wait beyond the kernel | decode | rest | wait, without timestamps |\n|---|---|---|---|---|---|---|\n";
        for c in &self.cases {
            for r in &c.gpu {
                s += &format!(
                    "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
                    c.case,
                    r.instances,
                    1e3 * r.host_setup_s,
                    1e3 * r.host_wait_beyond_kernel_s,
                    1e3 * r.host_decode_s,
                    1e3 * r.host_finish_s,
                    1e3 * r.host_wait_beyond_kernel_untimed_s
                );
            }
        }
        s += "\n| case | CPU mirror 1 thread | CPU mirror all cores | CPU engine all cores | CPU engine, fused | f64 reference | GPU / CPU 1 thread | GPU / CPU all cores | GPU / reference |\n|---|---|---|---|---|---|---|---|---|\n";
        for c in &self.cases {
            s += &format!(
                "| {} | {:.3e} | {:.3e} | {:.3e} | {} | {:.3e} | {:.1} | {:.1} | {:.1} |\n",
                c.case,
                c.cpu_single_instance_steps_per_s,
                c.cpu_rayon_instance_steps_per_s,
                c.cpu_engine_instance_steps_per_s,
                fused_rate(c.cpu_engine_fused_instance_steps_per_s),
                c.reference_instance_steps_per_s,
                c.gpu_over_cpu_single,
                c.gpu_over_cpu_rayon,
                c.gpu_over_reference
            );
        }
        s += &format!(
            "\nThird-order aero costs {:.2}x first-order per step (kernel time; the fastest of {} interleaved runs of each, at {} instances; the pairs' own ratios {:.2}-{:.2}).\n",
            self.third_order_cost_ratio,
            self.third_order_cost_ratio_pairs_s.len(),
            self.third_order_cost_ratio_instances,
            self.third_order_cost_ratio_pairs_s.iter().map(|p| p[1] / p[0]).fold(f64::INFINITY, f64::min),
            self.third_order_cost_ratio_pairs_s.iter().map(|p| p[1] / p[0]).fold(f64::NEG_INFINITY, f64::max),
        );
        s += &format!(
            "\nThe Lyapunov exponent (`lyapunov = true`) costs {:.2}x the plain first-order kernel per step (measured alike; the pairs' own ratios {:.2}-{:.2}).\n",
            self.lyapunov_cost_ratio,
            self.lyapunov_cost_ratio_pairs_s.iter().map(|p| p[1] / p[0]).fold(f64::INFINITY, f64::min),
            self.lyapunov_cost_ratio_pairs_s.iter().map(|p| p[1] / p[0]).fold(f64::NEG_INFINITY, f64::max),
        );
        s += &format!("\nWorkgroup size (first-order kernel; the cases above ran with {}, {}):\n\n| workgroup size | instances x steps | GPU kernel (inst-steps/s) |\n|---|---|---|\n", self.workgroup_size, self.workgroup_source);
        for r in &self.workgroup_scan {
            s += &format!(
                "| {} | {} x {} | {:.3e} |\n",
                r.workgroup_size, r.instances, r.steps, r.gpu_instance_steps_per_s
            );
        }
        s += &match &self.tuning_file {
            Some(f) => format!(
                "\nFastest here: {}; recorded for this adapter in {f}, which later runs on it use (WINGSWEEP_WORKGROUP_SIZE={} sets it by hand).\n",
                self.best_workgroup_size, self.best_workgroup_size
            ),
            None => {
                format!("\nFastest here: {} (no tuning file; set WINGSWEEP_WORKGROUP_SIZE={} to use it).\n", self.best_workgroup_size, self.best_workgroup_size)
            }
        };
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gpu_row(instances: usize, rate: f64) -> GpuRow {
        GpuRow {
            instances,
            kernel_s: 0.5,
            end_to_end_s: 0.6,
            gpu_instance_steps_per_s: rate,
            end_to_end_instance_steps_per_s: rate / 1.2,
            runs: 3,
            end_to_end_over_kernel: 1.25,
            end_to_end_over_kernel_paired: 1.2,
            kernel_flop_per_s: 2.5e10,
            host_setup_s: 1e-3,
            host_wait_beyond_kernel_s: 2e-3,
            host_decode_s: 3e-3,
            host_finish_s: 4e-4,
            host_wait_beyond_kernel_untimed_s: 5e-3,
        }
    }

    fn case(name: &str, fused: Option<f64>) -> CaseResult {
        CaseResult {
            case: name.into(),
            kernel_flop_per_step: 258.0,
            gpu: vec![gpu_row(1000, 1.5e8), gpu_row(10_000, 2.0e8)],
            cpu_single_instance_steps_per_s: 2.0e7,
            cpu_rayon_instance_steps_per_s: 4.0e7,
            cpu_engine_instance_steps_per_s: 3.5e8,
            cpu_engine_fused_instance_steps_per_s: fused,
            reference_instance_steps_per_s: 1.0e6,
            gpu_over_cpu_single: 10.0,
            gpu_over_cpu_rayon: 5.0,
            gpu_over_reference: 200.0,
            kernel_fraction_of_fma_peak: 0.5,
        }
    }

    fn report(tuning_file: Option<String>) -> BenchReport {
        BenchReport {
            adapter: "test adapter".into(),
            driver: "test driver".into(),
            cpu_threads: 2,
            cpu_vector_path: "AVX2 + FMA".into(),
            kernel_time_from_timestamps: true,
            direct_mapping: false,
            options: BenchOptions::default(),
            fma_probe_flop_per_s: 5.0e10,
            fma_probe_chains: 8,
            fma_probe: vec![ProbeRow { chains: 8, flop_per_s: 5.0e10, runs: 4, iterations: 64 }],
            gpu_instance_steps_per_s: 2.0e8,
            cpu_single_instance_steps_per_s: 2.0e7,
            cpu_rayon_instance_steps_per_s: 4.0e7,
            cpu_engine_instance_steps_per_s: 3.5e8,
            cpu_engine_fused_instance_steps_per_s: Some(5.0e8),
            kernel_flop_per_step: 258.0,
            kernel_fraction_of_fma_peak: 0.5,
            third_order_cost_ratio: 2.2,
            third_order_cost_ratio_pairs_s: vec![[1.0, 2.0], [1.0, 2.5], [2.0, 4.4]],
            third_order_cost_ratio_instances: 10_000,
            lyapunov_cost_ratio: 2.4,
            lyapunov_cost_ratio_pairs_s: vec![[1.0, 2.4], [1.0, 3.0]],
            workgroup_size: 64,
            workgroup_scan: vec![
                WorkgroupRow { workgroup_size: 32, instances: 10_000, steps: 1000, gpu_instance_steps_per_s: 1.9e8 },
                WorkgroupRow { workgroup_size: 64, instances: 10_000, steps: 1000, gpu_instance_steps_per_s: 2.1e8 },
            ],
            workgroup_source: "default".into(),
            best_workgroup_size: 64,
            tuning_file,
            tuning_error: None,
            cases: vec![case("first order, free-play", Some(5.0e8)), case("third order, free-play", None)],
        }
    }

    #[test]
    fn the_markdown_states_every_measured_figure() {
        let md = report(Some("/tmp/tuning.json".into())).markdown();
        let has = |text: &str| assert!(md.contains(text), "bench.md lacks {text:?}:\n{md}");
        has("Device: test adapter (driver test driver), 2 CPU threads (vector path AVX2 + FMA)");
        has("FMA probe 5.000e10 FLOP/s (8 chains 5.000e10); kernel time from timestamp queries");
        has("states and results through staging copies");
        // One GPU row per case and instance count, its FLOP rate as a fraction of the probe's.
        has("| first order, free-play | 1000 | 3 | 1.500e8 | 1.250e8 | 1.250 | 1.200 | 2.500e10 | 0.500 |");
        has("| third order, free-play | 10000 | 3 | 2.000e8 |");
        // Host phases in milliseconds.
        has("| first order, free-play | 1000 | 1.000 | 2.000 | 3.000 | 0.400 | 5.000 |");
        // The CPU rows; a CPU without the fused step says "none".
        has("| first order, free-play | 2.000e7 | 4.000e7 | 3.500e8 | 5.000e8 | 1.000e6 | 10.0 | 5.0 | 200.0 |");
        has("| third order, free-play | 2.000e7 | 4.000e7 | 3.500e8 | none | 1.000e6 |");
        // The cost ratios with the range of the pairs' own ratios.
        has("Third-order aero costs 2.20x first-order per step (kernel time; the fastest of 3 interleaved runs of each, at 10000 instances; the pairs' own ratios 2.00-2.50)");
        has("costs 2.40x the plain first-order kernel per step (measured alike; the pairs' own ratios 2.40-3.00)");
        has("the cases above ran with 64, default");
        has("| 32 | 10000 x 1000 | 1.900e8 |");
        has("Fastest here: 64; recorded for this adapter in /tmp/tuning.json");
        let untuned = report(None).markdown();
        assert!(untuned.contains("Fastest here: 64 (no tuning file; set WINGSWEEP_WORKGROUP_SIZE=64 to use it)"));
    }

    #[test]
    fn the_json_keeps_a_missing_fused_rate_as_null_and_leaves_out_a_missing_tuning_error() {
        let json = serde_json::to_value(report(None)).unwrap();
        assert_eq!(json["cases"][1]["cpu_engine_fused_instance_steps_per_s"], serde_json::Value::Null);
        assert_eq!(json["cpu_engine_fused_instance_steps_per_s"], 5.0e8);
        assert!(json.get("tuning_error").is_none());
        assert_eq!(json["tuning_file"], serde_json::Value::Null);
        let mut failed = report(None);
        failed.tuning_error = Some("read-only home".into());
        assert_eq!(serde_json::to_value(failed).unwrap()["tuning_error"], "read-only home");
        assert_eq!(json["third_order_cost_ratio_pairs_s"][2][1], 4.4);
    }
}
