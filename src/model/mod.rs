//! The one Rust home of the wing's physics: the assembled model (inertia, springs, damping,
//! piston-theory shape matrices, flow) built from a validated config, and the first-order
//! state matrix at a given airspeed. Every integrator and the GPU coefficient block are
//! built from this.

pub mod flow;
pub mod heated;
pub mod panels;
pub mod rhs;
pub mod thermal;

use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector3};

use crate::config::{DampingSpec, GeometryConfig, HingeSpec, Spring, WingSpec};
use crate::error::{Error, Result};
pub use flow::Flow;
pub use panels::{Panel, PanelGrid};

/// The assembled linear model: `A q'' + (B + 2 rho a lambda Ct) q' + (D + 2 rho a lambda U Kt) q = Q_nl`.
#[derive(Debug, Clone)]
pub struct Model {
    /// A (kg m^2 and kg m^2-equivalents), rows gamma, theta, beta.
    pub inertia: Matrix3<f64>,
    /// D = diag(K_gamma, K_theta, K_beta), N m/rad.
    pub stiffness: Matrix3<f64>,
    /// B, N m s/rad.
    pub damping: Matrix3<f64>,
    /// Ct = int phi_i phi_j dA, m^4.
    pub aero_damping_shape: Matrix3<f64>,
    /// Kt = int phi_i d(phi_j)/dx dA, m^3.
    pub aero_stiffness_shape: Matrix3<f64>,
    pub flow: Flow,
    pub aero_enabled: bool,
    pub aero_order: u8,
    pub hinge: HingeSpec,
    /// The inertia grid the model was assembled from.
    pub grid: PanelGrid,
    /// The cold planform the aerodynamics act on (heating does not change it).
    pub aero_geometry: GeometryConfig,
    /// The temperature field the structure was heated with (`none` when cold).
    pub thermal_field: crate::config::FieldName,
    inertia_inverse: Matrix3<f64>,
}

/// Why a checked wing's inertia factors: its ranges keep it positive definite.
const CHECKED_INERTIA: &str = "a checked config's inertia is positive definite";

/// A^-1 of a checked wing's inertia.
fn checked_inverse(inertia: &Matrix3<f64>) -> Matrix3<f64> {
    inertia.try_inverse().expect(CHECKED_INERTIA)
}

/// Generalised symmetric eigenproblem `D v = w^2 A v`: returns (w^2 ascending, mass-normalised
/// modes as columns).
pub fn generalized_modes(stiffness: &Matrix3<f64>, inertia: &Matrix3<f64>) -> Result<(Vector3<f64>, Matrix3<f64>)> {
    let chol = inertia.cholesky().ok_or_else(|| Error::Numerical("inertia matrix is not positive definite".into()))?;
    let l_inv = chol.l().try_inverse().ok_or_else(|| Error::Numerical("inertia factor is singular".into()))?;
    let s = l_inv * stiffness * l_inv.transpose();
    let s = (s + s.transpose()) * 0.5;
    let eig = SymmetricEigen::new(s);
    let mut order: Vec<usize> = (0..3).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let w2 = Vector3::from_iterator(order.iter().map(|&k| eig.eigenvalues[k]));
    let v = Matrix3::from_columns(&order.iter().map(|&k| eig.eigenvectors.column(k).into_owned()).collect::<Vec<_>>());
    Ok((w2, l_inv.transpose() * v))
}

impl Model {
    /// The cold model, whatever `thermal.field` says. A checked config's ranges make every
    /// assembled matrix finite and the inertia invertible (`extreme_checked_wings_assemble_finite_models`).
    pub fn cold(config: &WingSpec) -> Self {
        let laws = config.laws();
        let grid = PanelGrid::new(&config.geometry, &config.plate, laws.hinge_column);
        let inertia = grid.inertia(config.geometry.flexural_axis_m);
        let k = [0, 1, 2].map(|d| {
            let k = match laws.springs[d] {
                Spring::FrequencyHz(f) => (2.0 * std::f64::consts::PI * f).powi(2) * inertia[(d, d)],
                Spring::StiffnessNmRad(k) => k,
            };
            k * config.springs.stiffness_scale
        });
        let stiffness = Matrix3::from_diagonal(&Vector3::from(k));
        Self::assemble(config, grid, inertia, stiffness)
    }

