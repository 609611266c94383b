// The ensemble kernel: one invocation = one wing instance, marched with fixed-step RK4 in
// f32 and reduced on line. It follows `RhsCoefficients::acceleration_in_region`,
// `rk4_step` and `Reducer::push` (src/model/rhs.rs, src/reference/rk4.rs,
// src/analysis/mod.rs) operation by operation, so the CPU f32 mirror can check it tightly.
//
// The coefficients are computed on the CPU in f64 (one block per airspeed and structure)
// and rounded to f32 once; the shader only evaluates them. Simulated time is always the
// step index times dt, never a running sum.
//
// The hinge law, the aerodynamic order and the optional outputs (traces, density) are
// pipeline-overridable constants, so each pipeline holds only the code its instances run:
// a software rasteriser such as lavapipe executes both sides of every branch under a lane
// mask, so a branch that no lane takes still costs its whole body there.
//
// The step loop is split into segments (transient, early record window, late record
// window, each cut at the sum-of-squares flush boundaries). Every lane of a dispatch
// shares the segment boundaries, since they come from the uniform params, so no lane
// waits on another; and the per-step work is only what that segment needs.
//
// Every loop is bounded: each segment loop runs at most `params.steps` steps (a uniform);
// an event block runs at most EVENT_BLOCK steps, and every pass over the blocks of a
// record segment takes up at least one step of each live lane (the pass starts with no
// turning point kept, so its first step cannot be turned back) or ends that lane by
// divergence; the segment loop advances at least one step per pass; and the
// kink-splitting loop runs at most the constant MAX_KINK_SPLITS passes. So the module may
// be created without loop bounding.

// Set per adapter by the engine (`EnsembleEngine::with_workgroup_size`); this default is
// `ENSEMBLE_WORKGROUP_SIZE` in src/gpu/shaders.rs.
override WORKGROUP_SIZE: u32 = 64u;

// Set per pipeline by the engine (src/gpu/ensemble.rs, `KernelVariant`).
override HINGE_KIND: u32 = HINGE_FREEPLAY_STANDARD;
override AERO_ORDER: u32 = 1u;
override TRACES: bool = false;
override DENSITY: bool = false;
override LYAPUNOV: bool = false;

// Mirrors `GpuCoefficients` (src/gpu/layout.rs).
struct Coefficients {
    // Columns of A^-1 (D' + 2 rho a lambda U Kt); w unused. (Column form gives each
    // component the same operation order as the row-wise CPU mirror.)
    stiffness: array<vec4<f32>, 3>,
    // Columns of A^-1 (B + 2 rho a lambda Ct); w unused.
    damping: array<vec4<f32>, 3>,
    // A^-1 e_beta in xyz; w = airspeed (m/s).
    hinge_vector: vec4<f32>,
    // delta (rad), linear slope, outer slope, inner slope (N m/rad).
    hinge_params: vec4<f32>,
    // Signed cubic hinge coefficient (N m/rad^3).
    hinge_cubic: f32,
    // The cubic pressure coefficient c3 (already inside `cubic_moments`; kept for reading).
    cubic_pressure: f32,
    _pad0: f32,
    _pad1: f32,
    // The engine picks the pipeline whose HINGE_KIND and AERO_ORDER equal these, so the
    // shader does not read them.
    hinge_kind: u32,
    aero_order: u32,
    _pad2: u32,
    _pad3: u32,
    // x0 - x_f of the cubic-aero regions (wing, control surface), unused, unused.
    cubic_offsets: vec4<f32>,
    // Region r, monomial m at r * REGION_MONOMIALS + m, then the regions' common c2^3: the
    // moment (-c3 included) in xyz.
    cubic_moments: array<vec4<f32>, 19>,
}

// Mirrors `GpuParams` (src/gpu/layout.rs). One per dispatch, at a dynamic offset.
struct Params {
    dt: f32,
    divergence_bound: f32,
    density_beta_lo: f32,
    density_beta_scale: f32,
    step_offset: u32,
    steps: u32,
    transient_steps: u32,
    record_steps: u32,
    n_instances: u32,
    poincare_capacity: u32,
    density_beta_bins: u32,
    flush_interval: u32,
    amplitude_floor: f32,
    finalize: u32,
    trace_every: u32,
    trace_len: u32,
    lyapunov_renorm_steps: u32,
    lyapunov_separation: f32,
    lyapunov_rate_weight_s: f32,
    lyapunov_relative_separation: f32,
}

// `Envelope` and `Instance`, the state each invocation reads and writes, are in
// instance.wgsl (shared with resume.wgsl).

@group(0) @binding(0) var<storage, read> coefficients: array<Coefficients>;
@group(0) @binding(1) var<storage, read_write> instances: array<Instance>;
// (t, beta) per point, t negative for a minimum; capacity per instance.
@group(0) @binding(2) var<storage, read_write> poincare: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read_write> density: array<atomic<u32>>;
@group(0) @binding(4) var<uniform> params: Params;
// Decimated trajectories of the traced instances: per sample (q, t) then (v, 0).
@group(0) @binding(5) var<storage, read_write> traces: array<vec4<f32>>;

