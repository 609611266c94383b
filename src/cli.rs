//! Command-line surface (clap derive). Each subcommand becomes one validated job before
//! any work starts.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

use wingsweep::app::{self, ConfigSource, FlutterJob};
use wingsweep::linear::ScanRange;

#[derive(Debug, Parser)]
#[command(name = "wingsweep", version, about = "Nonlinear aeroelastic response maps of a hypersonic wing with a control surface")]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Linear flutter analysis: eigenvalues, frequency and damping versus airspeed.
    Flutter {
        /// Model config (TOML); the embedded configs/default.toml when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// First airspeed, m/s (must exceed the speed of sound).
        #[arg(long, default_value_t = app::DEFAULT_SCAN.from_m_s)]
        from: f64,
        /// Last airspeed, m/s.
        #[arg(long, default_value_t = app::DEFAULT_SCAN.to_m_s)]
        to: f64,
        /// Airspeed step, m/s.
        #[arg(long, default_value_t = app::DEFAULT_SCAN.step_m_s)]
        step: f64,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Print the assembled model.
    Model {
        #[arg(long)]
        config: Option<PathBuf>,
        /// Machine-readable JSON.
        #[arg(long)]
        json: bool,
    },
    /// List GPU adapters and run a checked compute smoke test on the chosen one.
    Info,
}

/// A validated job.
pub enum Job {
    Flutter(FlutterJob),
    Model { source: ConfigSource, json: bool },
    Info,
}

fn source(config: Option<PathBuf>) -> ConfigSource {
    config.map(ConfigSource::File).unwrap_or(ConfigSource::Embedded)
}

impl Cli {
    pub fn into_job(self) -> Result<Job> {
        Ok(match self.command {
            Command::Flutter { config, from, to, step, out } => {
                let source = source(config);
                let model = wingsweep::model::Model::from_config(&source.load()?)?;
                let range = ScanRange { from_m_s: from, to_m_s: to, step_m_s: step };
                range.validate(&model)?;
                Job::Flutter(FlutterJob { source, range, out_dir: out })
            }
            Command::Model { config, json } => {
                let source = source(config);
                source.load()?;
                Job::Model { source, json }
            }
            Command::Info => Job::Info,
        })
    }
}

impl Job {
    pub fn run(self) -> Result<String> {
        Ok(match self {
            Job::Flutter(job) => app::run_flutter(&job)?,
            Job::Model { source, json } => app::run_model(&source, json)?,
            Job::Info => app::run_info()?,
        })
    }
}