    /// Assembles a model from an inertia grid and springs computed from `config` (cold or
    /// heated); flow, aerodynamics and hinge come from the config.
    pub(crate) fn assemble(config: &WingSpec, grid: PanelGrid, inertia: Matrix3<f64>, stiffness: Matrix3<f64>) -> Self {
        let laws = config.laws();
        let inertia_inverse = checked_inverse(&inertia);
        let damping = match laws.damping {
            DampingSpec::None => Matrix3::zeros(),
            DampingSpec::Diagonal(b) => Matrix3::from_diagonal(&Vector3::from(b)),
            DampingSpec::Modal { ratio: zeta } => {
                let (w2, phi) = generalized_modes(&stiffness, &inertia).expect(CHECKED_INERTIA);
                let diag = Matrix3::from_diagonal(&w2.map(|w2| 2.0 * zeta * w2.max(0.0).sqrt()));
                inertia * phi * diag * phi.transpose() * inertia
            }
        };
        let planform = PanelGrid::planform(&config.geometry);
        let model = Model {
            inertia,
            stiffness,
            damping,
            aero_damping_shape: planform.inertia(config.geometry.flexural_axis_m),
            aero_stiffness_shape: panels::aero_stiffness_shape(&config.geometry),
            flow: Flow::new(&config.flow, laws.mach),
            aero_enabled: config.aero.enabled,
            aero_order: config.aero.order,
            hinge: laws.hinge,
            grid,
            aero_geometry: config.geometry.clone(),
            thermal_field: crate::config::FieldName::None,
            inertia_inverse,
        };
        debug_assert!(model.is_finite(), "a checked config assembled a non-finite model");
        model
    }

    /// Every assembled matrix is finite.
    pub fn is_finite(&self) -> bool {
        [
            &self.inertia,
            &self.stiffness,
            &self.damping,
            &self.aero_damping_shape,
            &self.aero_stiffness_shape,
            &self.inertia_inverse,
        ]
        .iter()
        .all(|m| m.iter().all(|v| v.is_finite()))
    }

    /// A^-1.
    pub fn inertia_inverse(&self) -> &Matrix3<f64> {
        &self.inertia_inverse
    }

    /// Effective linear damping and stiffness at an airspeed, aerodynamics included:
    /// `(B + 2 rho a lambda Ct, D + 2 rho a lambda U Kt)`.
    pub fn linear_matrices(&self, airspeed_m_s: f64) -> Result<(Matrix3<f64>, Matrix3<f64>)> {
        self.flow.check_airspeed(airspeed_m_s)?;
        if !self.aero_enabled {
            return Ok((self.damping, self.stiffness));
        }
        let q = self.flow.linear_pressure_coefficient(airspeed_m_s)?;
        Ok((
            self.damping + self.aero_damping_shape * q,
            self.stiffness + self.aero_stiffness_shape * (q * airspeed_m_s),
        ))
    }

