//! Parameter studies end to end: further axes over model keys and the initial state, the
//! Zarr store, its export back to CSV, and a real client (xarray) reading the store.

// Tests say on stderr what they skip.
#![allow(clippy::print_stderr)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;

/// A 2 x 2 x 2 x 2 study over a model key, a spaced key, an enum key and an initial state,
/// on a 3 x 2 grid of airspeed and beta0: 96 instances.
fn four_axis_study(backend: &str) -> String {
    let axes = "[[sweep.axes]]\nkey = \"hinge.delta_rad\"\nvalues = [5e-5, 1e-4]\n\n\
                [[sweep.axes]]\nkey = \"springs.stiffness_scale\"\nfrom = 0.9\nto = 1.1\ncount = 2\n\n\
                [[sweep.axes]]\nkey = \"thermal.field\"\nvalues = [\"spike1\", \"hot1\"]\n\n\
                [[sweep.axes]]\nkey = \"initial_state.theta_rad\"\nvalues = [0.0, 0.01]\n";
    let extra = format!("verify_samples = 2\nverify_boundary_limit = 4\nbackend = \"{backend}\"\nsettle = {{ max_duration_s = 0.0 }}\n{axes}");
    let sections =
        "[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\nfreeplay_law = \"standard\"\n";
    sweep_toml((1890.0, 1910.0, 3), (0.5, 1.0, 2), 0.6, &extra, sections)
}

/// A sampled design of `count` over a free-play width and the stiffness scale, on a
/// 3 x 1 grid of airspeed and beta0 (3 instances a sample).
fn design_study(method: &str, count: usize, backend: &str) -> String {
    let extra = format!(
        "verify_samples = 2\nverify_boundary_limit = 4\nbackend = \"{backend}\"\nsettle = {{ max_duration_s = 0.0 }}\n\n\
         [sweep.sample]\nmethod = \"{method}\"\ncount = {count}\nseed = 1\n\n[sweep.sample.ranges]\n\
         \"hinge.delta_rad\" = {{ from = 5e-5, to = 2e-4, distribution = \"log_uniform\" }}\n\
         \"springs.stiffness_scale\" = {{ from = 0.95, to = 1.05 }}\n"
    );
    let sections =
        "[thermal]\nfield = \"spike1\"\n[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\n";
    sweep_toml((1880.0, 1940.0, 3), (1.0, 1.0, 1), 0.6, &extra, sections)
}

fn run_study(dir: &Path, toml: &str, extra_args: &[&str]) -> PathBuf {
    std::fs::write(dir.join("study.toml"), toml).unwrap();
    let mut args = vec!["sweep", "--config", "study.toml"];
    args.extend_from_slice(extra_args);
    let o = wingsweep(dir, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    dir.join("out")
}

/// The Python with xarray and zarr that scripts/test.sh makes, or None (printed as
/// skipped) outside CI; under CI a missing one fails.
fn client_python() -> Option<PathBuf> {
    let python = std::env::var_os("WINGSWEEP_CLIENT_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/client-venv/bin/python"));
    let works =
        Command::new(&python).args(["-c", "import xarray, zarr, SALib"]).output().is_ok_and(|o| o.status.success());
    if !works {
        assert!(
            std::env::var("CI").is_err(),
            "{} cannot import xarray, zarr and SALib; under CI it is required (scripts/test.sh makes the venv)",
            python.display()
        );
        eprintln!("SKIPPED: the Python client check ({} cannot import xarray, zarr and SALib)", python.display());
        return None;
    }
    Some(python)
}

