//! `cargo bench --workspace --bench lockstep`: simulated seconds per wall
//! second of the multi-process lockstep loop on the nominal scenario over
//! one orbit, next to the in-process figure and to a raw iceoryx2 ping-pong
//! measured in the same run.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use atitude_runtime::domain::Domain;
use atitude_runtime::pingpong;
use atitude_sim::{Accumulator, Components, Scenario};

const ORBIT_S: f64 = 6180.0;
const REPEATS: usize = 3;
const PINGS: usize = 20_000;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn pct(v: &[u64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_unstable();
    s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1] as f64
}

/// Loop throughput from the plant's log line, and the launcher's wall time.
fn multi(root: &Path, spin_us: u64, dir: &Path) -> (f64, f64) {
    let sc = dir.join(format!("spin{spin_us}.toml"));
    std::fs::write(
        &sc,
        format!("name = \"nominal\"\nseed = 101\nduration_s = {ORBIT_S}\n[runtime]\nspin_us = {spin_us}\n"),
    )
    .expect("scenario");
    let _ = root;
    let out = dir.join(format!("run{spin_us}"));
    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_atitude"))
        .arg("run")
        .arg(&sc)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("atitude run");
    let wall = t0.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = std::fs::read_to_string(out.join("logs/plant.log")).expect("plant log");
    let rate = log
        .split("sim_s_per_wall_s=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse::<f64>().ok())
        .expect("plant reports its loop rate");
    (rate, ORBIT_S / wall)
}

fn pingpong_row(spin: Duration) -> (f64, f64, f64) {
    let domain = Domain::unique();
    let pinger = pingpong::Pinger::new(&domain).expect("ping side");
    let mut child = Command::new(std::env::current_exe().expect("bench exe"))
        .args([
            "--pong",
            domain.name(),
            &PINGS.to_string(),
            &(spin.as_micros().to_string()),
        ])
        .env("ATITUDE_DOMAIN", domain.name())
        .spawn()
        .expect("pong process");
    let rtt = pinger.run(PINGS - 1000, 1000, spin).expect("ping-pong");
    let _ = child.wait();
    drop(pinger);
    domain.remove_all();
    (
        pct(&rtt, 0.5) / 2e3,
        pct(&rtt, 0.99) / 2e3,
        pct(&rtt, 0.5) / 1e3,
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--pong") {
        let domain = Domain::new(&args[i + 1]).expect("domain");
        let n: usize = args[i + 2].parse().expect("n");
        let spin = Duration::from_micros(args[i + 3].parse().expect("spin"));
        pingpong::pong(&domain, n, spin).expect("pong");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let sc = Scenario::load(&root.join("launch/nominal.toml"))
        .expect("nominal")
        .with_overrides(None, Some(ORBIT_S))
        .expect("valid");
    let mut inproc = Vec::new();
    for _ in 0..5 {
        let mut c = Components::new(&sc).expect("components");
        let t0 = Instant::now();
        let mut acc = Accumulator::new(&sc.summary, sc.n_steps() as usize + 1);
        atitude_sim::run(&mut c, sc.n_steps(), &mut acc);
        std::hint::black_box(acc.summary());
        inproc.push(ORBIT_S / t0.elapsed().as_secs_f64());
    }
    let dir = std::env::temp_dir().join(format!("atitude-bench-lockstep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut rows = Vec::new();
    for spin in [50u64, 0] {
        let (mut loops, mut walls) = (Vec::new(), Vec::new());
        for _ in 0..REPEATS {
            let (l, w) = multi(&root, spin, &dir);
            loops.push(l);
            walls.push(w);
        }
        rows.push((spin, median(loops), median(walls)));
    }
    let _ = std::fs::remove_dir_all(&dir);
    let pp_block = pingpong_row(Duration::ZERO);
    let pp_spin = pingpong_row(Duration::from_micros(50));

    println!(
        "lockstep loop, nominal scenario, one orbit ({ORBIT_S} s simulated, 61 801 base steps, 6 181 control periods)"
    );
    println!(
        "{:<58} {:>14} {:>16}",
        "variant", "sim s / wall s", "wall per Δt [µs]"
    );
    let per = |r: f64| 1e6 / r;
    let inp = median(inproc);
    println!(
        "{:<58} {:>14.0} {:>16.1}",
        "in-process (atitude sim, summary, no file)",
        inp,
        per(inp)
    );
    for (spin, l, w) in &rows {
        let name = if *spin == 0 {
            "7 processes, blocking wake-ups (runtime.spin_us = 0)".to_string()
        } else {
            format!("7 processes, spin {spin} µs before blocking (default)")
        };
        println!("{name:<58} {l:>14.0} {:>16.1}", per(*l));
        println!(
            "{:<58} {w:>14.0}",
            "  same, whole `atitude run` incl. start-up and outputs"
        );
    }
    println!();
    println!(
        "raw iceoryx2 ping-pong between two processes, {} round trips, 256-byte payload",
        PINGS - 1000
    );
    println!(
        "{:<58} {:>10} {:>10} {:>10}",
        "", "one-way p50", "p99 [µs]", "RTT p50"
    );
    println!(
        "{:<58} {:>10.1} {:>10.1} {:>10.1}",
        "WaitSet + event, blocking (the loop's wait)", pp_block.0, pp_block.1, pp_block.2
    );
    println!(
        "{:<58} {:>10.1} {:>10.1} {:>10.1}",
        "spin 50 µs with yield, then WaitSet", pp_spin.0, pp_spin.1, pp_spin.2
    );
    println!();
    println!(
        "critical path per control period: 4 hops (plant → sensors → estimator → controller → plant);\n\
         with blocking hops at {:.1} µs that bounds the loop to about {:.0} sim s / wall s",
        pp_block.0,
        1e6 / (4.0 * pp_block.0)
    );
    println!(
        "target: >= 10000 sim s / wall s (twice an independent single-process C++ simulator, ~5200)"
    );
}
