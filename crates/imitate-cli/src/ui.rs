//! Verbosity and progress bars, all on stderr.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

/// How much to print.
pub struct Ui {
    pub quiet: bool,
    pub verbose: bool,
    bars: bool,
}

impl Ui {
    pub fn new(quiet: bool, verbose: bool, no_progress: bool) -> Self {
        let bars = !quiet && !no_progress && std::io::stderr().is_terminal();
        Ui {
            quiet,
            verbose,
            bars,
        }
    }

    /// A normal message.
    pub fn info(&self, msg: impl AsRef<str>) {
        if !self.quiet {
            eprintln!("{}", msg.as_ref());
        }
    }

    /// A message for `-v` only.
    pub fn detail(&self, msg: impl AsRef<str>) {
        if self.verbose {
            eprintln!("{}", msg.as_ref());
        }
    }

    /// A progress bar of `len` steps (hidden when not drawing bars).
    pub fn bar(&self, len: u64, what: &str) -> ProgressBar {
        if !self.bars {
            return ProgressBar::hidden();
        }
        let pb = ProgressBar::new(len);
        pb.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta} {msg}",
            )
            .unwrap()
            .progress_chars("=> "),
        );
        pb.set_prefix(what.to_string());
        pb
    }

    /// Prints through the bar without tearing it.
    pub fn println(&self, pb: &ProgressBar, msg: impl AsRef<str>) {
        if self.quiet {
            return;
        }
        if pb.is_hidden() {
            eprintln!("{}", msg.as_ref());
        } else {
            pb.println(msg.as_ref());
        }
    }
}

/// Writes `text` to stdout. A closed pipe (`imitate list | head -1`) ends the
/// output quietly instead of panicking, as `println!` would.
pub fn stdout(text: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r,
    }
}
