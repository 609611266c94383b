//! The panel method for the inertia matrix (model.md section 2, the paper's Eqs 17-22 with
//! their typos corrected): the planform is cut into N_s x N_c rectangular panels, each with
//! its own thickness and density, and each panel's exact integral of `rho_m t phi_i phi_j`
//! is summed. The same exact panel integrals, with unit weight, give the aerodynamic `Ct`.

use nalgebra::Matrix3;

use crate::config::{GeometryConfig, PlateConfig};

/// One rectangular panel: `x0..x1` along the chord, `y0..y1` along the span.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Panel {
    pub x0_m: f64,
    pub x1_m: f64,
    pub y0_m: f64,
    pub y1_m: f64,
    pub thickness_m: f64,
    pub density_kg_m3: f64,
    /// Whether the panel belongs to the control surface.
    pub control: bool,
    /// The hinge line of this panel's chordwise row (heating can move it row by row).
    pub hinge_m: f64,
}

impl Panel {
    pub fn area_m2(&self) -> f64 {
        (self.x1_m - self.x0_m) * (self.y1_m - self.y0_m)
    }
}

/// Panels over the planform, row-major: panel (i, j) is row i (spanwise index, root to
/// tip), column j (chordwise, leading to trailing edge), at index `i * n_chord + j`. A cold
/// grid is a tensor grid; a heated one has each panel expanded on its own, so its edges
/// need not line up.
#[derive(Debug, Clone, PartialEq)]
pub struct PanelGrid {
    pub n_span: usize,
    pub n_chord: usize,
    /// Index of the first control-surface column (its leading edge lies on the hinge line).
    pub hinge_column: usize,
    pub panels: Vec<Panel>,
}

/// `int_a^b (x - p)^k dx`, written about `p` so no large terms cancel.
fn moment(a: f64, b: f64, p: f64, k: i32) -> f64 {
    ((b - p).powi(k + 1) - (a - p).powi(k + 1)) / f64::from(k + 1)
}

/// `int_a^b (x - p)(x - r) dx`, expanded about `r`.
fn cross_moment(a: f64, b: f64, p: f64, r: f64) -> f64 {
    moment(a, b, r, 2) + (r - p) * moment(a, b, r, 1)
}

impl PanelGrid {
    /// The uniform grid of a checked config: equal panels, the wing thickness everywhere
    /// except on the control surface when `control_surface_thickness_m` is given.
    /// `hinge_column` is the chordwise edge on the hinge line (`WingLaws::hinge_column`).
    pub fn new(geometry: &GeometryConfig, plate: &PlateConfig, hinge_column: usize) -> Self {
        let n_s = plate.spanwise_panels;
        let n_c = plate.chordwise_panels;
        let mut x_edges: Vec<f64> = (0..=n_c).map(|j| geometry.chord_m * j as f64 / n_c as f64).collect();
        // The hinge edge is the exact configured value, not its rounded grid multiple.
        x_edges[hinge_column] = geometry.hinge_m;
        let y_edges: Vec<f64> = (0..=n_s).map(|i| geometry.semi_span_m * i as f64 / n_s as f64).collect();
        let control_t = plate.control_surface_thickness_m.unwrap_or(plate.thickness_m);
        let mut panels = Vec::with_capacity(n_s * n_c);
        for i in 0..n_s {
            for j in 0..n_c {
                let control = j >= hinge_column;
                panels.push(Panel {
                    x0_m: x_edges[j],
                    x1_m: x_edges[j + 1],
                    y0_m: y_edges[i],
                    y1_m: y_edges[i + 1],
                    thickness_m: if control { control_t } else { plate.thickness_m },
                    density_kg_m3: plate.density_kg_m3,
                    control,
                    hinge_m: geometry.hinge_m,
                });
            }
        }
        PanelGrid { n_span: n_s, n_chord: n_c, hinge_column, panels }
    }

    /// Unit-weight panels, one for the wing and one for the control surface: integrating
    /// over them gives the pure shape integrals of the cold planform.
    pub fn planform(geometry: &GeometryConfig) -> Self {
        let p = |x0, x1, control| Panel {
            x0_m: x0,
            x1_m: x1,
            y0_m: 0.0,
            y1_m: geometry.semi_span_m,
            thickness_m: 1.0,
            density_kg_m3: 1.0,
            control,
            hinge_m: geometry.hinge_m,
        };
        PanelGrid {
            n_span: 1,
            n_chord: 2,
            hinge_column: 1,
            panels: vec![p(0.0, geometry.hinge_m, false), p(geometry.hinge_m, geometry.chord_m, true)],
        }
    }