/// Opens the store with xarray and checks it against instances.csv (tests/client/check_store.py).
fn check_with_xarray(out: &Path) {
    let Some(python) = client_python() else { return };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/client/check_store.py");
    let o = Command::new(python)
        .arg(script)
        .arg(out.join("results.zarr"))
        .arg(out.join("instances.csv"))
        .output()
        .expect("python runs");
    assert!(o.status.success(), "{}{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).starts_with("ok: "), "{}", stdout(&o));
}

/// SALib's indices of the study's own outputs against the study's (tests/client/check_salib.py).
fn check_with_salib(out: &Path) {
    let Some(python) = client_python() else { return };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/client/check_salib.py");
    let o = Command::new(python).arg(script).arg(out).output().expect("python runs");
    assert!(o.status.success(), "{}{}", stdout(&o), stderr(&o));
}

/// `wingsweep export` of the store gives the sweep's own CSV tables, byte for byte.
fn assert_export_equals_the_tables(dir: &Path, out: &Path) {
    let o = wingsweep(dir, &["export", "out/results.zarr", "--csv", "--out", "exported"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let tables = ["instances.csv", "bifurcation.csv", "density.csv", "points.csv"];
    for table in tables.into_iter().filter(|t| out.join(t).is_file()) {
        let (a, b) =
            (std::fs::read(out.join(table)).unwrap(), std::fs::read(dir.join("exported").join(table)).unwrap());
        assert!(a == b, "{table} differs after export");
    }
}

#[test]
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn a_four_axis_study_runs_on_the_gpu_into_a_store_that_xarray_opens_and_export_reproduces() {
    let dir = tempfile::tempdir().unwrap();
    let out = run_study(dir.path(), &four_axis_study("gpu"), &[]);
    let mut rdr = csv::Reader::from_path(out.join("instances.csv")).unwrap();
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(
        header[..7],
        [
            "speed_m_s",
            "beta0_rad",
            "hinge.delta_rad",
            "springs.stiffness_scale",
            "thermal.field",
            "initial_state.theta_rad",
            "class"
        ]
    );
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 96);
    // Instances run point by point, the last axis the fastest: the second point's first
    // instance (after 3 x 2) has theta0 = 0.01.
    assert_eq!((&rows[0][5], &rows[6][5], &rows[12][4]), ("0.0", "0.01", "hot1"));
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["axes"].as_array().unwrap().len(), 4);
    assert_eq!(summary["axes"][1]["values"], serde_json::json!([0.9, 1.1]));
    assert_eq!(summary["lco_ranges"].as_array().unwrap().len(), 2 * 16);
    // 16 points: the class map is 16 small multiples on a 4 x 4 grid.
    let png = std::fs::read(out.join("sensitivity.png")).unwrap();
    let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
    assert_eq!(width, 4 * wingsweep::plot::SmallMultiples::GRID_PANEL.0 + 130);
    assert_export_equals_the_tables(dir.path(), &out);
    check_with_xarray(&out);
}

#[test]
fn a_study_on_the_cpu_engine_writes_a_store_that_xarray_opens_and_export_reproduces() {
    let dir = tempfile::tempdir().unwrap();
    let out = run_study(dir.path(), &four_axis_study("cpu"), &[]);
    assert!(out.join("results.zarr/zarr.json").is_file());
    assert_export_equals_the_tables(dir.path(), &out);
    check_with_xarray(&out);
}

#[test]
fn outputs_choose_what_a_sweep_writes() {
    let dir = tempfile::tempdir().unwrap();
    let study = four_axis_study("cpu").replace("verify_samples = 2", "verify_samples = 2\noutputs = [\"zarr\"]");
    let out = run_study(dir.path(), &study, &[]);
    assert_eq!(listing(&out), [".wingsweep-result.json", "results.zarr", "summary.json"]);
    let study = four_axis_study("cpu").replace("verify_samples = 2", "verify_samples = 2\noutputs = [\"csv\"]");
    let out = run_study(dir.path(), &study, &[]);
    assert_eq!(
        listing(&out),
        [".wingsweep-result.json", "bifurcation.csv", "density.csv", "instances.csv", "points.csv", "summary.json"]
    );
}

#[test]
fn the_older_parameter_axis_still_runs_and_its_column_is_named_by_its_key() {
    let dir = tempfile::tempdir().unwrap();
    let extra = "backend = \"cpu\"\nverify_samples = 1\nsettle = { max_duration_s = 0.0 }\nparameter = { name = \"hinge.delta_rad\", values = [1e-4, 2e-4] }";
    let sections = "[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\n";
    let out = run_study(dir.path(), &sweep_toml((1900.0, 1910.0, 2), (1.0, 1.0, 1), 0.3, extra, sections), &[]);
    let text = std::fs::read_to_string(out.join("instances.csv")).unwrap();
    assert!(text.starts_with("speed_m_s,beta0_rad,hinge.delta_rad,class,"), "{text}");
    assert_eq!(text.lines().count(), 1 + 4);
}

#[test]
fn bad_axes_and_bad_stores_get_one_line_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let bad = |name: &str, axis: &str, needles: &[&str]| {
        let toml = sweep_toml((1900.0, 1910.0, 2), (1.0, 1.0, 1), 0.3, &format!("backend = \"cpu\"\n{axis}"), "");
        std::fs::write(dir.path().join(name), toml).unwrap();
        assert_one_line_error(&wingsweep(dir.path(), &["sweep", "--config", name]), needles);
    };
    // The default hinge is linear: a free-play width is not its key.
    bad(
        "a.toml",
        "[[sweep.axes]]\nkey = \"hinge.delta_rad\"\nvalues = [1e-4]",
        &["sweep.axes[0]", "hinge.delta_rad = 0.0001", "not used by kind"],
    );
    bad(
        "b.toml",
        "[[sweep.axes]]\nkey = \"springs.stiffness_scale\"\nvalues = [1.0, -2.0]",
        &["sweep.axes[0]", "springs.stiffness_scale = -2"],
    );
    bad(
        "c.toml",
        "[[sweep.axes]]\nkey = \"flow.density\"\nvalues = [1.0]",
        &["sweep.axes[0]", "flow.density", "unknown field"],
    );
    bad(
        "d.toml",
        "[[sweep.axes]]\nkey = \"aero.order\"\nvalues = [1, 2]",
        &["sweep.axes[0]", "aero.order = 2", "is not 1 or 3"],
    );
    bad(
        "e.toml",
        "[[sweep.axes]]\nkey = \"springs.stiffness_scale\"\nfrom = 0.0\nto = 1.0\ncount = 3\nspacing = \"log\"",
        &["sweep.axes[0]", "spacing = \"log\""],
    );
    let design = |name: &str, sample: &str, needles: &[&str]| {
        let toml = sweep_toml((1900.0, 1910.0, 2), (1.0, 1.0, 1), 0.3, &format!("backend = \"cpu\"\n{sample}"), "");
        std::fs::write(dir.path().join(name), toml).unwrap();
        assert_one_line_error(&wingsweep(dir.path(), &["sweep", "--config", name]), needles);
    };
    design(
        "f.toml",
        "[sweep.sample]\nmethod = \"sobol\"\ncount = 8\n[sweep.sample.ranges]\n\"springs.stiffness_scale\" = { from = 1.0, to = 0.5 }",
        &["sweep.sample.ranges.\"springs.stiffness_scale\".to"],
    );
    design(
        "g.toml",
        "[sweep.sample]\nmethod = \"sobol\"\ncount = 8\n[sweep.sample.ranges]\n\"flow.density\" = { from = 0.5, to = 1.0 }",
        &["sweep.sample.ranges.\"flow.density\"", "unknown field"],
    );
    design(
        "i.toml",
        "[sweep.sample]\nmethod = \"random\"\ncount = 8\n[sweep.sample.ranges]\n\"hinge.outer_stiffness_ratio\" = { from = -1.0, to = -0.5 }",
        &["sweep.sample", "sample 0 (hinge.outer_stiffness_ratio = -", "not used by kind"],
    );
    design(
        "h.toml",
        "[sweep.sample]\nmethod = \"halton\"\ncount = 8\n[sweep.sample.ranges]\n\"springs.stiffness_scale\" = { from = 0.5, to = 1.0 }",
        &["halton"],
    );
    let o = wingsweep(dir.path(), &["export", "nowhere.zarr", "--csv"]);
    assert_one_line_error(&o, &["nowhere.zarr", "not a Zarr store"]);
    let o = wingsweep(dir.path(), &["export", "nowhere.zarr"]);
    assert_one_line_error(&o, &["--csv"]);
}

