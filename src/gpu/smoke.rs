//! A tiny compute dispatch whose result is known, to prove the adapter really computes.
//!
//! Twin of `shaders/smoke.wgsl` (every copy of the physics: `gpu::shaders::SHADER_TWINS`).

use wgpu::util::DeviceExt;

use super::shaders::{SMOKE_WGSL, SMOKE_WORKGROUP_SIZE};
use super::GpuContext;
use crate::error::{Error, Result};

/// Runs `shaders/smoke.wgsl` on `n` values and checks every result; returns `n`.
pub fn run_smoke(ctx: &GpuContext, n: u32) -> Result<u32> {
    let input: Vec<f32> = (0..n).map(|i| i as f32 * 0.25 - 3.0).collect();
    let device = &ctx.device;
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = ctx.wgsl_module("smoke.module", SMOKE_WGSL);
    let pipeline = ctx.compute_pipeline("smoke.pipeline", None, &module, "main");
    let bytes = (n as u64) * 4;
    let input_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("smoke.input"),
        contents: bytemuck::cast_slice(&input),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let output_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("smoke.output"),
        size: bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = ctx.readback_buffer(bytes);
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("smoke.bind_group"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: input_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: output_buf.as_entire_binding() },
        ],
    });
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("smoke.encoder") });
    {
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("smoke.pass"), timestamp_writes: None });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(n.div_ceil(SMOKE_WORKGROUP_SIZE), 1, 1);
    }
    encoder.copy_buffer_to_buffer(&output_buf, 0, &readback, 0, bytes);
    ctx.queue.submit([encoder.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(Error::Gpu(format!("smoke shader rejected: {e}")));
    }
    let got: Vec<f32> = ctx.read_buffer(&readback)?;
    for (i, (&x, &y)) in input.iter().zip(&got).enumerate() {
        if y != 2.0 * x + 1.0 {
            return Err(Error::Gpu(format!("smoke result wrong at {i}: got {y}, expected {}", 2.0 * x + 1.0)));
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On lavapipe where there is no GPU (the GPU test gate: `gpu_required_by_environment`).
    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn smoke_dispatch_computes_on_an_adapter() {
        let ctx = GpuContext::new().unwrap_or_else(|e| panic!("this GPU test needs an adapter (lavapipe): {e}"));
        // Not a multiple of the workgroup size, so the bounds check is exercised.
        assert_eq!(run_smoke(&ctx, 1000).unwrap(), 1000);
    }
}
