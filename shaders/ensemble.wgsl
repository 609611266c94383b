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
// Cubic-aero monomials per region (`REGION_MONOMIALS` in src/model/rhs.rs).
const REGION_MONOMIALS: u32 = 9u;
// Steps per event block of a record segment (`record_segment`).
const EVENT_BLOCK: u32 = 32u;
// Boundaries one step may cross in `kink_split_step`: `MAX_KINK_SPLITS` in src/reference/rk4.rs.
const MAX_KINK_SPLITS: u32 = 2u;

const HINGE_LINEAR: u32 = 0u;
const HINGE_FREEPLAY_STANDARD: u32 = 1u;
const HINGE_FREEPLAY_AS_PRINTED: u32 = 2u;
const HINGE_BILINEAR: u32 = 3u;
const HINGE_CUBIC: u32 = 4u;

// Set per pipeline by the engine (src/gpu/ensemble.rs, `KernelVariant`).
override HINGE_KIND: u32 = HINGE_FREEPLAY_STANDARD;
override AERO_ORDER: u32 = 1u;
override TRACES: bool = false;
override DENSITY: bool = false;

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
    // x: hinge law code, y: aerodynamic order (1 or 3); the engine picks the pipeline
    // whose HINGE_KIND and AERO_ORDER equal these, so the shader does not read them.
    modes: vec4<u32>,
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
    // first and last level-crossing time (s), unused, unused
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
var<private> counters: vec4<u32>;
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

// Region of a deflection: +1 above delta, -1 below -delta, 0 inside (selects, no branches).
fn region_of(beta: f32) -> f32 {
    let d = c.hinge_params.x;
    return select(0.0, 1.0, beta > d) - select(0.0, 1.0, beta < -d);
}

// M(beta) with the formula of region s (as `HingeLaw::moment_in_region`).
fn hinge_moment_in_region(beta: f32, s: f32) -> f32 {
    let d = c.hinge_params.x;
    if (HINGE_KIND == HINGE_CUBIC) {
        return c.hinge_params.y * beta + c.extra.x * beta * beta * beta;
    }
    if (HINGE_KIND == HINGE_LINEAR) {
        return c.hinge_params.y * beta;
    }
    let outside = s != 0.0;
    if (HINGE_KIND == HINGE_BILINEAR) {
        return select(c.hinge_params.w * beta, c.hinge_params.z * beta + s * (c.hinge_params.w - c.hinge_params.z) * d, outside);
    }
    if (HINGE_KIND == HINGE_FREEPLAY_AS_PRINTED) {
        return select(0.0, c.hinge_params.z * (beta + s * d), outside);
    }
    return select(0.0, c.hinge_params.z * (beta - s * d), outside);
}

// One region's share of the cubic form, added to the three partial sums (p0, p1, p2) of
// `cubic_aero`, as `RhsCoefficients::cubic_aero_acceleration` (src/model/rhs.rs): the
// downwash there is c0 + c1 xi + c2 y. `r` is a literal at both call sites, so every
// index is a constant; the wing's terms start the sums (the mirror's 0 + s is s).
fn cubic_region(p: CubicSums, r: u32, c0: f32, c1: f32) -> CubicSums {
    let c00 = c0 * c0;
    let c01 = c0 * c1;
    let c11 = c1 * c1;
    let m = r * REGION_MONOMIALS;
    var s = p;
    if (r == 0u) {
        s.p0 = c.cubic_moments[m].xyz * (c00 * c0);
        s.p1 = c.cubic_moments[m + 2u].xyz * c00;
        s.p2 = c.cubic_moments[m + 5u].xyz * c0;
    } else {
        s.p0 = s.p0 + c.cubic_moments[m].xyz * (c00 * c0);
        s.p1 = s.p1 + c.cubic_moments[m + 2u].xyz * c00;
        s.p2 = s.p2 + c.cubic_moments[m + 5u].xyz * c0;
    }
    s.p0 = s.p0 + c.cubic_moments[m + 1u].xyz * (c00 * c1);
    s.p0 = s.p0 + c.cubic_moments[m + 3u].xyz * (c01 * c1);
    s.p0 = s.p0 + c.cubic_moments[m + 6u].xyz * (c11 * c1);
    s.p1 = s.p1 + c.cubic_moments[m + 4u].xyz * c01;
    s.p1 = s.p1 + c.cubic_moments[m + 7u].xyz * c11;
    s.p2 = s.p2 + c.cubic_moments[m + 8u].xyz * c1;
    return s;
}

