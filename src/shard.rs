//! A sweep split into shards that run apart (Slurm array tasks, Kubernetes indexed jobs)
//! and write into one shared folder, then merged by `finalize`.
//!
//! The folder of a sharded sweep:
//! - `results.zarr`: the store, made by the first shard to start (under `shards/create.lock`).
//!   Every write to it is a temporary file renamed into place (`crate::store::atomic`).
//! - `shards/work.json`: what the folder is for (`WorkRecord`): the resolved config and its
//!   SHA-256, the shard count, the chunk count. A shard of another config, or another count,
//!   is refused in one line naming the difference.
//! - `shards/done/F-E.json`: one per group of chunks `F..E` written (`GroupRecord`): it is
//!   renamed into place after every chunk of the group is, so it marks them complete, and
//!   holds what the group adds to the sweep besides its chunks: its density counts, its
//!   traced instances, its settling report and its engine time.
//! - `shards/I.json`: shard I's own record (`ShardRecord`), written when it ends: its
//!   device, time, chunks computed and skipped, and its verification sample.
//! - `shards/I.lock`: locked (`flock`) while shard I runs, so a second copy of the same
//!   shard stops at once instead of writing beside it.
//!
//! Shard I of N takes the chunks `I * C / N .. (I + 1) * C / N` of the store's C chunks:
//! no two shards share a chunk, and together they take every chunk.

use std::fs::File;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::analysis::Class;
use crate::engine::{EnsembleTiming, TraceSample};
use crate::error::{Error, Result};
use crate::output::io_error as io;
use crate::store;
use crate::sweep::groups::{Group, Totals};
use crate::sweep::{cells::Cells, settle::SettleReport, SweepPlan};

/// The folder of shard records inside a sharded sweep's folder.
pub const SHARDS_DIR: &str = "shards";
const WORK_RECORD: &str = "work.json";
const DONE_DIR: &str = "done";
/// `WorkRecord`'s own layout.
const WORK_LAYOUT: u32 = 1;

/// One shard of a sweep: `index` of `count` (from 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// `I/N`, with `I` from 0 to `N - 1`.
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |why: &str| Error::invalid("--shard", format!("`{text}` {why}; give I/N (e.g. 0/4) or auto"));
        let (i, n) = text.split_once('/').ok_or_else(|| bad("is not I/N"))?;
        let index: usize = i.trim().parse().map_err(|_| bad("has no whole number before the /"))?;
        let count: usize = n.trim().parse().map_err(|_| bad("has no whole number after the /"))?;
        Shard::new(index, count).map_err(|e| bad(&e))
    }

    fn new(index: usize, count: usize) -> std::result::Result<Self, String> {
        if count == 0 {
            return Err("has no shards (N = 0)".into());
        }
        if index >= count {
            return Err(format!("asks for shard {index}, but shards count from 0 to {}", count - 1));
        }
        Ok(Shard { index, count })
    }

    /// `--shard auto`: Slurm's array task (`SLURM_ARRAY_TASK_ID` of
    /// `SLURM_ARRAY_TASK_COUNT`, counted from `SLURM_ARRAY_TASK_MIN`), or a Kubernetes
    /// indexed job's `JOB_COMPLETION_INDEX` of `count` (`--shard-count`).
    pub fn from_environment(count: Option<usize>, var: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let number = |name: &str| -> Result<Option<usize>> {
            var(name)
                .map(|v| {
                    v.trim()
                        .parse()
                        .map_err(|_| Error::invalid("--shard auto", format!("{name}={v} is not a whole number")))
                })
                .transpose()
        };
        let fail = |why: String| Error::invalid("--shard auto", why);
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let tasks = number("SLURM_ARRAY_TASK_COUNT")?
                .ok_or_else(|| fail("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not".into()))?;
            let first = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let n = count.unwrap_or(tasks);
            if n != tasks {
                return Err(fail(format!("--shard-count {n} differs from SLURM_ARRAY_TASK_COUNT={tasks}")));
            }
            return Shard::new(id.saturating_sub(first), n)
                .map_err(|e| fail(format!("SLURM_ARRAY_TASK_ID={id} (from {first}) of {n} {e}")));
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let n = count.ok_or_else(|| {
                fail("JOB_COMPLETION_INDEX is set: give the job's completions as --shard-count".into())
            })?;
            return Shard::new(index, n).map_err(|e| fail(format!("JOB_COMPLETION_INDEX={index} of {n} {e}")));
        }
        Err(fail(
            "found neither SLURM_ARRAY_TASK_ID (a Slurm array task) nor JOB_COMPLETION_INDEX (a Kubernetes indexed job); give --shard I/N".into(),
        ))
    }

    /// The chunks (indices into `SweepPlan::chunks`) this shard computes, of `chunks`.
    pub fn chunk_range(&self, chunks: usize) -> Range<usize> {
        self.index * chunks / self.count..(self.index + 1) * chunks / self.count
    }
}

