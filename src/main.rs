//! The `wingsweep` binary: parses the command line into one validated job, runs it, and
//! prints either its one-line summary or a one-line error (exit code 1).

mod cli;

use clap::Parser;

fn main() {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let args = cli::Cli::parse();
    match args.into_job().and_then(|job| job.run()) {
        Ok(summary) => println!("{summary}"),
        Err(e) => {
            let line = format!("{e:#}").replace('\n', " ");
            eprintln!("error: {line}");
            std::process::exit(1);
        }
    }
}
