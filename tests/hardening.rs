//! End-to-end tests of the promise "bad input gets one line, nothing is lost": degenerate
//! sweeps that used to hang, kills at every rename and unlink of a commit, signals, closed
//! and full outputs, sizes refused before work, and the validation gaps.

// Tests say on stderr what they skip.
#![allow(clippy::print_stderr)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use common::*;

/// The files a sweep always writes.
const SWEEP_FILES: [&str; 7] = [
    "amplitude_map.png",
    "bifurcation.csv",
    "bifurcation.png",
    "density.csv",
    "instances.csv",
    "sensitivity.png",
    "summary.json",
];

fn sweep_run(dir: &Path, toml: &str, backend: &str, out: &str) -> Output {
    std::fs::write(dir.join("s.toml"), toml).unwrap();
    run_bounded(command(dir, &["sweep", "--config", "s.toml", "--backend", backend, "--out", out]))
}

fn assert_complete_sweep(o: &Output, out: &Path) {
    assert!(o.status.success(), "status {:?}: {}", o.status, stderr(o));
    let names = listing(out);
    for f in SWEEP_FILES {
        assert!(names.iter().any(|n| n == f), "{f} missing from {names:?}");
    }
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["instances"].as_u64().unwrap() > 0);
}

fn classes(out: &Path) -> BTreeMap<String, u64> {
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    summary["classes"].as_object().unwrap().iter().map(|(k, v)| (k.clone(), v.as_u64().unwrap())).collect()
}

#[test]
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn sweeps_where_every_instance_diverges_one_diverges_or_all_rest_finish_with_a_complete_result() {
    let dir = tempfile::tempdir().unwrap();
    // The cold linear wing flutters at 2158 m/s: at 2600-2700 m/s every instance passes the
    // divergence bound within 1.5 s (over 0.3 s they are still `growing`).
    let all_divergent = sweep_toml((2600.0, 2700.0, 3), (1.0, 2.0, 2), 1.5, "", "");
    for backend in ["cpu", "gpu"] {
        let out = format!("div_{backend}");
        let o = sweep_run(dir.path(), &all_divergent, backend, &out);
        assert_complete_sweep(&o, &dir.path().join(&out));
        assert_eq!(classes(&dir.path().join(&out))["divergent"], 6, "{backend}");
    }
    let one = sweep_toml((2600.0, 2600.0, 1), (1.0, 1.0, 1), 1.5, "", "");
    let o = sweep_run(dir.path(), &one, "cpu", "one");
    assert_complete_sweep(&o, &dir.path().join("one"));
    assert_eq!(classes(&dir.path().join("one"))["divergent"], 1);
    // beta0 = 0 and a zero initial state: the wing stays on its equilibrium, amplitude 0.
    let at_rest = sweep_toml((1900.0, 1950.0, 2), (0.0, 0.0, 1), 0.3, "", "");
    let o = sweep_run(dir.path(), &at_rest, "cpu", "rest");
    assert_complete_sweep(&o, &dir.path().join("rest"));
    assert_eq!(classes(&dir.path().join("rest"))["decay"], 2);
    assert_eq!(
        listing(dir.path()).iter().filter(|n| n.contains(".wingsweep-")).count(),
        0,
        "temporaries left: {:?}",
        listing(dir.path())
    );
}

#[test]
fn a_degenerate_structure_is_refused_in_one_line_and_the_softest_accepted_one_completes() {
    let dir = tempfile::tempdir().unwrap();
    let degenerate = sweep_toml((2000.0, 2100.0, 2), (1.0, 1.0, 1), 0.3, "", "[springs]\nstiffness_scale = 1e-300\n");
    let o = sweep_run(dir.path(), &degenerate, "cpu", "out");
    assert_one_line_error(&o, &["springs.stiffness_scale", "1e-300", "[1e-6, 1e6]"]);
    let o = run_bounded(command(dir.path(), &["model", "--json", "--config", "s.toml"]));
    assert_one_line_error(&o, &["springs.stiffness_scale"]);
    let soft = sweep_toml((2000.0, 2100.0, 2), (1.0, 1.0, 1), 0.3, "", "[springs]\nstiffness_scale = 1e-6\n");
    let o = sweep_run(dir.path(), &soft, "cpu", "out");
    assert_complete_sweep(&o, &dir.path().join("out"));
}

