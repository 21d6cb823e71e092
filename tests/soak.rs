//! Issue 22, point 5, the CI part of the soak: ten short realtime runs,
//! each with one role killed and one hung at random (a fixed draw), with
//! `on_failure = "restart"` where a role may restart. Each must end
//! normally or with a named cause, and leave nothing behind. The full soak
//! (100 runs) is `cargo bench --workspace --bench soak`; its table is in
//! docs/reliability.md.

mod common;

use common::soak;

#[test]
fn ten_runs_with_random_kills_and_hangs_end_normally_or_name_their_cause() {
    let dir = common::scratch("soak");
    let outcomes: Vec<soak::Outcome> = soak::plans(soak::SOAK, 22, 10)
        .iter()
        .map(|p| soak::run(p, &dir, std::time::Duration::from_secs(120)))
        .collect();
    let table = soak::table(&outcomes);
    println!("{table}");
    for o in &outcomes {
        assert!(
            !matches!(o.ending, soak::Ending::Unexplained(_)),
            "run {}: {:?}\n{table}",
            o.plan.index,
            o.ending
        );
        assert!(
            o.leaked_files.is_empty(),
            "run {}: {:?}",
            o.plan.index,
            o.leaked_files
        );
        assert!(
            o.leftover_processes.is_empty(),
            "run {}: {:?}",
            o.plan.index,
            o.leftover_processes
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
