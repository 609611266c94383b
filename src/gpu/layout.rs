//! Rust mirrors of the GPU memory the ensemble kernel reads and writes. Each is
//! `#[repr(C)]` + `bytemuck::Pod`, and a test checks its size and member offsets against
//! naga's layout of the WGSL struct it names.
//!
//! Twin of `shaders/ensemble.wgsl` and `shaders/instance.wgsl` (every copy of the physics:
//! `gpu::shaders::SHADER_TWINS`).

use bytemuck::{Pod, Zeroable};

use super::narrow::{f32_of, u32_of};
use crate::analysis::ReducerOptions;
use crate::error::Result;
use crate::model::rhs::{RhsCoefficients, CUBIC_REGIONS, REGION_MONOMIALS};

/// How the ensemble kernel reads one of its bindings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BindingKind {
    StorageRead,
    StorageReadWrite,
    /// A uniform at a dynamic offset, one `GpuParams` per dispatch.
    ParamsUniform,
}

/// One binding of the ensemble kernel's group 0: its WGSL variable, number and kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KernelBinding {
    pub name: &'static str,
    pub binding: u32,
    pub kind: BindingKind,
}

/// The binding numbers of `shaders/ensemble.wgsl`, by name.
pub mod binding {
    pub const COEFFICIENTS: u32 = 0;
    pub const INSTANCES: u32 = 1;
    pub const POINCARE: u32 = 2;
    pub const DENSITY: u32 = 3;
    pub const PARAMS: u32 = 4;
    pub const TRACES: u32 = 5;
}

/// The one binding table: the bind group layout is built from it, and a test checks it
/// against the bindings naga reads from the shader.
pub const KERNEL_BINDINGS: [KernelBinding; 6] = [
    KernelBinding { name: "coefficients", binding: binding::COEFFICIENTS, kind: BindingKind::StorageRead },
    KernelBinding { name: "instances", binding: binding::INSTANCES, kind: BindingKind::StorageReadWrite },
    KernelBinding { name: "poincare", binding: binding::POINCARE, kind: BindingKind::StorageReadWrite },
    KernelBinding { name: "density", binding: binding::DENSITY, kind: BindingKind::StorageReadWrite },
    KernelBinding { name: "params", binding: binding::PARAMS, kind: BindingKind::ParamsUniform },
    KernelBinding { name: "traces", binding: binding::TRACES, kind: BindingKind::StorageReadWrite },
];

/// Matches WGSL `struct Coefficients` in `shaders/ensemble.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuCoefficients {
    /// Columns of A^-1 K' (w unused).
    pub stiffness: [[f32; 4]; 3],
    /// Columns of A^-1 B_eff (w unused).
    pub damping: [[f32; 4]; 3],
    /// A^-1 e_beta, w = airspeed.
    pub hinge_vector: [f32; 4],
    /// delta, linear, outer, inner.
    pub hinge_params: [f32; 4],
    /// Signed cubic hinge coefficient (N m/rad^3).
    pub hinge_cubic: f32,
    /// The cubic pressure coefficient c3.
    pub cubic_pressure: f32,
    pub _pad0: f32,
    pub _pad1: f32,
    /// `HingeLawKind::code` of the hinge law.
    pub hinge_kind: u32,
    /// `AeroOrder::code`: 1 or 3.
    pub aero_order: u32,
    pub _pad2: u32,
    pub _pad3: u32,
    /// x0 - x_f of the wing and of the control surface, unused, unused.
    pub cubic_offsets: [f32; 4],
    /// Region r, monomial m at `r * REGION_MONOMIALS + m`, then the shared c2^3: the moment
    /// in xyz, w unused.
    pub cubic_moments: [[f32; 4]; CUBIC_REGIONS * REGION_MONOMIALS + 1],
}