/// The result's files and their bytes, those in its folders (the store) by their paths,
/// `summary.json` and the store's root metadata only by name (they hold wall times and the
/// device); empty when the folder is missing.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    if dir.exists() {
        add_files(dir, "", &mut out);
    }
    out
}

fn add_files(dir: &Path, prefix: &str, out: &mut BTreeMap<String, Vec<u8>>) {
    for n in listing(dir) {
        let (path, name) = (dir.join(&n), format!("{prefix}{n}"));
        if path.is_dir() {
            add_files(&path, &format!("{name}/"), out);
        } else {
            let timed = name == "summary.json" || name == "results.zarr/zarr.json";
            out.insert(name, if timed { Vec::new() } else { std::fs::read(&path).unwrap() });
        }
    }
}

#[test]
fn after_sigkill_at_any_rename_unlink_mkdir_or_fsync_the_folder_holds_the_old_set_or_the_new_one() {
    let Some(strace) = required_tool("strace") else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Set A traces an instance (one file more); set B does not, at other speeds.
    std::fs::write(
        d.join("a.toml"),
        sweep_toml((2000.0, 2100.0, 2), (1.0, 2.0, 2), 0.3, "record_traces = [0]\ntrace_every = 50", ""),
    )
    .unwrap();
    std::fs::write(d.join("b.toml"), sweep_toml((1950.0, 2050.0, 2), (1.0, 2.0, 2), 0.3, "", "")).unwrap();
    let run = |config: &str, out: &str| {
        run_bounded(command(d, &["sweep", "--config", config, "--backend", "cpu", "--out", out]))
    };
    assert!(run("a.toml", "A").status.success());
    assert!(run("b.toml", "B").status.success());
    let (a, b) = (snapshot(&d.join("A")), snapshot(&d.join("B")));
    assert_ne!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for calls in ["rename,renameat,renameat2", "unlink,unlinkat,rmdir", "mkdir,mkdirat", "fsync,fdatasync"] {
        let mut finished = false;
        // Each file of the set (the store's too) is synced, each folder made: about 90
        // fsyncs and 30 mkdirs for these tiny sweeps.
        for n in 1..=400 {
            assert!(run("a.toml", "R").status.success());
            let mut c = Command::new(&strace);
            c.current_dir(d).env("WINGSWEEP_TUNING_FILE", d.join("tuning.json"));
            c.args([
                "-f",
                "-qq",
                "-o",
                "/dev/null",
                "-e",
                &format!("trace={calls}"),
                "-e",
                &format!("inject={calls}:signal=SIGKILL:when={n}"),
            ]);
            c.args([BIN, "sweep", "--config", "b.toml", "--backend", "cpu", "--out", "R"]);
            let o = run_bounded(c);
            let now = snapshot(&d.join("R"));
            assert!(
                now == a || now == b,
                "after SIGKILL at {calls} #{n} the folder is a mix: {:?}",
                now.keys().collect::<Vec<_>>()
            );
            if o.status.success() {
                assert_eq!(now, b, "a run that finished left the old set");
                finished = true;
                break;
            }
        }
        assert!(finished, "the run never got past {calls}");
    }
    // The next run clears what the killed runs left beside the folder.
    assert!(run("b.toml", "R").status.success());
    assert!(listing(d).iter().all(|n| !n.contains(".wingsweep-")), "{:?}", listing(d));
}

/// A sweep of a few seconds' work on the CPU, to be interrupted.
fn long_sweep(dir: &Path) {
    std::fs::write(dir.join("long.toml"), sweep_toml((1900.0, 2100.0, 40), (1.0, 3.0, 10), 30.0, "", "")).unwrap();
}

