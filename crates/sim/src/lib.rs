//! The in-process harness of atitude: the wiring of the model components
//! without IPC, the summary statistics, the trajectory file and the
//! campaign statistics. `atitude sim` is this crate; the multi-process runtime drives the
//! same components and feeds the same [`Observer`]s from its log.

pub mod campaign;
pub mod exact;
pub mod harness;
pub mod pool;
pub mod profile;
pub mod summary;
pub mod trajectory;

pub use atitude_scenario::{Scenario, ScenarioError};
pub use harness::{Components, Observer, StepRecord, run};
pub use summary::{Accumulator, Summary, Verdict};
