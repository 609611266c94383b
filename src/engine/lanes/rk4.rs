//! Twin of `shaders/rk4.wgsl` in lanes: the RK4 step of a vector block, in the scalar
//! mirror's operation order, and the printed free-play law's split step (`printed_step`).
//!
//! Every copy of the physics is on one map: `gpu::shaders::SHADER_TWINS`.

use super::model::*;
use super::*;

/// `RhsCoefficients::derivative` of each lane. (One level of closure only, in `lanes`:
/// a closure left out of line runs the baseline code, not the vector clone's.)
#[inline(always)]
pub(super) fn derivative<const KIND: u32, const O3: bool>(c: &LaneCoefficients, x: &LaneState) -> LaneState {
    let m = moment::<KIND>(c, &x[2]);
    let a3 = cubic_aero::<O3>(c, x);
    let a = |i: usize| acceleration::<O3>(c, x, &m, &a3, i);
    [x[3], x[4], x[5], a(0), a(1), a(2)]
}

/// `x + h k` in each lane.
#[inline(always)]
pub(super) fn axpy(x: &Lanes, h: f32, k: &Lanes) -> Lanes {
    lanes(|l| x[l] + h * k[l])
}

/// `x + h k` for the whole state.
#[inline(always)]
pub(super) fn stage(x: &LaneState, h: f32, k: &LaneState) -> LaneState {
    [
        axpy(&x[0], h, &k[0]),
        axpy(&x[1], h, &k[1]),
        axpy(&x[2], h, &k[2]),
        axpy(&x[3], h, &k[3]),
        axpy(&x[4], h, &k[4]),
        axpy(&x[5], h, &k[5]),
    ]
}

/// The RK4 combination of one component in each lane.
#[inline(always)]
pub(super) fn combined(x: &Lanes, sixth: f32, k1: &Lanes, k2: &Lanes, k3: &Lanes, k4: &Lanes) -> Lanes {
    lanes(|l| x[l] + sixth * (k1[l] + 2.0 * (k2[l] + k3[l]) + k4[l]))
}

/// `rk4_step` of each lane.
#[inline(always)]
pub(super) fn rk4<const KIND: u32, const O3: bool>(c: &LaneCoefficients, x: &LaneState, dt: f32) -> LaneState {
    let half = dt * 0.5;
    let sixth = dt / 6.0;
    let k1 = derivative::<KIND, O3>(c, x);
    let k2 = derivative::<KIND, O3>(c, &stage(x, half, &k1));
    let k3 = derivative::<KIND, O3>(c, &stage(x, half, &k2));
    let k4 = derivative::<KIND, O3>(c, &stage(x, dt, &k3));
    let r = |i: usize| combined(&x[i], sixth, &k1[i], &k2[i], &k3[i], &k4[i]);
    [r(0), r(1), r(2), r(3), r(4), r(5)]
}

/// `derivative_in_region` of the printed law, the region held in each lane.
#[inline(always)]
pub(super) fn printed_derivative_held<const O3: bool>(c: &LaneCoefficients, x: &LaneState, s: &Lanes) -> LaneState {
    let m = printed_moment_held(c, &x[2], s);
    let a3 = cubic_aero::<O3>(c, x);
    let a = |i: usize| acceleration::<O3>(c, x, &m, &a3, i);
    [x[3], x[4], x[5], a(0), a(1), a(2)]
}

/// `x + h k` for the whole state, `h` per lane.
#[inline(always)]
pub(super) fn stage_per_lane(x: &LaneState, h: &Lanes, k: &LaneState) -> LaneState {
    let a = |i: usize| lanes(|l| x[i][l] + h[l] * k[i][l]);
    [a(0), a(1), a(2), a(3), a(4), a(5)]
}

/// `rk4_step_in_region` of the printed law in each lane: step `h` and region `s` per lane.
#[inline(always)]
pub(super) fn printed_rk4_held<const O3: bool>(c: &LaneCoefficients, x: &LaneState, h: &Lanes, s: &Lanes) -> LaneState {
    let half = lanes(|l| h[l] * 0.5);
    let sixth = lanes(|l| h[l] / 6.0);
    let k1 = printed_derivative_held::<O3>(c, x, s);
    let k2 = printed_derivative_held::<O3>(c, &stage_per_lane(x, &half, &k1), s);
    let k3 = printed_derivative_held::<O3>(c, &stage_per_lane(x, &half, &k2), s);
    let k4 = printed_derivative_held::<O3>(c, &stage_per_lane(x, h, &k3), s);
    let r = |i: usize| lanes(|l| x[i][l] + sixth[l] * (k1[i][l] + 2.0 * (k2[i][l] + k3[i][l]) + k4[i][l]));
    [r(0), r(1), r(2), r(3), r(4), r(5)]
}

/// `kink_split_step` in each lane, as the shader does it: every lane takes the held-region
/// step; the lanes that left their region (the few near a jump) are split at it while the
/// others are done, so a block pays for the splits only when one of its lanes crosses.
#[inline(always)]
pub(super) fn printed_step<const O3: bool>(c: &LaneCoefficients, x0: &LaneState, dt: f32) -> LaneState {
    let mut x = *x0;
    let mut left = [dt; LANES];
    let mut s = region_sign(c, &x[2]);
    let mut out = *x0;
    let mut open = [true; LANES];
    for _ in 0..crate::reference::rk4::MAX_KINK_SPLITS {
        let y = printed_rk4_held::<O3>(c, &x, &left, &s);
        let landed = region_sign(c, &y[2]);
        let mut done = [false; LANES];
        for l in 0..LANES {
            let finite = y.iter().all(|v| v[l].is_finite());
            done[l] = open[l] & ((landed[l] == s[l]) | !finite);
        }
        out = select_state(&done, &y, &out);
        for l in 0..LANES {
            open[l] &= !done[l];
        }
        if lane_bits(|l| open[l]) == 0 {
            return out;
        }
        // Out of the gap through the boundary on y's side, or from outside into the gap.
        let boundary = lanes(|l| {
            let d = c.delta[l];
            let side = if s[l] == 0.0 { landed[l] } else { s[l] };
            if side > 0.0 {
                d
            } else {
                -d
            }
        });
        let next = lanes(|l| if s[l] == 0.0 { landed[l] } else { 0.0 });
        let h0 = lanes(|l| left[l] * ((boundary[l] - x[2][l]) / (y[2][l] - x[2][l])));
        let m0 = printed_rk4_held::<O3>(c, &x, &h0, &s);
        let h = lanes(|l| {
            let newton = h0[l] - (m0[2][l] - boundary[l]) / m0[5][l];
            if newton.is_finite() {
                newton.max(0.0).min(left[l])
            } else {
                0.0
            }
        });
        let moved = printed_rk4_held::<O3>(c, &x, &h, &s);
        x = select_state(&open, &moved, &x);
        left = lanes(|l| if open[l] { left[l] - h[l] } else { left[l] });
        s = lanes(|l| if open[l] { next[l] } else { s[l] });
    }
    let last = printed_rk4_held::<O3>(c, &x, &left, &s);
    select_state(&open, &last, &out)
}