fn staging_appears(parent: &Path, child: &mut std::process::Child) {
    for _ in 0..3000 {
        if listing(parent).iter().any(|n| n.contains(".wingsweep-")) {
            return;
        }
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it staged anything");
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("no staging folder appeared");
}

#[test]
fn sigint_and_sigterm_remove_the_staging_and_the_folders_made_for_it_and_exit_130_or_143() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    long_sweep(d);
    std::fs::write(d.join("tiny.toml"), sweep_toml((2000.0, 2100.0, 2), (1.0, 2.0, 2), 0.3, "", "")).unwrap();
    assert!(wingsweep(d, &["sweep", "--config", "tiny.toml", "--backend", "cpu", "--out", "R"]).status.success());
    let before = snapshot(&d.join("R"));
    for (signal, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        // Replacing an earlier result: it stays as it was.
        let mut c = command(d, &["sweep", "--config", "long.toml", "--backend", "cpu", "--out", "R"]);
        let mut child = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        staging_appears(d, &mut child);
        // SAFETY: a signal to the child we started.
        unsafe { libc::kill(child.id() as i32, signal) };
        let o = wait_or_kill(child, Duration::from_secs(20));
        assert_eq!(o.status.code(), Some(code), "{}", stderr(&o));
        assert_eq!(snapshot(&d.join("R")), before);
        assert!(listing(d).iter().all(|n| !n.contains(".wingsweep-")), "{:?}", listing(d));
        // Into a new folder: the folders made for it go too.
        let mut c = command(d, &["sweep", "--config", "long.toml", "--backend", "cpu", "--out", "new/deeper/R"]);
        let mut child = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        for _ in 0..3000 {
            if d.join("new/deeper").is_dir() && listing(&d.join("new/deeper")).iter().any(|n| n.contains(".wingsweep-"))
            {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        staging_appears(&d.join("new/deeper"), &mut child);
        unsafe { libc::kill(child.id() as i32, signal) };
        let o = wait_or_kill(child, Duration::from_secs(20));
        assert_eq!(o.status.code(), Some(code), "{}", stderr(&o));
        assert!(!d.join("new").exists(), "the folders made for the run stay");
    }
}

#[test]
fn a_closed_pipe_ends_quietly_and_a_full_disk_on_stdout_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    for args in [&["model", "--json"][..], &["model"][..], &["flutter"][..]] {
        let mut child = command(dir.path(), args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        drop(child.stdout.take());
        let o = wait_or_kill(child, HANG_LIMIT);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), "", "{args:?}");
    }
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let o = command(dir.path(), &["model", "--json"]).stdout(full).output().unwrap();
    assert_one_line_error(&o, &["standard output", "No space left"]);
}

#[test]
fn a_file_size_limit_is_a_one_line_error_that_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let script = format!("ulimit -f 1 && exec '{BIN}' flutter --out R");
    let o = run_bounded({
        let mut c = Command::new("sh");
        c.args(["-c", &script]).current_dir(dir.path()).env("WINGSWEEP_TUNING_FILE", dir.path().join("t.json"));
        c
    });
    assert_one_line_error(&o, &["File too large"]);
    assert!(listing(dir.path()).is_empty(), "{:?}", listing(dir.path()));
}

#[test]
fn figures_are_drawn_with_the_embedded_font_whatever_the_machine_s_font_configuration() {
    // An empty font configuration (no font at all, to a program that asks fontconfig):
    // the figures still come, since their font is in the binary.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("fonts.conf"), "<?xml version=\"1.0\"?><fontconfig></fontconfig>\n").unwrap();
    std::fs::write(d.join("s.toml"), sweep_toml((2000.0, 2100.0, 2), (1.0, 2.0, 2), 0.3, "", "")).unwrap();
    let mut c = command(d, &["sweep", "--config", "s.toml", "--backend", "cpu", "--out", "R"]);
    c.env("FONTCONFIG_FILE", d.join("fonts.conf")).env("FONTCONFIG_PATH", d);
    let o = run_bounded(c);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["bifurcation.png", "sensitivity.png", "amplitude_map.png"] {
        let png = std::fs::read(d.join("R").join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000, "{f}: {} bytes", png.len());
    }
}

