//! Which engine a sweep runs on. `gpu` and `cpu` are what they say. `auto` chooses by
//! measurement, not by kind:
//! - no adapter: the CPU engine (said loudly);
//! - a hardware adapter (discrete, integrated or virtual GPU): the GPU engine;
//! - a software adapter (lavapipe, which runs on the same cores as the CPU engine): the
//!   faster of the two by the rates recorded for this machine in the tuning file (`bench`
//!   records them; without a record, or with another thread count, a short calibration of
//!   both engines runs first, about a second on lavapipe, and is recorded).
//!
//! `summary.json` says which engine ran and why.

use std::time::Instant;

use crate::analysis::ReducerOptions;
use crate::config::{Backend, FreeplayLaw};
use crate::engine::Arithmetic;
use crate::engine::{CpuMirrorEngine, Engine, EnsembleInstance, EnsembleSpec};
use crate::error::Result;
use crate::gpu::ensemble::GpuEngine;
use crate::gpu::tuning::{self, BackendRates};
use crate::gpu::GpuContext;
use crate::model::rhs::RhsCoefficients;
use crate::model::Model;

/// The engine chosen, and why.
pub struct BackendChoice {
    /// The adapter to run on; `None`: the CPU engine.
    pub ctx: Option<GpuContext>,
    /// Why (for `summary.json`).
    pub reason: String,
    /// Set when `auto` found no adapter: the reason, for a loud warning.
    pub fallback: Option<String>,
    /// How the CPU engine's step rounds (`cpu-fast`: fused; else exact).
    pub arithmetic: Arithmetic,
}

impl BackendChoice {
    /// The CPU engine with `arithmetic`, for `reason`.
    fn cpu(reason: &str, arithmetic: Arithmetic) -> Self {
        BackendChoice { ctx: None, reason: reason.into(), fallback: None, arithmetic }
    }
}

/// Chooses the engine `backend` asks for (see the module).
pub fn choose(backend: Backend) -> Result<BackendChoice> {
    match backend {
        Backend::Cpu => Ok(BackendChoice::cpu("backend = cpu", Arithmetic::Exact)),
        Backend::CpuFast => Ok(BackendChoice::cpu("backend = cpu-fast", Arithmetic::Fused)),
        Backend::Gpu => Ok(BackendChoice {
            ctx: Some(GpuContext::new()?),
            reason: "backend = gpu".into(),
            fallback: None,
            arithmetic: Arithmetic::Exact,
        }),
        Backend::Auto => match GpuContext::new() {
            Err(e) => Ok(BackendChoice {
                ctx: None,
                reason: format!("auto: no GPU adapter ({e})"),
                fallback: Some(e.to_string()),
                arithmetic: Arithmetic::Exact,
            }),
            Ok(ctx) if ctx.summary.device_type != "Cpu" => Ok(BackendChoice {
                reason: format!("auto: a hardware adapter ({})", ctx.summary.device_type),
                ctx: Some(ctx),
                fallback: None,
                arithmetic: Arithmetic::Exact,
            }),
            Ok(ctx) => {
                let (rates, source) = rates_for(&ctx)?;
                let (gpu, reason) = decide(&rates, &source);
                Ok(BackendChoice { ctx: gpu.then_some(ctx), reason, fallback: None, arithmetic: Arithmetic::Exact })
            }
        },
    }
}

/// Whether the GPU engine is the faster by `rates`, and the sentence that says so.
pub fn decide(rates: &BackendRates, source: &str) -> (bool, String) {
    let (g, c) = (rates.gpu_instance_steps_per_s, rates.cpu_engine_instance_steps_per_s);
    let gpu = g >= c;
    let winner = if gpu { "the GPU engine" } else { "the CPU engine" };
    (
        gpu,
        format!(
            "auto: a software adapter, and {winner} is the faster here (the GPU engine {g:.3e}, the CPU engine {c:.3e} instance-steps/s on {} threads; {source})",
            rates.cpu_threads
        ),
    )
}

/// The recorded rates for this machine, or a fresh calibration (recorded where there is a
/// tuning file), and where they came from.
fn rates_for(ctx: &GpuContext) -> Result<(BackendRates, String)> {
    let threads = rayon::current_num_threads();
    let path = tuning::tuning_path();
    if let Some(p) = &path {
        match tuning::TuningFile::load(p) {
            Ok(f) => {
                if let Some(r) = f.backends.get(&tuning::adapter_key(&ctx.summary)).filter(|r| r.cpu_threads == threads)
                {
                    return Ok((r.clone(), format!("measured by {}, {}", r.measured_by, p.display())));
                }
            }
            Err(e) => log::warn!("ignoring the tuning file: {e}"),
        }
    }
    let rates = calibrate(ctx)?;
    let source = match &path {
        Some(p) => match tuning::record_backends(p, &ctx.summary, rates.clone()) {
            Ok(()) => format!("calibrated now, recorded in {}", p.display()),
            Err(e) => format!("calibrated now, not recorded: {e}"),
        },
        None => "calibrated now (no tuning file)".into(),
    };
    Ok((rates, source))
}

