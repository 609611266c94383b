//! Writing to the terminal without panicking. `print!` panics when standard output is a
//! full disk or a closed pipe. Here a closed pipe is `Error::ClosedOutput`, which the binary
//! ends quietly with exit code 0, as other command-line tools do. Any other write error is
//! the one-line error. Lines for standard error (warnings, progress) are best-effort: no
//! other channel is left to report their failure on.

use std::io::Write;

use crate::error::{Error, Result};

/// Writes `text` and a newline to standard output, and flushes it.
pub fn print_stdout(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{text}").and_then(|()| out.flush()).map_err(stdout_error)
}

fn stdout_error(cause: std::io::Error) -> Error {
    if cause.kind() == std::io::ErrorKind::BrokenPipe {
        Error::ClosedOutput
    } else {
        Error::Io { action: "cannot write to", path: "standard output".into(), cause }
    }
}

/// Writes one line to standard error; a failure is ignored.
pub fn note(line: &str) {
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}
