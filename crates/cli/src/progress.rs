//! Progress bars and logging set-up: one factory, hidden when quiet or not a terminal.

use std::io::IsTerminal;
use std::time::Duration;

use std::collections::HashMap;

use indicatif::{ProgressBar, ProgressStyle};
use steerlab_data::progress::{Progress, Show};
use tracing_subscriber::EnvFilter;

/// Installs the tracing subscriber (stderr; `RUST_LOG` overrides `-v`/`-q`).
pub fn init_logging(verbose: u8, quiet: bool) {
    let default = match (quiet, verbose) {
        (true, _) => "warn",
        (false, 0) => "warn",
        (false, 1) => "info",
        _ => "debug",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .without_time()
        .try_init();
}

/// User-interface settings shared by the subcommands.
pub struct Ui {
    quiet: bool,
    tty: bool,
}

impl Ui {
    /// Settings for this process.
    pub fn new(quiet: bool) -> Self {
        Self {
            quiet,
            tty: std::io::stderr().is_terminal(),
        }
    }

    /// A progress bar of `len` steps, hidden when quiet or stderr is not a terminal.
    pub fn bar(&self, len: u64, what: &str) -> ProgressBar {
        if self.quiet || !self.tty {
            return ProgressBar::hidden();
        }
        let pb = ProgressBar::new(len);
        pb.set_style(
            ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} {per_sec} eta {eta}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        pb.set_message(what.to_string());
        pb.enable_steady_tick(Duration::from_millis(200));
        pb
    }

    /// Whether normal output is wanted.
    pub fn verbose(&self) -> bool {
        !self.quiet
    }
}

/// Draws the libraries' events ([`Show`]): bars by id, lines where they go.
pub struct Display<'a> {
    ui: &'a Ui,
    bars: HashMap<&'static str, ProgressBar>,
}

impl<'a> Display<'a> {
    /// A display for `ui`.
    pub fn new(ui: &'a Ui) -> Self {
        Self {
            ui,
            bars: HashMap::new(),
        }
    }

    /// Shows one event.
    pub fn event(&mut self, e: &impl Progress) {
        for s in e.show() {
            match s {
                Show::Bar {
                    id,
                    label,
                    total,
                    position,
                    message,
                } => {
                    let ui = self.ui;
                    let bar = self.bars.entry(id).or_insert_with(|| ui.bar(total, &label));
                    bar.set_length(total);
                    bar.set_position(position);
                    message.into_iter().for_each(|m| bar.set_message(m));
                }
                Show::Step(id) => self.bars.get(id).iter().for_each(|b| b.inc(1)),
                Show::Clear(id) => self
                    .bars
                    .remove(id)
                    .iter()
                    .for_each(ProgressBar::finish_and_clear),
                Show::Log(line) if self.ui.verbose() => eprintln!("{line}"),
                Show::Info(line) if self.ui.verbose() => println!("{line}"),
                Show::Out(line) => println!("{line}"),
                Show::Log(_) | Show::Info(_) => {}
            }
        }
    }
}
