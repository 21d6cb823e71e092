//! `cargo bench --workspace --bench campaign`: Monte Carlo throughput, runs
//! of one orbit (6180 s) per minute, in process with 1 and 2 jobs and as
//! seven-process lockstep loops with 1 and 2 jobs; then how often a
//! 20-run campaign of the (consistent) baseline filter passes each T4
//! criterion of method.md §10.2, over 50 disjoint blocks of seeds.

use std::path::Path;
use std::time::Instant;

use atitude_launch::campaign::{Plan, run_campaign};
use atitude_sim::Scenario;
use atitude_sim::campaign::{InProcess, campaign};

const ORBIT_S: f64 = 6180.0;

fn nominal(root: &Path) -> Scenario {
    let mut sc = Scenario::load(&root.join("launch/nominal.toml")).expect("nominal scenario");
    sc.duration_s = ORBIT_S;
    sc
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let sc = nominal(&root);
    let tmp = std::env::temp_dir().join(format!("atitude-bench-mc-{}", std::process::id()));
    println!("Monte Carlo throughput, nominal scenario, one orbit ({ORBIT_S} s) per run");
    println!("| mode | jobs | runs | wall [s] | runs per minute |");
    println!("|---|---|---|---|---|");
    for (mode, runs, mp) in [
        ("in process", 16usize, false),
        ("seven processes, lockstep", 4, true),
    ] {
        for jobs in [1usize, 2] {
            let plan = Plan {
                runs,
                range: 0..runs,
                jobs,
                multiprocess: mp.then(|| tmp.join(format!("j{jobs}"))),
                verbose: false,
            };
            let t0 = Instant::now();
            let ran = run_campaign(&sc, &plan);
            let wall = t0.elapsed().as_secs_f64();
            assert_eq!(ran.campaign.runs_failed, 0, "{}", ran.campaign);
            println!(
                "| {mode} | {jobs} | {runs} | {wall:.2} | {:.0} |",
                runs as f64 / wall * 60.0
            );
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);

    // how often does a consistent filter pass T4 with N = 20?
    let mut sc = Scenario::load(&root.join("launch/nominal.toml")).expect("nominal scenario");
    let blocks = 50u64;
    let mut pass = [0u32; 5];
    for b in 0..blocks {
        sc.seed = 101 + 20 * b;
        let c = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
        let t4 = c.consistency.expect("T4 figures");
        for (i, ok) in [
            t4.nees_band_ok,
            t4.nees_mean_ok,
            t4.fig4_ok,
            t4.ratio_ok,
            t4.consistent,
        ]
        .into_iter()
        .enumerate()
        {
            pass[i] += ok as u32;
        }
    }
    println!();
    println!(
        "T4 with N = 20 on the baseline ({} s), {blocks} disjoint blocks of seeds from 101: blocks passing",
        sc.duration_s
    );
    println!(
        "| NEES in band ≥ 90 % | NEES mean 6 ± 10 % | ±1σ, ±3σ (Fig. 4) | rms(e)/rms(√P) | all four |"
    );
    println!("|---|---|---|---|---|");
    println!(
        "| {}/{blocks} | {}/{blocks} | {}/{blocks} | {}/{blocks} | {}/{blocks} |",
        pass[0], pass[1], pass[2], pass[3], pass[4]
    );
}
