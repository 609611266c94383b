//! The steady temperature field and the heated structure (model.md section 5, the paper's
//! Section 2.3): panel temperatures from a named field, a blend or a table; Young's
//! modulus from a table; each panel expanded on its own (dx, dy, thickness grow by
//! 1 + alpha dT, positions accumulating from the leading edge and the root, the hinge
//! moving with its row, x_f fixed at the root springs); the inertia recomputed from the
//! expanded panels; the springs scaled by area-weighted mean moduli. The aerodynamic
//! geometry stays cold.

use nalgebra::Matrix3;

use crate::config::{DensityMode, FieldLaw, FieldName, Heating, ModulusTable, ThermalConfig, WingSpec};
use crate::model::{Model, Panel, PanelGrid};

/// Mean of `exp(-x / l)` over `[x0, x1]`.
fn mean_exp(x0: f64, x1: f64, l: f64) -> f64 {
    l * ((-x0 / l).exp() - (-x1 / l).exp()) / (x1 - x0)
}

/// Panel temperatures (K) of a field's law on a cold grid, row-major like the panels.
pub fn field_temperatures(law: &FieldLaw, t: &ThermalConfig, grid: &PanelGrid, chord_m: f64) -> Vec<f64> {
    let t_ref = t.reference_temperature_k;
    match law {
        FieldLaw::Uniform { rise_k } => vec![t_ref + rise_k; grid.panels.len()],
        FieldLaw::Spike { scale } => {
            let l = t.spike_decay_chord_fraction * chord_m;
            grid.panels
                .iter()
                .map(|p| t_ref + scale * (t.spike_base_rise_k + t.spike_peak_rise_k * mean_exp(p.x0_m, p.x1_m, l)))
                .collect()
        }
        FieldLaw::Blend { from, to, weight } => {
            let (a, b) = (field_temperatures(from, t, grid, chord_m), field_temperatures(to, t, grid, chord_m));
            a.iter().zip(&b).map(|(a, c)| (1.0 - weight) * a + weight * c).collect()
        }
        FieldLaw::Table(values) => values.clone(),
    }
}

/// Expands every panel by `1 + alpha (T - T_ref)`: positions accumulate along each row
/// from the leading edge and along each column from the root; the hinge of a row is the
/// leading edge of its first control panel.
pub fn expand(
    grid: &PanelGrid,
    temperatures_k: &[f64],
    alpha_per_k: f64,
    t_ref_k: f64,
    density: DensityMode,
) -> PanelGrid {
    let (n_s, n_c) = (grid.n_span, grid.n_chord);
    let growth: Vec<f64> = temperatures_k.iter().map(|t| 1.0 + alpha_per_k * (t - t_ref_k)).collect();
    let mut panels: Vec<Panel> = grid.panels.clone();
    // Positions are the cold ones plus the accumulated growth of the panels before them,
    // so a zero rise gives back the cold grid bit for bit.
    for i in 0..n_s {
        let mut extra = 0.0;
        for j in 0..n_c {
            let k = i * n_c + j;
            let p = &grid.panels[k];
            if j == grid.hinge_column {
                for jj in 0..n_c {
                    panels[i * n_c + jj].hinge_m = p.hinge_m + extra;
                }
            }
            panels[k].x0_m = p.x0_m + extra;
            extra += (p.x1_m - p.x0_m) * (growth[k] - 1.0);
            panels[k].x1_m = p.x1_m + extra;
        }
    }
    for j in 0..n_c {
        let mut extra = 0.0;
        for i in 0..n_s {
            let k = i * n_c + j;
            let p = &grid.panels[k];
            panels[k].y0_m = p.y0_m + extra;
            extra += (p.y1_m - p.y0_m) * (growth[k] - 1.0);
            panels[k].y1_m = p.y1_m + extra;
            panels[k].thickness_m = p.thickness_m * growth[k];
            if density == DensityMode::MassConserving {
                panels[k].density_kg_m3 = p.density_kg_m3 / growth[k].powi(3);
            }
        }
    }
    PanelGrid { panels, ..grid.clone() }
}

/// What heating did to the structure.
#[derive(Debug, Clone)]
pub struct HeatedStructure {
    pub field: FieldName,
    pub temperatures_k: Vec<f64>,
    pub cold_grid: PanelGrid,
    pub expanded_grid: PanelGrid,
    pub reference_modulus_gpa: f64,
    /// Area-weighted mean modulus over the whole wing (scales K_gamma, K_theta).
    pub wing_modulus_gpa: f64,
    /// Area-weighted mean modulus over the control panels (scales K_beta).
    pub control_modulus_gpa: f64,
    pub inertia: Matrix3<f64>,
    pub stiffness: Matrix3<f64>,
}

