//! Helpers shared by the workspace-level tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use atitude_sim::summary::Summary;
use atitude_sim::{Accumulator, Components, Scenario};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("repository root")
}

/// Load a shipped scenario by its path relative to the root.
pub fn scenario(rel: &str) -> Scenario {
    Scenario::load(&root().join(rel)).unwrap_or_else(|e| panic!("{e}"))
}

/// Run a scenario in process for each seed and pool the statistics.
pub fn pooled(sc: &Scenario, seeds: impl IntoIterator<Item = u64>) -> (Summary, Vec<Summary>) {
    let mut pool: Option<Accumulator> = None;
    let mut each = Vec::new();
    for seed in seeds {
        let mut s = sc.clone();
        s.seed = seed;
        let mut c = Components::new(&s).expect("components");
        let mut acc = Accumulator::new(&s.summary, s.n_steps() as usize + 1);
        atitude_sim::run(&mut c, s.n_steps(), &mut acc);
        each.push(acc.clone().summary());
        match &mut pool {
            None => pool = Some(acc),
            Some(p) => p.merge(&acc),
        }
    }
    (pool.expect("at least one seed").summary(), each)
}