// This invocation's coefficient block and state, in registers for the whole dispatch.
var<private> c: Coefficients;
var<private> dt: f32;
// dt / 2, dt / 6 and the divergence bound, read or computed once per dispatch: a uniform
// read inside the step loop is a bounds-checked gather on every step on lavapipe, and the
// division was not hoisted out of the loop there (the same values as at each step).
var<private> half_dt: f32;
var<private> sixth_dt: f32;
var<private> divergence_bound: f32;
var<private> q: vec3<f32>;
var<private> v: vec3<f32>;
var<private> qn: vec3<f32>;
var<private> vn: vec3<f32>;
var<private> q_min: vec3<f32>;
var<private> q_max: vec3<f32>;
var<private> sumsq: vec3<f32>;
var<private> sumsq_block: vec3<f32>;
var<private> windows: vec4<f32>;
var<private> crossing: vec2<f32>;
var<private> diverged_step: u32;
var<private> poincare_count: u32;
var<private> crossing_count: u32;
var<private> envelope_early: Envelope;
var<private> envelope_late: Envelope;
var<private> last_turn: vec4<f32>;
// Level crossings of this dispatch, kept as (step, numerator, denominator) and turned into
// times once at its end: the same operations as at the crossing, without a division in
// every step (a masked division is paid by every lane on every step on a CPU rasteriser).
var<private> first_cross: vec3<f32>;
var<private> first_cross_step: u32;
var<private> last_cross: vec3<f32>;
var<private> last_cross_step: u32;
var<private> index: u32;
var<private> density_row: u32;
var<private> trace_slot: u32;
// This instance's Poincare ring: first element, and the slot of the next point.
var<private> ring_base: u32;
var<private> ring_slot: u32;
// The turning point kept in this event block: (beta, beta_dot) before and after its step,
// and the step (0 = none; steps are 1-based).
var<private> kept: vec4<f32>;
var<private> kept_n: u32;
// The Lyapunov shadow (only where LYAPUNOV): its state, the sum of the logs of its growth,
// the separation after the last renormalisation, the fit, the rate weight of the norm, and
// the steps left to the next renormalisation.
var<private> sq: vec3<f32>;
var<private> sv: vec3<f32>;
var<private> log_sum: f32;
var<private> separation: f32;
var<private> lyapunov: Envelope;
var<private> rate_weight: f32;
var<private> renorm_left: u32;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    index = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if (index >= params.n_instances) {
        return;
    }
    var st = instances[index];
    if (st.diverged_step != 0u) {
        return; // diverged earlier: frozen
    }
    c = coefficients[st.coefficient_index];
    dt = params.dt;
    half_dt = dt * 0.5;
    sixth_dt = dt / 6.0;
    divergence_bound = params.divergence_bound;
    density_row = st.density_row;
    trace_slot = st.trace_slot;
    q = st.q.xyz;
    v = st.v.xyz;
    q_min = st.q_min.xyz;
    q_max = st.q_max.xyz;
    sumsq = st.sumsq.xyz;
    sumsq_block = st.sumsq_block.xyz;
    windows = st.windows;
    crossing = st.crossing.xy;
    diverged_step = st.diverged_step;
    poincare_count = st.poincare_count;
    crossing_count = st.crossing_count;
    envelope_early = st.envelope_early;
    envelope_late = st.envelope_late;
    last_turn = st.last_turn;
    ring_base = index * params.poincare_capacity;
    ring_slot = poincare_count % max(params.poincare_capacity, 1u);
    first_cross_step = 0u;
    last_cross_step = 0u;
    kept_n = 0u;
    if (LYAPUNOV) {
        rate_weight = params.lyapunov_rate_weight_s;
        let every = params.lyapunov_renorm_steps;
        renorm_left = every - params.step_offset % every;
        sq = st.shadow_q.xyz;
        sv = st.shadow_v.xyz;
        log_sum = st.shadow_q.w;
        separation = st.shadow_v.w;
        lyapunov = st.lyapunov;
        if (params.step_offset == 0u) {
            shadow_started();
        }
    }
    let transient = params.transient_steps;
    let half_record = params.record_steps / 2u;
    let flush = params.flush_interval;
    let end = params.step_offset + params.steps;
    var done = params.step_offset;
    // Each pass ends a segment strictly after `done` (see the bounds argument at the top).
    loop {
        if (done >= end || diverged_step != 0u) {
            break;
        }
        if (done < transient) {
            let to = min(end, transient);
            transient_segment(done, to);
            done = to;
        } else {
            let kk = done - transient;
            var to = min(end, transient + (kk / flush + 1u) * flush);
            if (kk < half_record) {
                to = min(to, transient + half_record);
                record_segment(done, to, false);
            } else {
                record_segment(done, to, true);
            }
            done = to;
            if (diverged_step == 0u && (done - transient) % flush == 0u) {
                sumsq = sumsq + sumsq_block;
                sumsq_block = vec3<f32>(0.0);
            }
        }
    }
    if (first_cross_step != 0u) {
        crossing.x = crossing_time(first_cross);
    }
    if (last_cross_step != 0u) {
        crossing.y = crossing_time(last_cross);
    }
    st.q = vec4<f32>(q, 0.0);
    st.v = vec4<f32>(v, 0.0);
    st.q_min = vec4<f32>(q_min, 0.0);
    st.q_max = vec4<f32>(q_max, 0.0);
    st.sumsq = vec4<f32>(sumsq, 0.0);
    st.sumsq_block = vec4<f32>(sumsq_block, 0.0);
    st.windows = windows;
    st.crossing = vec4<f32>(crossing, 0.0, 0.0);
    st.diverged_step = diverged_step;
    st.poincare_count = poincare_count;
    st.crossing_count = crossing_count;
    st.envelope_early = envelope_early;
    st.envelope_late = envelope_late;
    st.last_turn = last_turn;
    if (LYAPUNOV) {
        st.shadow_q = vec4<f32>(sq, log_sum);
        st.shadow_v = vec4<f32>(sv, separation);
        st.lyapunov = lyapunov;
    }
    // The host classifies from these accumulators (src/analysis/classify.rs).
    if (params.finalize != 0u || st.diverged_step != 0u) {
        st.sumsq = st.sumsq + st.sumsq_block;
        st.sumsq_block = vec4<f32>(0.0);
    }
    instances[index] = st;
}
