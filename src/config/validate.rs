//! The validation of a whole config: every value checked, the error naming the first
//! offending key, with the physical ranges that make the model meaningful. The hinge,
//! damping, springs and Mach rule are checked by their conversion into typed specs
//! (`spec`), which validation hands back as the wing's `WingLaws`. The ranges (`*_RANGE`)
//! are what makes the assembled model finite and its inertia invertible, so the model
//! built from a checked config cannot fail. `[sweep]` is checked by `SweepSpec::new`.

use super::*;

impl WingConfig {
    /// Checks every value and returns the typed laws; the error names the first offending key.
    pub(super) fn validate(&self) -> Result<WingLaws> {
        let g = &self.geometry;
        within("geometry.semi_span_m", g.semi_span_m, LENGTH_RANGE_M, "m")?;
        within("geometry.chord_m", g.chord_m, LENGTH_RANGE_M, "m")?;
        finite("geometry.flexural_axis_m", g.flexural_axis_m)?;
        finite("geometry.hinge_m", g.hinge_m)?;
        if !(g.flexural_axis_m >= 0.0 && g.flexural_axis_m <= g.chord_m) {
            return Err(Error::invalid(
                "geometry.flexural_axis_m",
                format!("{} m lies outside the chord [0, {}] m", g.flexural_axis_m, g.chord_m),
            ));
        }
        if !(g.hinge_m > 0.0 && g.hinge_m < g.chord_m) {
            return Err(Error::invalid(
                "geometry.hinge_m",
                format!("{} m lies outside the chord (0, {}) m", g.hinge_m, g.chord_m),
            ));
        }

        let p = &self.plate;
        within("plate.density_kg_m3", p.density_kg_m3, PLATE_DENSITY_RANGE_KG_M3, "kg/m^3")?;
        within("plate.thickness_m", p.thickness_m, THICKNESS_RANGE_M, "m")?;
        if let Some(t) = p.control_surface_thickness_m {
            within("plate.control_surface_thickness_m", t, THICKNESS_RANGE_M, "m")?;
        }
        if p.spanwise_panels == 0 {
            return Err(Error::invalid("plate.spanwise_panels", "must be at least 1"));
        }
        if p.chordwise_panels < 2 {
            return Err(Error::invalid(
                "plate.chordwise_panels",
                "must be at least 2 (one edge must lie on the hinge line)",
            ));
        }
        for (key, n) in [("plate.spanwise_panels", p.spanwise_panels), ("plate.chordwise_panels", p.chordwise_panels)] {
            if n > PANELS_PER_SIDE_MAX {
                return Err(Error::invalid(
                    key,
                    format!("{n} exceeds {PANELS_PER_SIDE_MAX}: the panel integrals of a rigid plate converge long before (the calibrated grid is 20 x 40)"),
                ));
            }
        }
        if p.spanwise_panels * p.chordwise_panels > PANELS_MAX {
            return Err(Error::invalid(
                "plate.spanwise_panels",
                format!("{} x {} panels exceed {PANELS_MAX} in all", p.spanwise_panels, p.chordwise_panels),
            ));
        }
        let hinge_column = hinge_edge_index(g.chord_m, g.hinge_m, p.chordwise_panels)?;

        let s = &self.springs;
        let mut springs = [Spring::FrequencyHz(0.0); 3];
        for (d, (key, spec)) in SPRING_KEYS.into_iter().zip([&s.flap, &s.pitch, &s.control]).enumerate() {
            springs[d] = spec.spec(key)?;
        }
        positive("springs.stiffness_scale", s.stiffness_scale)?;
        let (lo, hi) = STIFFNESS_SCALE_RANGE;
        if !(lo..=hi).contains(&s.stiffness_scale) {
            return Err(Error::invalid(
                "springs.stiffness_scale",
                format!(
                    "{} must lie in [{lo:e}, {hi:e}]: it scales the springs' frequencies by its square root, and beyond that range by more than 1000x",
                    show(s.stiffness_scale)
                ),
            ));
        }

        let damping = self.damping.spec()?;

        let f = &self.flow;
        positive("flow.density_kg_m3", f.density_kg_m3)?;
        positive("flow.speed_of_sound_m_s", f.speed_of_sound_m_s)?;
        finite("flow.gamma_c", f.gamma_c)?;
        if !(f.gamma_c > 1.0 && f.gamma_c <= GAMMA_C_MAX) {
            return Err(Error::invalid(
                "flow.gamma_c",
                format!("{} must lie in (1, {GAMMA_C_MAX}]: a ratio of specific heats (1.4 for air)", show(f.gamma_c)),
            ));
        }
        if f.density_kg_m3 > FLOW_DENSITY_MAX_KG_M3 {
            return Err(Error::invalid(
                "flow.density_kg_m3",
                format!(
                    "{} kg/m^3 exceeds {FLOW_DENSITY_MAX_KG_M3} kg/m^3: not a gas (sea-level air is 1.225)",
                    show(f.density_kg_m3)
                ),
            ));
        }
        let mach = f.mach_rule()?;

        if self.aero.order != 1 && self.aero.order != 3 {
            return Err(Error::invalid("aero.order", format!("{} is not 1 or 3", self.aero.order)));
        }

        let hinge = self.hinge.spec()?;
        self.validate_thermal()?;
        Ok(WingLaws { hinge, damping, springs, mach, hinge_column })
    }