/// What a sharded sweep's folder is for (`shards/work.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkRecord {
    pub tool: String,
    pub layout: u32,
    pub version: String,
    /// The config as the first shard was given it (`ConfigSource::describe`).
    pub config_source: String,
    /// The resolved config as TOML, and its SHA-256 (hex).
    pub config_toml: String,
    pub config_sha256: String,
    pub shards: usize,
    pub chunks: usize,
    pub instances: usize,
}

impl WorkRecord {
    pub fn of(config_toml: String, source: &str, plan: &SweepPlan, shards: usize) -> Self {
        WorkRecord {
            tool: "wingsweep".into(),
            layout: WORK_LAYOUT,
            version: env!("CARGO_PKG_VERSION").into(),
            config_source: source.into(),
            config_sha256: sha256_hex(config_toml.as_bytes()),
            config_toml,
            shards,
            chunks: plan.chunks().len(),
            instances: plan.instance_count(),
        }
    }
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// The first keys (dotted) where two TOML documents differ, with both values.
pub fn config_difference(there: &str, here: &str) -> String {
    let parse = |t: &str| t.parse::<toml::Table>().map(toml::Value::Table).unwrap_or(toml::Value::String(t.into()));
    let mut out = Vec::new();
    differ("", &parse(there), &parse(here), &mut out);
    match out.len() {
        0 => "the same keys, written differently".into(),
        1..=3 => out.join("; "),
        n => format!("{} and {} more keys", out[..3].join("; "), n - 3),
    }
}

fn differ(key: &str, a: &toml::Value, b: &toml::Value, out: &mut Vec<String>) {
    let join = |k: &str| if key.is_empty() { k.to_string() } else { format!("{key}.{k}") };
    match (a, b) {
        (toml::Value::Table(x), toml::Value::Table(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => differ(&join(k), p, q, out),
                    (Some(p), None) => out.push(format!("`{}` is {p} there and absent here", join(k))),
                    (None, Some(q)) => out.push(format!("`{}` is absent there and {q} here", join(k))),
                    (None, None) => {}
                }
            }
        }
        _ if a != b => out.push(format!("`{key}` is {a} there and {b} here")),
        _ => {}
    }
}

/// What one group of whole chunks added, besides its chunks (`shards/done/F-E.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupRecord {
    /// The chunks `first..end` of `SweepPlan::chunks`.
    pub first: usize,
    pub end: usize,
    pub shard: usize,
    /// Density rows of the plan with their bins' counts.
    pub density: Vec<(u32, Vec<u32>)>,
    /// Traced instances: (slot of `record_traces`, times in s, states as f32 bits).
    pub traces: Vec<(usize, Vec<f64>, Vec<[u32; 6]>)>,
    pub settle: Option<SettleReport>,
    pub timing: EnsembleTiming,
}

impl GroupRecord {
    pub fn new(chunks: Range<usize>, shard: usize) -> Self {
        GroupRecord { first: chunks.start, end: chunks.end, shard, ..Default::default() }
    }

