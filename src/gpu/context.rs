//! Choosing and opening the adapter. `WGPU_BACKEND` (e.g. `vulkan`, `gl`) limits the
//! backends searched, `WGPU_ADAPTER_NAME` picks an adapter by a case-insensitive part of
//! its name; otherwise a discrete GPU is preferred over an integrated one, then a virtual
//! one, then a software rasteriser such as Mesa lavapipe.
//!
//! Under a scheduler that binds GPUs to tasks (Slurm's `--gpus-per-task`, a Kubernetes
//! device plugin), the Vulkan adapter list follows what the process may open: with
//! device cgroups (Slurm's `ConstrainDevices=yes`) only the bound GPU is listed, and the
//! choice above takes it. Without them every GPU of the node is listed, and only the
//! environment says which is this task's: several equally ranked hardware adapters are
//! then ordered by PCI bus and the one at the index of `CUDA_VISIBLE_DEVICES`' (else
//! `ROCR_VISIBLE_DEVICES`', else `GPU_DEVICE_ORDINAL`'s) first entry is taken
//! (`bound_index`). Slurm numbers those from the node's device files, which follow the PCI
//! order on the usual one-GPU-per-file nodes; `WGPU_ADAPTER_NAME` overrides all of this.

use serde::Serialize;

use crate::error::{Error, Result};

/// What `wingsweep info` and the summaries report about an adapter.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
}

impl From<&wgpu::AdapterInfo> for AdapterSummary {
    fn from(i: &wgpu::AdapterInfo) -> Self {
        AdapterSummary {
            name: i.name.clone(),
            backend: format!("{:?}", i.backend).to_lowercase(),
            device_type: format!("{:?}", i.device_type),
            driver: i.driver.clone(),
            driver_info: i.driver_info.clone(),
        }
    }
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {}, driver {} {})", self.name, self.backend, self.device_type, self.driver, self.driver_info)
    }
}

/// The one GPU context of a run.
pub struct GpuContext {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub summary: AdapterSummary,
    /// The adapter shares memory with the CPU (a software rasteriser or an integrated GPU)
    /// and the device was opened with `MAPPABLE_PRIMARY_BUFFERS`: storage buffers can be
    /// mapped directly, so uploads and read-backs need no staging copies.
    pub unified_memory: bool,
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
    desc.flags = wgpu::InstanceFlags::from_build_config().with_env();
    wgpu::Instance::new(desc)
}

fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let by_type = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let by_backend = if info.backend == wgpu::Backend::Vulkan { 0 } else { 1 };
    (by_type, by_backend)
}

/// The variables through which schedulers name a task's GPUs, in the order trusted.
pub const BOUND_GPU_VARIABLES: [&str; 3] = ["CUDA_VISIBLE_DEVICES", "ROCR_VISIBLE_DEVICES", "GPU_DEVICE_ORDINAL"];

/// Of `candidates` equally ranked hardware adapters (their PCI bus ids), the index of the
/// one the scheduler bound this process to, with the variable that said so: the first
/// entry of the first `BOUND_GPU_VARIABLES` that is set, as an index in PCI bus order.
/// None with one candidate (the bound GPU when device cgroups hide the rest), or when no
/// variable gives a usable index (a UUID, out of range).
pub fn bound_index(pci_bus_ids: &[String], var: impl Fn(&str) -> Option<String>) -> Option<(usize, String)> {
    if pci_bus_ids.len() < 2 {
        return None;
    }
    let (name, value) = BOUND_GPU_VARIABLES.iter().find_map(|&n| var(n).map(|v| (n, v)))?;
    let k: usize = value.split(',').next()?.trim().parse().ok()?;
    let mut order: Vec<usize> = (0..pci_bus_ids.len()).collect();
    order.sort_by(|&a, &b| pci_bus_ids[a].cmp(&pci_bus_ids[b]));
    order.get(k).map(|&i| (i, format!("{name}={value}: GPU {k} of {} in PCI order", pci_bus_ids.len())))
}

