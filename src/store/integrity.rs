//! What makes a store trustworthy after it travels: every chunk checksummed (the arrays'
//! codec chains end in Zarr v3's `crc32c`), every chunk written (fill-valued ones too), and
//! a manifest of what must be there, written into the root group's attributes as the last
//! step of the store's commit.
//!
//! The manifest (`wingsweep_manifest`) holds, for every array, its chunk count, the SHA-256
//! of its sorted chunk keys and the SHA-256 of its `zarr.json`. A store without one is
//! incomplete. Readers check it (`verify`) before they read, and read chunks through
//! `chunk` and `whole`, which refuse a missing chunk (Zarr would read it as fill values)
//! and name the array, the chunk key and the instances it holds when one fails its
//! checksum. `check` reads every chunk as well: `wingsweep check-store`.

use std::path::{Path, PathBuf};

use serde_json::{json, Map, Value};
use sha2::{Digest, Sha256};
use zarrs::array::{Array, ElementOwned};

use crate::error::{Error, Result};

/// The filesystem store the project writes (`atomic`).
type Store = super::atomic::AtomicStore;

/// The root attribute that holds the manifest.
pub const MANIFEST_KEY: &str = "wingsweep_manifest";

/// What to do about a damaged chunk, in the error line.
const REMEDY: &str = "rerun the shard that holds it with --resume, or recompute the sweep";

/// A read failure of the store at `dir`.
pub fn read_error(dir: &Path, reason: impl std::fmt::Display) -> Error {
    Error::Input { path: dir.to_path_buf(), reason: reason.to_string() }
}

/// One thing wrong with a store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// The array (or "/" for the root group).
    pub array: String,
    /// The chunk key, where one chunk is at fault.
    pub chunk: Option<String>,
    /// The instances the chunk holds, as index ranges of its dimensions.
    pub region: Option<String>,
    pub problem: String,
}

impl Damage {
    /// Damage of array `array` as a whole (or of the root group, "/").
    fn of_array(array: &str, problem: impl Into<String>) -> Self {
        Damage { array: array.to_string(), chunk: None, region: None, problem: problem.into() }
    }
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.array == "/" {
            return write!(f, "{}", self.problem);
        }
        write!(f, "array {}", self.array)?;
        if let Some(c) = &self.chunk {
            write!(f, " chunk {c}")?;
        }
        if let Some(r) = &self.region {
            write!(f, " (instances {r})")?;
        }
        write!(f, ": {}", self.problem)
    }
}

/// The damage as the one error line a reader gives: the first problem, how many there are,
/// and what to do.
pub fn damage_error(dir: &Path, damage: &[Damage]) -> Error {
    let more = match damage.len() {
        0 | 1 => String::new(),
        n => format!(" (and {} more problems; `wingsweep check-store` lists them)", n - 1),
    };
    let first = damage.first().map_or_else(|| "damaged".to_string(), Damage::to_string);
    let remedy = match damage.first() {
        Some(d) if d.chunk.is_some() => REMEDY,
        Some(d) if d.array == "/" => {
            "if it is a sharded sweep's, run `wingsweep finalize` on its folder; else recompute it"
        }
        _ => "restore the store from where it came from, or recompute the sweep",
    };
    read_error(dir, format!("{first}{more}: {remedy}"))
}

/// The arrays of the store at `dir` (folders with a `zarr.json` of an array), sorted.
fn arrays_on_disk(dir: &Path) -> Result<Vec<String>> {
    let entries = std::fs::read_dir(dir).map_err(|e| read_error(dir, e))?;
    let mut names = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| read_error(dir, e))?;
        let meta = entry.path().join("zarr.json");
        if meta.is_file() {
            let text = std::fs::read(&meta).map_err(|e| read_error(&meta, e))?;
            let v: Value = serde_json::from_slice(&text).unwrap_or(Value::Null);
            if v["node_type"] == "array" {
                names.push(entry.file_name().to_string_lossy().into_owned());
            }
        }
    }
    names.sort();
    Ok(names)
}