    /// The record of group `g`, of the chunks `chunks` (of `SweepPlan::chunks`), by `shard`.
    pub fn of(g: &Group, chunks: Range<usize>, shard: usize) -> Self {
        let mut r = GroupRecord::new(chunks, shard);
        if let Some(d) = &g.density {
            let bins = d.len() / g.density_rows.len().max(1);
            r.density = g.density_rows.iter().zip(d.chunks(bins.max(1))).map(|(&row, c)| (row, c.to_vec())).collect();
        }
        r.set_traces(&g.traces);
        (r.settle, r.timing) = (g.settle.clone(), g.timing);
        r
    }

    /// Keeps the traces of the slots that have samples.
    pub fn set_traces(&mut self, traces: &[Vec<TraceSample>]) {
        self.traces = traces
            .iter()
            .enumerate()
            .filter(|(_, t)| !t.is_empty())
            .map(|(slot, t)| (slot, t.iter().map(|s| s.0).collect(), t.iter().map(|s| s.1.map(f32::to_bits)).collect()))
            .collect();
    }

    /// The traces back in the engine's form, by slot.
    pub fn traces(&self) -> impl Iterator<Item = (usize, Vec<TraceSample>)> + '_ {
        self.traces
            .iter()
            .map(|(slot, t, x)| (*slot, t.iter().zip(x).map(|(&t, x)| (t, x.map(f32::from_bits))).collect()))
    }
}

/// Shard I's record (`shards/I.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShardRecord {
    pub shard: Shard,
    /// Its chunks `first..end`, and how many of them this run computed and found complete.
    pub first_chunk: usize,
    pub end_chunk: usize,
    pub computed_chunks: usize,
    pub skipped_chunks: usize,
    pub instances_computed: usize,
    pub backend: crate::sweep::BackendUsed,
    pub device: String,
    pub host: String,
    pub wall_time_s: f64,
    pub engine: EnsembleTiming,
    pub store_write_time_s: f64,
    /// The verification of its own sample (`verify::select_among`), on its own device.
    pub verification: serde_json::Value,
}

/// A sharded sweep's folder (module docs).
#[derive(Debug)]
pub struct WorkFolder {
    pub dir: PathBuf,
    pub record: WorkRecord,
}

impl WorkFolder {
    fn shards_dir(dir: &Path) -> PathBuf {
        dir.join(SHARDS_DIR)
    }

    pub fn store_dir(&self) -> PathBuf {
        self.dir.join(store::STORE_NAME)
    }

    fn error(&self, reason: impl Into<String>) -> Error {
        Error::Shards { dir: self.dir.clone(), reason: reason.into() }
    }

    /// Opens the folder at `dir` for `record`'s sweep, making it (and, by `make_store`, its
    /// store) when it is new or empty. The first shard makes it; the others wait on the
    /// creation lock and then check that it is theirs.
    pub fn open_or_create(
        dir: &Path,
        record: &WorkRecord,
        make_store: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<Self> {
        let shown = |reason: String| Error::Shards { dir: dir.to_path_buf(), reason };
        if dir.is_file() {
            return Err(shown("is a file, not a folder".into()));
        }
        let shards = Self::shards_dir(dir);
        // Refused before anything is made in it, unless a shard is making it now (then
        // it is checked again under the lock).
        if !shards.exists() {
            Self::check_empty(dir)?;
        }
        std::fs::create_dir_all(&shards).map_err(io("cannot create folder", &shards))?;
        let lock_path = shards.join("create.lock");
        let lock = File::create(&lock_path).map_err(io("cannot create", &lock_path))?;
        lock.lock().map_err(io("cannot lock", &lock_path))?;
        let dir = dir.canonicalize().map_err(io("cannot resolve folder", dir))?;
        let work_path = shards.join(WORK_RECORD);
        if !work_path.is_file() {
            Self::check_empty(&dir)?;
            make_store(&dir.join(store::STORE_NAME))?;
            write_json(&work_path, record)?;
        }
        let folder = WorkFolder { dir, record: read_json(&work_path)? };
        folder.check(record)?;
        std::fs::create_dir_all(folder.done_dir()).map_err(io("cannot create folder", &folder.done_dir()))?;
        Ok(folder)
    }

    /// A folder that is not a sharded sweep's may be made one only when it is missing or
    /// empty (or holds only an empty start of `shards/`).
    fn check_empty(dir: &Path) -> Result<()> {
        let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
        let mut foreign: Vec<String> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != SHARDS_DIR)
            .collect();
        if foreign.is_empty() {
            return Ok(());
        }
        foreign.sort();
        let shown =
            if foreign.len() > 3 { format!("{} and more", foreign[..3].join(", ")) } else { foreign.join(", ") };
        Err(Error::Shards {
            dir: dir.to_path_buf(),
            reason: format!(
                "holds {shown} and is not a sharded sweep's folder (no {SHARDS_DIR}/{WORK_RECORD}); give a new or empty folder"
            ),
        })
    }

