//! The ensemble kernel's workgroup size, per adapter. `bench` times every candidate size
//! and records the fastest for its adapter in a small JSON file; `EnsembleEngine::new`
//! then uses that record on the same adapter and driver, unless `WINGSWEEP_WORKGROUP_SIZE`
//! says otherwise. Results are bit-for-bit the same at every size (tested); only speed
//! depends on it, which is why a machine-local cache is acceptable here.
//!
//! The file: `WINGSWEEP_TUNING_FILE` if set (empty: no file), else
//! `$XDG_CACHE_HOME/wingsweep/tuning.json`, else `$HOME/.cache/wingsweep/tuning.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::shaders::ENSEMBLE_WORKGROUP_SIZE;
use super::AdapterSummary;
use crate::error::{Error, Result};
use crate::output::write_file_atomically;

/// What `bench` measured on one adapter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunedAdapter {
    /// The fastest size of the scan.
    pub workgroup_size: u32,
    /// First-order kernel rate at each size (instance-steps/s).
    pub rates: BTreeMap<u32, f64>,
}

/// What `auto` compares on a software adapter: the GPU engine and the CPU engine on the
/// same first-order work, whole runs (instance-steps/s), measured on this machine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackendRates {
    pub gpu_instance_steps_per_s: f64,
    pub cpu_engine_instance_steps_per_s: f64,
    /// The CPU engine's threads when measured (another count measures again).
    pub cpu_threads: usize,
    /// `bench`, or the short calibration a sweep ran.
    pub measured_by: String,
}

/// The whole file: one entry per adapter key (`adapter_key`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningFile {
    #[serde(default)]
    pub adapters: BTreeMap<String, TunedAdapter>,
    /// Per adapter key, the backend rates `auto` chooses by (`sweep::backend`).
    #[serde(default)]
    pub backends: BTreeMap<String, BackendRates>,
}

/// Adapter, backend and driver: a driver update re-tunes.
pub fn adapter_key(a: &AdapterSummary) -> String {
    format!("{} | {} | {} {}", a.name, a.backend, a.driver, a.driver_info)
}

/// Where the tuning file lives (see the module docs); `None` when disabled or homeless.
pub fn tuning_path() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("WINGSWEEP_TUNING_FILE") {
        return (!p.is_empty()).then(|| PathBuf::from(p));
    }
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .filter(|p| !p.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").filter(|p| !p.is_empty()).map(|h| PathBuf::from(h).join(".cache")))?;
    Some(cache.join("wingsweep").join("tuning.json"))
}

impl TuningFile {
    /// Reads the file; a missing file is an empty one.
    pub fn load(path: &Path) -> Result<Self> {
        match std::fs::read_to_string(path) {
            Ok(text) => serde_json::from_str(&text)
                .map_err(|e| Error::invalid(path.display().to_string(), format!("not a wingsweep tuning file: {e}"))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(TuningFile::default()),
            Err(cause) => Err(Error::Io { action: "cannot read tuning file", path: path.to_path_buf(), cause }),
        }
    }

    /// Writes the file through a temporary name and a rename (never half-written).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut bytes = serde_json::to_vec_pretty(self)
            .map_err(|e| Error::Output { path: path.to_path_buf(), reason: e.to_string() })?;
        bytes.push(b'\n');
        write_file_atomically(path, &bytes)
    }
}

/// Where an engine's workgroup size came from.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum WorkgroupSource {
    Environment,
    Tuned {
        file: PathBuf,
    },
    Default,
    /// Passed to `EnsembleEngine::with_workgroup_size` (the bench scan).
    Given,
}

impl std::fmt::Display for WorkgroupSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WorkgroupSource::Environment => write!(f, "WINGSWEEP_WORKGROUP_SIZE"),
            WorkgroupSource::Tuned { file } => write!(f, "tuned by bench, {}", file.display()),
            WorkgroupSource::Default => write!(f, "default"),
            WorkgroupSource::Given => write!(f, "given"),
        }
    }
}

/// `WINGSWEEP_WORKGROUP_SIZE`, if set: the ensemble kernel's workgroup size for this adapter.
pub fn workgroup_size_from_environment() -> Result<Option<u32>> {
    match std::env::var("WINGSWEEP_WORKGROUP_SIZE") {
        Err(_) => Ok(None),
        Ok(v) => v
            .trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| n > 0)
            .map(Some)
            .ok_or_else(|| Error::invalid("WINGSWEEP_WORKGROUP_SIZE", format!("'{v}' is not a positive integer"))),
    }
}

