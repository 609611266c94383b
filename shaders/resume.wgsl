// Packs the instances that go on from an earlier pass into a new batch without their
// states leaving the GPU (run until settled, src/sweep/settle.rs). One invocation per
// pick (source slot, destination slot): the destination gets the source's state, its
// coefficient block and density row, no trace, and a reduction that has not begun
// (`fresh_instance`, instance.wgsl), which is what the host would upload for the same
// instance from the read-back state. Twin: src/gpu/resume.rs.

// `RESUME_WORKGROUP_SIZE` in src/gpu/shaders.rs.
const WORKGROUP_SIZE: u32 = 64u;

// The earlier pass's instance buffer, as it left it.
@group(0) @binding(0) var<storage, read> before: array<Instance>;
// (slot in `before`, slot in `after`) per instance packed.
@group(0) @binding(1) var<storage, read> picks: array<vec2<u32>>;
// The new batch's instance buffer.
@group(0) @binding(2) var<storage, read_write> after: array<Instance>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if (k >= arrayLength(&picks)) {
        return;
    }
    let pick = picks[k];
    // Only the fields it takes are read (not the whole instance).
    let q0 = before[pick.x].q.xyz;
    let v0 = before[pick.x].v.xyz;
    let block = before[pick.x].coefficient_index;
    let row = before[pick.x].density_row;
    after[pick.y] = fresh_instance(q0, v0, block, row, 0u);
}