#[test]
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn bench_keeps_its_measurements_when_the_tuning_file_is_corrupt_or_cannot_be_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bench = |tuning: &Path, out: &str| {
        let mut c = command(d, &["bench", "--instances", "64", "--steps", "200", "--repeats", "1", "--out", out]);
        c.env("WINGSWEEP_TUNING_FILE", tuning);
        run_bounded(c)
    };
    // Corrupt: replaced by the new record (it is a cache), the run succeeds.
    std::fs::write(d.join("corrupt.json"), b"{ not json").unwrap();
    let o = bench(&d.join("corrupt.json"), "b1");
    assert!(o.status.success(), "{}", stderr(&o));
    let t: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("corrupt.json")).unwrap()).unwrap();
    assert!(t["adapters"].as_object().is_some_and(|a| !a.is_empty()));
    // Unwritable (its folder is a file): the measurements are written, the record named.
    std::fs::write(d.join("blocker"), b"x").unwrap();
    let o = bench(&d.join("blocker/tuning.json"), "b2");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let last = stderr(&o).lines().last().unwrap_or_default().to_string();
    assert!(last.starts_with("error: ") && last.contains("workgroup tuning record"), "{last}");
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("b2/bench.json")).unwrap()).unwrap();
    assert!(report["tuning_error"].as_str().is_some());
    assert!(d.join("b2/bench.md").is_file());
}

#[test]
fn a_second_run_with_fewer_files_leaves_none_of_the_first_run_s_and_empty_tables_have_headers() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let traced = sweep_toml((2000.0, 2100.0, 2), (1.0, 2.0, 2), 0.3, "record_traces = [3, 0]\ntrace_every = 50", "");
    let o = sweep_run(d, &traced, "cpu", "R");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(listing(&d.join("R")).contains(&"traces.csv".to_string()));
    // Every instance decays inside a tiny density range: no density row, no Poincare point.
    // (Settling off: run on, they would decay far enough for their last windows' turning
    // points to fall inside it.)
    let plain = sweep_toml(
        (1850.0, 1860.0, 2),
        (0.01, 0.01, 1),
        0.3,
        "density_beta_limit_rad = 1e-9",
        "[sweep.settle]\nmax_duration_s = 0.0",
    );
    let o = sweep_run(d, &plain, "cpu", "R");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!listing(&d.join("R")).contains(&"traces.csv".to_string()), "the first run's traces.csv stayed");
    let density = std::fs::read_to_string(d.join("R/density.csv")).unwrap();
    assert_eq!(density, "speed_m_s,beta_lo_rad,beta_hi_rad,count\n");
}

#[test]
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn the_traces_of_the_gpu_and_the_cpu_are_those_of_the_instances_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let toml = sweep_toml((2000.0, 2100.0, 2), (1.0, 2.0, 3), 0.3, "record_traces = [5, 0]\ntrace_every = 100", "");
    for backend in ["cpu", "gpu"] {
        let o = sweep_run(d, &toml, backend, backend);
        assert!(o.status.success(), "{}", stderr(&o));
        let mut rdr = csv::Reader::from_path(d.join(backend).join("traces.csv")).unwrap();
        let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
        let first_of = |i: &str| rows.iter().find(|r| &r[0] == i).map(|r| r[4].parse::<f64>().unwrap());
        // Each trace starts at its instance's beta0 (instance 5: 2 deg, instance 0: 1 deg).
        assert!((first_of("5").unwrap() - 2f64.to_radians()).abs() < 1e-6, "{backend}");
        assert!((first_of("0").unwrap() - 1f64.to_radians()).abs() < 1e-6, "{backend}");
    }
    let dup = sweep_toml((2000.0, 2100.0, 2), (1.0, 2.0, 3), 0.3, "record_traces = [5, 5, 0]", "");
    assert_one_line_error(&sweep_run(d, &dup, "gpu", "dup"), &["sweep.record_traces", "instance 5 is listed twice"]);
}