#[test]
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn a_256_sample_sobol_study_runs_on_the_gpu_into_a_store_that_xarray_opens() {
    let dir = tempfile::tempdir().unwrap();
    let out = run_study(dir.path(), &design_study("sobol", 256, "gpu"), &[]);
    let text = std::fs::read_to_string(out.join("instances.csv")).unwrap();
    assert!(text.starts_with("speed_m_s,beta0_rad,sample,hinge.delta_rad,springs.stiffness_scale,class,"), "{text}");
    assert_eq!(text.lines().count(), 1 + 256 * 3);
    let points: Vec<csv::StringRecord> =
        csv::Reader::from_path(out.join("points.csv")).unwrap().records().map(Result::unwrap).collect();
    assert_eq!(points.len(), 256);
    for p in &points {
        let (delta, scale): (f64, f64) = (p[1].parse().unwrap(), p[2].parse().unwrap());
        assert!((5e-5..=2e-4).contains(&delta) && (0.95..=1.05).contains(&scale), "{p:?}");
    }
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let design = &summary["design"];
    assert_eq!(design["samples"], 256);
    assert!(design["sobol"].is_null());
    // A stiffer structure flutters later, whatever the free-play: the flutter speed rises
    // with the stiffness scale in rank, one for one.
    let rho = design["spearman"][1]["flutter_speed_m_s"].as_f64().unwrap();
    assert!(rho > 0.999, "Spearman rho of the flutter speed with the stiffness scale {rho}");
    for figure in ["onset_distribution.png", "onset_scatter.png", "sensitivity.png"] {
        assert!(out.join(figure).is_file(), "{figure}");
    }
    assert_export_equals_the_tables(dir.path(), &out);
    check_with_xarray(&out);
}

