//! Command-line surface (clap derive). Each subcommand becomes one validated job before
//! any work starts.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

use wingsweep::app::{self, ConfigSource, FlutterJob};
use wingsweep::config::{Backend, FieldName};
use wingsweep::linear::ScanRange;
use wingsweep::shard::Shard;

#[derive(Debug, Parser)]
#[command(
    name = "wingsweep",
    version,
    about = "Nonlinear aeroelastic response maps of a hypersonic wing with a control surface"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: an ensemble sweep over airspeed x initial control deflection on the GPU,
    /// verified against the f64 reference (default: the embedded configs/sweep_default.toml).
    Sweep {
        /// Config (TOML); the embedded configs/sweep_default.toml when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Temperature field; overrides `thermal.field`.
        #[arg(long, value_enum)]
        thermal: Option<FieldName>,
        /// auto, gpu, cpu or cpu-fast; overrides `sweep.backend`.
        #[arg(long, value_enum)]
        backend: Option<Backend>,
        /// Exit non-zero when the verification exceeds its tolerances.
        #[arg(long)]
        strict: bool,
        /// Output folder (created if needed; results appear only when all are written).
        /// With --shard: the folder the shards share, which `wingsweep finalize` completes.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Run one shard, I/N (from 0/N), of the sweep's chunks into the shared --out
        /// folder; `auto` takes it from a Slurm array task (SLURM_ARRAY_TASK_ID and
        /// SLURM_ARRAY_TASK_COUNT) or a Kubernetes indexed job (JOB_COMPLETION_INDEX of
        /// --shard-count).
        #[arg(long, value_name = "I/N|auto")]
        shard: Option<String>,
        /// The number of shards, for --shard auto in a Kubernetes indexed job.
        #[arg(long, requires = "shard")]
        shard_count: Option<usize>,
        /// Skip the shard's chunks that are already complete (a requeued task).
        #[arg(long, requires = "shard")]
        resume: bool,
    },
    /// Completes a sharded sweep once every shard has ended: checks that every chunk is
    /// there, merges the shards' records, verifies the whole sweep's sample, and writes
    /// the store's remaining arrays, the tables, figures and summary.json into DIR.
    Finalize {
        /// The folder the shards shared (their --out).
        dir: PathBuf,
        /// Exit non-zero when the verification exceeds its tolerances.
        #[arg(long)]
        strict: bool,
    },
    /// Writes a Slurm array job that runs the sweep as --shards tasks, each
    /// `wingsweep sweep --shard auto --resume`, and a finalize job chained after it; with
    /// --submit, submits both with sbatch and prints their job ids.
    Slurm {
        /// The sweep's config (TOML).
        #[arg(long)]
        config: PathBuf,
        /// Array tasks (shards).
        #[arg(long)]
        shards: usize,
        /// The shared folder of the sharded sweep (on a file system every node sees).
        #[arg(long)]
        out: PathBuf,
        /// Slurm partition.
        #[arg(long)]
        partition: Option<String>,
        /// GPUs per task (`--gpus-per-task`); none asks for no GPU.
        #[arg(long)]
        gpus_per_task: Option<u32>,
        /// Time limit of each task (Slurm's format, e.g. 2:00:00).
        #[arg(long)]
        time: Option<String>,
        /// At most this many tasks at once (`--array=0-(N-1)%K`).
        #[arg(long)]
        max_running: Option<usize>,
        /// auto, gpu, cpu or cpu-fast for every task; overrides `sweep.backend`.
        #[arg(long, value_enum)]
        backend: Option<Backend>,
        /// Submit the jobs with sbatch.
        #[arg(long)]
        submit: bool,
    },
    /// Linear flutter analysis: eigenvalues, frequency and damping versus airspeed.
    Flutter {
        /// Model config (TOML); the embedded configs/default.toml when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// First airspeed, m/s (must exceed the speed of sound).
        #[arg(long, allow_negative_numbers = true, default_value_t = app::DEFAULT_SCAN.from_m_s)]
        from: f64,
        /// Last airspeed, m/s.
        #[arg(long, allow_negative_numbers = true, default_value_t = app::DEFAULT_SCAN.to_m_s)]
        to: f64,
        /// Airspeed step, m/s.
        #[arg(long, allow_negative_numbers = true, default_value_t = app::DEFAULT_SCAN.step_m_s)]
        step: f64,
        /// Temperature field (none, hot1, hot2, spike1, spike2, uniform, blend, table);
        /// overrides `thermal.field`. Cold and hot are then reported side by side.
        #[arg(long, value_enum)]
        thermal: Option<FieldName>,
        /// Output folder (created if needed; results appear only when all are written).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Print the assembled model.
    Model {
        /// Model config (TOML); the embedded configs/default.toml when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Temperature field; overrides `thermal.field`.
        #[arg(long, value_enum)]
        thermal: Option<FieldName>,
        /// Machine-readable JSON.
        #[arg(long)]
        json: bool,
    },
    /// One trajectory with the f64 Dormand-Prince reference: time history, phase plots,
    /// spectrum and the analysis summary.
    Simulate {
        /// Model config (TOML); the embedded configs/default.toml when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Airspeed, m/s (must exceed the speed of sound).
        #[arg(long, allow_negative_numbers = true)]
        speed: f64,
        /// Initial control deflection in degrees (other states zero).
        #[arg(long, conflicts_with = "initial_state", allow_negative_numbers = true, default_value_t = 1.0)]
        beta0_deg: f64,
        /// Initial state gamma,theta,beta,gamma_dot,theta_dot,beta_dot (rad, rad/s), comma-
        /// or space-separated.
        // 1..=6 raw values: clap counts `num_args` before splitting at the commas, so an
        // exact 6 refused the comma form; the count of 6 is checked after splitting.
        #[arg(long, value_delimiter = ',', num_args = 1..=6, allow_negative_numbers = true)]
        initial_state: Option<Vec<f64>>,
        /// Simulated time, s.
        #[arg(long, allow_negative_numbers = true, default_value_t = 10.0)]
        duration_s: f64,
        /// Transient excluded from the analysis, s (default: half the duration).
        #[arg(long, allow_negative_numbers = true)]
        transient_s: Option<f64>,
        /// Sampling/analysis grid, s.
        #[arg(long, allow_negative_numbers = true, default_value_t = 1e-4)]
        dt_s: f64,
        /// Relative tolerance of Dormand-Prince.
        #[arg(long, allow_negative_numbers = true, default_value_t = 1e-9)]
        rtol: f64,
        /// Absolute tolerance of Dormand-Prince.
        #[arg(long, allow_negative_numbers = true, default_value_t = 1e-12)]
        atol: f64,
        /// Largest step, s.
        #[arg(long, allow_negative_numbers = true, default_value_t = 1e-3)]
        max_step_s: f64,
        /// Output folder (created if needed; results appear only when all are written).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Linear flutter speed over a blend of two temperature fields (the paper's Fig 8).
    ThermalScan {
        /// Model config (TOML); the embedded configs/default.toml when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Field at weight 0.
        #[arg(long, value_enum, default_value_t = FieldName::Hot1)]
        from: FieldName,
        /// Field at weight 1.
        #[arg(long, value_enum, default_value_t = FieldName::Spike1)]
        to: FieldName,
        /// Number of blend weights from 0 to 1.
        #[arg(long, default_value_t = 11)]
        steps: usize,
        /// Airspeed scan: first, last and step, m/s.
        #[arg(long, allow_negative_numbers = true, default_value_t = 1000.0)]
        speed_from: f64,
        #[arg(long, allow_negative_numbers = true, default_value_t = 3000.0)]
        speed_to: f64,
        #[arg(long, allow_negative_numbers = true, default_value_t = 5.0)]
        speed_step: f64,
        /// Output folder (created if needed; results appear only when all are written).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// The temperature field over the planform with the expanded outline.
    Field {
        /// Model config (TOML); the embedded configs/default.toml when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Temperature field; overrides `thermal.field`.
        #[arg(long, value_enum)]
        thermal: Option<FieldName>,
        /// Magnification of the drawn thermal displacement (automatic when absent).
        #[arg(long)]
        magnification: Option<f64>,
        /// Output folder (created if needed; results appear only when all are written).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Benchmarks: GPU kernel, end to end, CPU mirror (1 thread, all cores), f64 reference,
    /// and the FMA-probe ceiling; writes bench.json and bench.md.
    Bench {
        /// Instance counts, comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = vec![1_000usize, 10_000, 100_000])]
        instances: Vec<usize>,
        /// RK4 steps per instance.
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Runs of each GPU measurement (the fastest is reported; a case shorter than 0.5 s
        /// repeats until it has run 0.5 s, at most 50 times).
        #[arg(long, default_value_t = 3)]
        repeats: u32,
        /// Output folder (created if needed; results appear only when all are written).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Accuracy against cost: LCO and decay cases at several RK4 steps (f32 and f64 mirror)
    /// against the f64 Dormand-Prince reference; writes accuracy.csv and accuracy.png.
    Accuracy {
        /// Model config (TOML); the embedded configs/default.toml when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, allow_negative_numbers = true, default_value_t = 3.0)]
        transient_s: f64,
        #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
        record_s: f64,
        /// Output folder (created if needed; results appear only when all are written).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Reruns every result of the paper from configs/paper/ and writes REPRODUCTION.md
    /// (paper, ours, difference, why) with the figures.
    Reproduce {
        /// Reduced grids and durations (for CI).
        #[arg(long)]
        quick: bool,
        /// Output folder (created if needed; results appear only when all are written).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Converts a sweep's Zarr store (`results.zarr`) to its CSV tables.
    Export {
        /// The store, e.g. out/results.zarr.
        store: PathBuf,
        /// Write instances.csv, bifurcation.csv and density.csv, and points.csv for a sweep
        /// with further axes.
        #[arg(long)]
        csv: bool,
        /// Output folder; a `csv` folder beside the store when absent.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Export a damaged store all the same: the rows of its damaged chunks get class
        /// `damaged` and empty values (counts 0), and each problem is said on stderr.
        #[arg(long)]
        allow_damaged: bool,
    },
    /// Checks a sweep's Zarr store whole: reads every chunk (checksums) and compares the
    /// store with its manifest. Exit 0 only for a whole store.
    CheckStore {
        /// The store (out/results.zarr), or the result folder that holds it.
        dir: PathBuf,
    },
    /// List GPU adapters and run a checked compute smoke test on the chosen one.
    Info,
}

/// A validated job (built once per run, so its size does not matter).
#[allow(clippy::large_enum_variant)]
pub enum Job {
    Flutter(FlutterJob),
    Model { source: ConfigSource, thermal: Option<FieldName>, json: bool },
    ThermalScan(app::ThermalScanJob),
    Field(app::FieldJob),
    Simulate(app::SimulateJob),
    Sweep(app::SweepJob),
    Finalize(app::FinalizeJob),
    Slurm(app::slurm::SlurmJob),
    Bench { options: wingsweep::studies::bench::BenchOptions, out: PathBuf },
    Accuracy(app::AccuracyJob),
    Reproduce { quick: bool, out: PathBuf },
    Export(app::ExportJob),
    CheckStore(PathBuf),
    Info,
}

fn source(config: Option<PathBuf>) -> ConfigSource {
    config.map(ConfigSource::File).unwrap_or(ConfigSource::Embedded)
}

impl Cli {
    pub fn into_job(self) -> Result<Job> {
        if matches!(self.command, Command::Sweep { .. } | Command::Bench { .. } | Command::Reproduce { .. }) {
            // The kernel's workgroup size, read from the environment: refused before any work.
            wingsweep::gpu::tuning::workgroup_size_from_environment()?;
        }
        // The CPU engine's vector path, capped from the environment: refused before any work.
        wingsweep::engine::VectorPath::chosen()?;
        Ok(match self.command {
            Command::Flutter { config, from, to, step, thermal, out } => {
                let range = ScanRange { from_m_s: from, to_m_s: to, step_m_s: step };
                Job::Flutter(FlutterJob::new(source(config), thermal, range, out)?)
            }
            Command::Model { config, thermal, json } => {
                let source = source(config);
                source.load_with_thermal(thermal)?;
                Job::Model { source, thermal, json }
            }
            Command::ThermalScan { config, from, to, steps, speed_from, speed_to, speed_step, out } => {
                let range = ScanRange { from_m_s: speed_from, to_m_s: speed_to, step_m_s: speed_step };
                Job::ThermalScan(app::ThermalScanJob::new(source(config), (from, to, steps), range, out)?)
            }
            Command::Field { config, thermal, magnification, out } => {
                Job::Field(app::FieldJob::new(source(config), thermal, magnification, out)?)
            }
            Command::Simulate {
                config,
                speed,
                beta0_deg,
                initial_state,
                duration_s,
                transient_s,
                dt_s,
                rtol,
                atol,
                max_step_s,
                out,
            } => {
                let start = initial_state.map_or(app::Start::Beta0Deg(beta0_deg), app::Start::State);
                let dopri = wingsweep::reference::DopriOptions { rtol, atol, max_step_s, ..Default::default() };
                let windows = (duration_s, transient_s, dt_s);
                Job::Simulate(app::SimulateJob::new(source(config), speed, &start, windows, dopri, out)?)
            }
            Command::Sweep { config, thermal, backend, strict, out, shard, shard_count, resume } => {
                let source = config.map(ConfigSource::File).unwrap_or(ConfigSource::EmbeddedSweep);
                let mut job = app::SweepJob::new(source, thermal, backend, strict, out)?;
                if let Some(text) = shard {
                    let shard = match text.as_str() {
                        "auto" => Shard::from_environment(shard_count, |k| std::env::var(k).ok())?,
                        _ if shard_count.is_some() => {
                            return Err(wingsweep::Error::invalid("--shard-count", "goes with --shard auto only").into())
                        }
                        _ => Shard::parse(&text)?,
                    };
                    job.shard = Some(app::ShardOptions { shard, resume });
                }
                Job::Sweep(job)
            }
            Command::Finalize { dir, strict } => Job::Finalize(app::FinalizeJob { dir, strict }),
            Command::Slurm { config, shards, out, partition, gpus_per_task, time, max_running, backend, submit } => {
                let options = app::slurm::SlurmOptions { partition, gpus_per_task, time, max_running, backend };
                Job::Slurm(app::slurm::SlurmJob::new(config, shards, out, options, submit)?)
            }
            Command::Bench { instances, steps, repeats, out } => {
                let options = wingsweep::studies::bench::BenchOptions {
                    instance_counts: instances,
                    steps,
                    repeats,
                    ..Default::default()
                };
                options.validate()?;
                Job::Bench { options, out }
            }
            Command::Accuracy { config, transient_s, record_s, out } => {
                Job::Accuracy(app::AccuracyJob::new(source(config), transient_s, record_s, out)?)
            }
            Command::Reproduce { quick, out } => Job::Reproduce { quick, out },
            Command::Export { store, csv, out, allow_damaged } => {
                Job::Export(app::ExportJob::new(store, csv, out, allow_damaged)?)
            }
            Command::CheckStore { dir } => Job::CheckStore(dir),
            Command::Info => Job::Info,
        })
    }
}

impl Job {
    pub fn run(self) -> Result<String> {
        Ok(match self {
            Job::Flutter(job) => app::run_flutter(&job)?,
            Job::Model { source, thermal, json } => app::run_model(&source, thermal, json)?,
            Job::ThermalScan(job) => app::run_thermal_scan(&job)?,
            Job::Field(job) => app::run_field(&job)?,
            Job::Simulate(job) => app::run_simulate(&job)?,
            Job::Sweep(job) => app::run_sweep(job)?,
            Job::Finalize(job) => app::run_finalize(&job)?,
            Job::Slurm(job) => app::slurm::run_slurm(&job)?,
            Job::Bench { options, out } => app::run_bench(&options, &out)?,
            Job::Accuracy(job) => app::run_accuracy(&job)?,
            Job::Reproduce { quick, out } => app::run_reproduce(quick, &out)?,
            Job::Export(job) => app::run_export(&job)?,
            Job::CheckStore(dir) => app::run_check_store(&dir)?,
            Job::Info => app::run_info()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn the_command_line_definition_is_consistent() {
        super::Cli::command().debug_assert();
    }

    #[test]
    fn enum_flags_list_their_values_in_help() {
        let help = super::Cli::command().find_subcommand_mut("sweep").unwrap().render_help().to_string();
        for v in ["auto", "gpu", "cpu", "spike1", "hot2", "table"] {
            assert!(help.contains(v), "{v} missing from sweep --help:\n{help}");
        }
    }
}
