//! Accuracy against cost: LCO and decay cases marched by the RK4 mirror (f32, the GPU's
//! arithmetic, and f64) at several steps, compared with the f64 Dormand-Prince reference:
//! error of the LCO bounds and fundamental, class agreement, and the mirror's speed at
//! each step. Where the CPU engine's vector path has the fused step
//! (`engine::VectorPath::fused_set`), its `fast-math` variant (`backend = "cpu-fast"`) is
//! measured too, as precision `f32-fused`: one vector block of copies of the case.

use std::time::Instant;

use serde::Serialize;

use crate::analysis::{Class, ReducerOptions, TrajectorySummary};
use crate::config::{FreeplayLaw, HingeConfig, WingConfig};
use crate::engine::lanes::LANES;
use crate::engine::{Arithmetic, CpuEngineOn, Engine, EnsembleInstance, EnsembleSpec, VectorPath};
use crate::error::Result;
use crate::model::rhs::RhsCoefficients;
use crate::model::Model;
use crate::reference::{rk4, run_reference, DopriOptions};

/// The steps tried, s.
pub const STEPS_S: [f64; 5] = [4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5];

/// One case of the study.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub coefficients: RhsCoefficients<f64>,
    pub x0: [f64; 6],
}

/// The default cases: hot (spike1) free-play LCOs at three speeds, a hot free-play decay
/// below the onset, and a cold linear decay.
pub fn default_cases(base: &WingConfig) -> Result<Vec<Case>> {
    let mut fp = base.clone();
    fp.thermal.field = crate::config::FieldName::Spike1;
    fp.hinge = crate::zoo::paper_freeplay(FreeplayLaw::Standard);
    let hot = Model::from_config(&fp.spec()?);
    let mut lin = base.clone();
    lin.hinge = HingeConfig::default();
    lin.thermal.field = crate::config::FieldName::None;
    let cold = Model::from_config(&lin.spec()?);
    let x0 = [0.0, 0.0, 5e-4, 0.0, 0.0, 0.0];
    let mut cases = Vec::new();
    for u in [1920.0, 2000.0, 2080.0] {
        cases.push(Case {
            name: format!("freeplay_lco_{u:.0}"),
            coefficients: RhsCoefficients::from_model(&hot, u)?,
            x0,
        });
    }
    cases.push(Case {
        name: "freeplay_decay_1860".into(),
        coefficients: RhsCoefficients::from_model(&hot, 1860.0)?,
        x0,
    });
    cases.push(Case {
        name: "linear_decay_2000".into(),
        coefficients: RhsCoefficients::from_model(&cold, 2000.0)?,
        x0: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
    });
    Ok(cases)
}

/// One (case, dt, precision) result.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyRow {
    pub case: String,
    pub dt_s: f64,
    pub precision: &'static str,
    pub class: Class,
    pub reference_class: Class,
    pub beta_max_rel_err: f64,
    pub beta_min_rel_err: f64,
    pub fundamental_rel_err: Option<f64>,
    /// The CPU mirror's speed (the GPU runs the same arithmetic).
    pub instance_steps_per_s: f64,
    /// Simulated seconds per wall second per instance at that speed.
    pub simulated_s_per_s: f64,
}

/// The empty row: only its CSV header is used (a table without rows keeps its header).
impl Default for AccuracyRow {
    fn default() -> Self {
        AccuracyRow {
            case: String::new(),
            dt_s: 0.0,
            precision: "",
            class: Class::Decay,
            reference_class: Class::Decay,
            beta_max_rel_err: 0.0,
            beta_min_rel_err: 0.0,
            fundamental_rel_err: None,
            instance_steps_per_s: 0.0,
            simulated_s_per_s: 0.0,
        }
    }
}

fn compare(
    case: &str,
    dt: f64,
    precision: &'static str,
    s: &TrajectorySummary,
    r: &TrajectorySummary,
    rate: f64,
) -> AccuracyRow {
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
    AccuracyRow {
        case: case.into(),
        dt_s: dt,
        precision,
        class: s.class,
        reference_class: r.class,
        beta_max_rel_err: rel(s.q_max_rad[2], r.q_max_rad[2]),
        beta_min_rel_err: rel(s.q_min_rad[2], r.q_min_rad[2]),
        fundamental_rel_err: match (s.fundamental_hz, r.fundamental_hz) {
            (Some(a), Some(b)) if r.class == Class::Lco => Some(rel(a, b)),
            _ => None,
        },
        instance_steps_per_s: rate,
        simulated_s_per_s: rate * dt,
    }
}

/// The precision of the CPU engine's fused variant.
pub const FUSED: &str = "f32-fused";