#[test]
fn a_saltelli_study_s_sobol_indices_are_salib_s_on_the_same_samples() {
    let dir = tempfile::tempdir().unwrap();
    let out = run_study(dir.path(), &design_study("saltelli", 32, "cpu"), &[]);
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let sobol = &summary["design"]["sobol"];
    assert_eq!(sobol["keys"], serde_json::json!(["hinge.delta_rad", "springs.stiffness_scale"]));
    // The linear flutter speed does not see the free-play: all its variance is the
    // stiffness scale's (the estimators' scatter at 32 base rows aside).
    let s1 = &sobol["flutter_speed_m_s"]["first_order"];
    assert!(s1[0].as_f64().unwrap().abs() < 1e-12 && s1[1].as_f64().unwrap() > 0.8, "{sobol}");
    assert_eq!(
        std::fs::read_to_string(out.join("points.csv")).unwrap().lines().count(),
        1 + 32 * 4,
        "a Saltelli design of 2 keys has 4 samples a base row"
    );
    check_with_salib(&out);
    assert_export_equals_the_tables(dir.path(), &out);
}

#[test]
fn a_store_with_the_lyapunov_fields_and_no_density_exports_its_tables_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let extra = "backend = \"cpu\"\nverify_samples = 1\nsettle = { max_duration_s = 0.0 }\nlyapunov = true\ndensity_beta_bins = 0\n\
                 [[sweep.axes]]\nkey = \"hinge.outer_stiffness_ratio\"\nvalues = [1.5, 2.0]";
    let sections = "[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\n";
    let out = run_study(dir.path(), &sweep_toml((1900.0, 1910.0, 2), (1.0, 2.0, 2), 0.6, extra, sections), &[]);
    assert!(out.join("results.zarr/lyapunov_per_s/zarr.json").is_file());
    assert!(!out.join("results.zarr/density").exists() && !out.join("density.csv").exists());
    let mut rdr = csv::Reader::from_path(out.join("instances.csv")).unwrap();
    let column = rdr.headers().unwrap().iter().position(|h| h == "lyapunov_per_s").unwrap();
    for row in rdr.records().map(Result::unwrap) {
        assert!(row[column].parse::<f64>().is_ok(), "lyapunov_per_s {:?}", &row[column]);
    }
    assert_export_equals_the_tables(dir.path(), &out);
    assert!(!dir.path().join("exported/density.csv").exists());
    check_with_xarray(&out);
}

