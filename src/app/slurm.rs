//! `wingsweep slurm`: a sharded sweep as a Slurm array job (one task a shard, each
//! `wingsweep sweep --shard auto --resume`, requeued if its node fails) and a finalize job
//! that runs after every task succeeded (`--dependency=afterok`).
//!
//! The command makes the shared folder first (`shard::work_folder`), so a bad config or a
//! folder of another sweep is refused before anything is queued. The job scripts and the
//! tasks' logs go into the folder's `shards/`.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::job::SweepJob;
use super::ConfigSource;
use crate::config::Backend;
use crate::error::{Error, Result};
use crate::shard::SHARDS_DIR;

/// What the array tasks ask Slurm for.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    pub gpus_per_task: Option<u32>,
    pub time: Option<String>,
    pub max_running: Option<usize>,
    pub backend: Option<Backend>,
}

/// A validated `wingsweep slurm`.
#[derive(Debug)]
pub struct SlurmJob {
    sweep: SweepJob,
    /// The config's absolute path, which the tasks read.
    config: PathBuf,
    shards: usize,
    options: SlurmOptions,
    submit: bool,
    /// The binary the tasks run (this one).
    binary: PathBuf,
}

impl SlurmJob {
    pub fn new(config: PathBuf, shards: usize, out: PathBuf, options: SlurmOptions, submit: bool) -> Result<Self> {
        if shards == 0 {
            return Err(Error::invalid("--shards", "0: give at least one shard"));
        }
        if options.max_running == Some(0) {
            return Err(Error::invalid("--max-running", "0: give at least one task at a time"));
        }
        for (flag, v) in [("--partition", &options.partition), ("--time", &options.time)] {
            if let Some(v) = v.as_ref().filter(|v| v.is_empty() || v.chars().any(|c| c.is_whitespace() || c == '\'')) {
                return Err(Error::invalid(flag, format!("{v:?} must be one word")));
            }
        }
        let config = std::path::absolute(&config).map_err(|cause| Error::Io {
            action: "cannot resolve",
            path: config.clone(),
            cause,
        })?;
        let out = std::path::absolute(&out).map_err(|cause| Error::Io {
            action: "cannot resolve",
            path: out.clone(),
            cause,
        })?;
        if out.to_string_lossy().chars().any(char::is_whitespace) {
            return Err(Error::invalid(
                "--out",
                format!(
                    "{} has white space, which Slurm's #SBATCH lines cannot hold: give a folder without",
                    out.display()
                ),
            ));
        }
        let binary = std::env::current_exe().map_err(|cause| Error::Io {
            action: "cannot find",
            path: "the wingsweep binary".into(),
            cause,
        })?;
        let sweep = SweepJob::new(ConfigSource::File(config.clone()), None, options.backend, false, out)?;
        let chunks = sweep.plan.chunks().len();
        if shards > chunks {
            return Err(Error::invalid(
                "--shards",
                format!(
                    "{shards}, but the sweep has {chunks} chunks of at most {} instances (`sweep.chunk_instances`): give at most {chunks}",
                    sweep.plan.config.sweep.chunk_instances
                ),
            ));
        }
        Ok(SlurmJob { sweep, config, shards, options, submit, binary })
    }

    fn shards_dir(&self) -> PathBuf {
        self.sweep.out_dir.join(SHARDS_DIR)
    }

