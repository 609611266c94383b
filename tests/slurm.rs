//! A sharded sweep on a real one-node Slurm cluster (`scripts/slurm-local.sh`: Debian's
//! slurm-wlm and munge, controller and compute daemon on localhost): `wingsweep slurm
//! --submit` runs a 4-task array and its finalize job, and the result is the one-process
//! run's; a task cancelled mid-run (`scancel`) leaves the folder incomplete, finalize says
//! which shard is missing, and the array resubmitted recomputes only the unfinished chunks.
//!
//! It needs root (the daemons run as root) and starts and stops its own cluster. Under CI
//! a cluster that cannot be installed or started fails the test; elsewhere it says SKIPPED.

// Tests say on stderr what they skip.
#![allow(clippy::print_stderr)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use common::*;

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/slurm-local.sh");

/// The cluster this test started; stopped (by pid) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Option<Cluster> {
        let under_ci = std::env::var("CI").is_ok();
        let is_root =
            Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
        if !is_root {
            assert!(!under_ci, "the Slurm test needs root under CI (the daemons run as root)");
            eprintln!("SKIPPED: the Slurm test needs root");
            return None;
        }
        let install = Command::new("bash").args([SCRIPT, "install"]).output().unwrap();
        if !install.status.success() {
            assert!(!under_ci, "cannot install Slurm under CI: {}", stderr(&install));
            eprintln!("SKIPPED: Slurm is not installed and cannot be: {}", stderr(&install));
            return None;
        }
        let o = Command::new("bash").arg(SCRIPT).arg("start").arg(dir).output().unwrap();
        let cluster = Cluster { dir: dir.to_path_buf(), conf: dir.join("slurm.conf") };
        assert!(o.status.success(), "the one-node cluster did not start: {}", stderr(&o));
        Some(cluster)
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Waits until none of `jobs` is queued or running.
    fn wait_until_done(&self, jobs: &[&str], limit: Duration) {
        let start = Instant::now();
        loop {
            let o = self.command("squeue").args(["-h", "-o", "%i %T %r", "-j", &jobs.join(",")]).output().unwrap();
            let text = String::from_utf8_lossy(&o.stdout).into_owned();
            if text.trim().is_empty() {
                return;
            }
            assert!(start.elapsed() < limit, "jobs still queued after {limit:?}: {text}\n{}", self.logs());
            std::thread::sleep(Duration::from_millis(500));
        }
    }

    fn logs(&self) -> String {
        std::fs::read_to_string(self.dir.join("log/slurmctld.log"))
            .unwrap_or_default()
            .lines()
            .rev()
            .take(20)
            .collect::<Vec<_>>()
            .join("\n")
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash").arg(SCRIPT).arg("stop").arg(&self.dir).output();
    }
}

/// `wingsweep slurm --submit`: the array's and the finalize job's ids.
fn submit(cluster: &Cluster, dir: &Path, config: &Path, out: &Path, extra: &[&str]) -> (String, String) {
    let mut args = vec!["slurm", "--config", config.to_str().unwrap(), "--shards", "4", "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    args.push("--submit");
    let o: Output = command(dir, &args).env("SLURM_CONF", &cluster.conf).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let ids: Vec<String> =
        text.lines().filter(|l| !l.is_empty() && l.bytes().all(|b| b.is_ascii_digit())).map(str::to_string).collect();
    assert_eq!(ids.len(), 2, "{text}");
    (ids[0].clone(), ids[1].clone())
}

fn shard_record(out: &Path, i: usize) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join(format!("shards/{i}.json"))).unwrap()).unwrap()
}