/// A kind of damage to a store: its name, what does it, and what the error line says.
type Damage = (&'static str, fn(&Path), &'static [&'static str]);

/// A store that travelled badly is refused by `check-store` and `export`, each in one
/// `cannot read` line naming the array and the chunk: a deleted chunk, a truncated one,
/// one with a flipped bit that still decompresses, a removed manifest, a changed
/// `zarr.json`. A whole one checks whole.
#[test]
fn a_damaged_store_is_refused_by_check_store_and_export() {
    let dir = tempfile::tempdir().unwrap();
    let toml = "[sweep]\nspeed_from_m_s = 1860.0\nspeed_to_m_s = 2000.0\nspeed_count = 8\nbeta0_count = 3\ntransient_s = 0.02\nduration_s = 0.05\nverify_samples = 2\nchunk_instances = 3\n[sweep.settle]\nmax_duration_s = 0.0\n";
    std::fs::write(dir.path().join("s.toml"), toml).unwrap();
    let o = wingsweep(dir.path(), &["sweep", "--config", "s.toml", "--backend", "cpu", "--out", "whole"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = wingsweep(dir.path(), &["check-store", "whole"]);
    assert!(o.status.success() && stdout(&o).contains("is whole: "), "{}{}", stdout(&o), stderr(&o));
    let damage: [Damage; 5] = [
        ("deleted", |z| std::fs::remove_file(z.join("class/c.3.0")).unwrap(), &["array class chunk c.3.0", "missing"]),
        (
            "truncated",
            |z| {
                let p = z.join("beta_max_rad/c.3.0");
                let b = std::fs::read(&p).unwrap();
                std::fs::write(&p, &b[..b.len() / 2]).unwrap();
            },
            &["array beta_max_rad chunk c.3.0", "checksum"],
        ),
        (
            "flipped",
            |z| {
                // The gzip header's time stamp: it still decompresses to the same values.
                let p = z.join("beta_max_rad/c.3.0");
                let mut b = std::fs::read(&p).unwrap();
                b[4] ^= 1;
                std::fs::write(&p, b).unwrap();
            },
            &["array beta_max_rad chunk c.3.0", "checksum"],
        ),
        (
            "unmanifested",
            |z| {
                let p = z.join("zarr.json");
                let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
                v["attributes"].as_object_mut().unwrap().remove("wingsweep_manifest");
                std::fs::write(&p, serde_json::to_vec(&v).unwrap()).unwrap();
            },
            &["no manifest", "incomplete"],
        ),
        (
            "relabelled",
            |z| {
                let p = z.join("beta_max_rad/zarr.json");
                let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
                v["attributes"]["units"] = "deg".into();
                std::fs::write(&p, serde_json::to_vec(&v).unwrap()).unwrap();
            },
            &["array beta_max_rad", "zarr.json changed"],
        ),
    ];
    for (how, damage, needles) in damage {
        let copy = dir.path().join(how);
        let status = Command::new("cp").arg("-r").arg(dir.path().join("whole")).arg(&copy).status().unwrap();
        assert!(status.success());
        damage(&copy.join("results.zarr"));
        let store = format!("{how}/results.zarr");
        let mut all = vec!["cannot read", store.as_str()];
        all.extend_from_slice(needles);
        let o = wingsweep(dir.path(), &["check-store", how]);
        assert_eq!(o.status.code(), Some(1), "{how}: {}", stdout(&o));
        assert!(stdout(&o).contains("problem"), "{how}: the damage table: {}", stdout(&o));
        assert_one_line_error(&o, &all);
        let o = wingsweep(dir.path(), &["export", &store, "--csv", "--out", &format!("{how}-csv")]);
        assert_one_line_error(&o, &all);
        assert!(!dir.path().join(format!("{how}-csv")).exists(), "{how}: nothing exported");
        // Asked for, the export goes on: each problem said, the damaged chunk's three
        // instances (speed index 3) marked, every other row as the whole store's.
        let o = wingsweep(dir.path(), &["export", &store, "--csv", "--allow-damaged", "--out", &format!("{how}-csv")]);
        assert!(o.status.success(), "{how}: {}", stderr(&o));
        assert!(stderr(&o).lines().all(|l| l.starts_with("warning: ")) && !stderr(&o).is_empty(), "{}", stderr(&o));
        let rows = |csv: &Path| -> Vec<Vec<String>> {
            let mut r = csv::Reader::from_path(csv).unwrap();
            r.records().map(|x| x.unwrap().iter().map(String::from).collect()).collect()
        };
        let (got, want) =
            (rows(&dir.path().join(format!("{how}-csv/instances.csv"))), rows(&dir.path().join("whole/instances.csv")));
        let marked = matches!(how, "deleted" | "truncated" | "flipped");
        assert_eq!(got.len(), want.len());
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            if marked && (9..12).contains(&k) {
                assert_eq!(g[2], "damaged", "{how} row {k}: {g:?}");
                assert!(g[3..].iter().all(|c| c.is_empty() || c == "NaN" || c == "0"), "{how} row {k}: {g:?}");
            } else {
                assert_eq!(g, w, "{how} row {k}");
            }
        }
    }
}
