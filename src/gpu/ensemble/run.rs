//! One ensemble run on the GPU, in its stages: the buffers every batch shares
//! (`SharedBuffers`), each batch's own (`BatchBuffers`), its submissions (`submit`) and the
//! decode of its mapped results into the `Collector`, then the density and the traces read
//! back. The plan (which instances, in which batches) is the engine-independent `BatchPlan`.

use std::time::Instant;

use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::*;
use crate::engine::KeptStates;
use crate::gpu::narrow::{f32s_of, u32_of, usize_of};

/// How the host's time went, batch by batch (see `EnsembleTiming`).
struct Clock {
    timing: EnsembleTiming,
    /// The end of the last host phase timed.
    phase_end: Instant,
    done_work: f64,
    total_work: f64,
}

/// The buffers every batch of a run binds: coefficient blocks, density and traces.
struct SharedBuffers {
    coefficients: wgpu::Buffer,
    density: wgpu::Buffer,
    density_len: usize,
    traces: wgpu::Buffer,
    trace_words: usize,
    trace_len: u32,
    trace_slots: u32,
}

/// Refuses a buffer of `bytes` beyond the adapter's largest storage buffer, blaming `key`;
/// `advice` (empty, or ": what to change") ends the message.
fn check_fits(key: &str, bytes: u64, binding: u64, what: String, advice: &str) -> Result<()> {
    if bytes <= binding {
        return Ok(());
    }
    Err(Error::invalid(
        key,
        format!(
            "{what} need {bytes} bytes on the GPU, beyond the adapter's largest storage buffer ({binding} bytes){advice}"
        ),
    ))
}

impl SharedBuffers {
    fn new(ctx: &GpuContext, spec: &EnsembleSpec<'_>, plan: &BatchPlan) -> Result<Self> {
        let device = &ctx.device;
        let binding = largest_binding(ctx);
        if let Some(d) = spec.density {
            let bytes = u64::from(d.rows) * u64::from(d.beta_bins) * 4;
            let what = format!("{} rows x {} bins of the density", d.rows, d.beta_bins);
            check_fits("sweep.density_beta_bins", bytes, binding, what, "")?;
        }
        let coefficients: Vec<GpuCoefficients> = spec.coefficients.iter().map(GpuCoefficients::from_block).collect();
        let coef_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("ensemble.coefficients"),
            contents: bytemuck::cast_slice(&coefficients),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let density_len = spec.density.map(|d| d.rows as usize * d.beta_bins as usize).unwrap_or(0).max(1);
        let density_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ensemble.density"),
            size: (density_len * 4) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let trace_every = spec.trace_every.max(1);
        let trace_len = u32_of(spec.reducer.total_steps() / u64::from(trace_every) + 1, "trace length")?;
        let n_traces = plan.trace_slots();
        let trace_bytes = 2 * u64::from(n_traces) * u64::from(trace_len) * 16;
        check_fits(
            "sweep.record_traces",
            trace_bytes,
            binding,
            format!("{n_traces} traces of {trace_len} samples"),
            ": trace fewer instances or raise sweep.trace_every",
        )?;
        let mut trace_init = vec![[0f32; 4]; (2 * n_traces.max(1) * if n_traces > 0 { trace_len } else { 1 }) as usize];
        for (slot, x0) in &plan.traced {
            let at = 2 * (*slot * trace_len) as usize;
            let x = f32s_of(*x0);
            trace_init[at] = [x[0], x[1], x[2], 0.0];
            trace_init[at + 1] = [x[3], x[4], x[5], 0.0];
        }
        let trace_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("ensemble.traces"),
            contents: bytemuck::cast_slice(&trace_init),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        });
        Ok(SharedBuffers {
            coefficients: coef_buf,
            density: density_buf,
            density_len,
            traces: trace_buf,
            trace_words: trace_init.len(),
            trace_len,
            trace_slots: n_traces,
        })
    }

    /// The density, read back once after the last batch.
    fn read_density(&self, ctx: &GpuContext) -> Result<Vec<u32>> {
        let bytes = (self.density_len * 4) as u64;
        let rb = ctx.readback_buffer(bytes);
        let mut encoder =
            ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("ensemble.density.read") });
        encoder.copy_buffer_to_buffer(&self.density, 0, &rb, 0, bytes);
        ctx.queue.submit([encoder.finish()]);
        ctx.read_buffer(&rb)
    }

    /// The traces by slot, each up to the step its instance diverged at.
    fn read_traces(
        &self,
        ctx: &GpuContext,
        spec: &EnsembleSpec<'_>,
        summaries: &[TrajectorySummary],
    ) -> Result<Vec<Vec<TraceSample>>> {
        let r = &spec.reducer;
        let total_steps = r.total_steps();
        let trace_every = spec.trace_every.max(1);
        let bytes = (self.trace_words * 16) as u64;
        let rb = ctx.readback_buffer(bytes);
        let mut encoder =
            ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("ensemble.traces.read") });
        encoder.copy_buffer_to_buffer(&self.traces, 0, &rb, 0, bytes);
        ctx.queue.submit([encoder.finish()]);
        let raw: Vec<[f32; 4]> = ctx.read_buffer(&rb)?;
        // A slot no instance of the spec uses stays empty, as the CPU engine leaves it.
        let last_step = |slot: u32| {
            spec.instances
                .iter()
                .zip(summaries)
                .find(|(i, _)| i.trace_slot == Some(slot))
                .map(|(_, s)| s.diverged_at_s.map_or(total_steps, |t| r.step_at(t) - 1))
        };
        let trace_len = self.trace_len as usize;
        Ok((0..self.trace_slots)
            .map(|slot| {
                let samples = last_step(slot).map_or(0, |last| {
                    trace_len.min(usize::try_from(last / u64::from(trace_every) + 1).unwrap_or(usize::MAX))
                });
                (0..samples)
                    .map(|m| {
                        let at = 2 * (slot as usize * trace_len + m);
                        let (a, b) = (raw[at], raw[at + 1]);
                        ((m as u64 * u64::from(trace_every)) as f64 * r.dt_s, [a[0], a[1], a[2], b[0], b[1], b[2]])
                    })
                    .collect()
            })
            .collect())
    }
}

