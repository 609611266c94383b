//! Run until settled without the states leaving the GPU: a run that keeps its states
//! (`EnsembleSpec::keep_states`) leaves each batch's instance buffer in a `GpuKept`, and a
//! later run that resumes from them (`EnsembleSpec::resume`) fills its batches' instance
//! buffers on the GPU (`shaders/resume.wgsl`): each instance gets its final state there
//! and a reduction that has not begun. Only the picks, two words per instance, go up.
//!
//! Twin of `shaders/resume.wgsl` (every copy of the physics: `gpu::shaders::SHADER_TWINS`).

use wgpu::util::DeviceExt;

use super::context::storage_entry;
use super::narrow::u32_of;
use super::shaders::{RESUME_WGSL, RESUME_WORKGROUP_SIZE};
use super::GpuContext;
use crate::engine::Resume;
use crate::error::{Error, Result};

/// The final states of a GPU run: its batches' instance buffers, and where each of its
/// instances is in them (batch, slot).
pub struct GpuKept {
    batches: Vec<wgpu::Buffer>,
    at: Vec<Option<(u32, u32)>>,
}

impl GpuKept {
    /// Room for a run of `instances`.
    pub fn new(instances: usize) -> Self {
        GpuKept { batches: Vec::new(), at: vec![None; instances] }
    }

    /// Keeps one batch's instance buffer, whose slot `k` holds instance `chunk[k]`.
    pub fn keep(&mut self, states: &wgpu::Buffer, chunk: &[usize]) -> Result<()> {
        let batch = u32_of(self.batches.len(), "kept batches")?;
        for (k, &i) in chunk.iter().enumerate() {
            self.at[i] = Some((batch, u32_of(k, "batch slot")?));
        }
        self.batches.push(states.clone());
        Ok(())
    }

    /// The (slot in its source batch, slot in the new batch) pairs of a new batch whose
    /// slot `k` holds the resumed run's instance `chunk[k]`, by source batch.
    fn picks(&self, resume: &Resume<'_>, chunk: &[usize]) -> Result<Vec<Vec<[u32; 2]>>> {
        let mut by_batch = vec![Vec::new(); self.batches.len()];
        for (k, &j) in chunk.iter().enumerate() {
            let (batch, slot) = resume
                .sources
                .get(j)
                .and_then(|&i| self.at.get(i).copied().flatten())
                .ok_or_else(|| Error::Gpu(format!("resumed instance {j} has no kept state")))?;
            by_batch[batch as usize].push([slot, u32_of(k, "batch slot")?]);
        }
        Ok(by_batch)
    }
}

/// The compiled packing kernel.
pub struct ResumeKernel {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl ResumeKernel {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = ctx.wgsl_module("resume.module", RESUME_WGSL);
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("resume.bind_group_layout"),
            entries: &[storage_entry(0, true), storage_entry(1, true), storage_entry(2, false)],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("resume.pipeline_layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = ctx.compute_pipeline("resume.pipeline", Some(&pipeline_layout), &module, "main");
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("resume shader rejected: {e}")));
        }
        Ok(ResumeKernel { pipeline, layout })
    }

    /// Fills `after`, a new batch's instance buffer whose slot `k` holds the resumed
    /// run's instance `chunk[k]`, from the states `resume` points at, in one submission
    /// (queued ahead of the batch's own).
    pub fn pack(&self, ctx: &GpuContext, resume: &Resume<'_>, chunk: &[usize], after: &wgpu::Buffer) -> Result<()> {
        let kept = resume
            .from
            .get::<GpuKept>()
            .ok_or_else(|| Error::Gpu("the states to resume from were not kept by the GPU engine".into()))?;
        let device = &ctx.device;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("resume.pack") });
        let binds: Vec<(wgpu::BindGroup, u32)> = kept
            .picks(resume, chunk)?
            .iter()
            .zip(&kept.batches)
            .filter(|(picks, _)| !picks.is_empty())
            .map(|(picks, before)| {
                let picks_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("resume.picks"),
                    contents: bytemuck::cast_slice(picks),
                    usage: wgpu::BufferUsages::STORAGE,
                });
                let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("resume.bind_group"),
                    layout: &self.layout,
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: before.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: picks_buf.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: after.as_entire_binding() },
                    ],
                });
                Ok((bind, u32_of(picks.len(), "picks")?))
            })
            .collect::<Result<_>>()?;
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("resume.pass"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            for (bind, n) in &binds {
                let (gx, gy) = ctx.workgroup_grid(*n, RESUME_WORKGROUP_SIZE);
                pass.set_bind_group(0, bind, &[]);
                pass.dispatch_workgroups(gx, gy, 1);
            }
        }
        ctx.queue.submit([encoder.finish()]);
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::cast_possible_truncation)]
mod tests {
    use super::*;
    use crate::engine::KeptStates;
    use crate::gpu::context::test_context;
    use crate::gpu::layout::{GpuEnvelope, GpuInstance};