/// The chunk keys present in array `name`'s folder (`c.0.1`), sorted.
fn chunk_keys_on_disk(dir: &Path, name: &str) -> Result<Vec<String>> {
    let folder = dir.join(name);
    let entries = std::fs::read_dir(&folder).map_err(|e| read_error(&folder, e))?;
    let mut keys = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| read_error(&folder, e))?;
        let file = entry.file_name().to_string_lossy().into_owned();
        let temporary = file.contains(super::atomic::TEMPORARY_MARK);
        if (file == "c" || file.starts_with("c.")) && !temporary {
            keys.push(file);
        }
    }
    keys.sort();
    Ok(keys)
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// One array's manifest entry, from what is on disk now.
fn entry_on_disk(dir: &Path, name: &str) -> Result<Value> {
    let keys = chunk_keys_on_disk(dir, name)?;
    let meta_path = dir.join(name).join("zarr.json");
    let meta = std::fs::read(&meta_path).map_err(|e| read_error(&meta_path, e))?;
    Ok(json!({
        "chunks": keys.len(),
        "chunk_keys_sha256": sha256_hex(keys.join("\n").as_bytes()),
        "metadata_sha256": sha256_hex(&meta),
    }))
}

/// The manifest of the store at `dir` as it is on disk now: put into the root's
/// attributes by the store's last write (`store::consolidate`).
pub fn manifest(dir: &Path) -> Result<Value> {
    let mut arrays = Map::new();
    for name in arrays_on_disk(dir)? {
        arrays.insert(name.clone(), entry_on_disk(dir, &name)?);
    }
    Ok(json!({"version": 1, "arrays": arrays}))
}

/// The root group's attributes of the store at `dir`.
fn root_attributes(dir: &Path) -> Result<Value> {
    let path = dir.join("zarr.json");
    let text = std::fs::read(&path).map_err(|e| read_error(&path, e))?;
    let root: Value = serde_json::from_slice(&text).map_err(|e| read_error(&path, e))?;
    Ok(root["attributes"].clone())
}

/// The manifest recorded in the root group of the store at `dir`, if any.
fn recorded_manifest(dir: &Path) -> Result<Option<Value>> {
    Ok(root_attributes(dir)?.get(MANIFEST_KEY).cloned())
}

/// What is wrong with the store at `dir` against its manifest (nothing is read but the
/// metadata and the chunk listing): a missing manifest, arrays or chunks missing or added,
/// metadata changed. Empty for a whole store.
pub fn manifest_damage(dir: &Path) -> Result<Vec<Damage>> {
    let root = |problem: &str| Damage::of_array("/", problem);
    let Some(recorded) = recorded_manifest(dir)? else {
        let layout = root_attributes(dir)?["wingsweep_store_layout"].as_u64();
        if layout.is_some_and(|v| v < 3) {
            return Ok(vec![root(
                "the store has no manifest: an earlier wingsweep wrote it (store layout 2 or older, without checksums)",
            )]);
        }
        return Ok(vec![root("the store has no manifest: it is incomplete (its writer did not finish)")]);
    };
    let Some(arrays) = recorded["arrays"].as_object() else {
        return Ok(vec![root("the manifest lists no arrays")]);
    };
    let mut damage = Vec::new();
    let on_disk = arrays_on_disk(dir)?;
    for name in on_disk.iter().filter(|n| !arrays.contains_key(*n)) {
        damage.push(Damage::of_array(name, "not in the manifest"));
    }
    for (name, want) in arrays {
        let damaged = |problem: String| Damage::of_array(name, problem);
        if !on_disk.contains(name) {
            damage.push(damaged("missing (in the manifest, not in the store)".into()));
            continue;
        }
        let got = entry_on_disk(dir, name)?;
        if got["metadata_sha256"] != want["metadata_sha256"] {
            damage.push(damaged("its zarr.json changed since the store was written".into()));
            continue;
        }
        let before = damage.len();
        let store = std::sync::Arc::new(Store::new(dir).map_err(|e| read_error(dir, e))?);
        damage.extend(missing(&open(&store, dir, name)?, dir));
        if damage.len() == before && got != *want {
            damage.push(damaged(format!(
                "its chunks are not the manifest's ({} on disk, {} recorded)",
                got["chunks"], want["chunks"]
            )));
        }
    }
    Ok(damage)
}

/// Whether the store at `dir` has a manifest (a finished store).
pub fn has_manifest(dir: &Path) -> Result<bool> {
    Ok(recorded_manifest(dir)?.is_some())
}

