//! The FMA probe: the adapter's attainable f32 rate, by chains of fused multiply-adds, so
//! that the kernel's rate can be stated as a fraction of it.
//!
//! Twin of `shaders/fma_probe.wgsl` (every copy of the physics: `gpu::shaders::SHADER_TWINS`).

use std::time::Instant;

use serde::Serialize;
use wgpu::util::DeviceExt;

use super::options::MAX_REPEATS;
use crate::error::{Error, Result};
use crate::gpu::shaders::{FMA_PROBE_ENTRY_POINTS, FMA_PROBE_UNROLL, FMA_PROBE_WGSL, FMA_PROBE_WORKGROUP_SIZE};
use crate::gpu::GpuContext;

/// One entry point of the FMA probe: its best rate over the probe's runs.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeRow {
    /// Independent FMA chains per invocation.
    pub chains: u32,
    pub flop_per_s: f64,
    /// Runs the rate is the best of (over all the bench's spells).
    pub runs: u32,
    /// Loop iterations per invocation, sized so one run lasts `PROBE_RUN_S`.
    pub iterations: u32,
}

/// Invocations of one probe run on a CPU adapter (a few per SIMD lane and thread)...
const PROBE_INVOCATIONS_CPU: u32 = 1 << 16;
/// ... and on a GPU: enough to fill a large one (an H100 holds about 270 000 resident
/// invocations) several times over.
const PROBE_INVOCATIONS_GPU: u32 = 1 << 20;
/// A probe run lasts at least this long (iterations double until it does): as short as the
/// shortest bench case's runs, so the probe gets as many chances at a quiet moment of a
/// shared machine as the kernel does.
const PROBE_RUN_S: f64 = 4e-3;
/// A full spell runs each entry point this long (at most `MAX_REPEATS` runs).
const PROBE_SPELL_S: f64 = 0.5;
/// Between the bench's measurements the best entry point runs this long, so the ceiling
/// is sampled across the whole bench and not only at its two ends.
const PROBE_TOUCH_S: f64 = 0.2;

/// The FMA probe (`shaders/fma_probe.wgsl`): every entry point's best rate over the spells
/// run so far, timed with timestamp queries where the adapter has them (as the kernel is),
/// otherwise by the host around submit and wait.
pub struct FmaProbe {
    invocations: u32,
    pipelines: Vec<wgpu::ComputePipeline>,
    sink: wgpu::Buffer,
    query: Option<wgpu::QuerySet>,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    rows: Vec<ProbeRow>,
}

impl FmaProbe {
    /// Builds the entry points' pipelines and runs a full spell of each.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = ctx.wgsl_module("fma_probe", FMA_PROBE_WGSL);
        let pipelines =
            FMA_PROBE_ENTRY_POINTS.iter().map(|(entry, _)| ctx.compute_pipeline(entry, None, &module, entry)).collect();
        let timestamps = device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let invocations = if ctx.adapter.get_info().device_type == wgpu::DeviceType::Cpu {
            PROBE_INVOCATIONS_CPU
        } else {
            PROBE_INVOCATIONS_GPU
        };
        let mut probe = FmaProbe {
            invocations,
            pipelines,
            sink: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sink"),
                size: u64::from(invocations) * 4,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            }),
            query: timestamps.then(|| {
                device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("fma_probe"),
                    ty: wgpu::QueryType::Timestamp,
                    count: 2,
                })
            }),
            resolve: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("fma_probe timestamps"),
                size: 16,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            readback: ctx.readback_buffer(16),
            rows: FMA_PROBE_ENTRY_POINTS
                .iter()
                .map(|&(_, chains)| ProbeRow { chains, flop_per_s: 0.0, runs: 0, iterations: 0 })
                .collect(),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("fma probe rejected: {e}")));
        }
        probe.full_spell(ctx)?;
        Ok(probe)
    }

    /// Runs every entry point for `PROBE_SPELL_S`.
    pub fn full_spell(&mut self, ctx: &GpuContext) -> Result<()> {
        for k in 0..self.rows.len() {
            self.spell(ctx, k, PROBE_SPELL_S)?;
        }
        Ok(())
    }

    /// Runs the best entry point so far for `PROBE_TOUCH_S`.
    pub fn touch(&mut self, ctx: &GpuContext) -> Result<()> {
        let best = (0..self.rows.len())
            .max_by(|&a, &b| self.rows[a].flop_per_s.total_cmp(&self.rows[b].flop_per_s))
            .expect("entry points");
        self.spell(ctx, best, PROBE_TOUCH_S)
    }

    /// The rows so far.
    pub fn rows(&self) -> &[ProbeRow] {
        &self.rows
    }

    /// The ceiling: the best entry point's best rate, and its chains per invocation.
    pub fn ceiling(&self) -> (f64, u32) {
        self.rows.iter().map(|r| (r.flop_per_s, r.chains)).fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
    }

    /// Runs entry point `k` for about `seconds`, keeping its best rate.
    fn spell(&mut self, ctx: &GpuContext, k: usize, seconds: f64) -> Result<()> {
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut iterations = self.rows[k].iterations;
        if iterations == 0 {
            // The first run also compiles (lavapipe compiles at the first dispatch), so the
            // length is calibrated on later ones.
            self.run(ctx, k, 1)?;
            iterations = 16;
            while self.run(ctx, k, iterations)? < PROBE_RUN_S && iterations < 1 << 24 {
                iterations *= 2;
            }
            self.rows[k].iterations = iterations;
        }
        let flop = f64::from(self.invocations)
            * f64::from(iterations)
            * f64::from(FMA_PROBE_UNROLL * self.rows[k].chains)
            * 2.0;
        let (mut runs, mut spent) = (0u32, 0.0);
        while spent < seconds && runs < MAX_REPEATS {
            let s = self.run(ctx, k, iterations)?;
            let row = &mut self.rows[k];
            row.flop_per_s = row.flop_per_s.max(flop / s);
            row.runs += 1;
            runs += 1;
            spent += s;
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("fma probe rejected: {e}")));
        }
        Ok(())
    }

    /// One run of entry point `k` for `iterations`, in seconds.
    fn run(&self, ctx: &GpuContext, k: usize, iterations: u32) -> Result<f64> {
        let device = &ctx.device;
        let (entry, _) = FMA_PROBE_ENTRY_POINTS[k];
        let pipeline = &self.pipelines[k];
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("probe"),
            contents: bytemuck::cast_slice(&[iterations, self.invocations, 0, 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(entry),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.sink.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: params.as_entire_binding() },
            ],
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(entry) });
        {
            let timestamp_writes = self.query.as_ref().map(|q| wgpu::ComputePassTimestampWrites {
                query_set: q,
                beginning_of_pass_write_index: Some(0),
                end_of_pass_write_index: Some(1),
            });
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(entry), timestamp_writes });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(self.invocations / FMA_PROBE_WORKGROUP_SIZE, 1, 1);
        }
        if let Some(q) = &self.query {
            enc.resolve_query_set(q, 0..2, &self.resolve, 0);
            enc.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, 16);
        }
        let t = Instant::now();
        let index = ctx.queue.submit([enc.finish()]);
        if self.query.is_none() {
            ctx.wait_for(Some(index))?;
            return Ok(t.elapsed().as_secs_f64());
        }
        let ts: Vec<u64> =
            ctx.map_read_all_after(Some(index), &[&self.readback], |v| bytemuck::pod_collect_to_vec(v[0]))?;
        Ok(ctx.timestamp_span_s(&ts))
    }
}
