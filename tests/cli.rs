//! End-to-end tests: the real binary on tiny configs in temporary folders.

// Tests say on stderr what they skip.
#![allow(clippy::print_stderr)]

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::*;
use wingsweep::engine::lanes::CPU_PATH_VAR;
use wingsweep::engine::VectorPath;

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
    assert!((first["speed_m_s"].as_f64().unwrap() - wingsweep::paper::COLD_FLUTTER_M_S).abs() < 0.05);
    assert!((first["frequency_hz"].as_f64().unwrap() - 52.87).abs() < 0.02);
    let mut rdr = csv::Reader::from_path(out.join("modes.csv")).unwrap();
    assert_eq!(
        rdr.headers().unwrap().iter().take(4).collect::<Vec<_>>(),
        ["speed_m_s", "mode", "frequency_hz", "damping_ratio"]
    );
    assert_eq!(rdr.records().count(), 3 * 721);
    let png = std::fs::read(out.join("frequency_damping.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // Nothing but the three results (no temporaries left behind).
    let mut names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    assert_eq!(names, [".wingsweep-result.json", "flutter.json", "frequency_damping.png", "modes.csv"]);
}

#[test]
fn model_json_has_the_spec_keys_and_values() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["model", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "inertia",
        "stiffness",
        "damping",
        "aero_damping_shape",
        "aero_stiffness_shape",
        "density_kg_m3",
        "speed_of_sound_m_s",
        "gamma_c",
    ] {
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
    assert_one_line_error(
        &wingsweep(dir.path(), &["flutter", "--config", &unknown]),
        &["unknown.toml", "line 2", "unknown field `span_m`"],
    );
    let units = write("units.toml", "[flow]\nspeed_of_sound_ft_s = 1116.0\n");
    assert_one_line_error(
        &wingsweep(dir.path(), &["model", "--config", &units]),
        &["unknown field `speed_of_sound_ft_s`"],
    );
    let nan = write("nan.toml", "[plate]\nthickness_m = nan\n");
    assert_one_line_error(
        &wingsweep(dir.path(), &["model", "--json", "--config", &nan]),
        &["plate.thickness_m", "not a finite number"],
    );
    let hinge = write("hinge.toml", "[plate]\nchordwise_panels = 9\n");
    assert_one_line_error(
        &wingsweep(dir.path(), &["flutter", "--config", &hinge]),
        &["plate.chordwise_panels", "hinge line"],
    );
    assert_one_line_error(&wingsweep(dir.path(), &["flutter", "--from", "340.29"]), &["speed of sound"]);
    assert_one_line_error(&wingsweep(dir.path(), &["flutter", "--from", "500", "--to", "400"]), &["`to`"]);
    let missing = wingsweep(dir.path(), &["model", "--config", "does-not-exist.toml"]);
    assert_one_line_error(&missing, &["cannot read config", "does-not-exist.toml"]);
    assert_eq!(stderr(&missing).matches("os error").count(), 1, "the cause once: {}", stderr(&missing));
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
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn info_finds_an_adapter_and_checks_the_smoke_dispatch() {
    let dir = tempfile::tempdir().unwrap();
    // Headless, as in CI: no display session, nothing steering Mesa's device selection.
    let o = Command::new(env!("CARGO_BIN_EXE_wingsweep"))
        .arg("info")
        .current_dir(dir.path())
        .env("WINGSWEEP_TUNING_FILE", dir.path().join("tuning.json"))
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .env_remove("MESA_VK_DEVICE_SELECT")
        .output()
        .expect("binary runs");
    assert!(o.status.success(), "this GPU test needs an adapter (lavapipe where there is no GPU): {}", stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("chosen: ") && s.contains("values computed and checked on the GPU"), "{s}");
    // And the CPU engine's vector path, among the paths this CPU has.
    let paths: Vec<&str> = VectorPath::available_paths().iter().map(|p| p.name()).collect();
    assert!(s.contains(&format!("vector paths {}", paths.join(", "))), "{s}");
    assert!(s.contains(&format!("cpu engine: {} (fused step: ", VectorPath::detected().name())), "{s}");
    // A run that succeeds says nothing that reads as an error (Mesa's device-select layer
    // printed one for the missing XDG_RUNTIME_DIR).
    assert!(!stderr(&o).lines().any(|l| l.to_lowercase().starts_with("error")), "{}", stderr(&o));
}

#[test]
fn simulate_writes_every_file_and_a_summary_with_the_required_keys() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("fp.toml"),
        "[springs]\nstiffness_scale = 0.88284\n[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\n",
    )
    .unwrap();
    let o = wingsweep(
        dir.path(),
        &[
            "simulate",
            "--config",
            "fp.toml",
            "--speed",
            "2000",
            "--beta0-deg",
            "0.02",
            "--duration-s",
            "4",
            "--out",
            "sim",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).starts_with("lco at 2000 m/s"), "{}", stdout(&o));
    let out = dir.path().join("sim");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "class",
        "beta_min_rad",
        "beta_max_rad",
        "fundamental_hz",
        "poincare_beta_rad",
        "steps_accepted",
        "steps_rejected",
        "events",
    ] {
        assert!(!s[key].is_null(), "summary lacks {key}");
    }
    assert_eq!(s["class"], "lco");
    assert!(s["events"].as_u64().unwrap() > 0);
    let f = s["fundamental_hz"].as_f64().unwrap();
    assert!(f > 45.0 && f < 60.0, "{f}");
    assert!(!s["poincare_beta_rad"].as_array().unwrap().is_empty());
    let rows = csv::Reader::from_path(out.join("timeseries.csv")).unwrap().records().count();
    assert!(rows > 1000 && rows <= 20_001, "{rows}");
    assert!(csv::Reader::from_path(out.join("spectrum.csv")).unwrap().records().count() > 100);
    for png in ["response.png", "phase.png", "spectrum.png"] {
        assert_eq!(&std::fs::read(out.join(png)).unwrap()[1..4], b"PNG", "{png}");
    }
}