impl GpuCoefficients {
    /// Rounds the f64 block to f32 once (the same rounding as `RhsCoefficients::cast`).
    pub fn from_block(c: &RhsCoefficients<f64>) -> Self {
        let c = c.cast::<f32>();
        let row = |r: [f32; 3]| [r[0], r[1], r[2], 0.0];
        let columns = |m: [[f32; 3]; 3]| [0, 1, 2].map(|j| [m[0][j], m[1][j], m[2][j], 0.0]);
        GpuCoefficients {
            stiffness: columns(c.minv_stiffness),
            damping: columns(c.minv_damping),
            hinge_vector: [c.minv_hinge[0], c.minv_hinge[1], c.minv_hinge[2], c.airspeed_m_s],
            hinge_params: [c.hinge.delta_rad, c.hinge.linear_n_m_rad, c.hinge.outer_n_m_rad, c.hinge.inner_n_m_rad],
            hinge_cubic: c.hinge.cubic_n_m_rad3,
            cubic_pressure: c.cubic_pressure,
            _pad0: 0.0,
            _pad1: 0.0,
            hinge_kind: c.hinge.kind.code(),
            aero_order: c.aero_order.code(),
            _pad2: 0,
            _pad3: 0,
            cubic_offsets: [c.cubic[0].offset_m, c.cubic[1].offset_m, 0.0, 0.0],
            cubic_moments: std::array::from_fn(|k| {
                if k < CUBIC_REGIONS * REGION_MONOMIALS {
                    row(c.cubic[k / REGION_MONOMIALS].moments[k % REGION_MONOMIALS])
                } else {
                    row(c.cubic_c2_cubed)
                }
            }),
        }
    }
}

/// Matches WGSL `struct Params` in `shaders/ensemble.wgsl` (one per dispatch).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    pub dt: f32,
    pub divergence_bound: f32,
    pub density_beta_lo: f32,
    pub density_beta_scale: f32,
    pub step_offset: u32,
    pub steps: u32,
    pub transient_steps: u32,
    pub record_steps: u32,
    pub n_instances: u32,
    pub poincare_capacity: u32,
    pub density_beta_bins: u32,
    pub flush_interval: u32,
    pub amplitude_floor: f32,
    pub finalize: u32,
    pub trace_every: u32,
    pub trace_len: u32,
    /// Steps between the Lyapunov shadow's renormalisations (`analysis::lyapunov`).
    pub lyapunov_renorm_steps: u32,
    /// The smallest separation the shadow is pulled back to (weighted norm)...
    pub lyapunov_separation: f32,
    /// The weight of the rates in that norm (s).
    pub lyapunov_rate_weight_s: f32,
    /// ...and the separation relative to the instance's norm, where that is more.
    pub lyapunov_relative_separation: f32,
}

impl GpuParams {
    /// The parameters shared by every dispatch of a run (step window left zero).
    pub fn for_run(r: &ReducerOptions, n_instances: u32, density: Option<(f64, f64, u32)>) -> Result<Self> {
        let (lo, hi, bins) = density.unwrap_or((0.0, 1.0, 0));
        Ok(GpuParams {
            dt: f32_of(r.dt_s),
            divergence_bound: f32_of(r.thresholds.divergence_bound_rad),
            density_beta_lo: f32_of(lo),
            density_beta_scale: if bins > 0 { f32_of(f64::from(bins) / (hi - lo)) } else { 0.0 },
            step_offset: 0,
            steps: 0,
            transient_steps: u32_of(r.transient_steps, "transient steps")?,
            record_steps: u32_of(r.record_steps, "record steps")?,
            n_instances,
            poincare_capacity: u32_of(r.poincare_capacity, "poincare capacity")?,
            density_beta_bins: bins,
            flush_interval: u32_of(r.flush_interval, "flush interval")?,
            amplitude_floor: f32_of(r.thresholds.amplitude_floor_rad),
            finalize: 0,
            trace_every: 1,
            trace_len: 0,
            lyapunov_renorm_steps: match r.lyapunov {
                Some(l) => u32_of(l.renorm_steps, "lyapunov renormalisation steps")?,
                None => 1,
            },
            lyapunov_separation: f32_of(r.lyapunov.map_or(0.0, |l| l.separation)),
            lyapunov_rate_weight_s: f32_of(r.lyapunov.map_or(1.0, |l| l.rate_weight_s)),
            lyapunov_relative_separation: f32_of(r.lyapunov.map_or(0.0, |l| l.relative_separation)),
        })
    }
}

/// Matches WGSL `struct Envelope` in `shaders/instance.wgsl`: `analysis::EnvelopeFit` in f32.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
pub struct GpuEnvelope {
    pub n: f32,
    pub mean_t: f32,
    pub mean_y: f32,
    pub c_tt: f32,
    pub c_ty: f32,
    pub c_yy: f32,
    pub _pad0: f32,
    pub _pad1: f32,
}

impl GpuEnvelope {
    /// The fit it holds, in f64.
    pub fn fit(&self) -> crate::analysis::EnvelopeFit<f64> {
        let e = crate::analysis::EnvelopeFit {
            n: self.n,
            mean_t: self.mean_t,
            mean_y: self.mean_y,
            c_tt: self.c_tt,
            c_ty: self.c_ty,
            c_yy: self.c_yy,
        };
        e.to_f64()
    }
}

