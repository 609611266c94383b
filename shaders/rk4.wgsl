// The fixed-step RK4 march in f32: one step with the hinge region held, the step split
// at the printed free-play law's jumps, and the step of the ensemble with its divergence
// check. The twin of src/reference/rk4.rs (`rk4_step`, `kink_split_step`), operation by
// operation.

// Boundaries one step may cross in `kink_split_step`: `MAX_KINK_SPLITS` in src/reference/rk4.rs.
const MAX_KINK_SPLITS: u32 = 2u;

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

// One RK4 step (as `step`: split at the jumps of the printed free-play law, as
// kink_split_step) from (q, v) into (qn, vn).
fn step_only() {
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
}

// `step_only`, then the divergence check; step n is the 1-based index of the step.
// False, with the step recorded, when the new state is not finite or beyond the bound.
fn advance(n: u32) -> bool {
    step_only();
    // One test of the sum instead of six (as `Reducer::push`): a non-finite component
    // makes the sum non-finite, and finite ones overflow it only far beyond divergence.
    if (non_finite1(qn.x + qn.y + qn.z + vn.x + vn.y + vn.z) || abs(qn.z) > divergence_bound) {
        diverged_step = n;
        return false;
    }
    return true;
}
