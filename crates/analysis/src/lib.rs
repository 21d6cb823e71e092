//! What atitude makes of a run, once it has run:
//!
//! - [`runlog`]: the summary and `trajectory.csv` of a run, from the
//!   in-process loop or from the recorder's log (the same observers);
//! - [`latency`]: per-hop and end-to-end latency, period jitter and
//!   deadline misses, from the message headers in the log, hops derived
//!   from the loop's graph;
//! - [`report`]: `report.md` and the plots of a run folder;
//! - [`campaign`]: the campaign folder (CSV files, plots, report);
//! - [`diff`]: the comparison behind `atitude replay`;
//! - [`plot`]: what every plot shares.
//!
//! No IPC: everything here reads values and files.

pub mod campaign;
pub mod diff;
pub mod latency;
pub mod layout;
pub mod plot;
pub mod report;
pub mod runlog;