/// Matches WGSL `struct Instance` in `shaders/instance.wgsl`: one wing's state and its
/// running reduction.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuInstance {
    pub q: [f32; 4],
    pub v: [f32; 4],
    pub q_min: [f32; 4],
    pub q_max: [f32; 4],
    pub sumsq: [f32; 4],
    pub sumsq_block: [f32; 4],
    /// early min, early max, late min, late max of beta.
    pub windows: [f32; 4],
    /// first and last level-crossing time.
    pub crossing: [f32; 4],
    pub coefficient_index: u32,
    /// The step at which it diverged (0 = not diverged).
    pub diverged_step: u32,
    /// Poincare points found so far (the ring keeps the last `poincare_capacity`).
    pub poincare_count: u32,
    /// Upward crossings of the late window's mid level.
    pub crossing_count: u32,
    /// The airspeed bin of the density map.
    pub density_row: u32,
    /// Trace slot + 1 (0 = no trace).
    pub trace_slot: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    /// The envelope fits of the early and the late half of the record window.
    pub envelope_early: GpuEnvelope,
    pub envelope_late: GpuEnvelope,
    /// The record window's latest turning point: time from the record start, beta, 1 once
    /// there is one, unused.
    pub last_turn: [f32; 4],
    /// The Lyapunov shadow (`analysis::lyapunov`): its angles and the sum of the logs of
    /// its growth...
    pub shadow_q: [f32; 4],
    /// ...its rates and the separation after the last renormalisation...
    pub shadow_v: [f32; 4],
    /// ...and the fit of that sum against time over the record window.
    pub lyapunov: GpuEnvelope,
}

impl GpuInstance {
    /// A fresh instance at `x0` using coefficient block `coefficient_index` (its WGSL twin
    /// is `fresh_instance` in `shaders/instance.wgsl`).
    pub fn new(x0: [f32; 6], coefficient_index: u32, density_row: u32, trace_slot: Option<u32>) -> Self {
        let inf = f32::INFINITY;
        GpuInstance {
            q: [x0[0], x0[1], x0[2], 0.0],
            v: [x0[3], x0[4], x0[5], 0.0],
            q_min: [inf, inf, inf, 0.0],
            q_max: [-inf, -inf, -inf, 0.0],
            sumsq: [0.0; 4],
            sumsq_block: [0.0; 4],
            windows: [inf, -inf, inf, -inf],
            crossing: [0.0; 4],
            coefficient_index,
            diverged_step: 0,
            poincare_count: 0,
            crossing_count: 0,
            density_row,
            trace_slot: trace_slot.map_or(0, |s| s + 1),
            _pad0: 0,
            _pad1: 0,
            envelope_early: GpuEnvelope::default(),
            envelope_late: GpuEnvelope::default(),
            last_turn: [0.0; 4],
            shadow_q: [0.0; 4],
            shadow_v: [0.0; 4],
            lyapunov: GpuEnvelope::default(),
        }
    }
}

#[cfg(test)]
#[allow(clippy::cast_possible_truncation)]
mod tests {
    use super::*;
    use crate::gpu::shaders::{validate_wgsl, ENSEMBLE_WGSL, ENSEMBLE_WORKGROUP_SIZE};