/// The decoded results, in the instances' order: straight into the output when the plan
/// is one group (its batches come in order), else placed and sorted at the end.
struct Collector {
    out: EnsembleOutput,
    placed: Vec<Placed>,
    in_order: bool,
    keep_raw: bool,
    thresholds: ClassifyThresholds,
}

impl Collector {
    fn new(spec: &EnsembleSpec<'_>, plan: &BatchPlan) -> Self {
        let n = spec.instances.len();
        let in_order = plan.in_order();
        let mut out = EnsembleOutput {
            summaries: Vec::new(),
            raw: Vec::new(),
            final_states: Vec::new(),
            kept: None,
            density: None,
            traces: Vec::new(),
            timing: EnsembleTiming::default(),
        };
        if in_order {
            out.summaries.reserve(n);
            out.final_states.reserve(n);
        }
        let placed = Vec::with_capacity(if in_order { 0 } else { n });
        Collector { out, placed, in_order, keep_raw: spec.keep_raw, thresholds: spec.reducer.thresholds }
    }

    /// Decodes and classifies one batch in one pass, each `DECODE_BLOCK` instances'
    /// Poincare points in one block; on all cores only where that pays for waking them (a
    /// small batch finishes before the thread pool is up).
    fn decode(&mut self, states: &[GpuInstance], ring: &[[f32; 2]], chunk: &[usize], r: &ReducerOptions) {
        let th = &self.thresholds;
        let parallel = states.len() >= PARALLEL_DECODE_MIN;
        let gathered = Gathered::new(states, ring, r.poincare_capacity.max(1), r, parallel);
        let n = states.len();
        let out = &mut self.out;
        if !self.in_order {
            let keep_raw = self.keep_raw;
            let place = |i: usize| placed(gathered.raw(i), &states[i], chunk[i], th, keep_raw);
            if parallel {
                self.placed.par_extend((0..n).into_par_iter().map(place));
            } else {
                self.placed.extend((0..n).map(place));
            }
            return;
        }
        // One group: decoded straight into the output (each extra pass over a million
        // summaries costs).
        if self.keep_raw {
            // The raw accumulators too (tests): each instance still decoded once.
            let first = out.raw.len();
            out.raw.extend((0..n).map(|i| gathered.raw(i)));
            out.summaries.extend(out.raw[first..].iter().map(|raw| raw.clone().classify(th)));
        } else if parallel {
            out.summaries.par_extend((0..n).into_par_iter().map(|i| gathered.raw(i).classify(th)));
        } else {
            out.summaries.extend((0..n).map(|i| gathered.raw(i).classify(th)));
        }
        out.final_states.extend(states.iter().map(final_state));
    }