    pub fn panel(&self, i: usize, j: usize) -> &Panel {
        &self.panels[i * self.n_chord + j]
    }

    /// `sum over panels of rho_m t int phi_i phi_j dA` with `phi = [y, x - x_f,
    /// (x - x_h) H(x - x_h)]`: the inertia matrix A (rows/columns gamma, theta, beta).
    pub fn inertia(&self, flexural_axis_m: f64) -> Matrix3<f64> {
        let x_f = flexural_axis_m;
        let mut a = Matrix3::zeros();
        for p in &self.panels {
            let (x0, x1, y0, y1) = (p.x0_m, p.x1_m, p.y0_m, p.y1_m);
            let w = p.density_kg_m3 * p.thickness_m;
            let sy0 = y1 - y0;
            let sy1 = moment(y0, y1, 0.0, 1);
            let sy2 = moment(y0, y1, 0.0, 2);
            a[(0, 0)] += w * sy2 * (x1 - x0);
            a[(1, 1)] += w * sy0 * moment(x0, x1, x_f, 2);
            a[(0, 1)] += w * sy1 * moment(x0, x1, x_f, 1);
            if p.control {
                let x_h = p.hinge_m;
                a[(2, 2)] += w * sy0 * moment(x0, x1, x_h, 2);
                a[(0, 2)] += w * sy1 * moment(x0, x1, x_h, 1);
                a[(1, 2)] += w * sy0 * cross_moment(x0, x1, x_f, x_h);
            }
        }
        a[(1, 0)] = a[(0, 1)];
        a[(2, 0)] = a[(0, 2)];
        a[(2, 1)] = a[(1, 2)];
        a
    }

    /// Area-weighted mean of a per-panel quantity, over all panels or over the control
    /// surface only.
    pub fn area_weighted_mean(&self, values: &[f64], control_only: bool) -> f64 {
        let (mut sum, mut area) = (0.0, 0.0);
        for (p, v) in self.panels.iter().zip(values) {
            if control_only && !p.control {
                continue;
            }
            sum += p.area_m2() * v;
            area += p.area_m2();
        }
        sum / area
    }
}

