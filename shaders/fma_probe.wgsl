// FLOP-rate probe: independent fused multiply-add chains, so the adapter's attainable f32
// rate can be measured. The entry points differ only in how many chains each invocation
// carries (8, 12 or 16, as 2, 3 or 4 vec4 accumulators): too few leave the FMA units
// waiting on latency, too many spill registers, and where the balance lies depends on the
// adapter, so the bench runs all three and keeps the best. The chains are interleaved
// round by round: an out-of-order CPU (lavapipe) overlaps only what its scheduling window
// holds. FLOPs = invocations * iterations * UNROLL * chains * 2. A backend may split each
// FMA into a multiply and an add: lavapipe 22.3 does (its JIT code has no FMA instruction),
// as it does in the ensemble kernel, so the two are still counted alike there.

const WORKGROUP_SIZE: u32 = 64u;
const UNROLL: u32 = 8u;

struct ProbeParams {
    iterations: u32,
    n: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read_write> sink: array<f32>;
@group(0) @binding(1) var<uniform> probe: ProbeParams;

const M = 0.999999;
const C = 1e-7;

// One FMA on each lane of `a`: four independent chains.
fn f(a: vec4<f32>) -> vec4<f32> {
    return fma(a, vec4<f32>(M), vec4<f32>(C));
}

fn index(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * WORKGROUP_SIZE;
}

fn seed(i: u32, k: f32) -> vec4<f32> {
    let s = f32(i % 1024u) * 1e-6;
    return vec4<f32>(1.0, 1.1, 1.2, 1.3) + vec4<f32>(k * 0.4 + s);
}

fn total(a: vec4<f32>) -> f32 {
    return a.x + a.y + a.z + a.w;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn chains8(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if (i >= probe.n) {
        return;
    }
    var a0 = seed(i, 0.0);
    var a1 = seed(i, 1.0);
    for (var k = 0u; k < probe.iterations; k = k + 1u) {
        a0 = f(a0); a1 = f(a1);
        a0 = f(a0); a1 = f(a1);
        a0 = f(a0); a1 = f(a1);
        a0 = f(a0); a1 = f(a1);
        a0 = f(a0); a1 = f(a1);
        a0 = f(a0); a1 = f(a1);
        a0 = f(a0); a1 = f(a1);
        a0 = f(a0); a1 = f(a1);
    }
    sink[i] = total(a0 + a1);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn chains12(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if (i >= probe.n) {
        return;
    }
    var a0 = seed(i, 0.0);
    var a1 = seed(i, 1.0);
    var a2 = seed(i, 2.0);
    for (var k = 0u; k < probe.iterations; k = k + 1u) {
        a0 = f(a0); a1 = f(a1); a2 = f(a2);
        a0 = f(a0); a1 = f(a1); a2 = f(a2);
        a0 = f(a0); a1 = f(a1); a2 = f(a2);
        a0 = f(a0); a1 = f(a1); a2 = f(a2);
        a0 = f(a0); a1 = f(a1); a2 = f(a2);
        a0 = f(a0); a1 = f(a1); a2 = f(a2);
        a0 = f(a0); a1 = f(a1); a2 = f(a2);
        a0 = f(a0); a1 = f(a1); a2 = f(a2);
    }
    sink[i] = total(a0 + a1 + a2);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn chains16(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = index(gid, groups);
    if (i >= probe.n) {
        return;
    }
    var a0 = seed(i, 0.0);
    var a1 = seed(i, 1.0);
    var a2 = seed(i, 2.0);
    var a3 = seed(i, 3.0);
    for (var k = 0u; k < probe.iterations; k = k + 1u) {
        a0 = f(a0); a1 = f(a1); a2 = f(a2); a3 = f(a3);
        a0 = f(a0); a1 = f(a1); a2 = f(a2); a3 = f(a3);
        a0 = f(a0); a1 = f(a1); a2 = f(a2); a3 = f(a3);
        a0 = f(a0); a1 = f(a1); a2 = f(a2); a3 = f(a3);
        a0 = f(a0); a1 = f(a1); a2 = f(a2); a3 = f(a3);
        a0 = f(a0); a1 = f(a1); a2 = f(a2); a3 = f(a3);
        a0 = f(a0); a1 = f(a1); a2 = f(a2); a3 = f(a3);
        a0 = f(a0); a1 = f(a1); a2 = f(a2); a3 = f(a3);
    }
    sink[i] = total(a0 + a1 + a2 + a3);
}
