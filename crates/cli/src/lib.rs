//! The `atitude` package: the command-line program (`atitude sim`, `run`,
//! `export`, `clean`), the launcher behind `atitude run`, and what the seven
//! thin processes of the loop share ([`app`]).

pub mod app;
pub mod latency;
pub mod launch;
pub mod mc;
pub mod progress;
pub mod replay;
pub mod report;
pub mod runlog;
pub mod watchdog;
