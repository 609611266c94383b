//! End-to-end tests: the real binary on tiny configs in temporary folders.

use std::path::Path;
use std::process::{Command, Output};

fn wingsweep(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wingsweep")).args(args).current_dir(dir).output().expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A failure: exit code 1 and exactly one line on stderr that contains every needle.
fn assert_one_line_error(o: &Output, needles: &[&str]) {
    assert_eq!(o.status.code(), Some(1), "stdout {} stderr {}", stdout(o), stderr(o));
    let e = stderr(o);
    let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {e}");
    assert!(lines[0].starts_with("error: "), "{e}");
    for n in needles {
        assert!(lines[0].contains(n), "{n:?} missing from {e}");
    }
}

#[test]
fn flutter_with_no_arguments_reports_the_default_set_and_writes_three_files() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["flutter"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("flutter at 2157.70 m/s, 52.87 Hz"), "{}", stdout(&o));
    let out = dir.path().join("out");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("flutter.json")).unwrap()).unwrap();
    let first = &json["crossings"][0];
    assert_eq!(first["kind"], "flutter");
    assert!((first["speed_m_s"].as_f64().unwrap() - 2157.7).abs() < 0.05);
    assert!((first["frequency_hz"].as_f64().unwrap() - 52.87).abs() < 0.02);
    let mut rdr = csv::Reader::from_path(out.join("modes.csv")).unwrap();
    assert_eq!(rdr.headers().unwrap().iter().take(4).collect::<Vec<_>>(), ["speed_m_s", "mode", "frequency_hz", "damping_ratio"]);
    assert_eq!(rdr.records().count(), 3 * 721);
    let png = std::fs::read(out.join("frequency_damping.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // Nothing but the three results (no temporaries left behind).
    let mut names: Vec<String> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    assert_eq!(names, ["flutter.json", "frequency_damping.png", "modes.csv"]);
}

#[test]
fn model_json_has_the_spec_keys_and_values() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["model", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in ["inertia", "stiffness", "damping", "aero_damping_shape", "aero_stiffness_shape", "density_kg_m3", "speed_of_sound_m_s", "gamma_c"] {
        assert!(!v[key].is_null(), "missing {key}");
    }
    assert_eq!(v["aero_damping_shape"][0][0].as_f64().unwrap(), 281.25);
    assert!((v["aero_stiffness_shape"][1][2].as_f64().unwrap() - 2.52).abs() < 1e-12);
    assert_eq!(v["gamma_c"].as_f64().unwrap(), 1.4);
    let i_gamma = v["inertia"][0][0].as_f64().unwrap();
    assert!((i_gamma - 84.9325 * 2.0 * 7.5f64.powi(3) / 3.0).abs() < 1e-6 * i_gamma);
}

#[test]
fn bad_input_gets_a_one_line_error_and_exit_code_1() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        std::fs::write(dir.path().join(name), text).unwrap();
        name.to_string()
    };
    let unknown = write("unknown.toml", "[geometry]\nspan_m = 7.5\n");
    assert_one_line_error(&wingsweep(dir.path(), &["flutter", "--config", &unknown]), &["unknown.toml", "line 2", "unknown field `span_m`"]);
    let units = write("units.toml", "[flow]\nspeed_of_sound_ft_s = 1116.0\n");
    assert_one_line_error(&wingsweep(dir.path(), &["model", "--config", &units]), &["unknown field `speed_of_sound_ft_s`"]);
    let nan = write("nan.toml", "[plate]\nthickness_m = nan\n");
    assert_one_line_error(&wingsweep(dir.path(), &["model", "--json", "--config", &nan]), &["plate.thickness_m", "not a finite number"]);
    let hinge = write("hinge.toml", "[plate]\nchordwise_panels = 9\n");
    assert_one_line_error(&wingsweep(dir.path(), &["flutter", "--config", &hinge]), &["plate.chordwise_panels", "hinge line"]);
    assert_one_line_error(&wingsweep(dir.path(), &["flutter", "--from", "340.29"]), &["speed of sound"]);
    assert_one_line_error(&wingsweep(dir.path(), &["flutter", "--from", "500", "--to", "400"]), &["`to`"]);
    assert_one_line_error(&wingsweep(dir.path(), &["model", "--config", "does-not-exist.toml"]), &["cannot read config", "does-not-exist.toml"]);
    // None of these runs may leave an output folder behind.
    assert!(!dir.path().join("out").exists());
}

#[test]
fn an_unwritable_output_folder_fails_before_any_work_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a-file"), "x").unwrap();
    let o = wingsweep(dir.path(), &["flutter", "--out", "a-file/out"]);
    assert_one_line_error(&o, &["output folder", "a-file/out"]);
    assert_eq!(std::fs::read_to_string(dir.path().join("a-file")).unwrap(), "x");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn info_finds_an_adapter_and_checks_the_smoke_dispatch() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["info"]);
    if !o.status.success() && !wingsweep::gpu::context::gpu_required_by_environment() {
        eprintln!("SKIPPED (no adapter, CI not set): {}", stderr(&o));
        return;
    }
    assert!(o.status.success(), "CI=true requires a GPU adapter (lavapipe): {}", stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("chosen: ") && s.contains("values computed and checked on the GPU"), "{s}");
}