    /// The array job's script.
    pub fn array_script(&self) -> String {
        let o = &self.options;
        let logs = self.shards_dir().join("logs");
        let mut s = String::from("#!/bin/bash\n");
        s += &format!("#SBATCH --job-name=wingsweep-{}\n", job_name(&self.sweep.out_dir));
        let throttle = o.max_running.map_or(String::new(), |k| format!("%{k}"));
        s += &format!("#SBATCH --array=0-{}{throttle}\n", self.shards - 1);
        // A requeued task appends to its log.
        s += "#SBATCH --ntasks=1\n#SBATCH --requeue\n#SBATCH --open-mode=append\n";
        s += &format!("#SBATCH --output={}\n", logs.join("shard-%a.out").display());
        if let Some(p) = &o.partition {
            s += &format!("#SBATCH --partition={p}\n");
        }
        if let Some(g) = o.gpus_per_task.filter(|&g| g > 0) {
            s += &format!("#SBATCH --gpus-per-task={g}\n");
        }
        if let Some(t) = &o.time {
            s += &format!("#SBATCH --time={t}\n");
        }
        s += "set -euo pipefail\n";
        s += "# Each task is one shard (SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT); --resume\n";
        s += "# skips the chunks a requeued or resubmitted task already wrote.\n";
        let backend = o
            .backend
            .and_then(|b| clap::ValueEnum::to_possible_value(&b))
            .map_or(String::new(), |v| format!(" --backend {}", v.get_name()));
        s += &format!(
            "exec {} sweep --config {} --shard auto --resume --out {}{backend}\n",
            quote(&self.binary),
            quote(&self.config),
            quote(&self.sweep.out_dir)
        );
        s
    }

    /// The finalize job's script.
    pub fn finalize_script(&self) -> String {
        let mut s = String::from("#!/bin/bash\n");
        s += &format!("#SBATCH --job-name=wingsweep-{}-finalize\n", job_name(&self.sweep.out_dir));
        s += &format!("#SBATCH --output={}\n", self.shards_dir().join("logs").join("finalize.out").display());
        if let Some(p) = &self.options.partition {
            s += &format!("#SBATCH --partition={p}\n");
        }
        if let Some(t) = &self.options.time {
            s += &format!("#SBATCH --time={t}\n");
        }
        s += "set -euo pipefail\n";
        s += &format!("exec {} finalize {}\n", quote(&self.binary), quote(&self.sweep.out_dir));
        s
    }
}

/// The folder's name, as a job name (letters, digits, `-`, `_`, `.`).
fn job_name(dir: &Path) -> String {
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    name.chars().map(|c| if c.is_ascii_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect()
}

/// A path in single quotes for bash.
fn quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// Runs `sbatch --parsable` with `args`; returns the job id.
fn sbatch(args: &[String]) -> Result<String> {
    let out = Command::new("sbatch").arg("--parsable").args(args).output().map_err(|cause| Error::Io {
        action: "cannot run",
        path: "sbatch (is Slurm installed and on PATH?)".into(),
        cause,
    })?;
    let text = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if !out.status.success() || text.is_empty() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(Error::Shards {
            dir: PathBuf::from("sbatch"),
            reason: format!("refused the job: {}", err.lines().next().unwrap_or("no message").trim()),
        });
    }
    // `--parsable` prints `id` or `id;cluster`.
    Ok(text.split(';').next().unwrap_or_default().to_string())
}

/// Writes the scripts (and submits them with `--submit`).
pub fn run_slurm(job: &SlurmJob) -> Result<String> {
    let folder = super::shard::work_folder(&job.sweep, job.shards)?;
    let dir = job.shards_dir();
    std::fs::create_dir_all(dir.join("logs")).map_err(|cause| Error::Io {
        action: "cannot create folder",
        path: dir.join("logs"),
        cause,
    })?;
    let (array, finalize) = (dir.join("array.sbatch"), dir.join("finalize.sbatch"));
    crate::output::write_file_atomically(&array, job.array_script().as_bytes())?;
    crate::output::write_file_atomically(&finalize, job.finalize_script().as_bytes())?;
    if !job.submit {
        return Ok(format!(
            "wrote {} ({} tasks) and {}; submit them with: id=$(sbatch --parsable {}) && sbatch --dependency=afterok:$id {}",
            array.display(),
            job.shards,
            finalize.display(),
            array.display(),
            finalize.display()
        ));
    }
    let id = sbatch(&[array.display().to_string()])?;
    let fin = sbatch(&[format!("--dependency=afterok:{id}"), finalize.display().to_string()])?;
    crate::console::print_stdout(&format!("{id}\n{fin}\n"))?;
    Ok(format!(
        "submitted array job {id} ({} tasks) and finalize job {fin} (after all succeed) for {}",
        job.shards,
        folder.dir.display()
    ))
}