    /// (size, [(member name, offset)]) of a WGSL struct as naga lays it out.
    fn naga_layout(module: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("struct {name}"));
        match &ty.inner {
            naga::TypeInner::Struct { members, span } => {
                (*span, members.iter().map(|m| (m.name.clone().unwrap(), m.offset)).collect())
            }
            _ => panic!("{name} is not a struct"),
        }
    }

    macro_rules! check_layout {
        ($module:expr, $wgsl:literal, $rust:ty, [$($field:ident),* $(,)?]) => {{
            let (size, members) = naga_layout($module, $wgsl);
            assert_eq!(size as usize, std::mem::size_of::<$rust>(), "size of {}", $wgsl);
            let rust: Vec<(String, u32)> = vec![$((stringify!($field).to_string(), std::mem::offset_of!($rust, $field) as u32)),*];
            assert_eq!(members, rust, "members of {}", $wgsl);
        }};
    }

    #[test]
    fn gpu_structs_match_naga_layout_and_workgroup_size() {
        let (module, _) = validate_wgsl(ENSEMBLE_WGSL).expect("ensemble.wgsl is valid");
        check_layout!(
            &module,
            "Coefficients",
            GpuCoefficients,
            [
                stiffness,
                damping,
                hinge_vector,
                hinge_params,
                hinge_cubic,
                cubic_pressure,
                _pad0,
                _pad1,
                hinge_kind,
                aero_order,
                _pad2,
                _pad3,
                cubic_offsets,
                cubic_moments
            ]
        );
        check_layout!(
            &module,
            "Params",
            GpuParams,
            [
                dt,
                divergence_bound,
                density_beta_lo,
                density_beta_scale,
                step_offset,
                steps,
                transient_steps,
                record_steps,
                n_instances,
                poincare_capacity,
                density_beta_bins,
                flush_interval,
                amplitude_floor,
                finalize,
                trace_every,
                trace_len,
                lyapunov_renorm_steps,
                lyapunov_separation,
                lyapunov_rate_weight_s,
                lyapunov_relative_separation
            ]
        );
        check_layout!(
            &module,
            "Instance",
            GpuInstance,
            [
                q,
                v,
                q_min,
                q_max,
                sumsq,
                sumsq_block,
                windows,
                crossing,
                coefficient_index,
                diverged_step,
                poincare_count,
                crossing_count,
                density_row,
                trace_slot,
                _pad0,
                _pad1,
                envelope_early,
                envelope_late,
                last_turn,
                shadow_q,
                shadow_v,
                lyapunov
            ]
        );
        check_layout!(&module, "Envelope", GpuEnvelope, [n, mean_t, mean_y, c_tt, c_ty, c_yy, _pad0, _pad1]);
        // The workgroup size is an override: its default is the Rust constant, and a
        // pipeline constant replaces it.
        let info = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&module)
            .unwrap();
        for (constants, size) in [(vec![], ENSEMBLE_WORKGROUP_SIZE), (vec![("WORKGROUP_SIZE", 256.0)], 256)] {
            let constants: naga::back::PipelineConstants =
                constants.into_iter().map(|(k, v): (&str, f64)| (k.to_string(), v)).collect();
            let (m, _) = naga::back::pipeline_constants::process_overrides(
                &module,
                &info,
                Some((naga::ShaderStage::Compute, "main")),
                &constants,
            )
            .unwrap();
            let ep = m.entry_points.iter().find(|e| e.name == "main").unwrap();
            assert_eq!(ep.workgroup_size, [size, 1, 1]);
        }
        // The binding table is the shader's: every resource variable, its number and access.
        let mut shader: Vec<(String, u32, BindingKind)> = module
            .global_variables
            .iter()
            .filter_map(|(_, g)| {
                let rb = g.binding.as_ref()?;
                assert_eq!(rb.group, 0, "group of {:?}", g.name);
                let kind = match g.space {
                    naga::AddressSpace::Uniform => BindingKind::ParamsUniform,
                    naga::AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE) => {
                        BindingKind::StorageReadWrite
                    }
                    naga::AddressSpace::Storage { .. } => BindingKind::StorageRead,
                    other => panic!("unexpected address space {other:?}"),
                };
                Some((g.name.clone().unwrap(), rb.binding, kind))
            })
            .collect();
        shader.sort_by_key(|b| b.1);
        let table: Vec<(String, u32, BindingKind)> =
            KERNEL_BINDINGS.iter().map(|b| (b.name.to_string(), b.binding, b.kind)).collect();
        assert_eq!(shader, table);
        // The shader's own constants agree with Rust's.
        for (name, value) in [
            ("REGION_MONOMIALS", REGION_MONOMIALS as u32),
            ("MAX_KINK_SPLITS", crate::reference::rk4::MAX_KINK_SPLITS as u32),
        ] {
            assert_eq!(crate::gpu::shaders::module_u32(&module, name), Some(value), "{name}");
        }
        // Every hinge law has its shader constant, with the enum's code (the match is
        // exhaustive, so a new law fails to compile here until the shader is named).
        for kind in crate::model::rhs::HingeLawKind::ALL {
            use crate::model::rhs::HingeLawKind as K;
            let name = match kind {
                K::Linear => "HINGE_LINEAR",
                K::FreeplayStandard => "HINGE_FREEPLAY_STANDARD",
                K::FreeplayAsPrinted => "HINGE_FREEPLAY_AS_PRINTED",
                K::Bilinear => "HINGE_BILINEAR",
                K::Cubic => "HINGE_CUBIC",
            };
            assert_eq!(crate::gpu::shaders::module_u32(&module, name), Some(kind.code()), "{name}");
        }
    }
}
