// The on-line reduction of a trajectory: extrema and sums of squares, Poincare turning
// points kept in event blocks into the ring, level crossings, the density, traces, the
// transient and record segments, the envelope fits and the Lyapunov shadow. The twin of
// src/analysis/mod.rs (`Reducer`), src/analysis/envelope.rs and src/analysis/lyapunov.rs;
// the class is the host's (src/analysis/classify.rs).

// Steps per event block of a record segment (`record_segment`).
const EVENT_BLOCK: u32 = 32u;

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

// `EnvelopeFit::push_log` (src/analysis/envelope.rs): Welford's updates of a fit of y
// against t (the time from the record window's start).
fn fit_pushed(e: Envelope, t: f32, y: f32) -> Envelope {
    var r = e;
    let n = e.n + 1.0;
    let dt_mean = t - e.mean_t;
    r.mean_t = e.mean_t + dt_mean / n;
    let dy = y - e.mean_y;
    r.mean_y = e.mean_y + dy / n;
    r.c_tt = e.c_tt + dt_mean * (t - r.mean_t);
    r.c_ty = e.c_ty + dt_mean * (y - r.mean_y);
    r.c_yy = e.c_yy + dy * (y - r.mean_y);
    r.n = n;
    return r;
}

// `EnvelopeFit::push`: the fit of ln(amplitude).
fn envelope_pushed(e: Envelope, t: f32, amplitude: f32) -> Envelope {
    return fit_pushed(e, t, log(amplitude));
}

// The kept turning point, if any, interpolated within its step (maxima and minima of beta)
// and stored in the Poincare ring and the envelope fit of its half of the record window:
// the same operations `Reducer::record` makes at the step.
fn store_kept(late: bool) {
    if (kept_n != 0u) {
        let v0 = kept.y;
        let v1 = kept.w;
        let s = v0 / (v0 - v1);
        let value = hermite(kept.x, v0 * dt, kept.z, v1 * dt, s);
        let t = (f32(kept_n - 1u) + s) * dt;
        let t_record = (f32(kept_n - 1u - params.transient_steps) + s) * dt;
        // `Reducer::push_swing`: the half swing from the previous turning point, at their
        // mid time (half swings below the amplitude floor carry no envelope: left out).
        if (last_turn.z != 0.0) {
            let swing = abs(value - last_turn.y) * 0.5;
            if (swing >= params.amplitude_floor) {
                let t_mid = (last_turn.x + t_record) * 0.5;
                if (late) {
                    envelope_late = envelope_pushed(envelope_late, t_mid, swing);
                } else {
                    envelope_early = envelope_pushed(envelope_early, t_mid, swing);
                }
            }
        }
        last_turn = vec4<f32>(t_record, value, 1.0, 0.0);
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
        poincare_count = poincare_count + 1u;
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

// `lyapunov::norm` (src/analysis/lyapunov.rs): the weighted norm of a state (dq, dv).
fn weighted_norm(dq: vec3<f32>, dv: vec3<f32>) -> f32 {
    let a = dq.x * dq.x + dq.y * dq.y + dq.z * dq.z;
    let b = dv.x * dv.x + dv.y * dv.y + dv.z * dv.z;
    return sqrt(a + rate_weight * rate_weight * b);
}

// `lyapunov::distance`: the weighted distance of the shadow.
fn shadow_distance() -> f32 {
    return weighted_norm(sq - q, sv - v);
}

// `lyapunov::target`: the separation for the instance's shadow, the smallest one or the
// relative one times the instance's weighted norm, whichever is more.
fn shadow_target() -> f32 {
    return max(params.lyapunov_separation, params.lyapunov_relative_separation * weighted_norm(q, v));
}

// `lyapunov::initial`: the shadow the separation away along (1, 1, 1, 1/w, 1/w, 1/w) / sqrt(6).
fn shadow_started() {
    let a = shadow_target() * 0.408248290463863;
    let b = a / rate_weight;
    sq = q + vec3<f32>(a);
    sv = v + vec3<f32>(b);
    separation = shadow_distance();
}

// `Lyapunov::renormalise` at step n: the growth into the sum (and, in the record window,
// the fit), and the shadow pulled back; a non-finite shadow starts afresh.
fn shadow_renormalised(n: u32) {
    let norm = shadow_distance();
    if (!non_finite1(norm) && norm > 0.0) {
        log_sum = log_sum + log(norm / separation);
        if (n > params.transient_steps) {
            let t = f32(n - params.transient_steps) * dt;
            lyapunov = fit_pushed(lyapunov, t, log_sum);
        }
        let scale = shadow_target() / norm;
        sq = q + (sq - q) * scale;
        sv = v + (sv - v) * scale;
    } else {
        shadow_started();
    }
    separation = shadow_distance();
}

// `Lyapunov::after_step`, after step n is taken up (the instance at (q, v)): the shadow's
// own step, through (qn, vn), and the renormalisation when one is due.
fn shadow_step(n: u32) {
    if (LYAPUNOV) {
        let mq = q;
        let mv = v;
        q = sq;
        v = sv;
        step_only();
        sq = qn;
        sv = vn;
        q = mq;
        v = mv;
        renorm_left = renorm_left - 1u;
        if (renorm_left == 0u) {
            renorm_left = params.lyapunov_renorm_steps;
            shadow_renormalised(n);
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
        shadow_step(n);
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
        if (n > last || diverged_step != 0u) {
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
                let first_time = crossed && crossing_count == 0u;
                first_cross = select(first_cross, at, first_time);
                first_cross_step = select(first_cross_step, n, first_time);
                last_cross = select(last_cross, at, crossed);
                last_cross_step = select(last_cross_step, n, crossed);
                crossing_count = crossing_count + select(0u, 1u, crossed);
            } else {
                windows.x = min(windows.x, qn.z);
                windows.y = max(windows.y, qn.z);
            }
            trace(n);
            q = qn;
            v = vn;
            shadow_step(n);
            n = n + 1u;
        }
        store_kept(late);
    }
}

fn crossing_time(at: vec3<f32>) -> f32 {
    let s = at.y / at.z;
    return (at.x + s) * dt;
}
