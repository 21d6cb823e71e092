//! `cargo bench --workspace --bench soak [-- --runs N --seed S --recovery]`:
//! the soak of issue 22 (tests/common/soak.rs): N short realtime runs
//! (default 100), each with one random role killed and one hung at random
//! times, and the table of how they ended (docs/reliability.md). With
//! `--recovery`, issue 33's campaign instead: 800 s runs, both faults in
//! the steady-state window on the roles that restart, and how many still
//! meet the requirements; `--no-bounded-correction` runs the same draw with
//! `controller.recovery = false`, to see what the correction does.

#[path = "../../../tests/common/mod.rs"]
mod common;

fn main() {
    let runs = common::arg("--runs").unwrap_or(100) as usize;
    let seed = common::arg("--seed").unwrap_or(22);
    let dir = std::env::temp_dir().join(format!("atitude-bench-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let kind = if std::env::args().any(|a| a == "--recovery") {
        common::soak::RECOVERY
    } else {
        common::soak::SOAK
    };
    // a run lasts duration / pace of wall time; the rest is start-up, a
    // hung recorder's minute, and room for a busy machine
    let deadline = std::time::Duration::from_secs_f64(kind.duration_s / common::soak::PACE + 110.0);
    let mut outcomes = Vec::new();
    let bounded = !std::env::args().any(|a| a == "--no-bounded-correction");
    for mut p in common::soak::plans(kind, seed, runs) {
        p.bounded_correction = bounded;
        let o = common::soak::run(&p, &dir, deadline);
        println!(
            "run {:>3}: kill {:<10} at {:>3} s, hang {:<10} at {:>3} s → {:?} ({:.1} s)",
            p.index, p.kill.0, p.kill.1, p.hang.0, p.hang.1, o.ending, o.wall_s
        );
        outcomes.push(o);
    }
    println!("\n{}", common::soak::table(&outcomes));
    let _ = std::fs::remove_dir_all(&dir);
}
