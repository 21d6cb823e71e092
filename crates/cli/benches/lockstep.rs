//! `cargo bench --workspace --bench lockstep`: simulated seconds per wall
//! second of the multi-process lockstep loop on the nominal scenario over
//! one orbit, next to the in-process figure and to a raw iceoryx2 ping-pong
//! measured in the same run; each variant's period against its bound (four
//! hops of the ping-pong and the in-process compute), the whole command's
//! wall time against its processes', and each role's wakes, polls and CPU
//! time per control period (from its `loop ended` log line).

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

/// What one multi-process run gave: the loop rate from the plant's log
/// line, the launcher's wall time, the processes' wall time (its
/// `N processes, … X s wall` line), and each role's `loop ended` counts
/// (wakes, polls, CPU s).
struct Multi {
    loop_rate: f64,
    whole_rate: f64,
    processes_wall_s: f64,
    whole_wall_s: f64,
    roles: Vec<(String, [f64; 3])>,
}

/// The last `loop ended` line of a role's log: wakes, polls, CPU s.
fn loop_counts(log: &str) -> Option<[f64; 3]> {
    let line = log.lines().rev().find(|l| l.contains("loop ended"))?;
    let field = |k: &str| {
        line.split(&format!("{k}="))
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse::<f64>().ok())
    };
    Some([field("wakes")?, field("polls")?, field("cpu_s")?])
}