    fn validate_thermal(&self) -> Result<()> {
        let t = &self.thermal;
        positive("thermal.reference_temperature_k", t.reference_temperature_k)?;
        non_negative("thermal.hot_rise_k", t.hot_rise_k)?;
        non_negative("thermal.spike_base_rise_k", t.spike_base_rise_k)?;
        non_negative("thermal.spike_peak_rise_k", t.spike_peak_rise_k)?;
        positive("thermal.spike_decay_chord_fraction", t.spike_decay_chord_fraction)?;
        let kind = t.field.as_str();
        match (t.field, t.uniform_rise_k) {
            (FieldName::Uniform, Some(r)) => {
                finite("thermal.uniform_rise_k", r)?;
                if t.reference_temperature_k + r < 0.0 {
                    return Err(Error::invalid("thermal.uniform_rise_k", format!("{r} K takes the plate below 0 K")));
                }
            }
            (FieldName::Blend, _)
                if t.blend.as_ref().is_some_and(|b| b.from == FieldName::Uniform || b.to == FieldName::Uniform) =>
            {
                let r = t
                    .uniform_rise_k
                    .ok_or_else(|| Error::invalid("thermal.uniform_rise_k", "required by a blend with \"uniform\""))?;
                finite("thermal.uniform_rise_k", r)?;
            }
            (FieldName::Uniform, None) => {
                return Err(Error::invalid("thermal.uniform_rise_k", "required by field = \"uniform\""))
            }
            (_, Some(_)) => {
                return Err(Error::invalid(
                    "thermal.uniform_rise_k",
                    format!("is not used by field = \"{kind}\"; remove it"),
                ))
            }
            _ => {}
        }
        match (&t.blend, t.field) {
            (Some(b), FieldName::Blend) => {
                finite("thermal.blend.weight", b.weight)?;
                if !(0.0..=1.0).contains(&b.weight) {
                    return Err(Error::invalid("thermal.blend.weight", format!("{} must lie in [0, 1]", b.weight)));
                }
            }
            (None, FieldName::Blend) => return Err(Error::invalid("thermal.blend", "required by field = \"blend\"")),
            (Some(_), _) => {
                return Err(Error::invalid("thermal.blend", format!("is not used by field = \"{kind}\"; remove it")))
            }
            (None, _) => {}
        }
        match (&t.table_csv, t.field) {
            (None, FieldName::Table) => {
                return Err(Error::invalid("thermal.table_csv", "required by field = \"table\""))
            }
            (Some(_), f) if f != FieldName::Table => {
                return Err(Error::invalid(
                    "thermal.table_csv",
                    format!("is not used by field = \"{kind}\"; remove it"),
                ))
            }
            _ => {}
        }
        let m = &self.material;
        positive("material.expansion_per_k", m.expansion_per_k).or_else(|e| {
            if m.expansion_per_k == 0.0 {
                Ok(())
            } else {
                Err(e)
            }
        })?;
        if m.modulus_table_k_gpa.len() < 2 {
            return Err(Error::invalid(
                "material.modulus_table_k_gpa",
                "needs at least two rows [temperature K, modulus GPa]",
            ));
        }
        for (k, row) in m.modulus_table_k_gpa.iter().enumerate() {
            finite("material.modulus_table_k_gpa", row[0])?;
            non_negative("material.modulus_table_k_gpa", row[1])?;
            if row[0] < 0.0 {
                return Err(Error::invalid(
                    "material.modulus_table_k_gpa",
                    format!("row {k}: {} K is below absolute zero", row[0]),
                ));
            }
            if k > 0 && row[0] <= m.modulus_table_k_gpa[k - 1][0] {
                return Err(Error::invalid(
                    "material.modulus_table_k_gpa",
                    format!("row {k}: temperatures must ascend"),
                ));
            }
        }
        Ok(())
    }
}

