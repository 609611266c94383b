//! Helpers shared by the end-to-end tests: the real binary, run in a temporary folder.
#![allow(dead_code)]
// Tests say on stderr what they skip.
#![allow(clippy::print_stderr)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

pub const BIN: &str = env!("CARGO_BIN_EXE_wingsweep");

/// The binary as a command in `dir`, with the workgroup tuning file there too (tests never
/// touch the user's cache).
pub fn command(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.args(args).current_dir(dir).env("WINGSWEEP_TUNING_FILE", dir.join("tuning.json"));
    c
}

/// Runs the binary in `dir`.
pub fn wingsweep(dir: &Path, args: &[&str]) -> Output {
    command(dir, args).output().expect("binary runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A failure: exit code 1 (bad input) or 2 (bad usage) and exactly one line on stderr that
/// contains every needle.
pub fn assert_one_line_error(o: &Output, needles: &[&str]) {
    assert!(
        matches!(o.status.code(), Some(1) | Some(2)),
        "status {:?} stdout {} stderr {}",
        o.status,
        stdout(o),
        stderr(o)
    );
    let e = stderr(o);
    let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {e}");
    assert!(lines[0].starts_with("error: "), "{e}");
    for n in needles {
        assert!(lines[0].contains(n), "{n:?} missing from {e}");
    }
}

/// How long a test waits before it calls a run hung. A liveness guard, not a speed bound:
/// every run here takes well under a second of work.
pub const HANG_LIMIT: Duration = Duration::from_secs(120);

/// Waits for `child` at most `limit`; a run still going then is killed and reported hung.
pub fn wait_or_kill(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().expect("output");
            panic!("still running after {limit:?} (hung): stderr {}", stderr(&o));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs `c` with its output captured, hung after `HANG_LIMIT`.
pub fn run_bounded(mut c: Command) -> Output {
    let child = c.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("binary starts");
    wait_or_kill(child, HANG_LIMIT)
}

/// A tiny sweep: `speeds` x `betas` instances over `duration_s` (a third of it transient),
/// with `sweep_extra` lines added to `[sweep]` and `sections` after it.
pub fn sweep_toml(
    speeds: (f64, f64, usize),
    betas_deg: (f64, f64, usize),
    duration_s: f64,
    sweep_extra: &str,
    sections: &str,
) -> String {
    format!(
        "[sweep]\nspeed_from_m_s = {:?}\nspeed_to_m_s = {:?}\nspeed_count = {}\nbeta0_from_deg = {:?}\nbeta0_to_deg = {:?}\nbeta0_count = {}\n\
         transient_s = {:?}\nduration_s = {duration_s:?}\n{sweep_extra}\n{sections}\n",
        speeds.0,
        speeds.1,
        speeds.2,
        betas_deg.0,
        betas_deg.1,
        betas_deg.2,
        duration_s / 3.0,
    )
}

/// The sorted names in a folder.
pub fn listing(d: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// Where a program is on PATH. Under CI a missing tool fails the test; elsewhere the test
/// says it is skipped (libtest has no runtime skip, so this is printed, never silent).
pub fn required_tool(name: &str) -> Option<PathBuf> {
    let found =
        std::env::var_os("PATH").and_then(|p| std::env::split_paths(&p).map(|d| d.join(name)).find(|p| p.is_file()));
    if found.is_none() {
        assert!(std::env::var("CI").is_err(), "{name} is required under CI (scripts/test.sh installs it)");
        eprintln!("SKIPPED: {name} is not installed");
    }
    found
}

/// A sweep of 24 x 6 instances in 8 chunks of 3 x 6, each chunk its own group, with
/// settling passes, two traced instances and the density: small enough for seconds, split
/// enough for shards. `duration_s` sets how long each shard runs.
pub fn sharded_toml(duration_s: f64) -> String {
    let extra = format!(
        "verify_samples = 4\nverify_boundary_limit = 8\nbackend = \"cpu\"\nchunk_instances = 18\ngroup_instances = 18\n\
         record_traces = [5, 100]\nsettle = {{ max_duration_s = {:?}, extend_s = {duration_s:?} }}\n",
        3.0 * duration_s
    );
    let sections =
        "[thermal]\nfield = \"spike1\"\n[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\n";
    sweep_toml((1868.0, 1938.0, 24), (0.5, 3.0, 6), duration_s, &extra, sections)
}

/// `summary.json`'s fields that time the run (they differ run to run), and the shards'
/// section, which only a sharded sweep has.
const TIMING_FIELDS: [&str; 9] = [
    "wall_time_s",
    "engine_wall_time_s",
    "store_write_time_s",
    "kernel_time_s",
    "instance_steps_per_s",
    "end_to_end_instance_steps_per_s",
    "batches",
    "dispatches",
    "shards",
];

fn untimed_summary(path: &Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let doc = v.as_object_mut().unwrap();
    for k in TIMING_FIELDS {
        doc.remove(k);
    }
    if let Some(settle) = doc.get_mut("settle").and_then(|s| s.as_object_mut()) {
        settle.remove("extension_timing");
    }
    v
}

/// Every file below `dir`, relative, sorted.
pub fn files_below(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                pending.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// A finalized sharded sweep holds what the one-process run holds: the same files, byte
/// for byte (the store's arrays and metadata, the tables, the figures), and the same
/// summary apart from its timing; besides them only its `shards` records and the marker.
pub fn assert_same_result(one: &Path, sharded: &Path) {
    let marker = ".wingsweep-result.json";
    let theirs = files_below(sharded);
    let mine = files_below(one);
    for f in &theirs {
        let top = f.components().next().unwrap().as_os_str().to_string_lossy().into_owned();
        assert!(top == "shards" || top == marker || mine.contains(f), "the sharded sweep has {f:?} besides");
    }
    assert!(mine.iter().any(|f| f.starts_with("results.zarr")) && mine.iter().any(|f| f.ends_with("instances.csv")));
    for f in mine.iter().filter(|f| f.as_os_str() != marker) {
        assert!(theirs.contains(f), "the sharded sweep lacks {f:?}");
        if f.as_os_str() == "summary.json" {
            assert_eq!(untimed_summary(&one.join(f)), untimed_summary(&sharded.join(f)), "summary.json differs");
        } else {
            assert!(std::fs::read(one.join(f)).unwrap() == std::fs::read(sharded.join(f)).unwrap(), "{f:?} differs");
        }
    }
}
