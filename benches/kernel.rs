//! Criterion micro-benchmarks of the integrators on the `bench` command's work (the hot
//! free-play wing, first- and third-order aero): one RK4 step of the f32 mirror, a short
//! f64 Dormand-Prince run, the CPU engine on each vector path this CPU has (exact and
//! fused), and the GPU ensemble end to end on a small batch. The `bench`
//! command is the full benchmark (instance counts up to 1e6, kernel-only time, the FMA
//! ceiling); this one gives criterion's statistics on the pieces. `cargo test` runs each
//! benchmark once, untimed.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use wingsweep::analysis::ReducerOptions;
use wingsweep::engine::{Arithmetic, CpuEngineOn, Engine, GpuRunOptions, VectorPath};
use wingsweep::gpu::ensemble::EnsembleEngine;
use wingsweep::gpu::GpuContext;
use wingsweep::reference::{rk4, run_reference, DopriOptions};
use wingsweep::studies::bench::{case_blocks, ensemble_spec, instances};

const DT_S: f64 = 1e-4;
const STEPS: u64 = 2000;

fn reducer() -> ReducerOptions {
    wingsweep::studies::bench::reducer_for(DT_S, STEPS)
}

fn cpu(c: &mut Criterion) {
    let r = reducer();
    for order in [1u8, 3] {
        let blocks = case_blocks(order).expect("benchmark model");
        let b32 = blocks[blocks.len() / 2].cast::<f32>();
        let x0 = instances(1, blocks.len())[0].x0;
        let mut g = c.benchmark_group(format!("order{order}"));
        g.throughput(Throughput::Elements(STEPS));
        g.bench_function("f32_mirror_2000_steps", |b| {
            b.iter(|| rk4::simulate_instance_raw(&b32, x0.map(|v| v as f32), &r, None))
        });
        g.sample_size(10);
        g.bench_function("f64_dopri_2000_samples", |b| {
            b.iter(|| {
                run_reference(&blocks[blocks.len() / 2], x0, &r, &DopriOptions::default(), |_, _, _| {})
                    .expect("reference runs")
            })
        });
        g.finish();
    }
}

/// The CPU engine on every vector path this CPU has, exact and (where the path has it)
/// fused: the paths a CPU without AVX-512 runs are measured on one with it too.
fn cpu_engine(c: &mut Criterion) {
    let r = reducer();
    let n = 1024;
    for order in [1u8, 3] {
        let blocks = case_blocks(order).expect("benchmark model");
        let inst = instances(n, blocks.len());
        let spec = ensemble_spec(&blocks, &inst, r);
        let mut g = c.benchmark_group(format!("order{order}"));
        g.sample_size(10);
        g.throughput(Throughput::Elements(n as u64 * STEPS));
        for path in VectorPath::available_paths() {
            let fused = path.fused_set().map(|_| Arithmetic::Fused);
            for arithmetic in std::iter::once(Arithmetic::Exact).chain(fused) {
                let engine = CpuEngineOn::new(path, arithmetic).expect("a path this CPU has");
                let name = format!("cpu_engine_{}_{arithmetic:?}_{n}x2000", path.key()).to_lowercase();
                g.bench_function(name, |b| b.iter(|| engine.run(&spec, &mut |_, _| {}).expect("engine runs")));
            }
        }
        g.finish();
    }
}

fn gpu(c: &mut Criterion) {
    let ctx = match GpuContext::new() {
        Ok(ctx) => ctx,
        Err(e) if !wingsweep::gpu::context::gpu_required_by_environment() => {
            wingsweep::console::note(&format!(
                "gpu benchmarks skipped (no adapter, WINGSWEEP_REQUIRE_GPU not set): {e}"
            ));
            return;
        }
        Err(e) => panic!("WINGSWEEP_REQUIRE_GPU is set and there is no GPU adapter: {e}"),
    };
    let engine = EnsembleEngine::new(&ctx).expect("kernel compiles");
    let r = reducer();
    let n = 4096;
    for order in [1u8, 3] {
        let blocks = case_blocks(order).expect("benchmark model");
        let inst = instances(n, blocks.len());
        let spec = ensemble_spec(&blocks, &inst, r);
        let steps = wingsweep::gpu::ensemble::DEFAULT_STEPS_PER_DISPATCH;
        let run = || engine.run(&ctx, &spec, steps, &GpuRunOptions::default(), |_, _| {});
        run().expect("warm-up run");
        let mut g = c.benchmark_group(format!("order{order}"));
        g.sample_size(10);
        g.throughput(Throughput::Elements(n as u64 * STEPS));
        g.bench_function(
            format!("gpu_ensemble_{n}x2000_on_{}", ctx.summary.name.split_whitespace().next().unwrap_or("gpu")),
            |b| b.iter_batched(|| (), |_| run().expect("ensemble runs"), BatchSize::PerIteration),
        );
        g.finish();
    }
}

criterion_group!(benches, cpu, cpu_engine, gpu);
criterion_main!(benches);