/// Refuses the store at `dir` unless its manifest says it is whole.
pub fn verify(dir: &Path) -> Result<()> {
    let damage = manifest_damage(dir)?;
    if damage.is_empty() {
        Ok(())
    } else {
        Err(damage_error(dir, &damage))
    }
}

/// Opens array `name` of the store at `dir` for reading.
fn open(store: &std::sync::Arc<Store>, dir: &Path, name: &str) -> Result<Array<Store>> {
    Array::open(store.clone(), &format!("/{name}")).map_err(|e| read_error(dir, format!("array {name}: {e}")))
}

/// Every chunk index of `array`'s chunk grid.
fn chunk_indices(array: &Array<Store>) -> Vec<Vec<u64>> {
    let grid = array.chunk_grid_shape().to_vec();
    let total: u64 = grid.iter().product();
    (0..total)
        .map(|mut k| {
            let mut index = vec![0; grid.len()];
            for (d, n) in grid.iter().enumerate().rev() {
                index[d] = k % n;
                k /= n;
            }
            index
        })
        .collect()
}

/// The chunk's key within its array's folder (`c.3.0`).
fn chunk_name(array: &Array<Store>, index: &[u64]) -> String {
    let key = array.chunk_key(index);
    key.as_str().rsplit('/').next().unwrap_or(key.as_str()).to_string()
}

/// The instances chunk `index` of `array` holds: each dimension's index range, by name.
fn region(array: &Array<Store>, index: &[u64]) -> String {
    let names = array.dimension_names().clone().unwrap_or_default();
    match array.chunk_subset(index) {
        Ok(subset) => subset
            .start()
            .iter()
            .zip(subset.shape())
            .enumerate()
            .map(|(d, (s, n))| {
                let name = names.get(d).cloned().flatten().unwrap_or_else(|| format!("dim{d}"));
                format!("{name} {s}..{}", s + n)
            })
            .collect::<Vec<_>>()
            .join(", "),
        Err(_) => format!("{index:?}"),
    }
}

fn chunk_damage(array: &Array<Store>, index: &[u64], problem: String) -> Damage {
    Damage { array: name_of(array), chunk: Some(chunk_name(array, index)), region: Some(region(array, index)), problem }
}

/// Whether chunk `index` of `array` has its file in the store at `dir`.
fn present(array: &Array<Store>, dir: &Path, index: &[u64]) -> bool {
    dir.join(array.chunk_key(index).as_str()).is_file()
}

/// The chunks of `array` whose files are missing from the store at `dir`.
fn missing(array: &Array<Store>, dir: &Path) -> Vec<Damage> {
    chunk_indices(array)
        .into_iter()
        .filter(|index| !present(array, dir, index))
        .map(|index| chunk_damage(array, &index, "missing".into()))
        .collect()
}

/// The name of `array` (its path without the leading slash).
fn name_of(array: &Array<Store>) -> String {
    array.path().as_str().trim_start_matches('/').to_string()
}

/// Chunk `index` of `array` in the store at `dir`, read and checked: a missing chunk (which
/// Zarr would read as fill values) or one that fails its checksum or its decoding is an
/// error naming the array, the chunk and the instances it holds.
pub fn chunk<T: ElementOwned>(array: &Array<Store>, dir: &Path, index: &[u64]) -> Result<Vec<T>> {
    if !present(array, dir, index) {
        return Err(damage_error(dir, &[chunk_damage(array, index, "missing".into())]));
    }
    array.retrieve_chunk::<Vec<T>>(index).map_err(|e| damage_error(dir, &[chunk_damage(array, index, e.to_string())]))
}

/// The whole of `array` in the store at `dir`, every chunk checked as `chunk` checks one.
pub fn whole<T: ElementOwned>(array: &Array<Store>, dir: &Path) -> Result<Vec<T>> {
    let lost = missing(array, dir);
    if !lost.is_empty() {
        return Err(damage_error(dir, &lost));
    }
    array.retrieve_array_subset::<Vec<T>>(&array.subset_all()).map_err(|e| {
        // Which chunk: the first that does not decode on its own.
        let bad = chunk_indices(array).into_iter().find_map(|index| {
            let decoded = array.retrieve_chunk::<Vec<T>>(&index);
            decoded.err().map(|e| chunk_damage(array, &index, e.to_string()))
        });
        damage_error(dir, &[bad.unwrap_or_else(|| Damage::of_array(&name_of(array), e.to_string()))])
    })
}