/// `case` through the CPU engine's fused variant on `path`, and its rate: one vector block
/// of `LANES` copies of the case (on one core).
fn fused_run(case: &Case, red: &ReducerOptions, path: VectorPath) -> Result<(TrajectorySummary, f64)> {
    let engine = CpuEngineOn::new(path, Arithmetic::Fused)?;
    let coefficients = [case.coefficients];
    let one = EnsembleInstance { coefficient_index: 0, x0: case.x0, density_row: 0, trace_slot: None };
    let instances = vec![one; LANES];
    let t = Instant::now();
    let out = engine.run(&EnsembleSpec::plain(&coefficients, &instances, *red), &mut |_, _| {})?;
    let rate = (LANES as u64 * red.total_steps()) as f64 / t.elapsed().as_secs_f64();
    Ok((out.summaries[0].clone(), rate))
}

/// Runs the study: transient and record in seconds; the fused variant on `path` (the CPU
/// engine's, `VectorPath::chosen`, in `wingsweep accuracy`), where it has the fused step.
pub fn run(cases: &[Case], transient_s: f64, record_s: f64, path: VectorPath) -> Result<Vec<AccuracyRow>> {
    let mut rows = Vec::new();
    for case in cases {
        for &dt in &STEPS_S {
            let red = ReducerOptions::from_durations(dt, transient_s, record_s, 256);
            // The reference is sampled on the same grid, so only integration error remains.
            let reference = run_reference(
                &case.coefficients,
                case.x0,
                &red,
                &DopriOptions { rtol: 1e-11, atol: 1e-16, ..Default::default() },
                |_, _, _| {},
            )?
            .summary;
            let work = red.total_steps() as f64;
            let t = Instant::now();
            let s32 = rk4::simulate_instance(&case.coefficients.cast::<f32>(), case.x0.map(|v| v as f32), &red);
            let r32 = work / t.elapsed().as_secs_f64();
            let t = Instant::now();
            let s64 = rk4::simulate_instance(&case.coefficients, case.x0, &red);
            let r64 = work / t.elapsed().as_secs_f64();
            rows.push(compare(&case.name, dt, "f32", &s32, &reference, r32));
            rows.push(compare(&case.name, dt, "f64", &s64, &reference, r64));
            if path.fused_set().is_some() {
                let (fused, rate) = fused_run(case, &red, path)?;
                rows.push(compare(&case.name, dt, FUSED, &fused, &reference, rate));
            }
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lco_bounds_converge_with_dt_and_classes_agree() {
        let cases = default_cases(&WingConfig::default()).unwrap();
        let path = VectorPath::detected();
        let rows = run(&cases[1..2], 2.0, 0.5, path).unwrap();
        let f64_rows: Vec<&AccuracyRow> = rows.iter().filter(|r| r.precision == "f64").collect();
        assert!(f64_rows.iter().all(|r| r.class == r.reference_class && r.class == Class::Lco));
        // The error at the finest step is well below the coarsest one's.
        assert!(f64_rows.last().unwrap().beta_max_rel_err < 0.1 * f64_rows[0].beta_max_rel_err, "{f64_rows:?}");
        assert!(f64_rows[2].beta_max_rel_err < 1e-3, "default dt error {}", f64_rows[2].beta_max_rel_err);
        let of = |p: &str| rows.iter().filter(|r| r.precision == p).cloned().collect::<Vec<_>>();
        let (fused, f32_rows) = (of(FUSED), of("f32"));
        assert_eq!(fused.len(), if path.fused_set().is_some() { STEPS_S.len() } else { 0 });
        assert_fused_rows_hold(&fused, &f32_rows, path);
        // The narrower paths with a fused step (AVX2 on a CPU with AVX-512: what a CPU
        // without it runs), against the same reference.
        for narrower in VectorPath::available_paths().into_iter().skip(1).filter(|p| p.fused_set().is_some()) {
            let rows = run(&cases[1..2], 2.0, 0.5, narrower).unwrap();
            let narrow: Vec<AccuracyRow> = rows.into_iter().filter(|r| r.precision == FUSED).collect();
            assert_eq!(narrow.len(), STEPS_S.len(), "{}", narrower.name());
            assert_fused_rows_hold(&narrow, &f32_rows, narrower);
        }
    }

    /// The fused variant's rows on `path`: the reference's classes, and at every step an
    /// error of the f32 mirror's order (both are f32; neither is the other's bound).
    fn assert_fused_rows_hold(fused: &[AccuracyRow], f32_rows: &[AccuracyRow], path: VectorPath) {
        for (f, e) in fused.iter().zip(f32_rows) {
            assert_eq!(f.class, f.reference_class, "{}: {f:?}", path.name());
            let err = f.beta_max_rel_err;
            assert!(err < 1e-3 && err < 10.0 * e.beta_max_rel_err + 1e-5, "{}: {f:?} {e:?}", path.name());
        }
    }
}