    /// The output in the instances' order.
    fn finish(mut self) -> EnsembleOutput {
        if !self.in_order {
            self.placed.sort_unstable_by_key(|p| p.0);
            debug_assert!(self.placed.iter().enumerate().all(|(i, p)| p.0 == i));
            for (_, raw, summary, state) in self.placed {
                self.out.raw.extend(raw);
                self.out.summaries.push(summary);
                self.out.final_states.push(state);
            }
        }
        self.out
    }
}

/// One batch's own buffers: states, Poincare rings, the per-dispatch parameters, the bind
/// group, and the read-back and timestamp buffers where they are used.
struct BatchBuffers {
    states: wgpu::Buffer,
    state_bytes: u64,
    rings: wgpu::Buffer,
    ring_bytes: u64,
    bind: wgpu::BindGroup,
    /// The uniform stride between dispatches' parameters.
    stride: u64,
    dispatches: u32,
    /// The steps each dispatch advances (`GpuRunOptions::steps_per_dispatch`).
    steps_per_dispatch: u32,
    /// The staging path's read-back buffer (none when mapped directly).
    readback: Option<wgpu::Buffer>,
    /// Timestamp queries: the set, its resolve buffer and read-back, and the submissions.
    queries: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer)>,
    submissions: u32,
}

impl BatchBuffers {
    fn query_bytes(&self) -> u64 {
        u64::from(2 * self.submissions) * 8
    }
}