    /// Opens an existing folder (for `finalize`).
    pub fn open(dir: &Path) -> Result<Self> {
        let work_path = Self::shards_dir(dir).join(WORK_RECORD);
        if !work_path.is_file() {
            return Err(Error::Shards {
                dir: dir.to_path_buf(),
                reason: format!("is not a sharded sweep's folder (no {SHARDS_DIR}/{WORK_RECORD})"),
            });
        }
        let dir = dir.canonicalize().map_err(io("cannot resolve folder", dir))?;
        Ok(WorkFolder { record: read_json(&work_path)?, dir })
    }

    /// Refuses a shard of another config or shard count.
    fn check(&self, mine: &WorkRecord) -> Result<()> {
        let there = &self.record;
        if there.config_sha256 != mine.config_sha256 {
            return Err(self.error(format!(
                "was made by another config ({}, SHA-256 {}): {}; give the same config, or a new folder",
                there.config_source,
                &there.config_sha256[..12],
                config_difference(&there.config_toml, &mine.config_toml)
            )));
        }
        if there.shards != mine.shards {
            return Err(self.error(format!(
                "is split into {} shards, not {}; give --shard I/{}",
                there.shards, mine.shards, there.shards
            )));
        }
        if (there.chunks, there.instances, there.layout) != (mine.chunks, mine.instances, mine.layout) {
            return Err(self.error(format!(
                "holds {} chunks of {} instances (layout {}), this build makes {} of {} (layout {}): made by another wingsweep version ({})",
                there.chunks, there.instances, there.layout, mine.chunks, mine.instances, mine.layout, there.version
            )));
        }
        Ok(())
    }

    fn done_dir(&self) -> PathBuf {
        Self::shards_dir(&self.dir).join(DONE_DIR)
    }

    pub fn shard_record_path(&self, shard: usize) -> PathBuf {
        Self::shards_dir(&self.dir).join(format!("{shard}.json"))
    }

    /// Locks shard `shard` for this process, or says that another process runs it.
    pub fn lock_shard(&self, shard: usize) -> Result<File> {
        let path = Self::shards_dir(&self.dir).join(format!("{shard}.lock"));
        let file = File::create(&path).map_err(io("cannot create", &path))?;
        match file.try_lock() {
            Ok(()) => Ok(file),
            Err(std::fs::TryLockError::WouldBlock) => Err(self.error(format!(
                "shard {shard} is already running in another process (it holds {}); two copies of one shard would write the same chunks",
                path.display()
            ))),
            Err(std::fs::TryLockError::Error(e)) => Err(io("cannot lock", &path)(e)),
        }
    }

    /// The shards whose lock a live process holds.
    pub fn running_shards(&self) -> Result<Vec<usize>> {
        let mut out = Vec::new();
        for shard in 0..self.record.shards {
            let path = Self::shards_dir(&self.dir).join(format!("{shard}.lock"));
            let Ok(file) = File::open(&path) else { continue };
            if matches!(file.try_lock(), Err(std::fs::TryLockError::WouldBlock)) {
                out.push(shard);
            }
        }
        Ok(out)
    }