/// A store checked whole: its manifest and every chunk of every array read and decoded
/// (checksums included).
#[derive(Debug, Clone)]
pub struct CheckReport {
    pub dir: PathBuf,
    pub arrays: usize,
    pub chunks: usize,
    pub damage: Vec<Damage>,
}

/// Checks the store at `dir` whole (`wingsweep check-store`).
pub fn check(dir: &Path) -> Result<CheckReport> {
    if !dir.join("zarr.json").is_file() {
        return Err(Error::invalid("STORE", format!("{} is not a Zarr store (no zarr.json)", dir.display())));
    }
    let mut damage = manifest_damage(dir)?;
    let store = std::sync::Arc::new(Store::new(dir).map_err(|e| read_error(dir, e))?);
    let names = arrays_on_disk(dir)?;
    let mut chunks = 0;
    for name in &names {
        let array = match open(&store, dir, name) {
            Ok(a) => a,
            Err(e) => {
                damage.push(Damage::of_array(name, e.to_string()));
                continue;
            }
        };
        // Each missing chunk once, whether the manifest's check listed it or stopped
        // before it (no manifest, changed metadata).
        for lost in missing(&array, dir) {
            if !damage.contains(&lost) {
                damage.push(lost);
            }
        }
        for index in chunk_indices(&array).into_iter().filter(|index| present(&array, dir, index)) {
            chunks += 1;
            if let Err(e) = array.retrieve_chunk::<zarrs::array::ArrayBytes<'static>>(&index) {
                damage.push(chunk_damage(&array, &index, e.to_string()));
            }
        }
    }
    Ok(CheckReport { dir: dir.to_path_buf(), arrays: names.len(), chunks, damage })
}

impl CheckReport {
    /// The one-line verdict.
    pub fn verdict(&self) -> String {
        if self.damage.is_empty() {
            format!(
                "store {} is whole: {} arrays, {} chunks, every checksum and the manifest agree",
                self.dir.display(),
                self.arrays,
                self.chunks
            )
        } else {
            format!("store {} is damaged: {} problems", self.dir.display(), self.damage.len())
        }
    }