/// The size for `adapter`: the environment, else the tuning file's record (a size above
/// `max` is ignored, with a warning), else the default.
pub fn choose_workgroup_size(adapter: &AdapterSummary, max: u32) -> Result<(u32, WorkgroupSource)> {
    if let Some(n) = workgroup_size_from_environment()? {
        return Ok((n, WorkgroupSource::Environment));
    }
    if let Some(path) = tuning_path() {
        match TuningFile::load(&path) {
            Ok(file) => {
                if let Some(t) = file.adapters.get(&adapter_key(adapter)) {
                    if t.workgroup_size >= 1 && t.workgroup_size <= max {
                        return Ok((t.workgroup_size, WorkgroupSource::Tuned { file: path }));
                    }
                    log::warn!(
                        "ignoring tuned workgroup size {} in {} (adapter allows 1..={max})",
                        t.workgroup_size,
                        path.display()
                    );
                }
            }
            // A broken cache must not stop a sweep: say so and use the default.
            Err(e) => log::warn!("ignoring the tuning file: {e}"),
        }
    }
    Ok((ENSEMBLE_WORKGROUP_SIZE, WorkgroupSource::Default))
}

/// The size with the highest rate of a scan of (size, rate).
pub fn fastest(rates: &[(u32, f64)]) -> Option<u32> {
    rates.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map(|r| r.0)
}

/// Records the scan of `bench` for `adapter` in the tuning file (other adapters kept).
pub fn record(path: &Path, adapter: &AdapterSummary, rates: &[(u32, f64)]) -> Result<u32> {
    let best = fastest(rates).ok_or_else(|| Error::invalid("workgroup scan", "no sizes measured"))?;
    let mut file = load_or_replace(path)?;
    file.adapters
        .insert(adapter_key(adapter), TunedAdapter { workgroup_size: best, rates: rates.iter().copied().collect() });
    file.save(path)?;
    Ok(best)
}

/// The file at `path`; one that cannot be read as a tuning file is replaced, not kept in
/// the way.
fn load_or_replace(path: &Path) -> Result<TuningFile> {
    match TuningFile::load(path) {
        Ok(f) => Ok(f),
        Err(e @ Error::Invalid { .. }) => {
            log::warn!("replacing the unreadable tuning file: {e}");
            Ok(TuningFile::default())
        }
        Err(e) => Err(e),
    }
}

/// Records the backend rates measured on `adapter`'s machine.
pub fn record_backends(path: &Path, adapter: &AdapterSummary, rates: BackendRates) -> Result<()> {
    let mut file = load_or_replace(path)?;
    file.backends.insert(adapter_key(adapter), rates);
    file.save(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn adapter(name: &str) -> AdapterSummary {
        AdapterSummary {
            name: name.into(),
            backend: "vulkan".into(),
            device_type: "Cpu".into(),
            driver: "llvmpipe".into(),
            driver_info: "Mesa 22.3.6".into(),
        }
    }

    #[test]
    fn a_record_round_trips_and_keeps_other_adapters() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join("tuning.json");
        assert_eq!(TuningFile::load(&path).unwrap(), TuningFile::default());
        assert_eq!(record(&path, &adapter("a"), &[(32, 1.0), (64, 3.0), (128, 2.0)]).unwrap(), 64);
        assert_eq!(record(&path, &adapter("b"), &[(256, 5.0)]).unwrap(), 256);
        let file = TuningFile::load(&path).unwrap();
        assert_eq!(file.adapters.len(), 2);
        let a = &file.adapters[&adapter_key(&adapter("a"))];
        assert_eq!((a.workgroup_size, a.rates[&128]), (64, 2.0));
        // A re-tune replaces the adapter's entry.
        record(&path, &adapter("a"), &[(128, 9.0)]).unwrap();
        assert_eq!(TuningFile::load(&path).unwrap().adapters[&adapter_key(&adapter("a"))].workgroup_size, 128);
        assert!(record(&path, &adapter("a"), &[]).is_err());
    }

    #[test]
    fn a_foreign_file_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tuning.json");
        std::fs::write(&path, "{\"adapters\": {}, \"extra\": 1}").unwrap();
        let e = TuningFile::load(&path).unwrap_err().to_string();
        assert!(e.contains("tuning.json") && e.contains("not a wingsweep tuning file"), "{e}");
    }
}