/// Heats the cold model of `config` with a checked field. The checks (`WingSpec::heating_with`)
/// keep every temperature inside the modulus table and every panel's growth in
/// `GROWTH_RANGE`, so this cannot fail.
pub fn heat(config: &WingSpec, cold: &Model, heating: &Heating) -> HeatedStructure {
    let t = &config.thermal;
    let m = &config.material;
    let table = ModulusTable::new(&m.modulus_table_k_gpa);
    let temperatures_k = field_temperatures(&heating.law, t, &cold.grid, config.geometry.chord_m);
    let expanded_grid =
        expand(&cold.grid, &temperatures_k, m.expansion_per_k, t.reference_temperature_k, m.density_mode);
    let reference_modulus_gpa = table.at(t.reference_temperature_k);
    // Averaged as deviations from E_0, so an unheated wing gives a ratio of exactly 1.
    let deviation: Vec<f64> = temperatures_k.iter().map(|&t| table.at(t) - reference_modulus_gpa).collect();
    let wing_modulus_gpa = reference_modulus_gpa + expanded_grid.area_weighted_mean(&deviation, false);
    let control_modulus_gpa = reference_modulus_gpa + expanded_grid.area_weighted_mean(&deviation, true);
    let mut stiffness = cold.stiffness;
    stiffness[(0, 0)] *= wing_modulus_gpa / reference_modulus_gpa;
    stiffness[(1, 1)] *= wing_modulus_gpa / reference_modulus_gpa;
    stiffness[(2, 2)] *= control_modulus_gpa / reference_modulus_gpa;
    let inertia = expanded_grid.inertia(config.geometry.flexural_axis_m);
    HeatedStructure {
        field: heating.field,
        temperatures_k,
        cold_grid: cold.grid.clone(),
        expanded_grid,
        reference_modulus_gpa,
        wing_modulus_gpa,
        control_modulus_gpa,
        inertia,
        stiffness,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{BlendConfig, DensityMode, WingConfig};
    use crate::linear::{scan, ScanRange};
    use approx::assert_relative_eq;

    fn with_field(field: FieldName) -> WingConfig {
        let mut c = WingConfig::default();
        c.thermal.field = field;
        c
    }

    fn uniform(rise: f64) -> WingConfig {
        let mut c = with_field(FieldName::Uniform);
        c.thermal.uniform_rise_k = Some(rise);
        c
    }

    fn flutter_speed(c: &WingConfig) -> f64 {
        let m = Model::from_config(&c.spec().unwrap());
        scan(&m, ScanRange { from_m_s: 1500.0, to_m_s: 2400.0, step_m_s: 5.0 })
            .unwrap()
            .first_flutter()
            .unwrap()
            .speed_m_s
    }

    #[test]
    fn modulus_table_interpolates_and_refuses_to_extrapolate() {
        let t = ModulusTable::new(&crate::config::MaterialConfig::default().modulus_table_k_gpa);
        assert_relative_eq!(t.modulus_gpa(293.15).unwrap(), 70.0);
        assert_relative_eq!(t.modulus_gpa(273.15 + 175.0).unwrap(), 0.5 * (65.1 + 60.2), max_relative = 1e-12);
        assert_relative_eq!(t.modulus_gpa(288.0).unwrap(), 70.0);
        let e = t.modulus_gpa(900.0).unwrap_err().to_string();
        assert!(e.contains("outside the modulus table") && e.contains("900.00 K"), "{e}");
        assert!(t.modulus_gpa(200.0).is_err());
    }

    #[test]
    fn zero_rise_reproduces_the_cold_model_exactly() {
        let cold = Model::from_config(&WingConfig::default().spec().unwrap());
        for c in [uniform(0.0), with_field(FieldName::None)] {
            let m = Model::from_config(&c.spec().unwrap());
            assert_eq!(m.inertia, cold.inertia);
            assert_eq!(m.stiffness, cold.stiffness);
        }
        let mut c = with_field(FieldName::Spike1);
        c.thermal.spike_base_rise_k = 0.0;
        c.thermal.spike_peak_rise_k = 0.0;
        let m = Model::from_config(&c.spec().unwrap());
        assert_eq!(m.inertia, cold.inertia);
        assert_eq!(m.stiffness, cold.stiffness);
    }

    #[test]
    fn uniform_rise_expands_the_plate_and_scales_the_springs() {
        let rise = 120.0;
        let c = uniform(rise);
        let cold = Model::cold(&c.spec().unwrap());
        let hot = Model::from_config(&c.spec().unwrap());
        let table = ModulusTable::new(&c.material.modulus_table_k_gpa);
        let ratio = table.modulus_gpa(288.0 + rise).unwrap() / table.modulus_gpa(288.0).unwrap();
        for d in 0..3 {
            assert_relative_eq!(hot.stiffness[(d, d)], cold.stiffness[(d, d)] * ratio, max_relative = 1e-12);
        }
        // Closed form of the expanded uniform plate, x_f fixed.
        let f = 1.0 + 23e-6 * rise;
        let g = &c.geometry;
        let (s, ch, x_f, x_h, m) =
            (g.semi_span_m * f, g.chord_m * f, g.flexural_axis_m, g.hinge_m * f, 2700.0 * 0.0314565 * f);
        let e = ch - x_h;
        let expected = Matrix3::new(
            m * ch * s.powi(3) / 3.0,
            m * ch * s * s * (ch - 2.0 * x_f) / 4.0,
            m * s * s * e * e / 4.0,
            m * ch * s * s * (ch - 2.0 * x_f) / 4.0,
            m * s * (ch.powi(3) / 3.0 - ch * ch * x_f + ch * x_f * x_f),
            m * s * e * e * (2.0 * ch + x_h - 3.0 * x_f) / 6.0,
            m * s * s * e * e / 4.0,
            m * s * e * e * (2.0 * ch + x_h - 3.0 * x_f) / 6.0,
            m * s * e.powi(3) / 3.0,
        );
        for k in 0..9 {
            assert_relative_eq!(hot.inertia[k], expected[k], max_relative = 1e-12);
        }
        // The aerodynamic shapes stay cold.
        assert_eq!(hot.aero_damping_shape, cold.aero_damping_shape);
    }

    #[test]
    fn mass_conserving_density_keeps_the_mass() {
        let mut c = with_field(FieldName::Spike1);
        c.material.density_mode = DensityMode::MassConserving;
        let spec = c.spec().unwrap();
        let cold = Model::cold(&spec);
        let h = heat(&spec, &cold, &spec.heating_with(FieldName::Spike1).unwrap());
        let mass = |g: &PanelGrid| g.panels.iter().map(|p| p.area_m2() * p.thickness_m * p.density_kg_m3).sum::<f64>();
        assert_relative_eq!(mass(&h.expanded_grid), mass(&cold.grid), max_relative = 1e-12);
        let c2 = with_field(FieldName::Spike1).spec().unwrap();
        let h2 = heat(&c2, &cold, &c2.heating_with(FieldName::Spike1).unwrap());
        assert!(mass(&h2.expanded_grid) > mass(&cold.grid) * 1.01, "constant density: expanded panels gain mass");
    }

    #[test]
    fn hotter_never_raises_the_flutter_speed() {
        let mut last = f64::INFINITY;
        for k in 0..=10 {
            let u = flutter_speed(&uniform(25.0 * k as f64));
            assert!(u <= last + 1e-9, "rise {} K: {u} m/s above {last} m/s", 25 * k);
            last = u;
        }
        assert!(last < 1800.0, "a 250 K rise costs a lot of flutter speed: {last}");
    }

    #[test]
    fn calibration_spike1_lands_on_the_papers_hot_speed_and_is_the_worst_field() {
        let speeds: Vec<(FieldName, f64)> = [FieldName::Spike1, FieldName::Hot1, FieldName::Hot2, FieldName::Spike2]
            .into_iter()
            .map(|f| (f, flutter_speed(&with_field(f))))
            .collect();
        assert!((speeds[0].1 - crate::paper::HOT_FLUTTER_M_S).abs() <= 0.5, "spike1 {}", speeds[0].1);
        for &(f, u) in &speeds[1..] {
            assert!(u > speeds[0].1, "{} ({u}) must be above spike1", f.as_str());
        }
        let cold = flutter_speed(&WingConfig::default());
        assert!((cold - speeds[0].1 - 257.0).abs() < 2.0, "drop {}", cold - speeds[0].1);
    }

    #[test]
    fn doubling_the_panel_counts_changes_the_hot_flutter_speed_by_under_0_1_m_s() {
        let base = with_field(FieldName::Spike1);
        let mut fine = base.clone();
        fine.plate.spanwise_panels *= 2;
        fine.plate.chordwise_panels *= 2;
        let (a, b) = (flutter_speed(&base), flutter_speed(&fine));
        assert!((a - b).abs() < 0.1, "{a} vs {b}");
    }

    #[test]
    fn blend_is_linear_in_the_panel_temperatures() {
        let mut c = with_field(FieldName::Blend);
        c.thermal.blend = Some(BlendConfig { from: FieldName::Hot1, to: FieldName::Spike1, weight: 0.3 });
        let spec = c.spec().unwrap();
        let cold = Model::cold(&spec);
        let t = |f| field_temperatures(&spec.heating_with(f).unwrap().law, &c.thermal, &cold.grid, 2.0);
        let (b, h, s) = (t(FieldName::Blend), t(FieldName::Hot1), t(FieldName::Spike1));
        for k in 0..b.len() {
            assert_relative_eq!(b[k], 0.7 * h[k] + 0.3 * s[k], max_relative = 1e-14);
        }
        let s2 = t(FieldName::Spike2);
        assert_relative_eq!(s2[0] - 288.0, 0.5 * (s[0] - 288.0), max_relative = 1e-12);
    }

    #[test]
    fn bad_thermal_input_is_rejected_with_a_clear_message() {
        let dir = tempfile::tempdir().unwrap();
        let run = |toml: &str| -> String {
            match WingConfig::parse(toml, "t.toml") {
                Err(e) => e.to_string(),
                Ok(mut c) => {
                    c.base_dir = Some(dir.path().to_path_buf());
                    c.spec().map(|s| Model::from_config(&s)).map(|_| "ok".to_string()).unwrap_or_else(|e| e.to_string())
                }
            }
        };
        std::fs::write(dir.path().join("short.csv"), "300,300\n300,300\n").unwrap();
        let row = vec!["300"; 40].join(",");
        std::fs::write(
            dir.path().join("nan.csv"),
            format!("{}\n", vec![row.replace("300,300,", "300,nan,"); 20].join("\n")),
        )
        .unwrap();
        std::fs::write(
            dir.path().join("neg.csv"),
            format!("{}\n", vec![row.replace("300,300,", "300,-5,"); 20].join("\n")),
        )
        .unwrap();
        std::fs::write(dir.path().join("good.csv"), format!("{}\n", vec![row.clone(); 20].join("\n"))).unwrap();
        let cases: &[(&str, &[&str])] = &[
            ("[thermal]\nfield = \"spike3\"\n", &["unknown variant `spike3`"]),
            ("[thermal]\nfield = \"uniform\"\nuniform_rise_k = -400.0\n", &["thermal.uniform_rise_k", "below 0 K"]),
            ("[thermal]\nfield = \"uniform\"\nuniform_rise_k = nan\n", &["thermal.uniform_rise_k", "not a finite"]),
            ("[thermal]\nfield = \"uniform\"\n", &["thermal.uniform_rise_k", "required"]),
            ("[thermal]\nfield = \"table\"\ntable_csv = \"short.csv\"\n", &["thermal.table_csv", "expected N_c = 40"]),
            ("[thermal]\nfield = \"table\"\ntable_csv = \"nan.csv\"\n", &["thermal.table_csv", "row 1, column 2"]),
            ("[thermal]\nfield = \"table\"\ntable_csv = \"neg.csv\"\n", &["thermal.table_csv", "-5 K"]),
            ("[thermal]\nfield = \"table\"\ntable_csv = \"missing.csv\"\n", &["thermal.table_csv", "cannot read"]),
            (
                "[thermal]\nfield = \"blend\"\nblend = { from = \"hot1\", to = \"spike1\", weight = 1.5 }\n",
                &["thermal.blend.weight"],
            ),
            (
                "[thermal]\nfield = \"blend\"\nblend = { from = \"hot1\", to = \"warm\", weight = 0.5 }\n",
                &["unknown variant `warm`"],
            ),
            ("[thermal]\nfield = \"uniform\"\nuniform_rise_k = 700.0\n", &["outside the modulus table"]),
            ("[thermal]\nfield = \"hot1\"\nhot_rise_k = -10.0\n", &["thermal.hot_rise_k"]),
            (
                "[material]\nmodulus_table_k_gpa = [[300.0, 70.0], [290.0, 60.0]]\n",
                &["material.modulus_table_k_gpa", "ascend"],
            ),
            ("[material]\nmodulus_table_k_gpa = [[-3.0, 70.0], [290.0, 60.0]]\n", &["below absolute zero"]),
            (
                "[thermal]\nreference_temperature_k = 250.0\nfield = \"hot1\"\n",
                &["thermal.reference_temperature_k", "outside the modulus table"],
            ),
        ];
        for (toml, needles) in cases {
            let e = run(toml);
            for n in *needles {
                assert!(e.contains(n), "{toml:?}: {e:?} lacks {n:?}");
            }
            assert!(!e.contains('\n'));
        }
        assert_eq!(run("[thermal]\nfield = \"table\"\ntable_csv = \"good.csv\"\n"), "ok");
        let e = FieldName::parse("spike7").unwrap_err().to_string();
        assert!(e.contains("no temperature field named \"spike7\""), "{e}");
    }
}