/// `Kt_ij = int phi_i d(phi_j)/dx dA` over the cold planform. `d(phi_gamma)/dx = 0`,
/// `d(phi_theta)/dx = 1`, `d(phi_beta)/dx = H(x - x_h)`, so the theta column is the first
/// moment of each shape over the whole planform and the beta column over the control surface.
pub fn aero_stiffness_shape(geometry: &GeometryConfig) -> Matrix3<f64> {
    let (s, c, x_f, x_h) = (geometry.semi_span_m, geometry.chord_m, geometry.flexural_axis_m, geometry.hinge_m);
    let span_1 = s * s / 2.0;
    let mut kt = Matrix3::zeros();
    // theta column: whole planform
    kt[(0, 1)] = span_1 * c;
    kt[(1, 1)] = s * moment(0.0, c, x_f, 1);
    kt[(2, 1)] = s * moment(x_h, c, x_h, 1);
    // beta column: control surface
    kt[(0, 2)] = span_1 * (c - x_h);
    kt[(1, 2)] = s * moment(x_h, c, x_f, 1);
    kt[(2, 2)] = s * moment(x_h, c, x_h, 1);
    kt
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::hinge_edge_index;
    use approx::assert_relative_eq;

    fn uniform_closed_form(g: &GeometryConfig, m: f64) -> Matrix3<f64> {
        let (s, c, x_f, x_h) = (g.semi_span_m, g.chord_m, g.flexural_axis_m, g.hinge_m);
        let e = c - x_h;
        let i_g = m * c * s.powi(3) / 3.0;
        let i_t = m * s * (c.powi(3) / 3.0 - c * c * x_f + c * x_f * x_f);
        let i_b = m * s * e.powi(3) / 3.0;
        let i_gt = m * c * s * s * (c - 2.0 * x_f) / 4.0;
        let i_gb = m * s * s * e * e / 4.0;
        let i_tb = m * s * e * e * (2.0 * c + x_h - 3.0 * x_f) / 6.0;
        Matrix3::new(i_g, i_gt, i_gb, i_gt, i_t, i_tb, i_gb, i_tb, i_b)
    }

    #[test]
    fn uniform_plate_matches_closed_form() {
        let g = GeometryConfig::default();
        for (n_s, n_c) in [(1, 5), (20, 20), (7, 35)] {
            let plate = PlateConfig { spanwise_panels: n_s, chordwise_panels: n_c, ..PlateConfig::default() };
            let grid =
                PanelGrid::new(&g, &plate, hinge_edge_index(g.chord_m, g.hinge_m, plate.chordwise_panels).unwrap());
            let a = grid.inertia(g.flexural_axis_m);
            let expected = uniform_closed_form(&g, plate.density_kg_m3 * plate.thickness_m);
            for k in 0..9 {
                assert_relative_eq!(a[k], expected[k], max_relative = 1e-12);
            }
        }
    }

    #[test]
    fn two_thickness_grid_matches_hand_computation() {
        // s = 2, c = 1, x_f = 0.4, x_h = 0.75; wing t1 = 0.01, control t2 = 0.004, rho = 1000.
        let g = GeometryConfig { semi_span_m: 2.0, chord_m: 1.0, flexural_axis_m: 0.4, hinge_m: 0.75 };
        let plate = PlateConfig {
            density_kg_m3: 1000.0,
            thickness_m: 0.01,
            control_surface_thickness_m: Some(0.004),
            spanwise_panels: 3,
            chordwise_panels: 4,
        };
        let a = PanelGrid::new(&g, &plate, hinge_edge_index(g.chord_m, g.hinge_m, plate.chordwise_panels).unwrap())
            .inertia(0.4);
        // rho t, kg/m^2
        let (m1, m2) = (10.0, 4.0);
        // By hand, region by region (wing [0, 0.75], control [0.75, 1]):
        let i_g = 8.0 / 3.0 * (m1 * 0.75 + m2 * 0.25);
        let i_t = 2.0 * (m1 * (0.35f64.powi(3) + 0.4f64.powi(3)) / 3.0 + m2 * (0.6f64.powi(3) - 0.35f64.powi(3)) / 3.0);
        let i_b = 2.0 * m2 * 0.25f64.powi(3) / 3.0;
        let i_gt =
            2.0 * (m1 * (0.35f64.powi(2) - 0.4f64.powi(2)) / 2.0 + m2 * (0.6f64.powi(2) - 0.35f64.powi(2)) / 2.0);
        let i_gb = 2.0 * m2 * 0.25f64.powi(2) / 2.0;
        let i_tb = 2.0 * m2 * (0.25f64.powi(3) / 3.0 + 0.35 * 0.25f64.powi(2) / 2.0);
        let expected = Matrix3::new(i_g, i_gt, i_gb, i_gt, i_t, i_tb, i_gb, i_tb, i_b);
        for k in 0..9 {
            assert_relative_eq!(a[k], expected[k], max_relative = 1e-12);
        }
        // Numbers, so a shared mistake in both expressions cannot hide: I_beta = 0.0416667.
        assert_relative_eq!(a[(2, 2)], 0.125 / 3.0, max_relative = 1e-12);
    }

    #[test]
    fn ct_and_kt_equal_the_spec_values() {
        let g = GeometryConfig::default();
        let ct = PanelGrid::planform(&g).inertia(g.flexural_axis_m);
        let ct_spec = Matrix3::new(281.25, 2.25, 2.25, 2.25, 5.024, 0.544, 2.25, 0.544, 0.16);
        let kt = aero_stiffness_shape(&g);
        let kt_spec = Matrix3::new(0.0, 56.25, 11.25, 0.0, 0.6, 2.52, 0.0, 0.6, 0.6);
        for k in 0..9 {
            assert!((ct[k] - ct_spec[k]).abs() <= 1e-12 * ct_spec[k].abs().max(1.0), "Ct[{k}] = {}", ct[k]);
            assert!((kt[k] - kt_spec[k]).abs() <= 1e-12 * kt_spec[k].abs().max(1.0), "Kt[{k}] = {}", kt[k]);
        }
    }

    #[test]
    fn ct_is_the_uniform_inertia_per_unit_mass() {
        let g = GeometryConfig::default();
        let ct = PanelGrid::planform(&g).inertia(g.flexural_axis_m);
        let a = uniform_closed_form(&g, 1.0);
        for k in 0..9 {
            assert_relative_eq!(ct[k], a[k], max_relative = 1e-12);
        }
    }
}
