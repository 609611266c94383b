// The ensemble kernel: one invocation = one wing instance, marched with fixed-step RK4 in
// f32 and reduced on line. It follows `RhsCoefficients::acceleration_in_region`,
// `rk4_step` and `Reducer::push` (src/model/rhs.rs, src/reference/rk4.rs,
// src/analysis/mod.rs) operation by operation, so the CPU f32 mirror can check it tightly.
//
// The coefficients are computed on the CPU in f64 (one block per airspeed and structure)
// and rounded to f32 once; the shader only evaluates them. Simulated time is always the
// step index times dt, never a running sum.
//
// Every loop is bounded: the step loop by `params.steps` (a uniform), the quadrature loop
// by the constant GAUSS_POINTS; so the module may be created without loop bounding.

const WORKGROUP_SIZE: u32 = 64u;
const GAUSS_POINTS: u32 = 18u;

const HINGE_LINEAR: u32 = 0u;
const HINGE_FREEPLAY_STANDARD: u32 = 1u;
const HINGE_FREEPLAY_AS_PRINTED: u32 = 2u;
const HINGE_BILINEAR: u32 = 3u;
const HINGE_CUBIC: u32 = 4u;

const CLASS_DECAY: u32 = 0u;
const CLASS_LCO: u32 = 1u;
const CLASS_DIVERGENT: u32 = 2u;
const CLASS_RUNNING: u32 = 3u;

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
    // x: signed cubic hinge coefficient (N m/rad^3), y: cubic pressure coefficient c3.
    extra: vec4<f32>,
    // x: hinge law code, y: aerodynamic order (1 or 3).
    modes: vec4<u32>,
    // Per Gauss point: y, x - x_f, ctrl, (x - x_h) ctrl.
    gauss_downwash: array<vec4<f32>, 18>,
    // Per Gauss point: weight A^-1 phi in xyz.
    gauss_force: array<vec4<f32>, 18>,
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
    decay_ratio: f32,
    growth_ratio: f32,
    finalize: u32,
    trace_every: u32,
    trace_len: u32,
    _pad0: u32,
    _pad1: u32,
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
    // first and last level-crossing time (s)
    crossing: vec4<f32>,
    // coefficient index, diverged step (0 = none), Poincare count, crossing count
    counters: vec4<u32>,
    // density row (airspeed bin), class, trace slot + 1 (0 = no trace), unused
    extra: vec4<u32>,
}

@group(0) @binding(0) var<storage, read> coefficients: array<Coefficients>;
@group(0) @binding(1) var<storage, read_write> instances: array<Instance>;
// (t, beta) per point, t negative for a minimum; capacity per instance.
@group(0) @binding(2) var<storage, read_write> poincare: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read_write> density: array<atomic<u32>>;
@group(0) @binding(4) var<uniform> params: Params;
// Decimated trajectories of the traced instances: per sample (q, t) then (v, 0).
@group(0) @binding(5) var<storage, read_write> traces: array<vec4<f32>>;

// This invocation's coefficient block, loaded once per dispatch.
var<private> c: Coefficients;

fn hinge_moment(beta: f32) -> f32 {
    let kind = c.modes.x;
    let d = c.hinge_params.x;
    if (kind == HINGE_CUBIC) {
        return c.hinge_params.y * beta + c.extra.x * beta * beta * beta;
    }
    if (kind == HINGE_LINEAR) {
        return c.hinge_params.y * beta;
    }
    // Region: +1 above delta, -1 below -delta, 0 inside (selects, no divergent branches).
    let s = select(0.0, 1.0, beta > d) - select(0.0, 1.0, beta < -d);
    let outside = s != 0.0;
    if (kind == HINGE_BILINEAR) {
        return select(c.hinge_params.w * beta, c.hinge_params.z * beta + s * (c.hinge_params.w - c.hinge_params.z) * d, outside);
    }
    if (kind == HINGE_FREEPLAY_AS_PRINTED) {
        return select(0.0, c.hinge_params.z * (beta + s * d), outside);
    }
    return select(0.0, c.hinge_params.z * (beta - s * d), outside);
}

fn acceleration(q: vec3<f32>, v: vec3<f32>) -> vec3<f32> {
    let m = hinge_moment(q.z);
    var aero3 = vec3<f32>(0.0, 0.0, 0.0);
    if (c.modes.y == 3u) {
        let u = c.hinge_vector.w;
        let c3 = c.extra.y;
        for (var p = 0u; p < GAUSS_POINTS; p = p + 1u) {
            let d = c.gauss_downwash[p];
            let w = u * (q.y + d.z * q.z) + d.x * v.x + d.y * v.y + d.w * v.z;
            let w3 = w * w * w;
            aero3 = aero3 - c3 * w3 * c.gauss_force[p].xyz;
        }
    }
    let stiff = c.stiffness[0].xyz * q.x + c.stiffness[1].xyz * q.y + c.stiffness[2].xyz * q.z;
    let damp = c.damping[0].xyz * v.x + c.damping[1].xyz * v.y + c.damping[2].xyz * v.z;
    return aero3 - stiff - damp - c.hinge_vector.xyz * m;
}

// IEEE exponent all ones: infinity or NaN (WGSL may assume neither exists, so no x != x).
fn non_finite(x: vec3<f32>) -> bool {
    let e = vec3<u32>(0x7f800000u);
    return any((bitcast<vec3<u32>>(x) & e) == e);
}

fn hermite(y0: f32, m0: f32, y1: f32, m1: f32, s: f32) -> f32 {
    let s2 = s * s;
    let s3 = s2 * s;
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = 3.0 * s2 - 2.0 * s3;
    let h11 = s3 - s2;
    return h00 * y0 + h10 * m0 + h01 * y1 + h11 * m1;
}