/// The three root springs' keys, in the order of the degrees of freedom (gamma, theta, beta).
pub const SPRING_KEYS: [&str; 3] = ["springs.flap", "springs.pitch", "springs.control"];
/// The semi-span and the chord lie in this range (a millimetre-scale model to a 10 km wing).
pub const LENGTH_RANGE_M: (f64, f64) = (1e-4, 1e4);
/// Plate thicknesses lie in this range.
pub const THICKNESS_RANGE_M: (f64, f64) = (1e-6, 1e2);
/// The plate's density lies in this range (aerogel to ten times osmium's, 22,590).
pub const PLATE_DENSITY_RANGE_KG_M3: (f64, f64) = (1e-2, 1e6);
/// An uncoupled spring frequency is at most this.
pub const SPRING_FREQUENCY_MAX_HZ: f64 = 1e12;
/// A spring stiffness is at most this.
pub const SPRING_STIFFNESS_MAX_N_M_RAD: f64 = 1e60;
/// A diagonal damping coefficient is at most this.
pub const DAMPING_MAX_N_M_S_RAD: f64 = 1e60;
/// A modal damping ratio is at most this (1 is critical damping).
pub const MODAL_RATIO_MAX: f64 = 100.0;

/// The ratio of specific heats is at most this (monatomic gases have 5/3).
pub const GAMMA_C_MAX: f64 = 3.0;
/// The free stream is a gas: denser than this is not (water is 1000 kg/m^3).
pub const FLOW_DENSITY_MAX_KG_M3: f64 = 100.0;
/// `springs.stiffness_scale` lies in this range (frequencies scaled by at most 1000x).
pub const STIFFNESS_SCALE_RANGE: (f64, f64) = (1e-6, 1e6);
/// Panels along one side of the plate, at most.
pub const PANELS_PER_SIDE_MAX: usize = 10_000;
/// Panels in all, at most (about 100 bytes each, cold and expanded).
pub const PANELS_MAX: usize = 4_000_000;

/// Index of the chordwise panel edge that lies on the hinge line, or the error that says
/// there is none.
pub fn hinge_edge_index(chord_m: f64, hinge_m: f64, chordwise_panels: usize) -> Result<usize> {
    let position = hinge_m / chord_m * chordwise_panels as f64;
    let index = position.round();
    if (position - index).abs() > 1e-9 || index < 1.0 || index >= chordwise_panels as f64 {
        return Err(Error::invalid(
            "plate.chordwise_panels",
            format!(
                "{chordwise_panels} uniform panels put no edge on the hinge line x_h = {hinge_m} m \
                 (x_h / c * N_c = {position:.6} must be a whole number)"
            ),
        ));
    }
    Ok(index as usize)
}

/// A number as an error message shows it: plain when it reads well, else in scientific
/// notation (1e300, not 301 digits).
pub fn show(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

pub(crate) fn finite(key: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{} is not a finite number", show(v))))
    }
}

pub(crate) fn positive(key: &str, v: f64) -> Result<()> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{} must be positive", show(v))))
    }
}

/// `v` lies in the closed range `(lo, hi)`, in `unit`.
pub(crate) fn within(key: &str, v: f64, (lo, hi): (f64, f64), unit: &str) -> Result<()> {
    positive(key, v)?;
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{} {unit} lies outside [{lo:e}, {hi:e}] {unit}", show(v))))
    }
}

/// `v` is finite, not negative and at most `max`.
pub(crate) fn at_most(key: &str, v: f64, max: f64) -> Result<()> {
    non_negative(key, v)?;
    if v <= max {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{} exceeds {max:e}", show(v))))
    }
}

pub(crate) fn non_negative(key: &str, v: f64) -> Result<()> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{} must not be negative", show(v))))
    }
}
