//! A progress bar for long runs: simulated time and the rate against the
//! wall clock. It appears only on a terminal and only once a run has taken
//! more than two seconds.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The bar of one run.
pub struct Bar {
    bar: ProgressBar,
    start: Instant,
    shown: std::cell::Cell<bool>,
    tty: bool,
    step_s: f64,
}

impl Bar {
    /// A bar over `n_steps` base steps of a `duration_s` run.
    pub fn new(n_steps: u64, duration_s: f64) -> Self {
        let bar = ProgressBar::with_draw_target(Some(n_steps.max(1)), ProgressDrawTarget::hidden());
        bar.set_style(
            ProgressStyle::with_template(
                "  {bar:40.cyan/blue} {percent:>3}% {msg} [{elapsed_precise}, {eta} left]",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Self {
            bar,
            start: Instant::now(),
            shown: std::cell::Cell::new(false),
            tty: std::io::stdout().is_terminal(),
            step_s: duration_s / n_steps.max(1) as f64,
        }
    }

    /// Never show this bar (a run inside a campaign).
    pub fn hide(&self) {
        self.shown.set(true);
    }

    /// The run has reached base step `k`.
    pub fn set(&self, k: u64) {
        if self.tty && !self.shown.get() && self.start.elapsed() > Duration::from_secs(2) {
            self.bar
                .set_draw_target(ProgressDrawTarget::stdout_with_hz(10));
            self.shown.set(true);
        }
        let sim = k as f64 * self.step_s;
        let rate = sim / self.start.elapsed().as_secs_f64().max(1e-9);
        self.bar
            .set_message(format!("t = {sim:.0} s simulated, {rate:.0}× real time"));
        self.bar.set_position(k);
    }

    /// Remove the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// An observer that moves a bar, for the in-process loop.
pub struct Follow<'a>(pub &'a Bar);

impl atitude_sim::harness::Observer for Follow<'_> {
    fn on_step(&mut self, rec: &atitude_sim::StepRecord<'_>) {
        if rec.truth.k.is_multiple_of(4096) {
            self.0.set(rec.truth.k);
        }
    }
}

/// The bar of a campaign: runs done, failures so far.
pub struct RunsBar {
    bar: ProgressBar,
    start: Instant,
}

impl RunsBar {
    /// A bar over `runs` runs, drawn on a terminal only.
    pub fn new(runs: usize) -> Self {
        let target = if std::io::stdout().is_terminal() {
            ProgressDrawTarget::stdout_with_hz(10)
        } else {
            ProgressDrawTarget::hidden()
        };
        let bar = ProgressBar::with_draw_target(Some(runs as u64), target);
        bar.set_style(
            ProgressStyle::with_template(
                "  {bar:40.cyan/blue} {pos}/{len} runs {msg} [{elapsed_precise}, {eta} left]",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Self {
            bar,
            start: Instant::now(),
        }
    }

    /// One more run finished; `failed` so far. Off a terminal (a batch
    /// job's log), a line at every tenth of the runs.
    pub fn done(&self, failed: usize) {
        if failed > 0 {
            self.bar.set_message(format!("({failed} failed)"));
        }
        self.bar.inc(1);
        let (pos, len) = (self.bar.position(), self.bar.length().unwrap_or(0));
        if self.bar.is_hidden() && len >= 20 && pos * 10 / len > (pos - 1) * 10 / len {
            println!(
                "  {pos}/{len} runs ({} %), {failed} failed, {:.0} s",
                pos * 100 / len,
                self.start.elapsed().as_secs_f64()
            );
        }
    }

    /// Print a line above the bar.
    pub fn println(&self, line: &str) {
        if self.bar.is_hidden() {
            println!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    /// Remove the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