/// Runs `args` with `files` written first, a 4 GB memory budget (the same on every machine),
/// and expects one error line with all `needles`.
fn refused(files: &[(&str, &str)], args: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in files {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let mut c = command(dir.path(), args);
    c.env("WINGSWEEP_MEMORY_BUDGET_GB", "4");
    let o = run_bounded(c);
    assert_one_line_error(&o, needles);
    assert!(
        listing(dir.path()).iter().all(|n| files.iter().any(|f| f.0 == n)),
        "{args:?} left {:?}",
        listing(dir.path())
    );
}

#[test]
fn sizes_that_cannot_fit_are_refused_before_work_with_the_estimate_and_the_limit() {
    let sweep =
        |sweep_extra: &str, sections: &str| sweep_toml((1900.0, 2000.0, 3), (1.0, 2.0, 2), 0.3, sweep_extra, sections);
    let cases: Vec<(String, Vec<&str>, Vec<&str>)> = vec![
        (
            // Streamed, an instance keeps one byte: 2e9 of them, and two groups of 128
            // Poincare points an instance in flight, exceed the 4 GB budget.
            sweep("poincare_capacity = 128", "")
                .replace("speed_count = 3", "speed_count = 40000")
                .replace("beta0_count = 2", "beta0_count = 50000"),
            vec!["sweep"],
            vec!["needs about", "2e9 instances", "budget 4 GB"],
        ),
        (
            // With further axes every CSV row is read back from the store: 1e7 of them do
            // not fit (without, the rows stream a chunk at a time).
            sweep("outputs = [\"csv\"]", "[[sweep.axes]]\nkey = \"hinge.delta_rad\"\nvalues = [1e-4, 2e-4]\n")
                .replace("speed_count = 3", "speed_count = 5000")
                .replace("beta0_count = 2", "beta0_count = 1000"),
            vec!["sweep"],
            vec!["needs about", "1e7 instances", "budget 4 GB", "write no CSV"],
        ),
        (
            sweep("", "").replace("speed_count = 3", "speed_count = 1000000000000"),
            vec!["sweep"],
            vec!["instances", "exceed the engine's limit"],
        ),
        (
            sweep("density_beta_bins = 4294967295", ""),
            vec!["sweep"],
            vec!["a density of 3 rows x 4294967295 bins", "sweep.density_beta_bins"],
        ),
        (
            sweep("poincare_capacity = 4096", "")
                .replace("speed_count = 3", "speed_count = 1000")
                .replace("beta0_count = 2", "beta0_count = 1000"),
            vec!["sweep"],
            vec!["1e6 instances", "poincare_capacity"],
        ),
        (
            sweep("", "[plate]\nspanwise_panels = 100000000\n"),
            vec!["model"],
            vec!["plate.spanwise_panels", "exceeds 10000"],
        ),
        (sweep("", "[plate]\nspanwise_panels = 4611686018427387904\n"), vec!["model"], vec!["plate.spanwise_panels"]),
        (sweep("", "[plate]\nchordwise_panels = 40000000\n"), vec!["model"], vec!["plate.chordwise_panels"]),
        (
            sweep("", "[thermal]\nfield = \"table\"\ntable_csv = \"/dev/zero\"\n"),
            vec!["model"],
            vec!["thermal.table_csv", "longer than"],
        ),
    ];
    for (toml, command_words, needles) in &cases {
        let mut args: Vec<&str> = command_words.clone();
        args.extend(["--config", "c.toml"]);
        if command_words[0] == "sweep" {
            args.extend(["--backend", "cpu", "--out", "o"]);
        }
        refused(&[("c.toml", toml)], &args, needles);
    }
    refused(&[], &["thermal-scan", "--steps", "1000000000", "--out", "o"], &["`steps`", "exceeds 10001"]);
    refused(&[], &["thermal-scan", "--steps", "18446744073709551615", "--out", "o"], &["`steps`"]);
    refused(&[], &["bench", "--steps", "18446744073709551615", "--out", "o"], &["`steps`"]);
    refused(&[], &["bench", "--steps", "5000000000", "--out", "o"], &["`steps`", "exceeds"]);
    refused(
        &[],
        &["bench", "--instances", "1000000000", "--out", "o"],
        &["bench needs about", "1e9 instances", "--instances"],
    );
    refused(
        &[],
        &["simulate", "--speed", "1900", "--duration-s", "100000", "--out", "o"],
        &["simulate needs about", "--duration-s"],
    );
}

#[test]
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn a_density_beyond_the_adapter_s_largest_buffer_is_blamed_on_its_key() {
    let toml = sweep_toml((1900.0, 1900.0, 1), (1.0, 1.0, 1), 0.3, "density_beta_bins = 100000000", "");
    refused(
        &[("c.toml", &toml)],
        &["sweep", "--config", "c.toml", "--backend", "gpu", "--out", "o"],
        &["sweep.density_beta_bins", "largest storage buffer"],
    );
}

#[test]
fn accepted_nonsense_is_refused_naming_the_key() {
    let sweep =
        |sweep_extra: &str, sections: &str| sweep_toml((1900.0, 2000.0, 3), (1.0, 2.0, 2), 0.3, sweep_extra, sections);
    let cases: Vec<(String, Vec<&str>)> = vec![
        (sweep("initial_state = [0, 0, 0, 0, 0, 0, 7]", ""), vec!["sweep.initial_state", "7 values", "exactly 6"]),
        (
            sweep("initial_state = [0, 0, 0, 0, 0, 0, 0, \"x\", 1]", ""),
            vec!["sweep.initial_state", "invalid type: string"],
        ),
        (
            sweep("", "[material]\nmodulus_table_k_gpa = [[273.0, 70.0, 1.0], [500.0, 50.0]]\n"),
            vec!["material.modulus_table_k_gpa", "row 0 has 3 values"],
        ),
        (
            sweep("", "[damping]\nkind = \"diagonal\"\ndiagonal_n_m_s_rad = [1, 2, 3, 4, 5]\n"),
            vec!["damping.diagonal_n_m_s_rad", "5 values"],
        ),
        (sweep("", "[flow]\ngamma_c = 1e300\n"), vec!["flow.gamma_c", "1e300", "(1, 3]"]),
        (sweep("", "[flow]\ndensity_kg_m3 = 1e300\n"), vec!["flow.density_kg_m3", "not a gas"]),
        (
            sweep("", "[geometry]\nsemi_span_m = 1e200\n"),
            vec!["geometry.semi_span_m", "1e200 m lies outside [1e-4, 1e4] m"],
        ),
        (
            sweep("", "[springs]\nflap = { frequency_hz = 1e200 }\n"),
            vec!["springs.flap.frequency_hz", "1e200 exceeds 1e12"],
        ),
        (sweep("", "[springs]\ncontrol = { stiffness_n_m_rad = 1e36 }\n"), vec!["sweep.dt_s", "in-vacuo mode"]),
        (sweep_toml((1e32, 2e32, 2), (1.0, 2.0, 2), 0.3, "", ""), vec!["f32 engines", "1e30"]),
        (
            sweep("", "[springs]\nflap = { frequency_hz = 4294967295 }\n"),
            vec!["sweep.dt_s", "in-vacuo mode", "RK4 is stable"],
        ),
    ];
    for (toml, needles) in &cases {
        refused(&[("c.toml", toml)], &["sweep", "--config", "c.toml", "--backend", "cpu", "--out", "o"], needles);
    }
}

#[test]
fn an_output_folder_of_other_files_is_refused_and_left_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("notes.txt"), b"mine").unwrap();
    let o = run_bounded(command(dir.path(), &["flutter", "--out", "."]));
    assert_one_line_error(&o, &["holds files that no wingsweep run wrote"]);
    assert_eq!(listing(dir.path()), ["notes.txt"]);
}