/// One run of the nominal orbit with `runtime` lines added.
fn multi(runtime: &str, tag: &str, dir: &Path) -> Multi {
    let sc = dir.join(format!("{tag}.toml"));
    std::fs::write(
        &sc,
        format!("name = \"nominal\"\nseed = 101\nduration_s = {ORBIT_S}\n[runtime]\n{runtime}\n"),
    )
    .expect("scenario");
    let out = dir.join(format!("run-{tag}"));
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
    let stdout = String::from_utf8_lossy(&o.stdout);
    let processes_wall_s = stdout
        .lines()
        .find(|l| l.contains("messages logged"))
        .and_then(|l| l.split(" s wall").next())
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|s| s.parse::<f64>().ok())
        .expect("the launcher reports the processes' wall time");
    let mut roles = Vec::new();
    for r in atitude_msgs::graph::LOOP.roles().iter().map(|r| r.name) {
        let text = std::fs::read_to_string(out.join(format!("logs/{r}.log"))).unwrap_or_default();
        if let Some(c) = loop_counts(&text) {
            roles.push((r.to_string(), c));
        }
    }
    let _ = std::fs::remove_dir_all(&out);
    Multi {
        loop_rate: rate,
        whole_rate: ORBIT_S / wall,
        processes_wall_s,
        whole_wall_s: wall,
        roles,
    }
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
    // the launcher's placement (on a machine with fewer CPUs than
    // processes, the loop on one CPU and the recorder beside it), the
    // kernel's (every CPU named), and blocking hops
    let all_cpus = atitude_runtime::sched::allowed_cpus()
        .map(|c| format!("{c:?}"))
        .unwrap_or_else(|_| "[0]".into());
    let variants = [
        (
            "7 processes, spin 50 µs (default; the launcher's placement)".to_string(),
            String::new(),
        ),
        (
            format!("7 processes, spin 50 µs, runtime.cpus = {all_cpus} (the kernel's)"),
            format!("cpus = {all_cpus}"),
        ),
        (
            "7 processes, blocking wake-ups (runtime.spin_us = 0)".to_string(),
            "spin_us = 0".to_string(),
        ),
    ];
    let mut rows = Vec::new();
    for (i, (name, runtime)) in variants.iter().enumerate() {
        let runs: Vec<Multi> = (0..REPEATS)
            .map(|r| multi(runtime, &format!("v{i}-{r}"), &dir))
            .collect();
        rows.push((name.clone(), runs));
    }
    let _ = std::fs::remove_dir_all(&dir);
    let pp_block = pingpong_row(Duration::ZERO);
    let pp_spin = pingpong_row(Duration::from_micros(50));
    let local = {
        let domain = Domain::unique();
        let c = pingpong::local_costs(&domain, 100_000).expect("local costs");
        domain.remove_all();
        c
    };
    // a control period's messages on the chain (the recorder's reads are
    // off it): 10 truths, 10 of each sensor, 10 estimates, 1 command
    // published; each truth read by the three sensors, each sensor's and
    // each estimate read once, the command once
    let (pubs, reads, notifies) = (51.0, 81.0, 6.0);
    let chain_ipc_us = (pubs * local.publish_ns
        + reads * local.receive_ns
        + notifies * (local.notify_ns + local.take_event_ns))
        / 1e3;

    let per = |r: f64| 1e6 / r;
    let inp = median(inproc);
    let compute_us = per(inp);
    let bound_spin = 4.0 * pp_spin.0 + compute_us;
    let bound_block = 4.0 * pp_block.0 + compute_us;
    println!(
        "lockstep loop, nominal scenario, one orbit ({ORBIT_S} s simulated, 61 801 base steps, 6 181 control periods); medians of {REPEATS} runs"
    );
    println!(
        "{:<66} {:>10} {:>10} {:>9} {:>9}",
        "variant", "sim s/s", "µs / Δt", "× bound", "whole ×"
    );
    println!(
        "{:<66} {:>10.0} {:>10.1}",
        "in-process (atitude sim, summary, no file): the compute", inp, compute_us
    );
    for (name, runs) in &rows {
        let l = median(runs.iter().map(|m| m.loop_rate).collect());
        let w = median(runs.iter().map(|m| m.whole_rate).collect());
        let whole_x = median(
            runs.iter()
                .map(|m| m.whole_wall_s / m.processes_wall_s)
                .collect(),
        );
        let bound = if name.contains("blocking") {
            bound_block
        } else {
            bound_spin
        };
        println!(
            "{name:<66} {l:>10.0} {:>10.1} {:>9.2} {whole_x:>9.2}",
            per(l),
            per(l) / bound
        );
        println!(
            "{:<66} {w:>10.0}",
            "  the whole `atitude run` (start-up, loop, outputs)"
        );
    }
    println!();
    println!(
        "bound per control period: 4 hops (plant → sensors → estimator → controller → plant) + the compute"
    );
    println!(
        "  spinning: 4 × {:.1} µs + {compute_us:.1} µs = {bound_spin:.1} µs (target: ≤ 2× it, ≤ {:.0} µs)",
        pp_spin.0,
        2.0 * bound_spin
    );
    println!(
        "  blocking: 4 × {:.1} µs + {compute_us:.1} µs = {bound_block:.1} µs",
        pp_block.0
    );
    println!(
        "  with the period's messages too: {pubs:.0} publishes × {:.0} ns + {reads:.0} receives × {:.0} ns + {notifies:.0} notify/take × {:.0} ns = {chain_ipc_us:.1} µs \
         (one process, no wait): {:.1} µs spinning, so × bound {:.2} at the default's period",
        local.publish_ns,
        local.receive_ns,
        local.notify_ns + local.take_event_ns,
        bound_spin + chain_ipc_us,
        rows.first()
            .map(|(_, runs)| per(median(runs.iter().map(|m| m.loop_rate).collect())))
            .unwrap_or(f64::NAN)
            / (bound_spin + chain_ipc_us)
    );
    println!(
        "whole ×: the whole command's wall time over its processes' (start-up and loop; target ≤ 1.3)"
    );
    println!();
    println!("per control period, each role (median run of the default variant):");
    println!(
        "{:<12} {:>8} {:>8} {:>12} {:>10}",
        "role", "wakes", "polls", "CPU [µs]", "CPU share"
    );
    let periods = ORBIT_S;
    if let Some((_, runs)) = rows.first() {
        let mut by_rate: Vec<&Multi> = runs.iter().collect();
        by_rate.sort_by(|a, b| a.loop_rate.total_cmp(&b.loop_rate));
        let m = by_rate[by_rate.len() / 2];
        let loop_s = ORBIT_S / m.loop_rate;
        for (role, [wakes, polls, cpu]) in &m.roles {
            println!(
                "{role:<12} {:>8.2} {:>8.2} {:>12.1} {:>9.0} %",
                wakes / periods,
                polls / periods,
                cpu * 1e6 / periods,
                100.0 * cpu / loop_s
            );
        }
        println!(
            "(CPU: the process's whole life, start-up included; share: of the loop's wall time, {loop_s:.2} s)"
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
}
