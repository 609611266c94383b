// The state of one instance as the ensemble kernel keeps it between dispatches
// (ensemble.wgsl), and the fresh state a pass starts from (`fresh_instance`, which
// resume.wgsl uses). Twin: `GpuEnvelope`, `GpuInstance` and `GpuInstance::new` in
// src/gpu/layout.rs.

// Mirrors `GpuEnvelope` (src/gpu/layout.rs): the on-line fit of the log half swing at the
// turning points of one half of the record window (`EnvelopeFit`, src/analysis/envelope.rs).
struct Envelope {
    n: f32,
    mean_t: f32,
    mean_y: f32,
    c_tt: f32,
    c_ty: f32,
    c_yy: f32,
    _pad0: f32,
    _pad1: f32,
}

// Mirrors `GpuInstance` (src/gpu/layout.rs).
struct Instance {
    q: vec4<f32>,
    v: vec4<f32>,
    q_min: vec4<f32>,
    q_max: vec4<f32>,
    sumsq: vec4<f32>,
    sumsq_block: vec4<f32>,
    // early min, early max, late min, late max of beta
    windows: vec4<f32>,
    // first and last level-crossing time (s), unused, unused
    crossing: vec4<f32>,
    coefficient_index: u32,
    // 0 = not diverged
    diverged_step: u32,
    poincare_count: u32,
    crossing_count: u32,
    // airspeed bin of the density map
    density_row: u32,
    // trace slot + 1 (0 = no trace)
    trace_slot: u32,
    _pad0: u32,
    _pad1: u32,
    envelope_early: Envelope,
    envelope_late: Envelope,
    // The record window's latest turning point: time from the record start, beta, and 1
    // once there is one (`Reducer::last_turn`).
    last_turn: vec4<f32>,
    // The Lyapunov shadow (`Lyapunov`, src/analysis/lyapunov.rs): angles and the sum of
    // the logs of its growth; rates and the separation after the last renormalisation; the
    // fit of that sum over the record window.
    shadow_q: vec4<f32>,
    shadow_v: vec4<f32>,
    lyapunov: Envelope,
}

// An instance at (q0, v0) whose reduction has not begun, bit for bit what
// `GpuInstance::new` writes: extremes at -+infinity, every sum and fit zero, no Poincare
// point, no crossing, not diverged (the ensemble kernel starts the Lyapunov shadow at the
// pass's first step).
fn fresh_instance(q0: vec3<f32>, v0: vec3<f32>, coefficient_index: u32, density_row: u32, trace_slot: u32) -> Instance {
    let inf = bitcast<f32>(0x7f800000u);
    var st: Instance;
    st.q = vec4<f32>(q0, 0.0);
    st.v = vec4<f32>(v0, 0.0);
    st.q_min = vec4<f32>(inf, inf, inf, 0.0);
    st.q_max = vec4<f32>(-inf, -inf, -inf, 0.0);
    st.sumsq = vec4<f32>(0.0);
    st.sumsq_block = vec4<f32>(0.0);
    st.windows = vec4<f32>(inf, -inf, inf, -inf);
    st.crossing = vec4<f32>(0.0);
    st.coefficient_index = coefficient_index;
    st.diverged_step = 0u;
    st.poincare_count = 0u;
    st.crossing_count = 0u;
    st.density_row = density_row;
    st.trace_slot = trace_slot;
    st._pad0 = 0u;
    st._pad1 = 0u;
    st.envelope_early = Envelope(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    st.envelope_late = st.envelope_early;
    st.last_turn = vec4<f32>(0.0);
    st.shadow_q = vec4<f32>(0.0);
    st.shadow_v = vec4<f32>(0.0);
    st.lyapunov = st.envelope_early;
    return st;
}