/// Every adapter the environment's backends expose.
pub fn list_adapters() -> Vec<AdapterSummary> {
    let instance = instance();
    let adapters = pollster::block_on(instance.enumerate_adapters(instance_backends()));
    adapters.iter().map(|a| AdapterSummary::from(&a.get_info())).collect()
}

fn instance_backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY)
}

/// A storage-buffer entry of a compute shader's bind group layout.
pub fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl GpuContext {
    /// The WGSL module of `source` (validation errors go to the caller's error scope).
    pub fn wgsl_module(&self, label: &str, source: &str) -> wgpu::ShaderModule {
        self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        })
    }

    /// The compute pipeline of `module`'s entry point `entry`, with default compilation
    /// options; its layout `layout`, or the shader's own where None.
    pub fn compute_pipeline(
        &self,
        label: &str,
        layout: Option<&wgpu::PipelineLayout>,
        module: &wgpu::ShaderModule,
        entry: &str,
    ) -> wgpu::ComputePipeline {
        self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout,
            module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    }

    /// Opens the adapter the environment asks for (see the module doc) with its full limits.
    pub fn new() -> Result<Self> {
        let instance = instance();
        let adapters = pollster::block_on(instance.enumerate_adapters(instance_backends()));
        if adapters.is_empty() {
            return Err(Error::Gpu(
                "no GPU adapter found (install a Vulkan driver, e.g. `apt-get install mesa-vulkan-drivers libvulkan1` for lavapipe)".into(),
            ));
        }
        let wanted = std::env::var("WGPU_ADAPTER_NAME").ok().map(|s| s.to_lowercase());
        let adapter = match &wanted {
            Some(name) => adapters
                .into_iter()
                .find(|a| a.get_info().name.to_lowercase().contains(name.as_str()))
                .ok_or_else(|| Error::Gpu(format!("no adapter whose name contains WGPU_ADAPTER_NAME = {name:?}")))?,
            None => {
                let best = adapters.iter().map(|a| rank(&a.get_info())).min().expect("non-empty");
                let mut tied: Vec<wgpu::Adapter> =
                    adapters.into_iter().filter(|a| rank(&a.get_info()) == best).collect();
                let hardware = best.0 <= 1;
                let buses: Vec<String> = tied.iter().map(|a| a.get_info().device_pci_bus_id).collect();
                match bound_index(&buses, |k| std::env::var(k).ok()).filter(|_| hardware) {
                    Some((i, why)) => {
                        log::info!("adapter bound by the scheduler: {why}");
                        tied.swap_remove(i)
                    }
                    None => tied.swap_remove(0),
                }
            }
        };
        let info = adapter.get_info();
        let summary = AdapterSummary::from(&info);
        log::info!("adapter: {summary}");
        // Mapping a storage buffer directly only pays where CPU and GPU share memory; on a
        // discrete GPU it would put the buffer in slow host-visible memory.
        let shared = matches!(info.device_type, wgpu::DeviceType::Cpu | wgpu::DeviceType::IntegratedGpu);
        let unified_memory = shared && adapter.features().contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS);
        let mut features = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        if unified_memory {
            features |= wgpu::Features::MAPPABLE_PRIMARY_BUFFERS;
        }
        let desc = wgpu::DeviceDescriptor {
            label: Some("wingsweep.device"),
            required_features: features,
            required_limits: adapter.limits(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| Error::Gpu(format!("cannot open {}: {e}", summary.name)))?;
        log::info!(
            "{}",
            if unified_memory {
                "unified memory: storage buffers mapped directly"
            } else {
                "separate memory: staging copies"
            }
        );
        Ok(GpuContext { adapter, device, queue, summary, unified_memory })
    }

    /// The (x, y) workgroup grid of a dispatch of `invocations` in groups of
    /// `workgroup_size`: a row as long as the adapter allows, as many rows as needed (a
    /// shader takes its index as `gid.x + gid.y * groups.x * WORKGROUP_SIZE` and skips
    /// those past the end).
    pub fn workgroup_grid(&self, invocations: u32, workgroup_size: u32) -> (u32, u32) {
        let groups = invocations.div_ceil(workgroup_size);
        let gx = groups.min(self.device.limits().max_compute_workgroups_per_dimension).max(1);
        (gx, groups.div_ceil(gx))
    }

    /// A buffer the CPU can map to read results back.
    pub fn readback_buffer(&self, size: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("context.readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Maps a readback buffer (after the copies into it were submitted) and returns its
    /// contents.
    pub fn read_buffer<T: bytemuck::Pod>(&self, buffer: &wgpu::Buffer) -> Result<Vec<T>> {
        self.map_read(buffer, |bytes| bytemuck::pod_collect_to_vec(bytes))
    }

    /// Maps a `readback_buffer` (after the copies into it were submitted), hands its bytes
    /// to `f`, and unmaps it.
    pub fn map_read<R>(&self, buffer: &wgpu::Buffer, f: impl FnOnce(&[u8]) -> R) -> Result<R> {
        self.map_read_all_after(None, &[buffer], |views| f(views[0]))
    }

    /// Maps several buffers for reading at once (one wait for all of them), hands their
    /// bytes to `f` in the same order, and unmaps them. With `index` (the buffers' last
    /// use) it waits for that submission only, not for later ones.
    pub fn map_read_all_after<R>(
        &self,
        index: Option<wgpu::SubmissionIndex>,
        buffers: &[&wgpu::Buffer],
        f: impl FnOnce(&[&[u8]]) -> R,
    ) -> Result<R> {
        let (tx, rx) = std::sync::mpsc::channel();
        for b in buffers {
            let tx = tx.clone();
            b.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        }
        drop(tx);
        self.wait_for(index)?;
        for _ in buffers {
            let mapped = match rx.try_recv() {
                Ok(r) => r,
                // A callback still pending after its submission: wait for all work.
                Err(_) => {
                    self.wait()?;
                    rx.recv().map_err(|_| Error::Gpu("readback callback never ran".into()))?
                }
            };
            mapped.map_err(|e| Error::Gpu(format!("readback failed: {e}")))?;
        }
        let views = buffers
            .iter()
            .map(|b| b.slice(..).get_mapped_range().map_err(|e| Error::Gpu(format!("cannot map readback: {e}"))))
            .collect::<Result<Vec<_>>>()?;
        let bytes: Vec<&[u8]> = views.iter().map(|v| &v[..]).collect();
        let r = f(&bytes);
        drop(bytes);
        drop(views);
        for b in buffers {
            b.unmap();
        }
        Ok(r)
    }

    /// Blocks until the submission `index` (and every one before it), or without one all
    /// submitted work, is done.
    pub fn wait_for(&self, index: Option<wgpu::SubmissionIndex>) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait { submission_index: index, timeout: None })
            .map(|_| ())
            .map_err(|e| Error::Gpu(format!("device poll failed: {e}")))
    }

    /// Blocks until all submitted work is done.
    pub fn wait(&self) -> Result<()> {
        self.wait_for(None)
    }

    /// Seconds between two resolved timestamp queries, `[begin, end]` in ticks.
    pub fn timestamp_span_s(&self, pair: &[u64]) -> f64 {
        pair[1].saturating_sub(pair[0]) as f64 * f64::from(self.queue.get_timestamp_period()) * 1e-9
    }
}