    /// Marks the group's chunks complete, with what it adds (after its chunks are written).
    pub fn write_group_record(&self, record: &GroupRecord) -> Result<()> {
        let _hold = crate::output::hold_staging();
        let path = self.done_dir().join(format!("{:06}-{:06}.json", record.first, record.end));
        // Compact: a group's density rows are most of it.
        let bytes =
            serde_json::to_vec(record).map_err(|e| Error::Output { path: path.clone(), reason: e.to_string() })?;
        crate::output::write_file_atomically(&path, &bytes)
    }

    /// Deletes the group records that cover any of `chunks` (a shard about to compute them
    /// again, perhaps in groups of another size): so each chunk keeps one record.
    pub fn forget_records(&self, chunks: &[usize]) -> Result<()> {
        for r in self.done_ranges()? {
            if chunks.iter().any(|c| r.contains(c)) {
                let path = self.done_dir().join(format!("{:06}-{:06}.json", r.start, r.end));
                std::fs::remove_file(&path).map_err(io("cannot delete", &path))?;
            }
        }
        Ok(())
    }

    /// The group records' chunk ranges, sorted (from their names).
    pub fn done_ranges(&self) -> Result<Vec<Range<usize>>> {
        let dir = self.done_dir();
        let mut out = Vec::new();
        let entries = match std::fs::read_dir(&dir) {
            Ok(e) => e,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
            Err(e) => return Err(io("cannot read folder", &dir)(e)),
        };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some((f, e)) = name.strip_suffix(".json").and_then(|n| n.split_once('-')) else { continue };
            if let (Ok(f), Ok(e)) = (f.parse::<usize>(), e.parse::<usize>()) {
                out.push(f..e);
            }
        }
        out.sort_by_key(|r| (r.start, r.end));
        Ok(out)
    }

    /// Which of the sweep's chunks are complete.
    pub fn complete_chunks(&self) -> Result<Vec<bool>> {
        Ok(self.covered(&self.done_ranges()?))
    }

    /// The chunks that `ranges` cover.
    fn covered(&self, ranges: &[Range<usize>]) -> Vec<bool> {
        let mut done = vec![false; self.record.chunks];
        for r in ranges {
            done.iter_mut().take(r.end).skip(r.start).for_each(|d| *d = true);
        }
        done
    }

    /// Every group record, in chunk order, once each chunk is covered exactly once;
    /// else the error names the shards and chunks missing.
    pub fn group_records(&self) -> Result<Vec<GroupRecord>> {
        let ranges = self.done_ranges()?;
        let done = self.covered(&ranges);
        let missing: Vec<usize> = (0..done.len()).filter(|&c| !done[c]).collect();
        if !missing.is_empty() {
            let n = self.record.shards;
            let mut shards: Vec<usize> = missing.iter().map(|&c| self.shard_of_chunk(c, n)).collect();
            shards.dedup();
            return Err(self.error(format!(
                "is incomplete: shard{} {} ha{} not finished ({} of {} chunks missing: {}); run {} again with --resume",
                if shards.len() == 1 { "" } else { "s" },
                list(&shards),
                if shards.len() == 1 { "s" } else { "ve" },
                missing.len(),
                done.len(),
                list(&missing),
                if shards.len() == 1 { "it" } else { "them" },
            )));
        }
        let mut next = 0;
        let mut out = Vec::new();
        for r in ranges {
            if r.start != next {
                return Err(self.error(format!(
                    "has two records for chunk {} ({DONE_DIR}/{:06}-{:06}.json overlaps); run the shards again without --resume",
                    r.start, r.start, r.end
                )));
            }
            next = r.end;
            out.push(read_json(&self.done_dir().join(format!("{:06}-{:06}.json", r.start, r.end)))?);
        }
        Ok(out)
    }

    /// The shard whose range holds chunk `c` of `n` shards.
    fn shard_of_chunk(&self, c: usize, n: usize) -> usize {
        (0..n).find(|&i| (Shard { index: i, count: n }).chunk_range(self.record.chunks).contains(&c)).unwrap_or(0)
    }

    /// Every shard's record; the error names the shards without one.
    pub fn shard_records(&self) -> Result<Vec<ShardRecord>> {
        let missing: Vec<usize> = (0..self.record.shards).filter(|&i| !self.shard_record_path(i).is_file()).collect();
        if !missing.is_empty() {
            return Err(self.error(format!(
                "is incomplete: shard{} {} wrote no record ({SHARDS_DIR}/I.json); run {} again with --resume",
                if missing.len() == 1 { "" } else { "s" },
                list(&missing),
                if missing.len() == 1 { "it" } else { "them" },
            )));
        }
        (0..self.record.shards).map(|i| read_json(&self.shard_record_path(i))).collect()
    }
}

