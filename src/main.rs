//! The `wingsweep` binary: parses the command line into one validated job, runs it, and
//! prints either its one-line summary or a one-line error (exit code 1).

mod cli;

use clap::Parser;
use wingsweep::console;

fn main() {
    // Mesa's Vulkan device-select layer probes Wayland and X11 to put the display's GPU
    // first, and without a display session prints "error: XDG_RUNTIME_DIR is invalid ..."
    // on every run: a false error line. The adapters are ranked here (WGPU_ADAPTER_NAME and
    // the device type), so the layer is switched off, unless the user steers it.
    if std::env::var_os("NODEVICE_SELECT").is_none() && std::env::var_os("MESA_VK_DEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let args = match cli::Cli::try_parse() {
        Ok(a) => a,
        Err(e) if !e.use_stderr() => {
            // --help and --version
            let _ = e.print();
            return;
        }
        Err(e) => {
            // clap's message is several lines; the paragraph before the usage says what is wrong.
            let text = e.to_string();
            let what: Vec<&str> =
                text.lines().map(str::trim).take_while(|l| !l.is_empty() && !l.starts_with("Usage:")).collect();
            console::note(&format!("error: {} (see --help)", what.join(" ").trim_start_matches("error: ")));
            std::process::exit(2);
        }
    };
    // A signal removes the run's unfinished result folder before the process ends.
    let outcome = wingsweep::output::install_signal_cleanup()
        .map_err(anyhow::Error::from)
        .and_then(|()| args.into_job())
        .and_then(|job| job.run())
        .and_then(|summary| Ok(console::print_stdout(&summary)?));
    if let Err(e) = outcome {
        if matches!(e.downcast_ref::<wingsweep::Error>(), Some(wingsweep::Error::ClosedOutput)) {
            return;
        }
        console::note(&format!("error: {}", format!("{e:#}").replace('\n', " ")));
        std::process::exit(1);
    }
}