#[test]
fn simulate_rejects_bad_numbers() {
    let dir = tempfile::tempdir().unwrap();
    assert_one_line_error(&wingsweep(dir.path(), &["simulate", "--speed", "300"]), &["speed", "speed of sound"]);
    assert_one_line_error(
        &wingsweep(dir.path(), &["simulate", "--speed", "2000", "--duration-s", "1", "--transient-s", "2"]),
        &["transient-s"],
    );
    assert_one_line_error(&wingsweep(dir.path(), &["simulate", "--speed", "2000", "--dt-s", "-1"]), &["dt-s"]);
    assert_one_line_error(&wingsweep(dir.path(), &["simulate", "--speed", "NaN"]), &["speed"]);
    // A start past the divergence bound (1.5 rad) is no trajectory to analyse.
    assert_one_line_error(
        &wingsweep(dir.path(), &["simulate", "--speed", "2000", "--beta0-deg", "100"]),
        &["beta0-deg", "divergence bound"],
    );
    assert_one_line_error(
        &wingsweep(dir.path(), &["simulate", "--speed", "2000", "--initial-state", "0,0,-2,0,0,0"]),
        &["initial-state", "divergence bound"],
    );
    assert_one_line_error(
        &wingsweep(dir.path(), &["simulate", "--speed", "2000", "--initial-state", "0,0,0.1"]),
        &["initial-state", "3 values"],
    );
    assert!(!dir.path().join("out").exists());
}

#[test]
fn simulate_says_when_a_run_diverged_before_its_record_window() {
    let dir = tempfile::tempdir().unwrap();
    // The hot structure far above its flutter speed, linear hinge: beta grows past 1.5 rad
    // within the first second, so the record window (from 1 s) is never reached.
    std::fs::write(dir.path().join("hot.toml"), "[springs]\nstiffness_scale = 0.88284\n").unwrap();
    let o = wingsweep(
        dir.path(),
        &["simulate", "--config", "hot.toml", "--speed", "2500", "--duration-s", "2", "--out", "d"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let line = stdout(&o);
    assert!(
        line.starts_with("divergent at 2500 m/s: diverged at t = ") && line.contains("before the record window"),
        "{line}"
    );
    assert!(!line.contains("inf"), "{line}");
}

#[test]
fn simulate_takes_the_initial_state_comma_or_space_separated() {
    let dir = tempfile::tempdir().unwrap();
    let run = |state: &[&str], out: &str| {
        let mut args = vec!["simulate", "--speed", "2000", "--duration-s", "0.4", "--out", out, "--initial-state"];
        args.extend_from_slice(state);
        let o = wingsweep(dir.path(), &args);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(dir.path().join(out).join("timeseries.csv")).unwrap()
    };
    let commas = run(&["0,0,-0.02,0,0,1e-3"], "a");
    let spaces = run(&["0", "0", "-0.02", "0", "0", "1e-3"], "b");
    assert_eq!(commas, spaces);
    // The first row is the initial state, in the given order.
    let first: Vec<f64> = commas.lines().nth(1).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(first, [0.0, 0.0, 0.0, -0.02, 0.0, 0.0, 1e-3], "t then the state");
}

#[test]
fn model_json_reports_the_nonlinearity() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("b.toml"),
        "[aero]\norder = 3\n[hinge]\nkind = \"bilinear\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 1.0\ninner_stiffness_ratio = 2.0\n",
    )
    .unwrap();
    let o = wingsweep(dir.path(), &["model", "--json", "--config", "b.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let n = &v["nonlinearity"];
    assert_eq!(n["kind"], "bilinear");
    assert_eq!(n["aero_order"], 3);
    let k_beta = v["stiffness"][2][2].as_f64().unwrap();
    assert!((n["inner_stiffness_n_m_rad"].as_f64().unwrap() - 2.0 * k_beta).abs() < 1e-9 * k_beta);
    assert!((n["outer_stiffness_n_m_rad"].as_f64().unwrap() - k_beta).abs() < 1e-9 * k_beta);
    assert_eq!(n["delta_rad"].as_f64().unwrap(), 1e-4);
}

#[test]
fn usage_errors_are_one_line_too() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["flutter", "--frm", "500"]);
    assert_eq!(o.status.code(), Some(2));
    assert_one_line_error(&o, &["--frm"]);
    let o = wingsweep(dir.path(), &["simulate"]);
    assert_one_line_error(&o, &["--speed"]);
}

