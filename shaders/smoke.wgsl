// Smoke test for the compute path: output[i] = 2 input[i] + 1, for as many elements as
// the input holds. Its result is checked on the CPU by `wingsweep info` and a test.

const WORKGROUP_SIZE: u32 = 64u;

@group(0) @binding(0) var<storage, read> input: array<f32>;
@group(0) @binding(1) var<storage, read_write> output: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (i < arrayLength(&input)) {
        output[i] = 2.0 * input[i] + 1.0;
    }
}