/// The one GPU test gate: `WINGSWEEP_REQUIRE_GPU` (set by `.ci/run`) makes a missing
/// adapter a failure. GPU tests are `#[ignore]`d, so a plain `cargo test` reports them as
/// ignored; `scripts/test.sh` includes them where a Vulkan driver exists, and always under
/// this gate, and a GPU test that runs requires an adapter.
pub fn gpu_required_by_environment() -> bool {
    std::env::var("WINGSWEEP_REQUIRE_GPU")
        .map(|v| !v.is_empty() && v != "0" && v.to_lowercase() != "false")
        .unwrap_or(false)
}

/// The adapter the crate's tests share, if there is one.
#[cfg(test)]
pub fn shared_test_context() -> Option<&'static GpuContext> {
    static CTX: std::sync::OnceLock<std::result::Result<GpuContext, String>> = std::sync::OnceLock::new();
    CTX.get_or_init(|| GpuContext::new().map_err(|e| e.to_string())).as_ref().ok()
}

/// The adapter of a GPU test, which only runs when one is expected: its absence fails it.
#[cfg(test)]
pub fn test_context() -> &'static GpuContext {
    shared_test_context().unwrap_or_else(|| {
        panic!(
            "this GPU test needs an adapter (lavapipe where there is no GPU): {}",
            GpuContext::new().err().map(|e| e.to_string()).unwrap_or_default()
        )
    })
}