fn classify(st: Instance) -> u32 {
    if (st.counters.y != 0u) {
        return CLASS_DIVERGENT;
    }
    let amp_early = 0.5 * (st.windows.y - st.windows.x);
    let amp_late = 0.5 * (st.windows.w - st.windows.z);
    if (!(amp_late >= params.amplitude_floor)) {
        return CLASS_DECAY;
    }
    if (amp_late < params.decay_ratio * amp_early) {
        return CLASS_DECAY;
    }
    if (amp_late > params.growth_ratio * amp_early) {
        return CLASS_DIVERGENT;
    }
    return CLASS_LCO;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if (index >= params.n_instances) {
        return;
    }
    var st = instances[index];
    if (st.counters.y != 0u) {
        return; // diverged earlier: frozen
    }
    c = coefficients[st.counters.x];
    let dt = params.dt;
    let half = dt * 0.5;
    let sixth = dt / 6.0;
    // Everything the step loop touches lives in registers until the loop ends.
    let transient = params.transient_steps;
    let half_record = params.record_steps / 2u;
    let flush = params.flush_interval;
    let capacity = params.poincare_capacity;
    let bins = params.density_beta_bins;
    let bound = params.divergence_bound;
    let trace_slot = st.extra.z;
    var q = st.q.xyz;
    var v = st.v.xyz;
    var q_min = st.q_min.xyz;
    var q_max = st.q_max.xyz;
    var sumsq = st.sumsq.xyz;
    var sumsq_block = st.sumsq_block.xyz;
    var windows = st.windows;
    var crossing = st.crossing.xy;
    var counters = st.counters;
    for (var k = 0u; k < params.steps; k = k + 1u) {
        let n = params.step_offset + k + 1u;
        // RK4, as rk4_step.
        let a1 = acceleration(q, v);
        let q2 = q + half * v;
        let v2 = v + half * a1;
        let a2 = acceleration(q2, v2);
        let q3 = q + half * v2;
        let v3 = v + half * a2;
        let a3 = acceleration(q3, v3);
        let q4 = q + dt * v3;
        let v4 = v + dt * a3;
        let a4 = acceleration(q4, v4);
        let qn = q + sixth * (v + 2.0 * (v2 + v3) + v4);
        let vn = v + sixth * (a1 + 2.0 * (a2 + a3) + a4);
        if (non_finite(qn) || non_finite(vn) || abs(qn.z) > bound) {
            counters.y = n;
            break;
        }
        if (n > transient) {
            let kk = n - transient;
            q_min = min(q_min, qn);
            q_max = max(q_max, qn);
            sumsq_block = sumsq_block + qn * qn;
            if (kk % flush == 0u) {
                sumsq = sumsq + sumsq_block;
                sumsq_block = vec3<f32>(0.0);
            }
            let beta = qn.z;
            let early = kk <= half_record;
            if (early) {
                windows.x = min(windows.x, beta);
                windows.y = max(windows.y, beta);
            } else {
                windows.z = min(windows.z, beta);
                windows.w = max(windows.w, beta);
            }
            let b0 = q.z;
            let v0 = v.z;
            let v1 = vn.z;
            let turned_down = v0 > 0.0 && v1 <= 0.0;
            let turned_up = v0 < 0.0 && v1 >= 0.0;
            if (turned_down || turned_up) {
                let s = v0 / (v0 - v1);
                let value = hermite(b0, v0 * dt, beta, v1 * dt, s);
                let t = (f32(n - 1u) + s) * dt;
                if (capacity > 0u) {
                    let slot = counters.z % capacity;
                    var tt = t;
                    if (!turned_down) {
                        tt = -t;
                    }
                    poincare[index * capacity + slot] = vec2<f32>(tt, value);
                }
                counters.z = counters.z + 1u;
                if (bins > 0u) {
                    let bin = (value - params.density_beta_lo) * params.density_beta_scale;
                    if (bin >= 0.0 && bin < f32(bins)) {
                        atomicAdd(&density[st.extra.x * bins + u32(bin)], 1u);
                    }
                }
            }
            if (!early) {
                let level = (windows.x + windows.y) / 2.0;
                if (b0 < level && beta >= level) {
                    let s = (level - b0) / (beta - b0);
                    let t = (f32(n - 1u) + s) * dt;
                    if (counters.w == 0u) {
                        crossing.x = t;
                    }
                    crossing.y = t;
                    counters.w = counters.w + 1u;
                }
            }
        }
        if (trace_slot != 0u && n % params.trace_every == 0u) {
            let sample = n / params.trace_every;
            if (sample < params.trace_len) {
                let at = 2u * ((trace_slot - 1u) * params.trace_len + sample);
                traces[at] = vec4<f32>(qn, f32(n) * dt);
                traces[at + 1u] = vec4<f32>(vn, 0.0);
            }
        }
        q = qn;
        v = vn;
    }
    st.q = vec4<f32>(q, 0.0);
    st.v = vec4<f32>(v, 0.0);
    st.q_min = vec4<f32>(q_min, 0.0);
    st.q_max = vec4<f32>(q_max, 0.0);
    st.sumsq = vec4<f32>(sumsq, 0.0);
    st.sumsq_block = vec4<f32>(sumsq_block, 0.0);
    st.windows = windows;
    st.crossing = vec4<f32>(crossing, 0.0, 0.0);
    st.counters = counters;
    if (params.finalize != 0u || st.counters.y != 0u) {
        st.sumsq = st.sumsq + st.sumsq_block;
        st.sumsq_block = vec4<f32>(0.0);
        st.extra.y = classify(st);
    } else {
        st.extra.y = CLASS_RUNNING;
    }
    instances[index] = st;
}