/// Keys a perturbation may set (leaves of the schema, `[sweep]`'s included).
const KEYS: &[&str] = &[
    "geometry.semi_span_m",
    "geometry.chord_m",
    "geometry.flexural_axis_m",
    "geometry.hinge_m",
    "plate.density_kg_m3",
    "plate.thickness_m",
    "plate.control_surface_thickness_m",
    "plate.spanwise_panels",
    "plate.chordwise_panels",
    "springs.stiffness_scale",
    "springs.flap.frequency_hz",
    "springs.pitch.stiffness_n_m_rad",
    "damping.kind",
    "damping.modal_ratio",
    "damping.diagonal_n_m_s_rad",
    "flow.density_kg_m3",
    "flow.speed_of_sound_m_s",
    "flow.gamma_c",
    "flow.sweep_mode",
    "flow.fixed_mach",
    "aero.enabled",
    "aero.order",
    "hinge.kind",
    "hinge.delta_rad",
    "hinge.outer_stiffness_ratio",
    "thermal.field",
    "thermal.reference_temperature_k",
    "thermal.hot_rise_k",
    "thermal.uniform_rise_k",
    "material.expansion_per_k",
    "material.modulus_table_k_gpa",
    "sweep.speed_from_m_s",
    "sweep.speed_to_m_s",
    "sweep.speed_count",
    "sweep.beta0_from_deg",
    "sweep.beta0_to_deg",
    "sweep.beta0_count",
    "sweep.initial_state",
    "sweep.dt_s",
    "sweep.transient_s",
    "sweep.duration_s",
    "sweep.poincare_capacity",
    "sweep.steps_per_dispatch",
    "sweep.chunk_instances",
    "sweep.group_instances",
    "sweep.density_beta_bins",
    "sweep.density_beta_limit_rad",
    "sweep.verify_samples",
    "sweep.verify_boundary_limit",
    "sweep.record_traces",
    "sweep.trace_every",
    "sweep.lyapunov",
    "sweep.axes",
    "sweep.outputs",
    "sweep.sample",
    "sweep.verify.amplitude_rtol",
    "sweep.verify.lyapunov_atol_per_s",
    "sweep.verify.envelope_growth_stderrs",
    "sweep.classify.stationary_per_s",
    "sweep.classify.decay_straightness",
];

