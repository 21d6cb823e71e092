//! Running the atitude loop as processes, and everything around a run:
//!
//! - [`specs`]: the processes of a run, derived from the loop's graph
//!   (executables, arguments, restarts, priorities, CPUs), and the checks
//!   before anything starts;
//! - [`supervisor`]: starting, watching and stopping them;
//! - [`session`]: what the launcher watches while the loop runs (progress,
//!   the hang watchdog, injected kills and hangs, dead nodes);
//! - [`watchdog`]: the hang watchdog's pure core, its table derived from
//!   the graph;
//! - [`run`]: `atitude run` from start to outcome;
//! - [`replay`]: one role fed its recorded inputs again;
//! - [`campaign`], [`matrix`]: Monte Carlo campaigns and the robustness
//!   matrix; [`shard`]: a campaign split into shards, and their exact merge;
//! - [`progress`]: the progress bars.

pub mod campaign;
pub mod matrix;
pub mod progress;
pub mod replay;
pub mod run;
pub mod rundir;
pub mod session;
pub mod shard;
pub mod specs;
pub mod supervisor;
pub mod watchdog;

pub use run::{Finished, Options, Outcome, run, run_observed};