    /// The table of damage (empty for a whole store).
    pub fn table(&self) -> String {
        let mut s = String::new();
        if !self.damage.is_empty() {
            s += "array                        chunk      instances                            problem\n";
        }
        for d in &self.damage {
            s += &format!(
                "{:<28} {:<10} {:<36} {}\n",
                d.array,
                d.chunk.as_deref().unwrap_or("-"),
                d.region.as_deref().unwrap_or("-"),
                d.problem
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WingConfig;
    use crate::engine::CpuMirrorEngine;
    use crate::store::{self, stream};
    use crate::sweep::BackendUsed;

    /// A finished store of 24 instances in 8 chunks of 3, at `dir/s.zarr`, and its plan.
    fn finished_store(dir: &Path) -> (PathBuf, crate::sweep::SweepPlan) {
        let mut c = WingConfig::embedded_sweep_default();
        let s = &mut c.sweep;
        (s.speed_count, s.beta0_count, s.chunk_instances) = (8, 3, 3);
        (s.duration_s, s.transient_s) = (0.02, 0.01);
        s.settle.max_duration_s = 0.0;
        let plan = crate::sweep::plan(&c).unwrap();
        let path = dir.join("s.zarr");
        std::fs::create_dir(&path).unwrap();
        let backend = BackendUsed::Cpu {
            threads: 1,
            fallback_reason: None,
            reason: "test".into(),
            arithmetic: "exact".into(),
            vector_path: "baseline".into(),
        };
        let (run, writer) = stream::run(plan.clone(), &CpuMirrorEngine, 6, backend, &path, &mut |_| {}).unwrap();
        writer.finish(&run, Default::default()).unwrap();
        (path, plan)
    }

    /// Each kind of damage, done to a copy of a whole store.
    fn damaged(whole: &Path, how: &str) -> PathBuf {
        let copy = whole.with_file_name(format!("{how}.zarr"));
        let status = std::process::Command::new("cp").arg("-r").arg(whole).arg(&copy).status().unwrap();
        assert!(status.success());
        let chunk = copy.join("beta_max_rad").join("c.3.0");
        match how {
            "deleted" => std::fs::remove_file(&chunk).unwrap(),
            "truncated" => {
                let bytes = std::fs::read(&chunk).unwrap();
                std::fs::write(&chunk, &bytes[..bytes.len() / 2]).unwrap();
            }
            "flipped" => {
                // One bit of the gzip header's time stamp, which decoders ignore: the chunk
                // still decompresses to the same values, and only its checksum changed.
                let mut bytes = std::fs::read(&chunk).unwrap();
                bytes[4] ^= 1;
                std::fs::write(&chunk, bytes).unwrap();
            }
            "unmanifested" => {
                let root = copy.join("zarr.json");
                let mut v: Value = serde_json::from_slice(&std::fs::read(&root).unwrap()).unwrap();
                v["attributes"].as_object_mut().unwrap().remove(MANIFEST_KEY);
                std::fs::write(&root, serde_json::to_vec(&v).unwrap()).unwrap();
            }
            "relabelled" => {
                let meta = copy.join("beta_max_rad").join("zarr.json");
                let mut v: Value = serde_json::from_slice(&std::fs::read(&meta).unwrap()).unwrap();
                v["attributes"]["units"] = json!("deg");
                std::fs::write(&meta, serde_json::to_vec(&v).unwrap()).unwrap();
            }
            _ => unreachable!("{how}"),
        }
        copy
    }

    #[test]
    fn a_whole_store_checks_whole_and_every_chunk_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = finished_store(dir.path());
        let report = check(&path).unwrap();
        assert!(report.damage.is_empty(), "{}", report.table());
        // 8 chunks of each per-instance array, fill-valued ones too (no instance diverges,
        // so diverged_at_s is all NaN).
        assert_eq!(chunk_keys_on_disk(&path, "diverged_at_s").unwrap().len(), 8);
        assert!(verify(&path).is_ok());
        assert!(report.verdict().contains("is whole"), "{}", report.verdict());
    }

    #[test]
    fn every_kind_of_damage_is_caught_by_the_check_the_readers_and_the_verification() {
        let dir = tempfile::tempdir().unwrap();
        let (whole, plan) = finished_store(dir.path());
        for (how, problem) in [
            ("deleted", "chunk c.3.0 (instances speed_m_s 3..4, beta0_rad 0..3): missing"),
            ("truncated", "chunk c.3.0 (instances speed_m_s 3..4, beta0_rad 0..3): the checksum is invalid"),
            ("flipped", "chunk c.3.0 (instances speed_m_s 3..4, beta0_rad 0..3): the checksum is invalid"),
            ("unmanifested", "the store has no manifest"),
            ("relabelled", "array beta_max_rad: its zarr.json changed"),
        ] {
            let path = damaged(&whole, how);
            let report = check(&path).unwrap();
            assert!(report.damage.iter().any(|d| d.to_string().contains(problem)), "{how}: {}", report.table());
            let line = |e: Error| e.to_string();
            // The manifest alone sees a missing chunk, a missing manifest and changed
            // metadata; a chunk whose bytes changed takes reading it.
            let chunk_damage = matches!(how, "deleted" | "truncated" | "flipped");
            match verify(&path).map_err(line) {
                Err(e) => assert!(
                    matches!(how, "deleted" | "unmanifested" | "relabelled") && e.contains(problem),
                    "{how}: {e}"
                ),
                Ok(()) => assert!(matches!(how, "truncated" | "flipped"), "{how}: the manifest check passed"),
            }
            let e = store::read_tables(&path, false).map(|_| ()).map_err(line);
            if chunk_damage {
                let e = e.unwrap_err();
                assert!(e.starts_with("cannot read ") && e.contains(problem), "{how}: {e}");
                // The verification's read-back of an instance in the chunk.
                let picks = [plan.instance_at(10)];
                let e = store::engine_sides(&path, &plan, &picks).map(|_| ()).map_err(line).unwrap_err();
                assert!(e.starts_with("cannot read ") && e.contains(problem), "{how}: {e}");
            }
        }
        // Without a manifest (the copy above), the check still lists a missing chunk, once.
        let path = whole.with_file_name("unmanifested.zarr");
        std::fs::remove_file(path.join("class").join("c.5.0")).unwrap();
        let listed = check(&path).unwrap().damage.iter().filter(|d| d.chunk.as_deref() == Some("c.5.0")).count();
        assert_eq!(listed, 1);
    }
}