#[cfg(test)]
mod binding_tests {
    use super::bound_index;

    #[test]
    fn a_scheduler_s_gpu_index_picks_that_gpu_in_pci_order() {
        let buses: Vec<String> = ["0000:c1:00.0", "0000:41:00.0", "0000:81:00.0"].map(String::from).to_vec();
        let env = |pairs: &'static [(&str, &str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        };
        // GPU 1 in PCI order is 0000:81, the third listed.
        assert_eq!(bound_index(&buses, env(&[("CUDA_VISIBLE_DEVICES", "1,2")])).map(|b| b.0), Some(2));
        assert_eq!(bound_index(&buses, env(&[("GPU_DEVICE_ORDINAL", "0")])).map(|b| b.0), Some(1));
        assert_eq!(bound_index(&buses, env(&[("CUDA_VISIBLE_DEVICES", "GPU-5f2c")])), None);
        assert_eq!(bound_index(&buses, env(&[("CUDA_VISIBLE_DEVICES", "3")])), None);
        assert_eq!(bound_index(&buses, env(&[])), None);
        // One listed adapter (device cgroups hide the rest): it is the bound one.
        assert_eq!(bound_index(&buses[..1], env(&[("CUDA_VISIBLE_DEVICES", "2")])), None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wgpu::util::DeviceExt;

    /// Fills a read-back buffer from `value` in a submission of its own; returns its index.
    fn copy_into(ctx: &GpuContext, target: &wgpu::Buffer, value: u32) -> wgpu::SubmissionIndex {
        let source = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("context.test.source"),
            contents: bytemuck::cast_slice(&[value; 64]),
            usage: wgpu::BufferUsages::COPY_SRC,
        });
        let mut encoder =
            ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("context.test.copy") });
        encoder.copy_buffer_to_buffer(&source, 0, target, 0, 256);
        ctx.queue.submit([encoder.finish()])
    }

    #[test]
    #[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
    fn mapping_after_a_submission_reads_what_the_last_use_left() {
        let ctx = test_context();
        let (a, b) = (ctx.readback_buffer(256), ctx.readback_buffer(256));
        let first = copy_into(ctx, &a, 1);
        copy_into(ctx, &b, 2);
        // Waiting for the first submission is enough for `a` ...
        let got: Vec<u32> =
            ctx.map_read_all_after(Some(first.clone()), &[&a], |v| bytemuck::pod_collect_to_vec(v[0])).unwrap();
        assert_eq!(got, vec![1; 64]);
        // ... but not for `b`, written later: the mapping then waits for all work.
        let got: Vec<u32> = ctx.map_read_all_after(Some(first), &[&b], |v| bytemuck::pod_collect_to_vec(v[0])).unwrap();
        assert_eq!(got, vec![2; 64]);
        assert_eq!(ctx.read_buffer::<u32>(&a).unwrap(), vec![1; 64]);
    }
}
