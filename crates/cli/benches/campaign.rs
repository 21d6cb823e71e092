//! `cargo bench --workspace --bench campaign`: Monte Carlo throughput, runs
//! of one orbit (6180 s) per minute, in process with 1 and 2 jobs and as
//! seven-process lockstep loops with 1 and 2 jobs; then how often a
//! 20-run campaign of the (consistent) baseline filter passes each T4
//! criterion of method.md §10.2, over 50 disjoint blocks of seeds; then
//! the scale of issue 21: `atitude mc` of 100, 1,000 and 10,000 one-orbit
//! runs on 2 jobs, its runs per minute and its peak resident set (its
//! VmHWM), which must stay flat. `-- --scale 100,1000` picks the sizes;
//! `-- scale` runs only that table.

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

/// `atitude mc` of `runs` one-orbit runs on 2 jobs: wall s, runs per
/// minute as it prints them, and its peak resident set in MB, as it prints
/// it (its own VmHWM). Not `wait4`'s `ru_maxrss`: Linux carries the
/// parent's resident set at the fork into the child's maximum, and this
/// bench has grown by then.
fn mc_scale(root: &Path, runs: usize, out: &Path) -> (f64, f64, f64) {
    let t0 = Instant::now();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_atitude"))
        .arg("mc")
        .arg(root.join("launch/nominal.toml"))
        .args([
            "--runs",
            &runs.to_string(),
            "--duration",
            "6180",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(out)
        .stderr(std::process::Stdio::inherit())
        .output()
        .expect("atitude mc runs");
    let wall = t0.elapsed().as_secs_f64();
    assert!(o.status.success(), "atitude mc --runs {runs} failed");
    let text = String::from_utf8_lossy(&o.stdout);
    let number_before = |what: &str| -> f64 {
        text.lines()
            .find_map(|l| {
                let (a, _) = l.split_once(what)?;
                a.rsplit(' ').next()?.parse::<f64>().ok()
            })
            .unwrap_or_else(|| panic!("no `{what}` in the output of atitude mc"))
    };
    let per_minute = number_before(" runs per minute");
    let rss_mb = text
        .lines()
        .find_map(|l| {
            l.split_once("peak memory ")?
                .1
                .strip_suffix(" MB")?
                .parse()
                .ok()
        })
        .expect("the peak memory");
    (wall, per_minute, rss_mb)
}

fn scale(root: &Path, sizes: &[usize]) {
    let tmp = std::env::temp_dir().join(format!("atitude-bench-scale-{}", std::process::id()));
    println!(
        "Campaign scale (issue 21): atitude mc launch/nominal.toml --runs N --duration 6180 --jobs 2"
    );
    println!(
        "| runs | wall [s], whole command | runs per minute (campaign) | whole command | peak RSS [MB] |"
    );
    println!("|---|---|---|---|---|");
    for &n in sizes {
        let (wall, per_minute, rss) = mc_scale(root, n, &tmp.join(n.to_string()));
        println!(
            "| {n} | {wall:.1} | {per_minute:.0} | {:.0} | {rss:.0} |",
            n as f64 / wall * 60.0
        );
    }
    println!(
        "targets: peak RSS ≤ 200 MB at 10,000 runs, flat in N; runs per minute ≥ the unbounded campaign's (2,200–4,400 by machine)"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let args: Vec<String> = std::env::args().collect();
    let sizes: Vec<usize> = args
        .iter()
        .position(|a| a == "--scale")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![100, 1000, 10_000]);
    if args.iter().any(|a| a == "scale") {
        scale(&root, &sizes);
        return;
    }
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
    println!();
    scale(&root, &sizes);
}