// The cubic form by powers of c2 (shared by the regions): p0 + c2 p1 + c2^2 p2, where p0
// holds the monomials without c2, p1 those with c2 once (divided by c2), p2 those with
// c2^2 and the regions' common c2^3 moment (divided by c2^2). Three independent sums
// instead of one chain of 19 terms, and c2 multiplied in once instead of per monomial.
struct CubicSums {
    p0: vec3<f32>,
    p1: vec3<f32>,
    p2: vec3<f32>,
}

// The third-order piston term: the wing's form (no control rotation in its downwash), the
// control surface's, and their common c2^3 term.
fn cubic_aero(x: vec3<f32>, y: vec3<f32>) -> vec3<f32> {
    let u = c.hinge_vector.w;
    let c2 = y.x;
    let zero = vec3<f32>(0.0);
    var s = cubic_region(CubicSums(zero, zero, zero), 0u, u * x.y + c.cubic_offsets.x * y.y, y.y);
    s = cubic_region(s, 1u, u * (x.y + x.z) + c.cubic_offsets.y * y.y, y.y + y.z);
    let p2 = s.p2 + c.cubic_moments[2u * REGION_MONOMIALS].xyz * c2;
    return s.p0 + s.p1 * c2 + p2 * (c2 * c2);
}

// q'' with hinge moment m.
fn acceleration_with(x: vec3<f32>, y: vec3<f32>, m: f32) -> vec3<f32> {
    var aero3 = vec3<f32>(0.0, 0.0, 0.0);
    if (AERO_ORDER == 3u) {
        aero3 = cubic_aero(x, y);
    }
    let stiff = c.stiffness[0].xyz * x.x + c.stiffness[1].xyz * x.y + c.stiffness[2].xyz * x.z;
    let damp = c.damping[0].xyz * y.x + c.damping[1].xyz * y.y + c.damping[2].xyz * y.z;
    return aero3 - stiff - damp - c.hinge_vector.xyz * m;
}

// q'' with the hinge region taken from the state.
fn acceleration(x: vec3<f32>, y: vec3<f32>) -> vec3<f32> {
    return acceleration_with(x, y, hinge_moment_in_region(x.z, region_of(x.z)));
}

struct State {
    q: vec3<f32>,
    v: vec3<f32>,
}

// One RK4 step of h with the hinge region held at s (as `rk4_step_in_region`).
fn rk4_held(x: vec3<f32>, y: vec3<f32>, h: f32, s: f32) -> State {
    let half = h * 0.5;
    let sixth = h / 6.0;
    let a1 = acceleration_with(x, y, hinge_moment_in_region(x.z, s));
    let q2 = x + half * y;
    let v2 = y + half * a1;
    let a2 = acceleration_with(q2, v2, hinge_moment_in_region(q2.z, s));
    let q3 = x + half * v2;
    let v3 = y + half * a2;
    let a3 = acceleration_with(q3, v3, hinge_moment_in_region(q3.z, s));
    let q4 = x + h * v3;
    let v4 = y + h * a3;
    let a4 = acceleration_with(q4, v4, hinge_moment_in_region(q4.z, s));
    return State(x + sixth * (y + 2.0 * (v2 + v3) + v4), y + sixth * (a1 + 2.0 * (a2 + a3) + a4));
}

// The step of a law whose moment jumps at +-delta, split where beta crosses a boundary,
// as `kink_split_step` (src/reference/rk4.rs), operation by operation.
fn kink_split_step() {
    let d = c.hinge_params.x;
    var x = q;
    var y = v;
    var left = dt;
    var region = region_of(q.z);
    for (var split = 0u; split < MAX_KINK_SPLITS; split = split + 1u) {
        let p = rk4_held(x, y, left, region);
        let landed = region_of(p.q.z);
        // A non-finite piece ends the step as it is, so the divergence is flagged.
        if (landed == region || non_finite(p.q) || non_finite(p.v)) {
            qn = p.q;
            vn = p.v;
            return;
        }
        var boundary = select(-d, d, region > 0.0);
        var next = 0.0;
        if (region == 0.0) {
            boundary = select(-d, d, landed > 0.0);
            next = landed;
        }
        let h0 = left * ((boundary - x.z) / (p.q.z - x.z));
        let m0 = rk4_held(x, y, h0, region);
        let newton = h0 - (m0.q.z - boundary) / m0.v.z;
        let h = select(clamp(newton, 0.0, left), 0.0, non_finite1(newton));
        let m = rk4_held(x, y, h, region);
        x = m.q;
        y = m.v;
        left = left - h;
        region = next;
    }
    let p = rk4_held(x, y, left, region);
    qn = p.q;
    vn = p.v;
}