/// A sharded sweep's totals, put back together from the store (`classes`, `cells`) and
/// its groups' records (in chunk order, as one process merges its groups).
pub fn totals(plan: &SweepPlan, classes: Vec<Class>, cells: Cells, records: &[GroupRecord]) -> Totals {
    let mut t = Totals::from_store(plan, classes, cells);
    for r in records {
        let rows: Vec<u32> = r.density.iter().map(|d| d.0).collect();
        let counts: Vec<u32> = r.density.iter().flat_map(|d| d.1.iter().copied()).collect();
        t.add_density(&rows, Some(&counts));
        let mut traces = Vec::new();
        for (slot, samples) in r.traces() {
            traces.resize(traces.len().max(slot + 1), Vec::new());
            traces[slot] = samples;
        }
        t.add_traces(traces);
        t.add_settle(r.settle.clone());
        t.add_timing(&r.timing);
    }
    t
}

/// `0, 2-5, 9`.
pub fn list(values: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut k = 0;
    while k < values.len() {
        let mut e = k;
        while e + 1 < values.len() && values[e + 1] == values[e] + 1 {
            e += 1;
        }
        out.push(if e > k { format!("{}-{}", values[k], values[e]) } else { values[k].to_string() });
        k = e + 1;
    }
    out.join(", ")
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let bytes = serde_json::to_vec_pretty(value)
        .map_err(|e| Error::Output { path: path.to_path_buf(), reason: e.to_string() })?;
    crate::output::write_file_atomically(path, &bytes)
}

pub fn write_shard_record(path: &Path, record: &ShardRecord) -> Result<()> {
    write_json(path, record)
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(io("cannot read", path))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::Input { path: path.to_path_buf(), reason: format!("unreadable record: {e}") })
}