    /// An instance well into a run: every field of its reduction away from a fresh one's.
    fn used(i: usize) -> GpuInstance {
        let x = i as f32;
        let busy = GpuEnvelope {
            n: 3.0 + x,
            mean_t: 0.5,
            mean_y: -2.0,
            c_tt: 1.0,
            c_ty: 0.25,
            c_yy: 4.0,
            ..Default::default()
        };
        GpuInstance {
            q_min: [-x, -1.0, -2.0, 0.0],
            q_max: [x, 1.0, 2.0, 0.0],
            sumsq: [x; 4],
            sumsq_block: [1.0; 4],
            windows: [-1.0, 1.0, -0.5, 0.5],
            crossing: [0.1, 0.9, 0.0, 0.0],
            poincare_count: 17,
            crossing_count: 5,
            trace_slot: 3,
            envelope_early: busy,
            envelope_late: busy,
            last_turn: [0.8, 0.01, 1.0, 0.0],
            shadow_q: [1e-5, 2e-5, 3e-5, 0.7],
            shadow_v: [1e-4, 2e-4, 3e-4, 1e-5],
            lyapunov: busy,
            ..GpuInstance::new([1e-3 * x, -2e-3, 0.01 + x, 0.5, -0.25, x * 0.125], i as u32 % 4, i as u32 % 3, None)
        }
    }

    fn storage(ctx: &GpuContext, contents: &[GpuInstance]) -> wgpu::Buffer {
        ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("resume.test"),
            contents: bytemuck::cast_slice(contents),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        })
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn packing_writes_what_the_host_would_upload_bit_for_bit() {
        let ctx = test_context();
        // Two kept batches of 70 and 90 instances (160 in the kept run, batch by batch).
        let all: Vec<GpuInstance> = (0..160).map(used).collect();
        let mut kept = GpuKept::new(all.len());
        let (a, b) = all.split_at(70);
        kept.keep(&storage(ctx, a), &(0..70).collect::<Vec<_>>()).unwrap();
        kept.keep(&storage(ctx, b), &(70..160).collect::<Vec<_>>()).unwrap();
        let kept = KeptStates::new(kept);
        // The resumed run: 100 of them, from both batches, out of order; a batch of its
        // 65 first instances in reverse order.
        let sources: Vec<usize> = (0..100).map(|j| (j * 37 + 11) % 160).collect();
        let chunk: Vec<usize> = (0..65).rev().collect();
        let zero = vec![GpuInstance::new([0.0; 6], 0, 0, None); chunk.len()];
        let after = storage(ctx, &zero);
        let resume = Resume { from: &kept, sources: &sources };
        ResumeKernel::new(ctx).unwrap().pack(ctx, &resume, &chunk, &after).unwrap();
        let bytes = (std::mem::size_of::<GpuInstance>() * chunk.len()) as u64;
        let rb = ctx.readback_buffer(bytes);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&after, 0, &rb, 0, bytes);
        ctx.queue.submit([encoder.finish()]);
        let packed: Vec<GpuInstance> = ctx.read_buffer(&rb).unwrap();
        for (k, &j) in chunk.iter().enumerate() {
            let s = &all[sources[j]];
            let x = [s.q[0], s.q[1], s.q[2], s.v[0], s.v[1], s.v[2]];
            let fresh = GpuInstance::new(x, s.coefficient_index, s.density_row, None);
            assert_eq!(bytemuck::bytes_of(&packed[k]), bytemuck::bytes_of(&fresh), "slot {k} (instance {j})");
        }
    }
}
