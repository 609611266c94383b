//! Sharded sweeps end to end, without a scheduler: shards run apart (at once, in separate
//! processes) into one folder, `finalize` merges them, and the result is the one-process
//! run's; a shard resumed after a kill recomputes only what it had not finished; every
//! refusal is one line. `tests/slurm.rs` runs the same on a real Slurm cluster.

mod common;

use std::path::Path;
use std::process::Stdio;

use common::*;

const SHARDS: usize = 4;

fn setup(duration_s: f64) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("c.toml"), sharded_toml(duration_s)).unwrap();
    let o = wingsweep(dir.path(), &["sweep", "--config", "c.toml", "--out", "one"]);
    assert!(o.status.success(), "{}", stderr(&o));
    dir
}

fn shard(dir: &Path, i: usize, extra: &[&str]) -> std::process::Output {
    let s = format!("{i}/{SHARDS}");
    let mut args = vec!["sweep", "--config", "c.toml", "--shard", &s, "--out", "sh"];
    args.extend_from_slice(extra);
    wingsweep(dir, &args)
}

fn record(dir: &Path, i: usize) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join(format!("sh/shards/{i}.json"))).unwrap()).unwrap()
}

#[test]
fn four_shards_run_at_once_then_finalized_equal_the_one_process_run() {
    let dir = setup(3.0);
    let d = dir.path();
    // All at once, as array tasks start: the first makes the folder, the others wait for it.
    let children: Vec<_> = (0..SHARDS)
        .map(|i| {
            command(d, &["sweep", "--config", "c.toml", "--shard", &format!("{i}/{SHARDS}"), "--out", "sh"])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = wait_or_kill(c, std::time::Duration::from_secs(300));
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stdout(&o).contains("shard "), "{}", stdout(&o));
    }
    // Each shard computed exactly its own chunks: two of the eight.
    for i in 0..SHARDS {
        let r = record(d, i);
        assert_eq!((r["first_chunk"].as_u64(), r["end_chunk"].as_u64()), (Some(2 * i as u64), Some(2 * i as u64 + 2)));
        assert_eq!((r["computed_chunks"].as_u64(), r["skipped_chunks"].as_u64()), (Some(2), Some(0)));
        assert!(r["verification"]["samples"].as_u64().unwrap() >= 1, "{r}");
    }
    let done = listing(&d.join("sh/shards/done"));
    assert_eq!(done.len(), 8, "one record per chunk-group: {done:?}");
    // Every record is its own shard's: no chunk was written by two shards.
    for name in &done {
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join("sh/shards/done").join(name)).unwrap()).unwrap();
        assert_eq!(r["shard"].as_u64(), Some(r["first"].as_u64().unwrap() / 2), "{name}");
        assert_eq!(r["end"].as_u64(), Some(r["first"].as_u64().unwrap() + 1), "{name}");
    }
    let o = wingsweep(d, &["finalize", "sh"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("in 4 shards"), "{}", stdout(&o));
    assert_same_result(&d.join("one"), &d.join("sh"));
    // The summary says what each shard did.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("sh/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["shards"]["count"], 4);
    assert_eq!(summary["shards"]["records"].as_array().unwrap().len(), 4);
    // The onset lies between speeds 5 and 6, across the edge of shards 0 and 1: no shard
    // saw that boundary, so finalize verifies it (8 of its 12 instances, the limit).
    assert_eq!(summary["shards"]["boundaries_across_shards"], 12);
    assert_eq!(summary["shards"]["edge_verification"]["samples"], 8);
    assert_eq!(summary["shards"]["edge_verification"]["passed"], true);
    // Finalizing again gives the same result.
    let o = wingsweep(d, &["finalize", "sh"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_result(&d.join("one"), &d.join("sh"));
    // The finalized store checks whole; one of its chunks lost, finalizing it again is
    // refused in one line naming the chunk.
    let o = wingsweep(d, &["check-store", "sh"]);
    assert!(o.status.success() && stdout(&o).contains("is whole"), "{}{}", stdout(&o), stderr(&o));
    std::fs::remove_file(d.join("sh/results.zarr/class/c.2.0")).unwrap();
    let o = wingsweep(d, &["finalize", "sh"]);
    assert_one_line_error(&o, &["cannot read", "array class chunk c.2.0", "missing", "--resume"]);
}

#[test]
#[ignore = "needs a GPU adapter: scripts/test.sh runs it where a Vulkan driver exists, and always under WINGSWEEP_REQUIRE_GPU"]
fn four_shards_on_the_gpu_equal_the_gpu_one_process_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("c.toml"), sharded_toml(3.0).replace("backend = \"cpu\"", "backend = \"gpu\"")).unwrap();
    let o = wingsweep(d, &["sweep", "--config", "c.toml", "--out", "one"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for i in 0..SHARDS {
        let o = shard(d, i, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = wingsweep(d, &["finalize", "sh"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_result(&d.join("one"), &d.join("sh"));
}

#[test]
fn a_shard_resumed_after_a_kill_recomputes_only_its_unfinished_chunks() {
    let dir = setup(3.0);
    let d = dir.path();
    for i in 0..SHARDS {
        let o = shard(d, i, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    // What a kill in shard 2's second group leaves: that group's record not yet written,
    // one of its chunk files replaced by garbage as if torn (the store never tears one: it
    // renames whole files into place, so this is worse than a kill), a temporary file.
    let done = d.join("sh/shards/done");
    std::fs::remove_file(done.join("000005-000006.json")).unwrap();
    let chunk = d.join("sh/results.zarr/class/c.5.0");
    assert!(chunk.is_file());
    std::fs::write(&chunk, b"torn").unwrap();
    std::fs::write(d.join("sh/results.zarr/class/c.5.0.wingsweep-tmp-1-0"), b"half").unwrap();
    // finalize refuses, naming the shard and the chunk.
    let o = wingsweep(d, &["finalize", "sh"]);
    assert_one_line_error(&o, &["incomplete", "shard 2 has not finished", "chunks missing: 5", "--resume"]);
    // Resumed: only chunk 5 is computed again.
    let o = shard(d, 2, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("(1 computed, 1 already complete)"), "{}", stdout(&o));
    let r = record(d, 2);
    assert_eq!((r["computed_chunks"].as_u64(), r["skipped_chunks"].as_u64()), (Some(1), Some(1)));
    assert_eq!(r["instances_computed"].as_u64(), Some(18));
    let o = wingsweep(d, &["finalize", "sh"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!d.join("sh/results.zarr/class/c.5.0.wingsweep-tmp-1-0").exists(), "finalize removes temporaries");
    assert_same_result(&d.join("one"), &d.join("sh"));
}

#[test]
fn finalize_names_the_shards_that_have_not_run() {
    let dir = setup(1.0);
    let d = dir.path();
    for i in [0, 2] {
        let o = shard(d, i, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = wingsweep(d, &["finalize", "sh"]);
    assert_one_line_error(&o, &["incomplete: shards 1, 3 have not finished", "4 of 8 chunks missing: 2-3, 6-7"]);
    assert!(!d.join("sh/summary.json").exists());
    let o = wingsweep(d, &["finalize", "one"]);
    assert_one_line_error(&o, &["is not a sharded sweep's folder"]);
}

#[test]
fn a_second_copy_of_a_shard_another_config_or_shard_count_is_refused_in_one_line() {
    let dir = setup(1.0);
    let d = dir.path();
    let o = shard(d, 0, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Another config into the same folder: the line names the key that differs.
    let other = sharded_toml(1.0).replace("speed_count = 24", "speed_count = 30");
    std::fs::write(d.join("other.toml"), other).unwrap();
    let o = wingsweep(d, &["sweep", "--config", "other.toml", "--shard", "1/4", "--out", "sh"]);
    assert_one_line_error(&o, &["made by another config", "`sweep.speed_count` is 24 there and 30 here"]);
    let o = wingsweep(d, &["sweep", "--config", "c.toml", "--shard", "1/3", "--out", "sh"]);
    assert_one_line_error(&o, &["split into 4 shards, not 3"]);
    // While a process holds shard 1's lock, a second copy stops before writing anything.
    let lock = std::fs::File::create(d.join("sh/shards/1.lock")).unwrap();
    lock.lock().unwrap();
    let o = shard(d, 1, &[]);
    assert_one_line_error(&o, &["shard 1 is already running"]);
    assert!(!d.join("sh/shards/1.json").exists());
    let o = wingsweep(d, &["finalize", "sh"]);
    assert_one_line_error(&o, &["shard 1 is still running"]);
    drop(lock);
    // A folder that holds other things is not taken for a sharded sweep's.
    let o = wingsweep(d, &["sweep", "--config", "c.toml", "--shard", "0/4", "--out", "one"]);
    assert_one_line_error(&o, &["is not a sharded sweep's folder"]);
    assert!(!d.join("one/shards").exists(), "nothing is made in a folder that is refused");
    for (args, needle) in [
        (&["--shard", "4/4"][..], "shards count from 0 to 3"),
        (&["--shard", "two/4"][..], "no whole number before the /"),
        (&["--shard", "auto"][..], "SLURM_ARRAY_TASK_ID"),
        (&["--shard", "0/4", "--shard-count", "4"][..], "--shard auto only"),
    ] {
        let mut a = vec!["sweep", "--config", "c.toml", "--out", "x"];
        a.extend_from_slice(args);
        let o = command(d, &a).env_remove("SLURM_ARRAY_TASK_ID").env_remove("JOB_COMPLETION_INDEX").output().unwrap();
        assert_one_line_error(&o, &[needle]);
    }
    let o = wingsweep(d, &["sweep", "--config", "c.toml", "--resume"]);
    assert_eq!(o.status.code(), Some(2), "--resume without --shard is a usage error: {}", stderr(&o));
}

#[test]
fn shard_auto_follows_the_scheduler_environment() {
    let dir = setup(1.0);
    let d = dir.path();
    for i in 0..SHARDS {
        let o = command(d, &["sweep", "--config", "c.toml", "--shard", "auto", "--shard-count", "4", "--out", "sh"])
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env("JOB_COMPLETION_INDEX", i.to_string())
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stdout(&o).contains(&format!("shard {i} of 4")), "{}", stdout(&o));
    }
    let o = wingsweep(d, &["finalize", "sh"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_result(&d.join("one"), &d.join("sh"));
}

#[test]
fn slurm_writes_the_array_and_finalize_jobs_and_refuses_bad_counts_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("c.toml"), sharded_toml(1.0)).unwrap();
    let args = |extra: &[&'static str]| {
        let mut a = vec!["slurm", "--config", "c.toml", "--out", "sh", "--gpus-per-task", "1"];
        a.extend_from_slice(extra);
        a
    };
    let o = wingsweep(
        d,
        &args(&["--shards", "4", "--max-running", "2", "--time", "0:30:00", "--partition", "gpu", "--backend", "cpu"]),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let array = std::fs::read_to_string(d.join("sh/shards/array.sbatch")).unwrap();
    for line in [
        "#SBATCH --array=0-3%2",
        "#SBATCH --requeue",
        "#SBATCH --gpus-per-task=1",
        "#SBATCH --time=0:30:00",
        "#SBATCH --partition=gpu",
        "--shard auto --resume",
        " --backend cpu",
    ] {
        assert!(array.contains(line), "{line} missing from {array}");
    }
    let finalize = std::fs::read_to_string(d.join("sh/shards/finalize.sbatch")).unwrap();
    assert!(finalize.contains(" finalize '"), "{finalize}");
    // The folder is made at submission: a shard of it runs as a task would.
    let o = command(d, &["sweep", "--config", "c.toml", "--shard", "auto", "--out", "sh"])
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "4")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("shard 1 of 4"), "{}", stdout(&o));
    for (extra, needle) in [
        (&["--shards", "0"][..], "at least one shard"),
        (&["--shards", "9"][..], "the sweep has 8 chunks"),
        (&["--shards", "4", "--max-running", "0"][..], "at least one task"),
        (&["--shards", "3"][..], "split into 4 shards, not 3"),
    ] {
        assert_one_line_error(&wingsweep(d, &args(extra)), &[needle]);
    }
}