/// Values a perturbation may give: extremes, wrong types, wrong lengths, and a few ordinary ones.
const VALUES: &[&str] = &[
    "0",
    "-1",
    "1",
    "2",
    "3",
    "0.5",
    "1e-300",
    "1e300",
    "-1e300",
    "nan",
    "inf",
    "-inf",
    "4294967295",
    "9223372036854775807",
    "\"x\"",
    "\"freeplay\"",
    "\"table\"",
    "\"modal\"",
    "true",
    "[]",
    "[1, 2]",
    "[1, 2, 3]",
    "[0, 0, 0.01, 0, 0, 0]",
    "[1, 2, 3, 4, 5, 6, 7]",
    "[[300, 70], [400]]",
    "{}",
    "[\"zarr\", \"csv\"]",
    "[{ key = \"hinge.delta_rad\", values = [1e-4, 2e-4] }]",
    "[{ key = \"thermal.field\", values = [\"hot1\", \"x\"] }]",
    "[{ key = \"springs.stiffness_scale\", from = 0.5, to = 2.0, count = 3, spacing = \"log\" }]",
    "[{ key = \"initial_state.theta_rad\", values = [0.0, 1e300] }]",
    "{ method = \"sobol\", count = 4, ranges = { \"springs.stiffness_scale\" = { from = 0.9, to = 1.1 } } }",
    "{ method = \"saltelli\", count = 2, ranges = { \"initial_state.theta_rad\" = { from = 0.0, to = 1e300 } } }",
];

/// The tiny base sweep with each (key, value) of `changes` set.
fn perturbed(changes: &[(usize, usize)]) -> String {
    let mut doc: toml::Table = toml::from_str(&sweep_toml((1900.0, 2000.0, 2), (1.0, 2.0, 2), 0.2, "", "")).unwrap();
    for &(k, v) in changes {
        let path: Vec<&str> = KEYS[k].split('.').collect();
        let value = toml::from_str::<toml::Table>(&format!("v = {}", VALUES[v])).unwrap().remove("v").unwrap();
        let mut table = &mut doc;
        for part in &path[..path.len() - 1] {
            let entry = table.entry(part.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            match entry.as_table_mut() {
                Some(t) => table = t,
                None => return toml::to_string(&doc).unwrap(),
            }
        }
        table.insert(path[path.len() - 1].to_string(), value);
    }
    toml::to_string(&doc).unwrap()
}

/// The files a successful sweep of `toml` must leave: `SWEEP_FILES` less what its
/// `outputs` list leaves out (`summary.json` is always written) and less `density.csv`
/// when no density is asked.
fn expected_sweep_files(toml: &str) -> Vec<&'static str> {
    let doc: toml::Table = toml::from_str(toml).unwrap();
    let sweep = doc.get("sweep").and_then(|s| s.as_table());
    let outputs: Option<Vec<&str>> = sweep
        .and_then(|s| s.get("outputs"))
        .map(|o| o.as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect());
    let density_off = sweep.and_then(|s| s.get("density_beta_bins")).and_then(|b| b.as_integer()) == Some(0);
    let asked = |f: &str| match &outputs {
        None => true,
        Some(list) if f.ends_with(".csv") => list.contains(&"csv"),
        Some(list) if f.ends_with(".png") => list.contains(&"figures"),
        Some(_) => true,
    };
    SWEEP_FILES.into_iter().filter(|f| asked(f) && !(density_off && *f == "density.csv")).collect()
}

