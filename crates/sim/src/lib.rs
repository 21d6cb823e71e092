//! The in-process harness of atitude: scenario files, the wiring of the
//! model components without IPC, the summary statistics and the trajectory
//! file. `atitude sim` is this crate; the multi-process runtime drives the
//! same components and feeds the same [`Observer`]s from its log.

pub mod campaign;
pub mod harness;
pub mod profile;
pub mod scenario;
pub mod summary;
pub mod trajectory;

pub use harness::{Components, Observer, StepRecord, run};
pub use scenario::{Scenario, ScenarioError};
pub use summary::{Accumulator, Summary};