impl EnsembleEngine {
    /// Runs the ensemble; `progress(instance_steps_done, instance_steps_total)` is called
    /// between submissions.
    pub fn run(
        &self,
        ctx: &GpuContext,
        spec: &EnsembleSpec<'_>,
        steps_per_dispatch: u32,
        gpu: &GpuRunOptions<'_>,
        mut progress: impl FnMut(f64, f64),
    ) -> Result<EnsembleOutput> {
        let start = Instant::now();
        if steps_per_dispatch == 0 {
            return Err(Error::invalid("sweep.steps_per_dispatch", "must be at least 1"));
        }
        let device = &ctx.device;
        // Each instance checked, its trace slot noted, and grouped by variant (results go
        // back to their original positions).
        let most = self.max_batch(ctx, spec.reducer.poincare_capacity);
        let plan = BatchPlan::new(spec, gpu.max_batch_instances.map_or(most, |m| most.min(m.max(1))))?;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let shared = SharedBuffers::new(ctx, spec, &plan)?;
        let timestamps = gpu.kernel_timestamps && device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut clock = Clock {
            timing: EnsembleTiming { kernel_time_from_timestamps: timestamps, ..Default::default() },
            phase_end: start,
            done_work: 0.0,
            total_work: spec.instances.len() as f64 * spec.reducer.total_steps() as f64,
        };
        let mut collector = Collector::new(spec, &plan);
        let mut kept = gpu.keep_states.then(|| GpuKept::new(spec.instances.len()));
        for (variant, chunk) in plan.batches() {
            let bufs = self.batch_buffers(ctx, spec, (steps_per_dispatch, gpu), &shared, chunk, timestamps)?;
            self.run_batch(ctx, spec, variant, chunk, &bufs, &mut clock, &mut collector, &mut progress)?;
            if let Some(k) = kept.as_mut() {
                k.keep(&bufs.states, chunk)?;
            }
        }
        let mut out = collector.finish();
        out.kept = kept.map(KeptStates::new);
        if spec.density.is_some() {
            out.density = Some(shared.read_density(ctx)?);
        }
        if shared.trace_slots > 0 {
            out.traces = shared.read_traces(ctx, spec, &out.summaries)?;
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("ensemble run failed: {e}")));
        }
        let end = Instant::now();
        let mut timing = clock.timing;
        timing.host_finish_s += end.duration_since(clock.phase_end).as_secs_f64();
        timing.wall_s = end.duration_since(start).as_secs_f64();
        timing.instance_steps = clock.total_work;
        out.timing = timing;
        Ok(out)
    }

    /// Creates one batch's buffers, its states written straight into the instance buffer.
    fn batch_buffers(
        &self,
        ctx: &GpuContext,
        spec: &EnsembleSpec<'_>,
        (steps_per_dispatch, gpu): (u32, &GpuRunOptions<'_>),
        shared: &SharedBuffers,
        chunk: &[usize],
        timestamps: bool,
    ) -> Result<BatchBuffers> {
        let device = &ctx.device;
        let r = &spec.reducer;
        let n = u32_of(chunk.len(), "batch instances")?;
        let direct = self.direct_mapping;
        // Mapped directly (unified memory) the GPU reads the states where they are written
        // and the CPU reads the results where the GPU left them; otherwise wgpu stages the
        // upload and the results are copied to a read-back buffer.
        let mappable = if direct { wgpu::BufferUsages::MAP_READ } else { wgpu::BufferUsages::COPY_SRC };
        let state_bytes = u64::from(n) * std::mem::size_of::<GpuInstance>() as u64;
        let states = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ensemble.instances"),
            size: state_bytes,
            usage: wgpu::BufferUsages::STORAGE
                | mappable
                | if direct { wgpu::BufferUsages::MAP_WRITE } else { wgpu::BufferUsages::empty() },
            // A resumed run's states are filled on the GPU, from those kept.
            mapped_at_creation: gpu.resume.is_none(),
        });
        if let Some(resume) = &gpu.resume {
            if let Some(j) = chunk.iter().find(|&&j| spec.instances[j].trace_slot.is_some()) {
                return Err(Error::Gpu(format!(
                    "resumed instance {j} asks for a trace (resumed instances are not traced)"
                )));
            }
            self.resume_kernel(ctx)?.pack(ctx, resume, chunk, &states)?;
        } else {
            let mut view = states
                .slice(..)
                .get_mapped_range_mut()
                .map_err(|e| Error::Gpu(format!("cannot map the instance buffer: {e}")))?;
            write_states(view.slice(..), chunk, spec.instances);
            drop(view);
            states.unmap();
        }
        let ring_bytes = u64::from(n) * (r.poincare_capacity.max(1) as u64) * 8;
        let rings = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ensemble.poincare"),
            size: ring_bytes,
            usage: wgpu::BufferUsages::STORAGE | mappable,
            mapped_at_creation: false,
        });
        let (params, stride, dispatches) = self.dispatch_params(ctx, spec, steps_per_dispatch, shared, n)?;
        let bind = self.bind_group(ctx, shared, &states, &rings, &params);
        let per_submission = dispatches.div_ceil(SUBMISSIONS_PER_BATCH).max(1);
        let submissions = dispatches.div_ceil(per_submission);
        let queries = timestamps.then(|| {
            let set = device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("ensemble.timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * submissions,
            });
            let bytes = u64::from(2 * submissions) * 8;
            let resolve = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ensemble.timestamps.resolve"),
                size: bytes,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            (set, resolve, ctx.readback_buffer(bytes))
        });
        // On the staging path the read-back copies ride in the last submission, saving a
        // round trip: one staging buffer, mapped once, the states then the rings.
        let readback = (!direct).then(|| ctx.readback_buffer(state_bytes + ring_bytes));
        Ok(BatchBuffers {
            states,
            state_bytes,
            rings,
            ring_bytes,
            bind,
            stride,
            dispatches,
            steps_per_dispatch,
            readback,
            queries,
            submissions,
        })
    }

    /// Each dispatch's step window in one uniform buffer, at dynamic offsets `stride` apart.
    fn dispatch_params(
        &self,
        ctx: &GpuContext,
        spec: &EnsembleSpec<'_>,
        steps_per_dispatch: u32,
        shared: &SharedBuffers,
        n: u32,
    ) -> Result<(wgpu::Buffer, u64, u32)> {
        let r = &spec.reducer;
        let total_steps = r.total_steps();
        let per = u64::from(steps_per_dispatch);
        let dispatches = u32_of(total_steps.div_ceil(per), "dispatches")?;
        let align = u64::from(ctx.device.limits().min_uniform_buffer_offset_alignment);
        let stride = (std::mem::size_of::<GpuParams>() as u64).div_ceil(align) * align;
        let density = spec.density.map(|d| (d.beta_lo_rad, d.beta_hi_rad, d.beta_bins));
        let trace_len = if shared.trace_slots > 0 { shared.trace_len } else { 0 };
        let base = GpuParams { trace_every: spec.trace_every.max(1), trace_len, ..GpuParams::for_run(r, n, density)? };
        let mut bytes = vec![0u8; usize_of(stride * u64::from(dispatches), "dispatch parameter bytes")?];
        for d in 0..dispatches {
            let offset = u64::from(d) * per;
            let steps = (total_steps - offset).min(per);
            let p = GpuParams {
                step_offset: u32_of(offset, "step offset")?,
                steps: u32_of(steps, "steps per dispatch")?,
                finalize: u32::from(d + 1 == dispatches),
                ..base
            };
            let at = usize_of(stride * u64::from(d), "dispatch parameter offset")?;
            bytes[at..at + std::mem::size_of::<GpuParams>()].copy_from_slice(bytemuck::bytes_of(&p));
        }
        let buffer = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("ensemble.params"),
            contents: &bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        });
        Ok((buffer, stride, dispatches))
    }

    /// The bind group of one batch (the bindings of `shaders/ensemble.wgsl`).
    fn bind_group(
        &self,
        ctx: &GpuContext,
        shared: &SharedBuffers,
        states: &wgpu::Buffer,
        rings: &wgpu::Buffer,
        params: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("ensemble.bind_group"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: binding::COEFFICIENTS,
                    resource: shared.coefficients.as_entire_binding(),
                },
                wgpu::BindGroupEntry { binding: binding::INSTANCES, resource: states.as_entire_binding() },
                wgpu::BindGroupEntry { binding: binding::POINCARE, resource: rings.as_entire_binding() },
                wgpu::BindGroupEntry { binding: binding::DENSITY, resource: shared.density.as_entire_binding() },
                wgpu::BindGroupEntry { binding: binding::TRACES, resource: shared.traces.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: binding::PARAMS,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: params,
                        offset: 0,
                        size: wgpu::BufferSize::new(std::mem::size_of::<GpuParams>() as u64),
                    }),
                },
            ],
        })
    }

    /// Submits one batch, waits for its results, decodes them, and reads its timestamps.
    #[allow(clippy::too_many_arguments)]
    fn run_batch(
        &self,
        ctx: &GpuContext,
        spec: &EnsembleSpec<'_>,
        variant: KernelVariant,
        chunk: &[usize],
        bufs: &BatchBuffers,
        clock: &mut Clock,
        collector: &mut Collector,
        progress: &mut impl FnMut(f64, f64),
    ) -> Result<()> {
        let pipeline = self.pipeline(ctx, variant)?;
        let first_submit = Instant::now();
        clock.timing.host_setup_s += first_submit.duration_since(clock.phase_end).as_secs_f64();
        let (last_index, last_work) =
            self.submit(ctx, spec, &pipeline, u32_of(chunk.len(), "batch instances")?, bufs, clock, progress)?;
        // The timestamps are resolved in a submission of their own, queued behind the last
        // one. (On lavapipe that submit returns only 0.25-0.5 ms after the kernel has ended;
        // resolving them in the last submission measured the same. Hence timestamps only
        // where asked.)
        let ts_index = bufs.queries.as_ref().map(|(set, resolve, ts_rb)| {
            let mut encoder = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("ensemble.timestamps") });
            encoder.resolve_query_set(set, 0..2 * bufs.submissions, resolve, 0);
            encoder.copy_buffer_to_buffer(resolve, 0, ts_rb, 0, bufs.query_bytes());
            ctx.queue.submit([encoder.finish()])
        });
        let mapped: Vec<&wgpu::Buffer> = match &bufs.readback {
            Some(rb) => vec![rb],
            None => vec![&bufs.states, &bufs.rings],
        };
        let timestamps = clock.timing.kernel_time_from_timestamps;
        // Decoded straight from the mapped memory (no copy of the whole read-back).
        let mapped_at = ctx.map_read_all_after(Some(last_index), &mapped, |views| {
            let mapped_at = Instant::now();
            let (states, ring) = if bufs.readback.is_none() {
                (views[0], views[1])
            } else {
                views[0].split_at(usize_of(bufs.state_bytes, "state bytes")?)
            };
            let states: &[GpuInstance] =
                bytemuck::try_cast_slice(states).map_err(|e| Error::Gpu(format!("read-back states: {e}")))?;
            let ring: &[[f32; 2]] =
                bytemuck::try_cast_slice(ring).map_err(|e| Error::Gpu(format!("read-back rings: {e}")))?;
            collector.decode(states, ring, chunk, &spec.reducer);
            Ok(mapped_at)
        })??;
        let decoded_at = Instant::now();
        if !timestamps {
            clock.timing.kernel_s += mapped_at.duration_since(first_submit).as_secs_f64();
        }
        clock.timing.host_queue_s += mapped_at.duration_since(first_submit).as_secs_f64();
        clock.timing.host_decode_s += decoded_at.duration_since(mapped_at).as_secs_f64();
        if let (Some(index), Some((_, _, ts_rb))) = (ts_index, &bufs.queries) {
            let ts: Vec<u64> =
                ctx.map_read_all_after(Some(index), &[ts_rb], |views| bytemuck::pod_collect_to_vec(views[0]))?;
            clock.timing.kernel_s += ts.chunks(2).map(|p| ctx.timestamp_span_s(p)).sum::<f64>();
        }
        clock.timing.batches += 1;
        clock.done_work += last_work;
        progress(clock.done_work, clock.total_work);
        clock.phase_end = Instant::now();
        clock.timing.host_finish_s += clock.phase_end.duration_since(decoded_at).as_secs_f64();
        Ok(())
    }

    /// Encodes and submits a batch's dispatches in `SUBMISSIONS_PER_BATCH` submissions. One
    /// stays queued behind the one being waited for, so the GPU never idles while the host
    /// reports progress; the last (returned, with its work) is waited for by the mapping.
    #[allow(clippy::too_many_arguments)]
    fn submit(
        &self,
        ctx: &GpuContext,
        spec: &EnsembleSpec<'_>,
        pipeline: &wgpu::ComputePipeline,
        n: u32,
        bufs: &BatchBuffers,
        clock: &mut Clock,
        progress: &mut impl FnMut(f64, f64),
    ) -> Result<(wgpu::SubmissionIndex, f64)> {
        let total_steps = spec.reducer.total_steps();
        let per = u64::from(bufs.steps_per_dispatch);
        let (gx, gy) = ctx.workgroup_grid(n, self.workgroup_size);
        let per_submission = bufs.dispatches.div_ceil(SUBMISSIONS_PER_BATCH).max(1);
        let mut pending: Option<(wgpu::SubmissionIndex, f64)> = None;
        for s in 0..bufs.submissions {
            let mut encoder = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("ensemble.submission") });
            {
                let timestamp_writes = bufs.queries.as_ref().map(|(set, _, _)| wgpu::ComputePassTimestampWrites {
                    query_set: set,
                    beginning_of_pass_write_index: Some(2 * s),
                    end_of_pass_write_index: Some(2 * s + 1),
                });
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("ensemble.pass"),
                    timestamp_writes,
                });
                pass.set_pipeline(pipeline);
                for d in s * per_submission..((s + 1) * per_submission).min(bufs.dispatches) {
                    pass.set_bind_group(0, &bufs.bind, &[u32_of(bufs.stride * u64::from(d), "dynamic offset")?]);
                    pass.dispatch_workgroups(gx, gy, 1);
                    clock.timing.dispatches += 1;
                }
            }
            if let (true, Some(rb)) = (s + 1 == bufs.submissions, &bufs.readback) {
                encoder.copy_buffer_to_buffer(&bufs.states, 0, rb, 0, bufs.state_bytes);
                encoder.copy_buffer_to_buffer(&bufs.rings, 0, rb, bufs.state_bytes, bufs.ring_bytes);
            }
            let index = ctx.queue.submit([encoder.finish()]);
            let first = u64::from(s * per_submission) * per;
            let last = (u64::from((s + 1) * per_submission) * per).min(total_steps);
            if let Some((before, work)) = pending.replace((index, f64::from(n) * (last - first) as f64)) {
                ctx.wait_for(Some(before))?;
                clock.done_work += work;
                progress(clock.done_work, clock.total_work);
            }
        }
        Ok(pending.expect("a batch has at least one submission"))
    }
}