#[test]
fn a_sweep_that_asks_for_no_outputs_writes_its_summary_alone() {
    let dir = tempfile::tempdir().unwrap();
    let toml = perturbed(&[(
        KEYS.iter().position(|k| *k == "sweep.outputs").unwrap(),
        VALUES.iter().position(|v| *v == "[]").unwrap(),
    )]);
    assert_eq!(expected_sweep_files(&toml), ["summary.json"]);
    std::fs::write(dir.path().join("c.toml"), &toml).unwrap();
    let o = run_bounded(command(dir.path(), &["sweep", "--config", "c.toml", "--backend", "cpu", "--out", "o"]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(listing(&dir.path().join("o")), [".wingsweep-result.json", "summary.json"]);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 64, ..Default::default() })]
    #[test]
    fn any_perturbed_config_runs_a_complete_sweep_or_gives_one_error_line_in_bounded_time(
        changes in proptest::collection::vec((0..KEYS.len(), 0..VALUES.len()), 1..4)
    ) {
        let dir = tempfile::tempdir().unwrap();
        let toml = perturbed(&changes);
        std::fs::write(dir.path().join("c.toml"), &toml).unwrap();
        let mut c = command(dir.path(), &["sweep", "--config", "c.toml", "--backend", "cpu", "--out", "o"]);
        c.env("WINGSWEEP_MEMORY_BUDGET_GB", "2");
        let o = run_bounded(c);
        match o.status.code() {
            Some(0) => {
                let names = listing(&dir.path().join("o"));
                let expected = expected_sweep_files(&toml);
                proptest::prop_assert!(expected.iter().all(|f| names.iter().any(|n| n == f)), "{toml}\nincomplete result {names:?}, expected {expected:?}");
            }
            Some(1) => {
                let e = stderr(&o);
                let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
                proptest::prop_assert!(lines.len() == 1 && lines[0].starts_with("error: "), "{toml}\nnot one error line: {e}");
                // The one failure that leaves a folder: the tables and summary written, a
                // figure named as missing ("wrote ... without ...").
                let incomplete = lines[0].starts_with("error: wrote ") && lines[0].contains(" without ");
                let folder = dir.path().join("o");
                proptest::prop_assert!(!folder.exists() || incomplete, "{toml}\na failed run left its folder: {e}");
                if incomplete {
                    let names = listing(&folder);
                    proptest::prop_assert!(names.iter().any(|n| n == "summary.json"), "{toml}\nno summary: {names:?}");
                }
            }
            _ => proptest::prop_assert!(false, "{toml}\nstatus {:?}: {}", o.status, stderr(&o)),
        }
    }
}

#[test]
fn a_full_disk_is_a_one_line_error_that_leaves_nothing_in_the_folder() {
    let Some(unshare) = required_tool("unshare") else { return };
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        assert!(std::env::var("CI").is_err(), "CI runs as root, which mounting a small file system needs");
        eprintln!("SKIPPED: mounting a small file system needs root");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let disk = dir.path().join("disk");
    std::fs::create_dir(&disk).unwrap();
    // A 64 KiB file system in a mount namespace of its own (gone when the script ends):
    // flutter's modes.csv alone is about 200 kB.
    let script = format!(
        "mount -t tmpfs -o size=64k tmpfs '{d}' || exit 90; '{BIN}' flutter --out '{d}/R' 2>'{d}.err'; echo \"rc=$?\"; ls -A '{d}'",
        d = disk.display()
    );
    let mut c = Command::new(unshare);
    c.args(["--mount", "sh", "-c", &script]).env("WINGSWEEP_TUNING_FILE", dir.path().join("t.json"));
    let o = run_bounded(c);
    let out = stdout(&o);
    assert!(out.starts_with("rc=1\n"), "{out} {}", stderr(&o));
    assert_eq!(out.lines().count(), 1, "the full disk kept {out}");
    let err = std::fs::read_to_string(dir.path().join("disk.err")).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    // A write failure says "cannot write", with the path (a read failure says "cannot read":
    // tests/studies.rs, a damaged store).
    assert!(err.starts_with("error: cannot write ") && err.contains("No space left on device"), "{err}");
}