/// The chunks of `range` (indices into `SweepPlan::chunks`) to compute: all, or with `resume`
/// the incomplete ones.
pub fn chunks_to_run(range: Range<usize>, complete: &[bool], resume: bool) -> Vec<usize> {
    range.filter(|&c| !(resume && complete[c])).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_the_chunks_into_disjoint_runs_that_cover_them() {
        for chunks in [0usize, 1, 3, 4, 7, 100] {
            for count in 1..=9 {
                let mut next = 0;
                for index in 0..count {
                    let r = Shard { index, count }.chunk_range(chunks);
                    assert_eq!(r.start, next, "{chunks} chunks, shard {index}/{count}");
                    assert!(r.len() <= chunks.div_ceil(count));
                    next = r.end;
                }
                assert_eq!(next, chunks);
            }
        }
    }

    #[test]
    fn a_shard_is_parsed_from_its_argument_or_the_scheduler() {
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
        for bad in ["4/4", "1/0", "x/2", "3", "-1/2"] {
            let e = Shard::parse(bad).unwrap_err().to_string();
            assert!(e.starts_with("invalid `--shard`"), "{bad}: {e}");
        }
        let env = |pairs: &'static [(&str, &str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        };
        let slurm = env(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "4")]);
        assert_eq!(Shard::from_environment(None, slurm).unwrap(), Shard { index: 3, count: 4 });
        let offset =
            env(&[("SLURM_ARRAY_TASK_ID", "11"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_MIN", "10")]);
        assert_eq!(Shard::from_environment(None, offset).unwrap(), Shard { index: 1, count: 4 });
        let k8s = env(&[("JOB_COMPLETION_INDEX", "5")]);
        assert_eq!(Shard::from_environment(Some(8), k8s).unwrap(), Shard { index: 5, count: 8 });
        let e = Shard::from_environment(None, k8s).unwrap_err().to_string();
        assert!(e.contains("--shard-count"), "{e}");
        let e = Shard::from_environment(None, env(&[])).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID") && e.contains("JOB_COMPLETION_INDEX"), "{e}");
    }

    #[test]
    fn a_config_difference_names_the_keys() {
        let a = "[sweep]\nspeed_count = 40\nbeta0_count = 3\n[hinge]\nlaw = \"cubic\"\n";
        let b = "[sweep]\nspeed_count = 60\nbeta0_count = 3\n[hinge]\nlaw = \"cubic\"\n";
        assert_eq!(config_difference(a, b), "`sweep.speed_count` is 40 there and 60 here");
        let c = "[sweep]\nspeed_count = 40\n[hinge]\nlaw = \"cubic\"\n";
        assert_eq!(config_difference(a, c), "`sweep.beta0_count` is 3 there and absent here");
    }

    /// A folder's records: chunks covered once each, gaps named, records forgotten when
    /// their chunks are computed again.
    #[test]
    fn group_records_mark_chunks_complete_and_are_forgotten_when_recomputed() {
        let dir = tempfile::tempdir().unwrap();
        let record = WorkRecord {
            tool: "wingsweep".into(),
            layout: WORK_LAYOUT,
            version: "test".into(),
            config_source: "test".into(),
            config_toml: "a = 1\n".into(),
            config_sha256: sha256_hex(b"a = 1\n"),
            shards: 2,
            chunks: 6,
            instances: 60,
        };
        let folder = WorkFolder::open_or_create(&dir.path().join("w"), &record, |_| Ok(())).unwrap();
        for (f, e, shard) in [(0, 2, 0), (2, 3, 0), (3, 6, 1)] {
            folder.write_group_record(&GroupRecord::new(f..e, shard)).unwrap();
        }
        assert_eq!(folder.complete_chunks().unwrap(), vec![true; 6]);
        assert_eq!(folder.group_records().unwrap().len(), 3);
        // Shard 1 computes chunk 4 again (in groups of another size): its old record goes.
        folder.forget_records(&[4]).unwrap();
        assert_eq!(folder.complete_chunks().unwrap(), vec![true, true, true, false, false, false]);
        let e = folder.group_records().unwrap_err().to_string();
        assert!(e.contains("shard 1 has not finished (3 of 6 chunks missing: 3-5)"), "{e}");
        folder.write_group_record(&GroupRecord::new(3..4, 1)).unwrap();
        folder.write_group_record(&GroupRecord::new(4..6, 1)).unwrap();
        assert_eq!(
            folder.group_records().unwrap().iter().map(|r| (r.first, r.end)).collect::<Vec<_>>(),
            vec![(0, 2), (2, 3), (3, 4), (4, 6)]
        );
        // Another config into the same folder is refused, naming the key.
        let other = WorkRecord { config_toml: "a = 2\n".into(), config_sha256: sha256_hex(b"a = 2\n"), ..record };
        let e = WorkFolder::open_or_create(&folder.dir, &other, |_| Ok(())).unwrap_err().to_string();
        assert!(e.contains("`a` is 1 there and 2 here"), "{e}");
    }

    #[test]
    fn ranges_are_listed_compactly() {
        assert_eq!(list(&[0, 2, 3, 4, 5, 9]), "0, 2-5, 9");
        assert_eq!(list(&[7]), "7");
    }
}