#[test]
#[ignore = "needs root and a one-node Slurm cluster: scripts/test.sh runs it (and under CI installs Slurm)"]
fn a_sharded_sweep_runs_on_slurm_resumes_after_scancel_and_equals_one_process() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().canonicalize().unwrap();
    let Some(cluster) = Cluster::start(&d.join("cluster")) else { return };
    let limit = Duration::from_secs(600);

    // A 4-task array and its finalize job: the result is the one-process run's.
    let config = d.join("c.toml");
    std::fs::write(&config, sharded_toml(3.0)).unwrap();
    let o = wingsweep(&d, &["sweep", "--config", config.to_str().unwrap(), "--out", "one"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (array, finalize) = submit(&cluster, &d, &config, &d.join("sh"), &[]);
    cluster.wait_until_done(&[&array, &finalize], limit);
    assert!(
        d.join("sh/summary.json").is_file(),
        "finalize did not run: {}",
        std::fs::read_to_string(d.join("sh/shards/logs/finalize.out")).unwrap_or_default()
    );
    assert_same_result(&d.join("one"), &d.join("sh"));
    for i in 0..4 {
        assert_eq!(shard_record(&d.join("sh"), i)["computed_chunks"], 2, "shard {i}");
    }

    // A slower sweep of 24 chunks (6 a shard), one task at a time: shard 2 is cancelled
    // once it has finished two chunks.
    let slow = d.join("slow.toml");
    std::fs::write(&slow, slow_toml()).unwrap();
    let o = wingsweep(&d, &["sweep", "--config", slow.to_str().unwrap(), "--out", "one-slow"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = d.join("sh-slow");
    let (array, finalize) = submit(&cluster, &d, &slow, &out, &["--max-running", "1"]);
    let done = out.join("shards/done");
    let shard_2_records = || {
        std::fs::read_dir(&done).map_or(0, |e| {
            e.flatten()
                .filter(|f| f.file_name().to_string_lossy().parse_chunk().is_some_and(|c| (12..18).contains(&c)))
                .count()
        })
    };
    let start = Instant::now();
    while shard_2_records() < 2 {
        assert!(start.elapsed() < limit, "shard 2 never finished two chunks: {}", cluster.logs());
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = cluster.command("scancel").arg(format!("{array}_2")).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // The rest of the array runs; finalize can never run (a task failed), so it goes too.
    let start = Instant::now();
    while cluster.command("squeue").args(["-h", "-j", &array]).output().is_ok_and(|o| !o.stdout.is_empty()) {
        assert!(start.elapsed() < limit, "the array did not end: {}", cluster.logs());
        std::thread::sleep(Duration::from_millis(500));
    }
    let _ = cluster.command("scancel").arg(&finalize).output();
    cluster.wait_until_done(&[&finalize], limit);
    let finished = shard_2_records();
    assert!((2..6).contains(&finished), "shard 2 finished {finished} of its 6 chunks before scancel");
    let o = wingsweep(&d, &["finalize", out.to_str().unwrap()]);
    assert_one_line_error(&o, &["incomplete", "shard 2 has not finished"]);

    // Resubmitted: every task resumes, and only shard 2's unfinished chunks are computed.
    let (array, finalize) = submit(&cluster, &d, &slow, &out, &[]);
    cluster.wait_until_done(&[&array, &finalize], limit);
    for i in [0, 1, 3] {
        let r = shard_record(&out, i);
        assert_eq!((r["computed_chunks"].as_u64(), r["skipped_chunks"].as_u64()), (Some(0), Some(6)), "shard {i}");
    }
    let r = shard_record(&out, 2);
    assert_eq!(r["skipped_chunks"].as_u64(), Some(finished as u64), "{r}");
    assert_eq!(r["computed_chunks"].as_u64(), Some(6 - finished as u64), "{r}");
    assert_same_result(&d.join("one-slow"), &out);
    drop(cluster);
}

/// 48 x 60 instances over 10 s, in 24 chunks of 2 x 60 (each its own group): a shard's
/// chunk takes long enough to cancel it between two.
fn slow_toml() -> String {
    let extra = "verify_samples = 2\nverify_boundary_limit = 4\nbackend = \"cpu\"\nchunk_instances = 120\ngroup_instances = 120\n\
                 settle = { max_duration_s = 0.0 }\n";
    let sections =
        "[thermal]\nfield = \"spike1\"\n[hinge]\nkind = \"freeplay\"\ndelta_rad = 1e-4\nouter_stiffness_ratio = 2.0\n";
    sweep_toml((1880.0, 1950.0, 48), (0.5, 3.0, 60), 10.0, extra, sections)
}

/// The first chunk of a group record's name (`F-E.json`).
trait ParseChunk {
    fn parse_chunk(&self) -> Option<usize>;
}

impl ParseChunk for str {
    fn parse_chunk(&self) -> Option<usize> {
        self.split_once('-')?.0.parse().ok()
    }
}
