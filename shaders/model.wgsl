// The wing's equations of motion, evaluated from a coefficient block: the hinge law's
// moment in each region, the third-order piston term as two cubic forms, and the
// acceleration. The twin of src/model/rhs.rs (`RhsCoefficients`, `HingeLaw`), operation
// by operation. Joined with rk4.wgsl, reduce.wgsl and ensemble.wgsl (src/gpu/shaders.rs).

// Cubic-aero monomials per region (`REGION_MONOMIALS` in src/model/rhs.rs).
const REGION_MONOMIALS: u32 = 9u;
const HINGE_LINEAR: u32 = 0u;
const HINGE_FREEPLAY_STANDARD: u32 = 1u;
const HINGE_FREEPLAY_AS_PRINTED: u32 = 2u;
const HINGE_BILINEAR: u32 = 3u;
const HINGE_CUBIC: u32 = 4u;

// Region of a deflection: +1 above delta, -1 below -delta, 0 inside (selects, no branches).
fn region_of(beta: f32) -> f32 {
    let d = c.hinge_params.x;
    return select(0.0, 1.0, beta > d) - select(0.0, 1.0, beta < -d);
}

// M(beta) with the formula of region s (as `HingeLaw::moment_in_region`).
fn hinge_moment_in_region(beta: f32, s: f32) -> f32 {
    let d = c.hinge_params.x;
    if (HINGE_KIND == HINGE_CUBIC) {
        return c.hinge_params.y * beta + c.hinge_cubic * beta * beta * beta;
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