#[test]
fn thermal_commands_report_cold_and_hot_and_write_their_files() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["flutter", "--thermal", "spike1", "--from", "1500", "--to", "2500", "--out", "fl"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    assert!(
        s.starts_with("spike1: flutter at 1901.") && s.contains("cold: flutter at 2157.70") && s.contains("drop 256."),
        "{s}"
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("fl/flutter.json")).unwrap()).unwrap();
    assert!(
        (j["cold"]["first_flutter"]["speed_m_s"].as_f64().unwrap() - wingsweep::paper::COLD_FLUTTER_M_S).abs() < 0.05
    );
    assert!((j["hot"]["first_flutter"]["speed_m_s"].as_f64().unwrap() - wingsweep::paper::HOT_FLUTTER_M_S).abs() < 0.5);
    assert_eq!(j["crossings"][0]["kind"], "flutter");
    let structures: std::collections::BTreeSet<String> = csv::Reader::from_path(dir.path().join("fl/modes.csv"))
        .unwrap()
        .records()
        .map(|r| r.unwrap()[6].to_string())
        .collect();
    assert_eq!(structures.into_iter().collect::<Vec<_>>(), ["cold", "hot"]);

    let o = wingsweep(
        dir.path(),
        &["thermal-scan", "--steps", "3", "--speed-from", "1500", "--speed-to", "2500", "--out", "ts"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: Vec<csv::StringRecord> =
        csv::Reader::from_path(dir.path().join("ts/thermal_scan.csv")).unwrap().records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 3);
    let speeds: Vec<f64> = rows.iter().map(|r| r[3].parse().unwrap()).collect();
    assert!((speeds[2] - wingsweep::paper::HOT_FLUTTER_M_S).abs() < 0.5 && speeds[0] > speeds[2], "{speeds:?}");
    assert_eq!(&std::fs::read(dir.path().join("ts/thermal_scan.png")).unwrap()[1..4], b"PNG");

    let o = wingsweep(dir.path(), &["field", "--thermal", "spike1", "--out", "fd"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(&std::fs::read(dir.path().join("fd/field.png")).unwrap()[1..4], b"PNG");
    assert_eq!(csv::Reader::from_path(dir.path().join("fd/field.csv")).unwrap().records().count(), 800);

    let cold: serde_json::Value = serde_json::from_slice(&wingsweep(dir.path(), &["model", "--json"]).stdout).unwrap();
    let hot: serde_json::Value =
        serde_json::from_slice(&wingsweep(dir.path(), &["model", "--json", "--thermal", "spike1"]).stdout).unwrap();
    assert_eq!(hot["thermal_field"], "spike1");
    assert!(hot["inertia"][0][0].as_f64().unwrap() > cold["inertia"][0][0].as_f64().unwrap());
    assert!(hot["stiffness"][1][1].as_f64().unwrap() < cold["stiffness"][1][1].as_f64().unwrap());
    assert_eq!(hot["aero_damping_shape"], cold["aero_damping_shape"]);

    assert_one_line_error(&wingsweep(dir.path(), &["flutter", "--thermal", "spike9"]), &["spike9"]);
    assert_one_line_error(
        &wingsweep(dir.path(), &["flutter", "--thermal", "uniform"]),
        &["thermal.uniform_rise_k", "required"],
    );
}

const TINY_SWEEP: &str = "[thermal]\nfield = \"spike1\"\n[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\n[sweep]\nspeed_from_m_s = 1860.0\nspeed_to_m_s = 2000.0\nspeed_count = 8\nbeta0_from_deg = -1.0\nbeta0_to_deg = 1.0\nbeta0_count = 3\ntransient_s = 2.0\nduration_s = 3.0\nverify_samples = 4\nrecord_traces = [5]\ntrace_every = 100\n";

fn sweep_in(dir: &Path, toml: &str, extra: &[&str]) -> Output {
    std::fs::write(dir.join("sweep.toml"), toml).unwrap();
    let mut args = vec!["sweep", "--config", "sweep.toml"];
    args.extend_from_slice(extra);
    wingsweep(dir, &args)
}

#[test]
fn sweep_writes_every_file_with_valid_contents() {
    let dir = tempfile::tempdir().unwrap();
    let o = sweep_in(dir.path(), TINY_SWEEP, &["--out", "sw"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("verification against f64 Dormand-Prince") && s.contains("24 instances on "), "{s}");
    let out = dir.path().join("sw");
    let mut rdr = csv::Reader::from_path(out.join("instances.csv")).unwrap();
    let headers: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    for h in [
        "speed_m_s",
        "beta0_rad",
        "class",
        "beta_min_rad",
        "beta_max_rad",
        "beta_rms_rad",
        "fundamental_hz",
        "poincare_count",
        "diverged_at_s",
    ] {
        assert!(headers.contains(&h.to_string()), "instances.csv lacks {h}");
    }
    let class_col = headers.iter().position(|h| h == "class").unwrap();
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 24);
    assert!(rows.iter().all(|r| ["decay", "lco", "growing", "divergent", "unsettled"].contains(&&r[class_col])));
    assert!(
        rows.iter().any(|r| &r[class_col] == "lco") && rows.iter().any(|r| &r[class_col] == "decay"),
        "both classes in the tiny sweep"
    );
    let bif = csv::Reader::from_path(out.join("bifurcation.csv")).unwrap().records().count();
    assert!(bif > 24, "{bif} Poincare points");
    assert!(csv::Reader::from_path(out.join("density.csv")).unwrap().records().count() > 0);
    assert_eq!(csv::Reader::from_path(out.join("traces.csv")).unwrap().records().count(), 301);
    for png in ["bifurcation.png", "sensitivity.png", "amplitude_map.png"] {
        assert_eq!(&std::fs::read(out.join(png)).unwrap()[1..4], b"PNG", "{png}");
    }
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "device",
        "driver",
        "instances",
        "dt_s",
        "transient_s",
        "duration_s",
        "steps",
        "wall_time_s",
        "kernel_time_s",
        "instance_steps_per_s",
        "lco_ranges",
        "verification",
    ] {
        assert!(!j[key].is_null(), "summary.json lacks {key}");
    }
    assert_eq!(j["instances"], 24);
    assert_eq!(j["duration_s"].as_f64().unwrap(), 3.0);
    // `auto` says why it chose its engine; on a software adapter it compared both, and
    // recorded the rates in the tuning file.
    let why = j["backend"]["reason"].as_str().unwrap_or_default();
    assert!(why.starts_with("auto: "), "{}", j["backend"]);
    if why.contains("software adapter") {
        let t: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("tuning.json")).unwrap()).unwrap();
        assert!(t["backends"].as_object().is_some_and(|b| !b.is_empty()), "{t}");
    }
    if j["backend"]["kind"] == "gpu" {
        // No tuning file in the test folder: the default size.
        assert_eq!(
            (j["backend"]["workgroup_size"].as_u64(), j["backend"]["workgroup_source"]["source"].as_str()),
            (Some(64), Some("default")),
            "{}",
            j["backend"]
        );
    }
    assert_eq!(j["verification"]["passed"], true, "{}", j["verification"]);
    assert!(j["verification"]["samples"].as_u64().unwrap() >= 4);
    assert_eq!(j["lco_ranges"].as_array().unwrap().len(), 3);

    // The CPU mirror gives the same classes.
    let o = sweep_in(dir.path(), TINY_SWEEP, &["--backend", "cpu", "--out", "cpu"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let classes = |p: &Path| -> Vec<String> {
        csv::Reader::from_path(p).unwrap().records().map(|r| r.unwrap()[class_col].to_string()).collect()
    };
    assert_eq!(classes(&out.join("instances.csv")), classes(&dir.path().join("cpu/instances.csv")));

    // So does the CPU engine's fast-math variant, and summary.json says how it rounded.
    let o = sweep_in(dir.path(), TINY_SWEEP, &["--backend", "cpu-fast", "--strict", "--out", "fast"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(classes(&out.join("instances.csv")), classes(&dir.path().join("fast/instances.csv")));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("fast/summary.json")).unwrap()).unwrap();
    let arithmetic = j["backend"]["arithmetic"].as_str().unwrap_or_default();
    let widest = VectorPath::detected();
    let expected = match widest.fused_set() {
        Some(set) => format!("fused ({})", set.name()),
        None => "exact (cpu-fast asked, but this CPU has neither AVX-512 nor AVX2 with FMA)".into(),
    };
    assert_eq!(arithmetic, expected, "{}", j["backend"]);
    assert_eq!(j["backend"]["reason"], "backend = cpu-fast", "{}", j["backend"]);
    assert_eq!(j["backend"]["vector_path"], widest.name(), "{}", j["backend"]);
}

/// `WINGSWEEP_CPU_PATH` runs the CPU engine on each vector path this CPU has (a machine
/// with AVX-512 runs the AVX2 path of a CPU without it): the same classes on every one,
/// and `summary.json` names the path and how it rounded.
#[test]
fn every_vector_path_of_this_cpu_sweeps_alike_and_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("sweep.toml"), TINY_SWEEP).unwrap();
    let class_of = |p: &Path| -> Vec<String> {
        let mut r = csv::Reader::from_path(p).unwrap();
        let col = r.headers().unwrap().iter().position(|h| h == "class").unwrap();
        r.records().map(|x| x.unwrap()[col].to_string()).collect()
    };
    let mut classes = Vec::new();
    for path in VectorPath::available_paths() {
        let out = format!("p-{}", path.key());
        let o = command(
            dir.path(),
            &["sweep", "--config", "sweep.toml", "--backend", "cpu-fast", "--strict", "--out", &out],
        )
        .env(CPU_PATH_VAR, path.key())
        .output()
        .unwrap();
        assert!(o.status.success(), "{}: {}", path.name(), stderr(&o));
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join(&out).join("summary.json")).unwrap()).unwrap();
        assert_eq!(j["backend"]["vector_path"], path.name(), "{}", j["backend"]);
        let expected = match path.fused_set() {
            Some(set) => format!("fused ({})", set.name()),
            None if path == VectorPath::detected() => {
                "exact (cpu-fast asked, but this CPU has neither AVX-512 nor AVX2 with FMA)".into()
            }
            None => format!("exact (cpu-fast asked, but {CPU_PATH_VAR} = {})", path.key()),
        };
        assert_eq!(j["backend"]["arithmetic"], expected.as_str(), "{}", j["backend"]);
        classes.push((path, class_of(&dir.path().join(&out).join("instances.csv"))));
    }
    for (path, c) in &classes[1..] {
        assert_eq!(c, &classes[0].1, "{} against {}", path.name(), classes[0].0.name());
    }
}