    /// The first-order state matrix of `x = [q, q']` at an airspeed (linear hinge).
    pub fn state_matrix(&self, airspeed_m_s: f64) -> Result<Matrix6<f64>> {
        let (b, k) = self.linear_matrices(airspeed_m_s)?;
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-self.inertia_inverse * k));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-self.inertia_inverse * b));
        Ok(m)
    }

    /// In-vacuo natural frequencies of (D, A) in Hz, ascending.
    pub fn in_vacuo_frequencies_hz(&self) -> Result<[f64; 3]> {
        let (w2, _) = generalized_modes(&self.stiffness, &self.inertia)?;
        Ok([0, 1, 2].map(|k| w2[k].max(0.0).sqrt() / (2.0 * std::f64::consts::PI)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{DampingConfig, DampingKind, SpringSpec, WingConfig};
    use crate::config::{LENGTH_RANGE_M, PLATE_DENSITY_RANGE_KG_M3, STIFFNESS_SCALE_RANGE, THICKNESS_RANGE_M};
    use crate::config::{MODAL_RATIO_MAX, SPRING_FREQUENCY_MAX_HZ, SPRING_STIFFNESS_MAX_N_M_RAD};
    use approx::assert_relative_eq;

    /// A wing at one corner of the checked ranges: bit k of `corner` picks the low or high
    /// end of the k-th range.
    fn corner_wing(corner: u32) -> WingConfig {
        let pick = |k: u32, (lo, hi): (f64, f64)| if corner >> k & 1 == 0 { lo } else { hi };
        let mut c = WingConfig::default();
        let chord = pick(1, LENGTH_RANGE_M);
        let n_c = if corner >> 2 & 1 == 0 { 2 } else { crate::config::PANELS_PER_SIDE_MAX };
        let hinge_edge = if corner >> 3 & 1 == 0 { 1 } else { n_c - 1 };
        c.geometry.semi_span_m = pick(0, LENGTH_RANGE_M);
        c.geometry.chord_m = chord;
        c.geometry.hinge_m = chord * hinge_edge as f64 / n_c as f64;
        c.geometry.flexural_axis_m = pick(4, (0.0, chord));
        c.plate.spanwise_panels = 1;
        c.plate.chordwise_panels = n_c;
        c.plate.thickness_m = pick(5, THICKNESS_RANGE_M);
        c.plate.control_surface_thickness_m = Some(pick(6, (THICKNESS_RANGE_M.1, THICKNESS_RANGE_M.0)));
        c.plate.density_kg_m3 = pick(7, PLATE_DENSITY_RANGE_KG_M3);
        c.springs.stiffness_scale = pick(8, STIFFNESS_SCALE_RANGE);
        c.springs.flap = SpringSpec::frequency(pick(9, (1e-300, SPRING_FREQUENCY_MAX_HZ)));
        c.springs.pitch = SpringSpec { frequency_hz: None, stiffness_n_m_rad: Some(SPRING_STIFFNESS_MAX_N_M_RAD) };
        c.springs.control = SpringSpec::frequency(SPRING_FREQUENCY_MAX_HZ);
        c.damping = if corner >> 10 & 1 == 0 {
            DampingConfig { kind: DampingKind::Modal, diagonal_n_m_s_rad: None, modal_ratio: Some(MODAL_RATIO_MAX) }
        } else {
            DampingConfig { kind: DampingKind::Diagonal, diagonal_n_m_s_rad: Some([1e60; 3]), modal_ratio: None }
        };
        c
    }

    #[test]
    fn extreme_checked_wings_assemble_finite_models() {
        // Every corner of the ranges a config is checked against, so that `Model::cold`
        // cannot fail on a checked config: finite matrices and a positive-definite inertia.
        for corner in 0..1 << 11 {
            let c = corner_wing(corner);
            let spec = c.spec().unwrap_or_else(|e| panic!("corner {corner:#b} is refused: {e}"));
            let m = Model::cold(&spec);
            assert!(m.is_finite(), "corner {corner:#b}: {m:?}");
            assert!(m.inertia.cholesky().is_some(), "corner {corner:#b}: {:?}", m.inertia);
        }
        let mut beyond = corner_wing(0);
        beyond.geometry.semi_span_m = 1e200;
        assert!(beyond.spec().unwrap_err().to_string().contains("geometry.semi_span_m"));
    }

    #[test]
    fn extreme_checked_heatings_assemble_finite_models() {
        // The heated corners: every panel halved or doubled (the ends of GROWTH_RANGE) and
        // the springs scaled by the largest modulus ratio, so `Model::heated` cannot fail.
        use crate::config::{FieldName, GROWTH_RANGE, MODULUS_RATIO_MAX};
        for corner in (0..1 << 11).step_by(5) {
            for (rise_k, growth) in [(-288.0, GROWTH_RANGE.0), (288.0, GROWTH_RANGE.1)] {
                let mut c = corner_wing(corner);
                c.thermal.reference_temperature_k = 288.0;
                c.thermal.field = FieldName::Uniform;
                c.thermal.uniform_rise_k = Some(rise_k);
                c.material.expansion_per_k = (growth - 1.0) / rise_k;
                c.material.modulus_table_k_gpa =
                    vec![[0.0, MODULUS_RATIO_MAX], [288.0, 1.0], [576.0, MODULUS_RATIO_MAX]];
                let spec = c.spec().unwrap_or_else(|e| panic!("corner {corner:#b}, growth {growth}: {e}"));
                let m = Model::from_config(&spec);
                assert!(m.is_finite(), "corner {corner:#b}, growth {growth}: {m:?}");
                assert!(m.inertia.cholesky().is_some(), "corner {corner:#b}, growth {growth}: {:?}", m.inertia);
                let cold_k = Model::cold(&spec).stiffness[(2, 2)];
                assert_relative_eq!(m.stiffness[(2, 2)], cold_k * MODULUS_RATIO_MAX, max_relative = 1e-9);
            }
        }
    }

    #[test]
    fn a_heating_beyond_its_checks_is_refused_naming_the_key() {
        use crate::config::FieldName;
        let mut c = WingConfig::default();
        c.thermal.field = FieldName::Uniform;
        c.thermal.uniform_rise_k = Some(200.0);
        c.material.expansion_per_k = 0.01;
        let e = c.spec().unwrap_err().to_string();
        assert!(e.contains("material.expansion_per_k") && e.contains("outside [0.5, 2]"), "{e}");
        c.material.expansion_per_k = 23e-6;
        c.material.modulus_table_k_gpa = vec![[0.0, 1e9], [288.0, 1e-9], [1000.0, 1e9]];
        let e = c.spec().unwrap_err().to_string();
        assert!(e.contains("material.modulus_table_k_gpa") && e.contains("1e-12"), "{e}");
        // Another field on a checked wing is checked where it is asked for.
        let spec = WingConfig::default().spec().unwrap();
        let mut hot = spec.clone().into_config();
        hot.material.modulus_table_k_gpa = vec![[273.15, 70.0], [400.0, 60.0]];
        let e = hot.spec().unwrap().heating_with(FieldName::Spike1).unwrap_err().to_string();
        assert!(e.contains("outside the modulus table"), "{e}");
        assert!(spec.heating().is_none() && spec.heating_with(FieldName::Spike1).is_ok());
    }

    #[test]
    fn panel_temperatures_lie_within_the_checked_bounds() {
        use crate::config::{BlendConfig, FieldName};
        let mut c = WingConfig::default();
        c.thermal.uniform_rise_k = Some(40.0);
        c.thermal.field = FieldName::Blend;
        c.thermal.blend = Some(BlendConfig { from: FieldName::Uniform, to: FieldName::Spike1, weight: 0.3 });
        let spec = c.spec().unwrap();
        let cold = Model::cold(&spec);
        for f in [FieldName::None, FieldName::Hot1, FieldName::Hot2, FieldName::Spike1, FieldName::Spike2] {
            let h = spec.heating_with(f).unwrap();
            let (lo, hi) = h.law.bounds_k(&spec.thermal);
            let t = thermal::field_temperatures(&h.law, &spec.thermal, &cold.grid, spec.geometry.chord_m);
            let ulp = 1e-12 * hi;
            assert!(t.iter().all(|&t| t >= lo - ulp && t <= hi + ulp), "{f:?}: [{lo}, {hi}]");
        }
        let h = spec.heating().unwrap();
        let (lo, hi) = h.law.bounds_k(&spec.thermal);
        let t = thermal::field_temperatures(&h.law, &spec.thermal, &cold.grid, spec.geometry.chord_m);
        assert!(t.iter().all(|&t| t >= lo - 1e-9 && t <= hi + 1e-9), "blend: [{lo}, {hi}]");
    }

    #[test]
    fn springs_from_frequencies_use_cold_diagonal_inertia() {
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        for (d, f) in [53.0, 70.0, 25.0].into_iter().enumerate() {
            let k = (2.0 * std::f64::consts::PI * f).powi(2) * m.inertia[(d, d)];
            assert_relative_eq!(m.stiffness[(d, d)], k, max_relative = 1e-14);
        }
    }

    #[test]
    fn aero_off_eigenfrequencies_are_the_generalized_eigenvalues_of_d_and_a() {
        let mut c = WingConfig::default();
        c.aero.enabled = false;
        let m = Model::from_config(&c.spec().unwrap());
        // Independent route: roots of det(D - w^2 A) = 0 via the eigenvalues of A^-1 D.
        let ad = m.inertia.try_inverse().unwrap() * m.stiffness;
        let mut w2: Vec<f64> = ad.complex_eigenvalues().iter().map(|l| l.re).collect();
        w2.sort_by(f64::total_cmp);
        let f_expected: Vec<f64> = w2.iter().map(|w| w.sqrt() / (2.0 * std::f64::consts::PI)).collect();
        let mut f_state: Vec<f64> = m
            .state_matrix(1000.0)
            .unwrap()
            .complex_eigenvalues()
            .iter()
            .filter(|l| l.im > 0.0)
            .map(|l| {
                assert!(l.re.abs() < 1e-9 * l.im, "undamped without aero");
                l.im / (2.0 * std::f64::consts::PI)
            })
            .collect();
        f_state.sort_by(f64::total_cmp);
        let f_model = m.in_vacuo_frequencies_hz().unwrap();
        for k in 0..3 {
            assert_relative_eq!(f_state[k], f_expected[k], max_relative = 1e-10);
            assert_relative_eq!(f_model[k], f_expected[k], max_relative = 1e-10);
        }
    }

    #[test]
    fn modal_damping_gives_each_mode_its_ratio() {
        let mut c = WingConfig {
            damping: crate::config::DampingConfig {
                kind: DampingKind::Modal,
                diagonal_n_m_s_rad: None,
                modal_ratio: Some(0.02),
            },
            ..Default::default()
        };
        c.aero.enabled = false;
        let m = Model::from_config(&c.spec().unwrap());
        for l in m.state_matrix(1000.0).unwrap().complex_eigenvalues().iter() {
            assert_relative_eq!(-l.re / l.norm(), 0.02, max_relative = 1e-9);
        }
    }

    #[test]
    fn state_matrix_rejects_subsonic_speed() {
        let m = Model::from_config(&WingConfig::default().spec().unwrap());
        let e = m.state_matrix(340.29).unwrap_err().to_string();
        assert!(e.contains("at or below the speed of sound"), "{e}");
        assert!(m.state_matrix(f64::NAN).is_err());
    }
}
