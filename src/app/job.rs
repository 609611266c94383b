//! The options of `wingsweep sweep`, with its validated plan: one process, or one shard of
//! a sweep over a shared folder (`ShardOptions`).

use std::path::PathBuf;

use super::ConfigSource;
use crate::config::{Backend, FieldName, WingConfig};
use crate::error::Result;
use crate::shard::Shard;
use crate::sweep;

/// The backend a sweep runs on: `requested` (`--backend`), else `[sweep] backend`, chosen,
/// and a warning on the terminal when no adapter made it fall back to the CPU engine.
pub fn choose_backend(requested: Option<Backend>, config: &WingConfig) -> Result<sweep::backend::BackendChoice> {
    let choice = sweep::backend::choose(requested.unwrap_or(config.sweep.backend))?;
    if let Some(reason) = &choice.fallback {
        crate::console::note(&format!("warning: no GPU adapter ({reason}); running the CPU engine instead"));
    }
    Ok(choice)
}

/// `--shard` and `--resume` of `wingsweep sweep`.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardOptions {
    pub shard: Shard,
    /// Skip the chunks already complete (a requeued or resubmitted task).
    pub resume: bool,
}

/// Options of `wingsweep sweep`, with the validated plan.
#[derive(Debug, Clone)]
pub struct SweepJob {
    pub source: ConfigSource,
    pub plan: sweep::SweepPlan,
    /// Overrides `sweep.backend`.
    pub backend: Option<Backend>,
    /// Exit non-zero when the verification exceeds its tolerances.
    pub strict: bool,
    pub out_dir: PathBuf,
    /// Run one shard of the sweep into a shared folder (`super::shard`).
    pub shard: Option<ShardOptions>,
}

impl SweepJob {
    /// Loads the config (with `--thermal` applied) and plans the sweep: every check before any work.
    pub fn new(
        source: ConfigSource,
        thermal: Option<FieldName>,
        backend: Option<Backend>,
        strict: bool,
        out_dir: PathBuf,
    ) -> Result<Self> {
        let spec = source.load_with_thermal(thermal)?;
        let plan = sweep::plan(&spec)?;
        Ok(SweepJob { source, plan, backend, strict, out_dir, shard: None })
    }
}