// IEEE exponent all ones: infinity or NaN (WGSL may assume neither exists, so no x != x).
fn non_finite(x: vec3<f32>) -> bool {
    let e = vec3<u32>(0x7f800000u);
    return any((bitcast<vec3<u32>>(x) & e) == e);
}

fn non_finite1(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) == 0x7f800000u;
}

// One RK4 step (as rk4_step; split at the jumps of the printed free-play law, as
// kink_split_step) from (q, v) into (qn, vn); step n is the 1-based index of the step.
// False, with the step recorded, when the new state is not finite or beyond the bound.
fn advance(n: u32) -> bool {
    if (HINGE_KIND == HINGE_FREEPLAY_AS_PRINTED) {
        kink_split_step();
    } else {
        let half = half_dt;
        let sixth = sixth_dt;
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
        qn = q + sixth * (v + 2.0 * (v2 + v3) + v4);
        vn = v + sixth * (a1 + 2.0 * (a2 + a3) + a4);
    }
    // One test of the sum instead of six (as `Reducer::push`): a non-finite component
    // makes the sum non-finite, and finite ones overflow it only far beyond divergence.
    if (non_finite1(qn.x + qn.y + qn.z + vn.x + vn.y + vn.z) || abs(qn.z) > divergence_bound) {
        counters.y = n;
        return false;
    }
    return true;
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

// A turning point of beta (beta_dot changes sign) in the step from (q, v) to (qn, vn): a
// point of the Poincare section beta_dot = 0.
fn turned() -> bool {
    let v0 = v.z;
    let v1 = vn.z;
    return (v0 > 0.0 && v1 <= 0.0) || (v0 < 0.0 && v1 >= 0.0);
}

// The reductions every recorded step makes: bounds and sums of squares; a turning point's
// bracket is kept for `store_kept`, which interpolates and stores it at the end of the
// event block (a CPU rasteriser runs a conditional block under a mask on every step;
// without the interpolation and the scattered store the kernel ran 7-10 % faster).
fn record(n: u32, event: bool) {
    q_min = min(q_min, qn);
    q_max = max(q_max, qn);
    sumsq_block = sumsq_block + qn * qn;
    kept = select(kept, vec4<f32>(q.z, v.z, qn.z, vn.z), event);
    kept_n = select(kept_n, n, event);
}

// The kept turning point, if any, interpolated within its step (maxima and minima of beta)
// and stored in the Poincare ring: the same operations `Reducer::record` makes at the step.
fn store_kept() {
    if (kept_n != 0u) {
        let v0 = kept.y;
        let v1 = kept.w;
        let s = v0 / (v0 - v1);
        let value = hermite(kept.x, v0 * dt, kept.z, v1 * dt, s);
        let t = (f32(kept_n - 1u) + s) * dt;
        let capacity = params.poincare_capacity;
        if (capacity > 0u) {
            // A maximum (beta_dot turned down) has a positive time, a minimum a negative one.
            var tt = t;
            if (!(v0 > 0.0)) {
                tt = -t;
            }
            poincare[ring_base + ring_slot] = vec2<f32>(tt, value);
            // The ring position wraps by a compare, not `%` (integer division is slow on a
            // CPU rasteriser).
            ring_slot = select(ring_slot + 1u, 0u, ring_slot + 1u == capacity);
        }
        counters.z = counters.z + 1u;
        if (DENSITY) {
            let bins = params.density_beta_bins;
            let bin = (value - params.density_beta_lo) * params.density_beta_scale;
            if (bin >= 0.0 && bin < f32(bins)) {
                atomicAdd(&density[density_row * bins + u32(bin)], 1u);
            }
        }
        kept_n = 0u;
    }
}

fn trace(n: u32) {
    if (TRACES) {
        if (trace_slot != 0u && n % params.trace_every == 0u) {
            let sample = n / params.trace_every;
            if (sample < params.trace_len) {
                let at = 2u * ((trace_slot - 1u) * params.trace_len + sample);
                traces[at] = vec4<f32>(qn, f32(n) * dt);
                traces[at + 1u] = vec4<f32>(vn, 0.0);
            }
        }
    }
}

// Steps `first + 1 ..= last`, all in the transient.
fn transient_segment(first: u32, last: u32) {
    for (var n = first + 1u; n <= last; n = n + 1u) {
        if (!advance(n)) {
            break;
        }
        trace(n);
        q = qn;
        v = vn;
    }
}

// Steps `first + 1 ..= last`, all in one half of the record window: the first half tracks
// its bounds of beta; the second half its own bounds and the upward crossings of the first
// half's mid level (the first half is complete by then). `late` is a literal at both call
// sites, so each inlined copy holds only its own half's per-step work.
//
// The steps run in blocks of at most EVENT_BLOCK, each ending with `store_kept`. A block
// keeps one turning point; a lane that meets a second one leaves the block before the step
// is taken up, stores the first, and computes the step again from the same state (the
// same bits). Turning points of an oscillation are about half a period apart (97 steps
// in the bench case at 1e-4 s), so that is rare.
fn record_segment(first: u32, last: u32, late: bool) {
    let level = (windows.x + windows.y) / 2.0;
    var n = first + 1u;
    loop {
        if (n > last || counters.y != 0u) {
            break;
        }
        // (n <= last here, so this cannot wrap.)
        let block_end = n + min(last - n, EVENT_BLOCK - 1u);
        loop {
            if (n > block_end) {
                break;
            }
            if (!advance(n)) {
                break;
            }
            let event = turned();
            if (event && kept_n != 0u) {
                break;
            }
            record(n, event);
            if (late) {
                windows.z = min(windows.z, qn.z);
                windows.w = max(windows.w, qn.z);
                let crossed = q.z < level && qn.z >= level;
                let at = vec3<f32>(f32(n - 1u), level - q.z, qn.z - q.z);
                let first_time = crossed && counters.w == 0u;
                first_cross = select(first_cross, at, first_time);
                first_cross_step = select(first_cross_step, n, first_time);
                last_cross = select(last_cross, at, crossed);
                last_cross_step = select(last_cross_step, n, crossed);
                counters.w = counters.w + select(0u, 1u, crossed);
            } else {
                windows.x = min(windows.x, qn.z);
                windows.y = max(windows.y, qn.z);
            }
            trace(n);
            q = qn;
            v = vn;
            n = n + 1u;
        }
        store_kept();
    }
}

fn crossing_time(at: vec3<f32>) -> f32 {
    let s = at.y / at.z;
    return (at.x + s) * dt;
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
    index = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if (index >= params.n_instances) {
        return;
    }
    var st = instances[index];
    if (st.counters.y != 0u) {
        return; // diverged earlier: frozen
    }
    c = coefficients[st.counters.x];
    dt = params.dt;
    half_dt = dt * 0.5;
    sixth_dt = dt / 6.0;
    divergence_bound = params.divergence_bound;
    density_row = st.extra.x;
    trace_slot = st.extra.z;
    q = st.q.xyz;
    v = st.v.xyz;
    q_min = st.q_min.xyz;
    q_max = st.q_max.xyz;
    sumsq = st.sumsq.xyz;
    sumsq_block = st.sumsq_block.xyz;
    windows = st.windows;
    crossing = st.crossing.xy;
    counters = st.counters;
    ring_base = index * params.poincare_capacity;
    ring_slot = counters.z % max(params.poincare_capacity, 1u);
    first_cross_step = 0u;
    last_cross_step = 0u;
    kept_n = 0u;
    let transient = params.transient_steps;
    let half_record = params.record_steps / 2u;
    let flush = params.flush_interval;
    let end = params.step_offset + params.steps;
    var done = params.step_offset;
    // Each pass ends a segment strictly after `done` (see the bounds argument at the top).
    loop {
        if (done >= end || counters.y != 0u) {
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
            if (counters.y == 0u && (done - transient) % flush == 0u) {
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