/// Instances and steps of the calibration (both engines, best of `CALIBRATION_RUNS`).
pub const CALIBRATION_INSTANCES: usize = 16_384;
pub const CALIBRATION_STEPS: u64 = 400;
const CALIBRATION_RUNS: usize = 2;

/// The short calibration: the default sweep's wing (spike 1 heating, standard free-play,
/// first-order aero) over four speeds, both engines through the `Engine` trait, whole runs.
/// The GPU runs once before it is timed (lavapipe compiles its pipeline on first use).
pub fn calibrate(ctx: &GpuContext) -> Result<BackendRates> {
    let model = Model::from_config(&crate::zoo::spike1_freeplay_wing(FreeplayLaw::Standard).spec()?);
    let blocks: Vec<RhsCoefficients<f64>> = [1850.0, 1900.0, 1950.0, 2000.0]
        .iter()
        .map(|&u| RhsCoefficients::from_model(&model, u))
        .collect::<Result<_>>()?;
    let instances: Vec<EnsembleInstance> = (0..CALIBRATION_INSTANCES)
        .map(|i| EnsembleInstance {
            coefficient_index: (i % blocks.len()) as u32,
            x0: [0.0, 0.0, 0.001 + 1e-6 * i as f64, 0.0, 0.0, 0.0],
            density_row: 0,
            trace_slot: None,
        })
        .collect();
    let half_s = CALIBRATION_STEPS as f64 * 1e-4 / 2.0;
    let spec = EnsembleSpec::plain(&blocks, &instances, ReducerOptions::from_durations(1e-4, half_s, half_s, 16));
    let gpu = GpuEngine::new(ctx)?;
    gpu.run(&spec, &mut |_, _| {})?;
    let work = CALIBRATION_INSTANCES as f64 * spec.reducer.total_steps() as f64;
    let best = |engine: &dyn Engine| -> Result<f64> {
        let mut best = f64::INFINITY;
        for _ in 0..CALIBRATION_RUNS {
            let t = Instant::now();
            engine.run(&spec, &mut |_, _| {})?;
            best = best.min(t.elapsed().as_secs_f64());
        }
        Ok(work / best)
    };
    Ok(BackendRates {
        gpu_instance_steps_per_s: best(&gpu)?,
        cpu_engine_instance_steps_per_s: best(&CpuMirrorEngine)?,
        cpu_threads: rayon::current_num_threads(),
        measured_by: "a sweep's calibration".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rates(g: f64, c: f64) -> BackendRates {
        BackendRates {
            gpu_instance_steps_per_s: g,
            cpu_engine_instance_steps_per_s: c,
            cpu_threads: 2,
            measured_by: "bench".into(),
        }
    }

    #[test]
    fn cpu_fast_is_the_cpu_engine_with_the_fused_step() {
        let c = choose(Backend::CpuFast).unwrap();
        assert!(c.ctx.is_none() && c.fallback.is_none(), "{}", c.reason);
        assert_eq!((c.arithmetic, c.reason.as_str()), (Arithmetic::Fused, "backend = cpu-fast"));
        assert_eq!(choose(Backend::Cpu).unwrap().arithmetic, Arithmetic::Exact);
        // Both spellings, in a config and on the command line.
        for name in ["cpu_fast", "cpu-fast"] {
            let b: Backend = toml::Value::String(name.into()).try_into().unwrap();
            assert_eq!(b, Backend::CpuFast);
            assert_eq!(<Backend as clap::ValueEnum>::from_str(name, false), Ok(Backend::CpuFast));
        }
    }

    #[test]
    fn the_faster_engine_wins_and_the_reason_gives_both_rates() {
        let (gpu, why) = decide(&rates(3.0e8, 2.6e8), "measured by bench");
        assert!(gpu, "{why}");
        assert!(why.contains("3.000e8") && why.contains("2.600e8") && why.contains("GPU engine"), "{why}");
        let (gpu, why) = decide(&rates(2.0e8, 2.6e8), "calibrated now");
        assert!(!gpu && why.contains("CPU engine is the faster"), "{why}");
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn the_calibration_measures_both_engines() {
        let ctx = crate::gpu::context::test_context();
        let r = calibrate(ctx).unwrap();
        assert!(r.gpu_instance_steps_per_s > 0.0 && r.cpu_engine_instance_steps_per_s > 0.0, "{r:?}");
        assert_eq!(r.cpu_threads, rayon::current_num_threads());
    }
}
