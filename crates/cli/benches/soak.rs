//! `cargo bench --workspace --bench soak [-- --runs N --seed S]`: the soak
//! of issue 22 (tests/common/soak.rs): N short realtime runs (default 100),
//! each with one random role killed and one hung at random times, and the
//! table of how they ended (docs/reliability.md).

#[path = "../../../tests/common/mod.rs"]
mod common;

fn main() {
    let runs = common::arg("--runs").unwrap_or(100) as usize;
    let seed = common::arg("--seed").unwrap_or(22);
    let dir = std::env::temp_dir().join(format!("atitude-bench-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let mut outcomes = Vec::new();
    for p in common::soak::plans(seed, runs) {
        let o = common::soak::run(&p, &dir, std::time::Duration::from_secs(120));
        println!(
            "run {:>3}: kill {:<10} at {:>3} s, hang {:<10} at {:>3} s → {:?} ({:.1} s)",
            p.index, p.kill.0, p.kill.1, p.hang.0, p.hang.1, o.ending, o.wall_s
        );
        outcomes.push(o);
    }
    println!("\n{}", common::soak::table(&outcomes));
    let _ = std::fs::remove_dir_all(&dir);
}
