use super::*;

fn err(toml: &str) -> String {
    WingConfig::from_toml_str(toml, "test.toml").unwrap_err().to_string()
}

#[test]
fn default_file_equals_the_documented_defaults() {
    assert_eq!(WingConfig::embedded_default(), WingConfig::default());
    assert_eq!(WingConfig::from_toml_str("", "empty").unwrap(), WingConfig::default());
}

#[test]
fn every_error_is_one_line_and_names_the_problem() {
    let cases: &[(&str, &[&str])] = &[
        ("[geometry]\nchord = 2.0\n", &["line 2", "unknown field `chord`"]),
        ("[geometry]\nhinge_deg = 10.0\n", &["unknown field `hinge_deg`"]),
        ("[wing]\nx = 1\n", &["unknown field `wing`"]),
        ("[geometry]\nsemi_span_m = -1.0\n", &["geometry.semi_span_m", "must be positive"]),
        ("[geometry]\nchord_m = 0.0\n", &["geometry.chord_m", "must be positive"]),
        ("[plate]\nthickness_m = 0.0\n", &["plate.thickness_m", "must be positive"]),
        ("[plate]\ndensity_kg_m3 = -2700.0\n", &["plate.density_kg_m3"]),
        ("[geometry]\nflexural_axis_m = 2.5\n", &["geometry.flexural_axis_m", "outside the chord"]),
        ("[geometry]\nhinge_m = 2.0\n", &["geometry.hinge_m", "outside the chord"]),
        ("[geometry]\nhinge_m = -0.1\n", &["geometry.hinge_m", "outside the chord"]),
        ("[plate]\nchordwise_panels = 7\n", &["plate.chordwise_panels", "no edge on the hinge line"]),
        ("[geometry]\nsemi_span_m = nan\n", &["geometry.semi_span_m", "not a finite number"]),
        ("[flow]\ndensity_kg_m3 = inf\n", &["flow.density_kg_m3", "not a finite number"]),
        ("[springs]\nflap = { frequency_hz = 53.0, stiffness_n_m_rad = 1.0 }\n", &["springs.flap", "not both"]),
        ("[springs]\npitch = {}\n", &["springs.pitch", "needs frequency_hz"]),
        ("[springs]\ncontrol = { frequency_hz = nan }\n", &["springs.control.frequency_hz", "not a finite"]),
        ("[flow]\nsweep_mode = \"fixed_mach\"\n", &["flow.fixed_mach", "required"]),
        ("[flow]\nsweep_mode = \"fixed_mach\"\nfixed_mach = 0.9\n", &["flow.fixed_mach", "M > 1"]),
        ("[flow]\nsweep_mode = \"sideways\"\n", &["unknown variant `sideways`"]),
        ("[aero]\norder = 2\n", &["aero.order", "not 1 or 3"]),
        ("[hinge]\nkind = \"freeplay\"\nouter_stiffness_ratio = 2.0\n", &["hinge.delta_rad", "required"]),
        ("[hinge]\nkind = \"linear\"\ndelta_rad = 1e-4\n", &["hinge.delta_rad", "not used"]),
        ("[hinge]\nkind = \"cubic\"\n", &["hinge.cubic_stiffness_n_m_rad3", "required"]),
        (
            "[hinge]\nkind = \"bilinear\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 1.0\n",
            &["hinge.inner_stiffness_ratio"],
        ),
        ("[damping]\nkind = \"modal\"\n", &["damping.modal_ratio", "required"]),
        ("[geometry]\nchord_m = \"two\"\n", &["invalid type"]),
    ];
    for (toml, needles) in cases {
        let e = err(toml);
        assert!(!e.contains('\n'), "multi-line error for {toml:?}: {e}");
        for n in *needles {
            assert!(e.contains(n), "error for {toml:?} lacks {n:?}: {e}");
        }
    }
}

#[test]
fn valid_nonlinearities_parse() {
    for toml in [
        "[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\nfreeplay_law = \"as_printed\"\n",
        "[hinge]\nkind = \"bilinear\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 1.0\ninner_stiffness_ratio = 2.0\n",
        "[hinge]\nkind = \"cubic\"\ncubic_stiffness_n_m_rad3 = 1e6\ncubic_sign = \"softening\"\ncubic_mode = \"replaces\"\n",
        "[springs]\nflap = { stiffness_n_m_rad = 2.6e9 }\n",
        "[flow]\nsweep_mode = \"fixed_mach\"\nfixed_mach = 6.0\n",
        "[damping]\nkind = \"diagonal\"\ndiagonal_n_m_s_rad = [1.0, 2.0, 0.0]\n",
    ] {
        WingConfig::from_toml_str(toml, "t").unwrap_or_else(|e| panic!("{toml}: {e}"));
    }
}