/// A vector path that is none, or that this CPU lacks, is refused in one line before any work.
#[test]
fn a_vector_path_this_cpu_lacks_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let refused =
        |value: &str| command(dir.path(), &["sweep", "--out", "x"]).env(CPU_PATH_VAR, value).output().unwrap();
    assert_one_line_error(&refused("sse9"), &[CPU_PATH_VAR, "'sse9' is not one of avx512, avx2, avx, baseline"]);
    for path in VectorPath::ALL.into_iter().filter(|p| !p.available()) {
        assert_one_line_error(&refused(path.key()), &[CPU_PATH_VAR, &format!("this CPU has no {}", path.name())]);
    }
    assert!(!dir.path().join("x").exists());
}

#[test]
fn a_sweep_with_lyapunov_writes_the_exponent_its_map_and_its_verification() {
    let dir = tempfile::tempdir().unwrap();
    let toml = format!("{TINY_SWEEP}lyapunov = true\n");
    let o = sweep_in(dir.path(), &toml, &["--out", "ly"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("max lambda error"), "{}", stdout(&o));
    let out = dir.path().join("ly");
    let mut rdr = csv::Reader::from_path(out.join("instances.csv")).unwrap();
    let headers: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap_or_else(|| panic!("no {name}"));
    let (lambda, class) = (col("lyapunov_per_s"), col("class"));
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    // Every instance that kept going has its exponent (a decay's may be positive over a
    // window in which it still crosses the free-play kinks: the reference agrees).
    for r in rows.iter().filter(|r| &r[class] != "divergent") {
        let l: f64 = r[lambda].parse().unwrap_or_else(|_| panic!("lambda of {r:?}"));
        assert!(l.is_finite(), "{r:?}");
    }
    assert_eq!(&std::fs::read(out.join("lyapunov_map.png")).unwrap()[1..4], b"PNG");
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let v = &j["verification"];
    assert_eq!((v["passed"].as_bool(), v["lyapunov_failures"].as_u64()), (Some(true), Some(0)), "{v}");
    assert!(v["max_lyapunov_err_per_s"].as_f64().is_some(), "{v}");
    // Off (the default), the column is there and empty, and there is no map.
    let o = sweep_in(dir.path(), TINY_SWEEP, &["--out", "plain"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plain = dir.path().join("plain");
    let mut rdr = csv::Reader::from_path(plain.join("instances.csv")).unwrap();
    assert!(rdr.records().all(|r| r.unwrap()[lambda].is_empty()));
    assert!(!plain.join("lyapunov_map.png").exists());
}

#[test]
fn bad_sweep_input_gets_a_clear_error_and_a_failed_run_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let with = |extra: &str| format!("{TINY_SWEEP}{extra}");
    let cases: &[(&str, &[&str])] = &[
        ("speed_count = 0\n", &["sweep.speed_count", "empty"]),
        ("beta0_count = 0\n", &["sweep.beta0_count", "empty"]),
        ("speed_from_m_s = 2100.0\n", &["sweep.speed_to", "inverted"]),
        ("dt_s = 0.0\n", &["sweep.dt_s", "positive"]),
        ("dt_s = -1e-4\n", &["sweep.dt_s"]),
        ("transient_s = 3.0\n", &["sweep.transient_s", "longer than the run"]),
        ("speed_from_m_s = 300.0\n", &["sweep.speed_from_m_s", "speed of sound"]),
        ("dt_s = nan\n", &["sweep.dt_s"]),
        ("record_traces = [99]\n", &["sweep.record_traces", "does not exist"]),
        ("speeds = 3\n", &["unknown field `speeds`"]),
        ("beta0_to_deg = 90.0\n", &["sweep.beta0_to_deg", "divergence bound"]),
    ];
    for (extra, needles) in cases {
        // Later keys override: TOML forbids duplicates, so replace the key's line instead.
        let key = extra.split(" = ").next().unwrap();
        let base: String =
            TINY_SWEEP.lines().filter(|l| !l.starts_with(&format!("{key} ="))).map(|l| format!("{l}\n")).collect();
        let toml = if base.len() == TINY_SWEEP.len() { with(extra) } else { format!("{base}{extra}") };
        let o = sweep_in(dir.path(), &toml, &["--out", "never"]);
        assert_one_line_error(&o, needles);
    }
    assert!(!dir.path().join("never").exists());
    std::fs::write(dir.path().join("blocker"), "x").unwrap();
    let o = sweep_in(dir.path(), TINY_SWEEP, &["--out", "blocker/out"]);
    assert_one_line_error(&o, &["output folder"]);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 2, "only the config and the blocker: {names:?}");
}

#[test]
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn bench_writes_its_report_with_the_required_keys() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["bench", "--instances", "64,130", "--steps", "40", "--out", "b"]);
    assert!(o.status.success(), "this GPU test needs an adapter: {}", stderr(&o));
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("b/bench.json")).unwrap()).unwrap();
    for key in [
        "adapter",
        "gpu_instance_steps_per_s",
        "cpu_single_instance_steps_per_s",
        "cpu_rayon_instance_steps_per_s",
        "cpu_engine_instance_steps_per_s",
        "fma_probe_flop_per_s",
        "kernel_flop_per_step",
        "kernel_fraction_of_fma_peak",
    ] {
        assert!(j[key].as_f64().map_or(j[key].is_string(), |v| v > 0.0), "bench.json: {key} = {}", j[key]);
    }
    assert_eq!(j["cases"].as_array().unwrap().len(), 2);
    // The ceiling is the best of the probe's entry points, each measured.
    let probe = j["fma_probe"].as_array().unwrap();
    let chains: Vec<u64> = probe.iter().map(|r| r["chains"].as_u64().unwrap()).collect();
    assert_eq!(chains, [8, 12, 16], "{probe:?}");
    let ceiling = probe.iter().map(|r| r["flop_per_s"].as_f64().unwrap()).fold(0.0, f64::max);
    assert_eq!(j["fma_probe_flop_per_s"].as_f64(), Some(ceiling));
    assert!(
        probe.iter().any(|r| r["chains"] == j["fma_probe_chains"] && r["flop_per_s"].as_f64() == Some(ceiling)),
        "{j}"
    );
    assert!(
        j["third_order_cost_ratio"].as_f64().unwrap() > 0.0
            && j["third_order_cost_ratio_instances"].as_u64() == Some(130),
        "{j}"
    );
    // The ratio is the fastest third-order run over the fastest first-order one, of at
    // least seven interleaved pairs.
    let pairs: Vec<[f64; 2]> = serde_json::from_value(j["third_order_cost_ratio_pairs_s"].clone()).unwrap();
    assert!(pairs.len() >= 7 && pairs.iter().flatten().all(|t| *t > 0.0), "{pairs:?}");
    // To the last bits only: serde_json's default float parsing may be one ulp off what
    // was written, so the pairs read back need not give the written ratio exactly.
    approx::assert_relative_eq!(
        j["third_order_cost_ratio"].as_f64().unwrap(),
        wingsweep::studies::bench::cost_ratio_of(&pairs),
        max_relative = 1e-12
    );
    // The Lyapunov shadow's cost, measured alike: a second march per step, so more.
    let pairs: Vec<[f64; 2]> = serde_json::from_value(j["lyapunov_cost_ratio_pairs_s"].clone()).unwrap();
    assert!(pairs.len() >= 7 && pairs.iter().flatten().all(|t| *t > 0.0), "{pairs:?}");
    approx::assert_relative_eq!(
        j["lyapunov_cost_ratio"].as_f64().unwrap(),
        wingsweep::studies::bench::cost_ratio_of(&pairs),
        max_relative = 1e-12
    );
    // Where CPU and GPU share memory (lavapipe in CI) the engine maps buffers directly.
    let cpu_adapter = j["adapter"].as_str().unwrap().contains("llvmpipe");
    assert!(j["direct_mapping"].as_bool() == Some(true) || !cpu_adapter, "{}", j["direct_mapping"]);
    for row in j["cases"][0]["gpu"].as_array().unwrap() {
        assert!(row["end_to_end_over_kernel_paired"].as_f64().unwrap() > 0.0, "{row}");
        // Within one run the kernel is part of the wall time.
        assert!(row["end_to_end_over_kernel"].as_f64().unwrap() >= 1.0, "{row}");
        // Where the host time beyond the kernel went, each phase measured.
        for key in ["host_setup_s", "host_decode_s", "host_finish_s"] {
            assert!(row[key].as_f64().unwrap() > 0.0, "{key}: {row}");
        }
        assert!(row["host_wait_beyond_kernel_s"].as_f64().unwrap().is_finite(), "{row}");
        assert!(row["host_wait_beyond_kernel_untimed_s"].as_f64().unwrap().is_finite(), "{row}");
    }
    let scan = j["workgroup_scan"].as_array().unwrap();
    assert!(scan.len() >= 2 && scan.iter().all(|r| r["gpu_instance_steps_per_s"].as_f64().unwrap() > 0.0), "{scan:?}");
    let best = j["best_workgroup_size"].as_u64().unwrap();
    assert!(scan.iter().any(|r| r["workgroup_size"].as_u64() == Some(best)));
    let md = std::fs::read_to_string(dir.path().join("b/bench.md")).unwrap();
    assert!(md.contains("| first_order_aero_freeplay | 130 |") && md.contains("third_order_aero_freeplay"), "{md}");
    assert!(md.contains(&format!("WINGSWEEP_WORKGROUP_SIZE={best}")), "{md}");
    // The scan is recorded for this adapter, and a sweep on it then uses that size.
    let tuning: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("tuning.json")).unwrap()).unwrap();
    let entries = tuning["adapters"].as_object().unwrap();
    assert_eq!(entries.len(), 1, "{tuning}");
    let (key, entry) = entries.iter().next().unwrap();
    assert!(key.starts_with(j["adapter"].as_str().unwrap()), "{key}");
    assert_eq!(entry["workgroup_size"].as_u64(), Some(best));
    // And the engines' rates, which `auto` chooses by.
    let rates = &tuning["backends"][key.as_str()];
    assert_eq!(rates["measured_by"], "bench", "{tuning}");
    assert!(rates["cpu_engine_instance_steps_per_s"].as_f64().unwrap() > 0.0, "{tuning}");
    // (The GPU engine asked for: `auto` may take the CPU engine on a software adapter.)
    let o = sweep_in(dir.path(), TINY_SWEEP, &["--backend", "gpu", "--out", "tuned"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("tuned/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["backend"]["workgroup_size"].as_u64(), Some(best), "{}", summary["backend"]);
    assert_eq!(summary["backend"]["workgroup_source"]["source"], "tuned", "{}", summary["backend"]);
    assert_one_line_error(&wingsweep(dir.path(), &["bench", "--instances", "0"]), &["instances"]);
    assert_one_line_error(&wingsweep(dir.path(), &["bench", "--repeats", "0"]), &["repeats"]);
    let o = Command::new(env!("CARGO_BIN_EXE_wingsweep"))
        .args(["sweep", "--out", "c"])
        .current_dir(dir.path())
        .env("WINGSWEEP_WORKGROUP_SIZE", "sixty")
        .output()
        .unwrap();
    assert_one_line_error(&o, &["WINGSWEEP_WORKGROUP_SIZE", "sixty"]);
}

#[test]
fn accuracy_reports_every_case_and_step() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["accuracy", "--transient-s", "0.5", "--record-s", "0.2", "--out", "a"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: Vec<csv::StringRecord> =
        csv::Reader::from_path(dir.path().join("a/accuracy.csv")).unwrap().records().map(|r| r.unwrap()).collect();
    // f32 and f64, and the fused variant where this CPU has it.
    let precisions = 2 + usize::from(VectorPath::detected().fused_set().is_some());
    assert_eq!(rows.len(), 5 * 5 * precisions);
    assert_eq!(&std::fs::read(dir.path().join("a/accuracy.png")).unwrap()[1..4], b"PNG");
}

#[test]
fn reproduce_quick_writes_the_report_and_its_figures() {
    let dir = tempfile::tempdir().unwrap();
    let o = wingsweep(dir.path(), &["reproduce", "--quick", "--out", "r"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(dir.path().join("r/REPRODUCTION.md")).unwrap();
    assert!(md.contains("| Fig | item | paper | ours | difference | why |"));
    assert!(!md.contains("does NOT hold"), "{md}");
    for line in md.lines().filter(|l| l.starts_with("![")) {
        let name = line.split('(').nth(1).unwrap().trim_end_matches(')');
        assert_eq!(&std::fs::read(dir.path().join("r").join(name)).unwrap()[1..4], b"PNG", "{name}");
    }
}

/// The hot bilinear wing at 1898 m/s from beta0 = 0.5 deg levels off onto an LCO slowly:
/// over 13-18 s its envelope is still bending (unsettled), over 13-23 s it is stationary.
const LEVELLING_BILINEAR: &str = "[thermal]\nfield = \"spike1\"\n[hinge]\nkind = \"bilinear\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 1.0\ninner_stiffness_ratio = 2.0\n[sweep]\nspeed_from_m_s = 1898.0\nspeed_to_m_s = 1898.0\nspeed_count = 1\nbeta0_from_deg = 0.5\nbeta0_to_deg = 0.5\nbeta0_count = 1\ntransient_s = 13.0\nduration_s = 18.0\nverify_samples = 1\n[sweep.settle]\nmax_duration_s = 0.0\n";

#[test]
fn a_class_that_changes_with_a_doubled_window_is_window_sensitive_and_fails_strict() {
    let dir = tempfile::tempdir().unwrap();
    let o = sweep_in(dir.path(), LEVELLING_BILINEAR, &["--backend", "cpu", "--strict", "--out", "ws"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let s = stdout(&o);
    assert!(s.contains("unsettled  unsettled  lco") && s.contains("window-sensitive 1 (allowed 0)"), "{s}");
    // Run on to its settled end, the reference is an LCO: a class the engine's end missed.
    assert!(s.contains("unsettled at the settled end 1 (allowed 0"), "{s}");
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("ws/summary.json")).unwrap()).unwrap();
    assert_eq!(j["verification"]["window_sensitive"], 1);
    assert_eq!(j["verification"]["rows"][0]["reference_long_class"], "lco");
    assert_eq!(j["verification"]["unsettled_at_end"], 1);
    assert_eq!(j["verification"]["rows"][0]["settled_class"], "lco");
    // Allowed one of each, the same run passes.
    let allowed = format!("{LEVELLING_BILINEAR}[sweep.verify]\nwindow_sensitive = 1\nunsettled_at_end = 1\n");
    // (Settling off above: run on, the instance settles, and nothing is window-sensitive.)
    let o = sweep_in(dir.path(), &allowed, &["--backend", "cpu", "--strict", "--out", "ws2"]);
    assert!(o.status.success(), "{}", stdout(&o));
}

/// The files of a command's output folder (its marker left out) and the columns of its
/// CSV tables, each of which `docs/outputs.md` must name in backticks.
fn named_outputs(folder: &Path, axis_keys: &[&str]) -> Vec<String> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(folder).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue;
        }
        if name.ends_with(".csv") {
            let mut rdr = csv::Reader::from_path(folder.join(&name)).unwrap();
            let headers = rdr.headers().unwrap().clone();
            names.extend(headers.iter().filter(|h| !axis_keys.contains(h)).map(|h| format!("{name}: {h}")));
        }
        if name.ends_with(".json") {
            let j: serde_json::Value = serde_json::from_slice(&std::fs::read(folder.join(&name)).unwrap()).unwrap();
            names.extend(j.as_object().unwrap().keys().map(|k| format!("{name}: {k}")));
        }
        names.push(name);
    }
    names
}

#[test]
fn docs_outputs_names_every_file_column_and_summary_key_the_commands_write() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = |args: &[&str]| {
        let o = wingsweep(d, args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    };
    run(&["flutter", "--thermal", "spike1", "--from", "1500", "--to", "2500", "--out", "flutter"]);
    run(&["simulate", "--speed", "1950", "--duration-s", "1", "--transient-s", "0.5", "--out", "simulate"]);
    run(&["thermal-scan", "--steps", "3", "--out", "thermal"]);
    run(&["field", "--thermal", "spike1", "--out", "field"]);
    let study = format!(
        "{TINY_SWEEP}lyapunov = true\n[[sweep.axes]]\nkey = \"springs.stiffness_scale\"\nvalues = [1.0, 0.98]\n"
    );
    let o = sweep_in(d, &study, &["--backend", "cpu", "--out", "sweep"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/outputs.md")).unwrap();
    let mut missing = Vec::new();
    for (folder, axes) in [
        ("flutter", &[][..]),
        ("simulate", &[]),
        ("thermal", &[]),
        ("field", &[]),
        ("sweep", &["springs.stiffness_scale"]),
    ] {
        for name in named_outputs(&d.join(folder), axes) {
            let word = name.rsplit(": ").next().unwrap();
            if !doc.contains(&format!("`{word}`")) {
                missing.push(format!("{folder}/{name}"));
            }
        }
    }
    assert!(missing.is_empty(), "docs/outputs.md does not name: {missing:?}");
}
