//! `cargo bench -p atitude --bench realtime`: the realtime loop at 100 Hz
//! and at 1 kHz for 30 s each, side by side with a raw iceoryx2 chain of the
//! same number of hops and a raw timer wake-up measured in the same run
//! (half just before the loop, half just after).
//! Per-hop and end-to-end latency percentiles, period jitter, deadline misses.
//! Each rate runs three times, the baselines alike: at the default policy;
//! (where permitted) at `SCHED_FIFO` (`runtime.realtime_priority`); and on
//! one CPU with a spinning plant (`runtime.cpus = [c]`,
//! `runtime.plant_spin_us` = one period).

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use atitude_runtime::domain::Domain;
use atitude_runtime::pingpong::{RingMember, TimerRun, timer_jitter};
use atitude_runtime::sched;

const HOPS: usize = 4;
/// The plant's priority in the SCHED_FIFO runs.
const PRIORITY: i32 = 80;

fn pct(v: &[u64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_unstable();
    s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1] as f64 / 1e3
}

/// A raw ring of HOPS processes paced at `period`, `n` traversals: latencies, ns.
/// The members inherit the calling thread's CPUs.
fn raw_chain(period: Duration, n: usize, cfg: Config) -> Vec<u64> {
    let domain = Domain::unique();
    let driver = RingMember::new(&domain, 0, HOPS).expect("ring driver");
    let exe = std::env::current_exe().expect("bench exe");
    let kids: Vec<_> = (1..HOPS)
        .map(|i| {
            let mut c = Command::new(&exe);
            c.args(["--ring-member", domain.name(), &i.to_string()]);
            if let Some(p) = cfg.prio {
                c.arg((p - 4 + i as i32).to_string());
            }
            c.spawn().expect("ring member")
        })
        .collect();
    let lat = driver.drive(n, period, cfg.spin(period)).expect("ring");
    for mut k in kids {
        let _ = k.wait();
    }
    drop(driver);
    domain.remove_all();
    lat
}

/// One bench configuration, for the loop and its baselines alike.
#[derive(Clone, Copy)]
struct Config {
    /// `Some(P)`: `runtime.realtime_priority = P` for the loop, and the same
    /// priorities for the baselines (the driver and the timer at P, like the
    /// plant; ring member i at P − 4 + i, like sensor, estimator,
    /// controller). `None`: the default policy.
    prio: Option<i32>,
    /// `Some(c)`: the loop's roles on CPU c (`runtime.cpus = [c]`) and the
    /// plant spinning a whole period to each tick (`runtime.plant_spin_us`);
    /// the timer, the driver and the ring members on c too, the timer and
    /// the driver spinning alike.
    one_cpu: Option<usize>,
}

impl Config {
    fn label(self) -> String {
        match (self.prio, self.one_cpu) {
            (Some(p), _) => format!("SCHED_FIFO, runtime.realtime_priority = {p}"),
            (None, Some(c)) => format!(
                "one CPU, spinning plant: runtime.cpus = [{c}], runtime.plant_spin_us = one period (SCHED_OTHER)"
            ),
            (None, None) => "default scheduling (SCHED_OTHER)".into(),
        }
    }

    fn tag(self) -> String {
        match (self.prio, self.one_cpu) {
            (Some(p), _) => format!("fifo{p}"),
            (None, Some(c)) => format!("cpu{c}-spin"),
            (None, None) => "other".into(),
        }
    }

    /// The `[runtime]` lines of the loop's scenario.
    fn runtime_lines(self, period: Duration) -> String {
        match (self.prio, self.one_cpu) {
            (Some(p), _) => format!("realtime_priority = {p}\n"),
            (None, Some(c)) => format!(
                "cpus = [{c}]\nplant_spin_us = {}\n",
                period.as_micros().min(1_000_000)
            ),
            (None, None) => String::new(),
        }
    }

    /// How long before each tick the plant, the timer and the driver spin.
    fn spin(self, period: Duration) -> Duration {
        if self.one_cpu.is_some() {
            period
        } else {
            Duration::ZERO
        }
    }
}

/// The raw timer and the raw chain under `cfg`, with the loop's processes
/// gone: half of each baseline is taken before the loop and half after, so
/// that a machine whose speed drifts shows it.
fn baselines(
    period: Duration,
    n_timer: usize,
    n_chain: usize,
    cfg: Config,
) -> (TimerRun, Vec<u64>) {
    let all = sched::allowed_cpus().expect("this thread's CPUs");
    if let Some(p) = cfg.prio {
        sched::fifo(p).expect("SCHED_FIFO for the baselines");
    }
    if let Some(c) = cfg.one_cpu {
        sched::set_affinity_raw(&sched::CpuSet::of(&[c]).expect("cpu")).expect("pin the baselines");
    }
    let timer = timer_jitter(period, n_timer, cfg.spin(period));
    let chain = raw_chain(period, n_chain, cfg);
    if cfg.prio.is_some() {
        sched::other().expect("back to SCHED_OTHER");
    }
    if cfg.one_cpu.is_some() {
        sched::set_affinity_raw(&sched::CpuSet::of(&all).expect("cpus")).expect("unpin");
    }
    (timer, chain)
}

/// The realtime bench: the loop at each rate, under each configuration, with
/// its baselines.
#[derive(clap::Parser)]
struct Args {
    /// Wall seconds of loop per rate and configuration (the figure is
    /// 30; at 100 Hz that gives 300 end-to-end samples, so p99 is the third
    /// largest).
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// Base rates, Hz.
    #[arg(long, value_delimiter = ',', default_values_t = [100.0, 1000.0])]
    rates: Vec<f64>,
    /// Which configurations to run, comma-separated: `other` (default
    /// policy), `fifo` (`SCHED_FIFO`, where permitted), `cpu` (the loop on
    /// one CPU with a spinning plant), or `all`.
    #[arg(long, value_delimiter = ',', default_value = "all", value_parser = ["other", "fifo", "cpu", "all"])]
    scheduling: Vec<String>,
    /// The CPU of the `cpu` configuration (default: the first this process
    /// may use).
    #[arg(long)]
    cpu: Option<usize>,
    /// Passed by `cargo bench`.
    #[arg(long, hide = true)]
    bench: bool,
    /// Internal: run as member of the raw ring (domain, index[, priority]).
    #[arg(long, hide = true, num_args = 2..=3)]
    ring_member: Option<Vec<String>>,
}

/// One rate under one configuration: half of the baselines, the loop for
/// `seconds`, the other half; prints the table.
fn measure(dir: &Path, seconds: f64, rate: f64, cfg: Config) {
    let period = Duration::from_secs_f64(1.0 / rate);
    let tag = format!("rt{rate}-{}", cfg.tag());
    let sc = dir.join(format!("{tag}.toml"));
    let prio_line = cfg.runtime_lines(period);
    std::fs::write(
        &sc,
        format!(
            "name = \"{tag}\"\nseed = 101\nduration_s = {seconds}\nclock = \"realtime\"\n\
             [plant]\nrate_hz = {rate}\n[controller]\nperiod_s = {}\n[summary]\nsteady_state_start_s = 0.0\n\
             [runtime]\n{prio_line}",
            10.0 / rate
        ),
    )
    .expect("scenario");
    let ticks = (seconds * rate) as usize;
    // the raw timer as many ticks as the loop (its misses are rare events);
    // the chain as many traversals as the loop has control periods
    let (n_timer, n_chain) = (ticks, (ticks / 10).max(300));
    let before = baselines(period, n_timer / 2, n_chain / 2, cfg);
    let out = dir.join(&tag);
    let o = Command::new(env!("CARGO_BIN_EXE_atitude"))
        .arg("run")
        .arg(&sc)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("atitude run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("json");
    let lat = &s["latency"];
    let after = baselines(period, n_timer - n_timer / 2, n_chain - n_chain / 2, cfg);
    let drift = format!(
        "baselines before / after the loop, p99 µs: raw chain {:.1} / {:.1}, raw timer {:.1} / {:.1}",
        pct(&before.1, 0.99),
        pct(&after.1, 0.99),
        pct(&before.0.jitter_ns, 0.99),
        pct(&after.0.jitter_ns, 0.99)
    );
    let chain: Vec<u64> = before.1.iter().chain(&after.1).copied().collect();
    let timer = TimerRun {
        jitter_ns: before
            .0
            .jitter_ns
            .iter()
            .chain(&after.0.jitter_ns)
            .copied()
            .collect(),
        late: atitude_runtime::Lateness {
            late: before.0.late.late + after.0.late.late,
            stalls: before.0.late.stalls + after.0.late.stalls,
            worst_behind_ns: before
                .0
                .late
                .worst_behind_ns
                .max(after.0.late.worst_behind_ns),
        },
        ticks: before.0.ticks + after.0.ticks,
    };
    println!(
        "\n=== {rate} Hz base rate (tick {:.0} µs), {} ===",
        1e6 / rate,
        cfg.label()
    );
    println!(
        "{:<46}{:>8}{:>9}{:>9}{:>9}{:>9}{:>9}",
        "[µs]", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    let row = |v: &serde_json::Value| {
        println!(
            "{:<46}{:>8}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>9.1}",
            v["name"].as_str().unwrap_or(""),
            v["count"].as_u64().unwrap_or(0),
            v["p50_us"].as_f64().unwrap_or(f64::NAN),
            v["p90_us"].as_f64().unwrap_or(f64::NAN),
            v["p99_us"].as_f64().unwrap_or(f64::NAN),
            v["p999_us"].as_f64().unwrap_or(f64::NAN),
            v["max_us"].as_f64().unwrap_or(f64::NAN)
        )
    };
    for h in lat["hops"].as_array().into_iter().flatten() {
        row(h);
    }
    for h in lat["end_to_end"].as_array().into_iter().flatten() {
        row(h);
    }
    let raw = |name: &str, v: &[u64]| {
        println!(
            "{name:<46}{:>8}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>9.1}",
            v.len(),
            pct(v, 0.5),
            pct(v, 0.9),
            pct(v, 0.99),
            pct(v, 0.999),
            pct(v, 1.0)
        )
    };
    raw(
        &format!("raw iceoryx2 chain, {HOPS} hops, blocking"),
        &chain,
    );
    for j in lat["jitter"].as_array().into_iter().flatten() {
        row(j);
    }
    raw(
        "raw timer wake-up |actual − nominal|, no work",
        &timer.jitter_ns,
    );
    let e2e_p99 = lat["end_to_end"][0]["p99_us"].as_f64().unwrap_or(f64::NAN);
    let jit_p99 = lat["jitter"][0]["p99_us"].as_f64().unwrap_or(f64::NAN);
    let (c99, t99) = (pct(&chain, 0.99), pct(&timer.jitter_ns, 0.99));
    // misses per 10 000 ticks, so that the loop and a raw timer of another
    // length compare
    let per10k = |n: u64, of: u64| 1e4 * n as f64 / of.max(1) as f64;
    println!("deadline misses (late ticks in stalls, worst behind schedule; late per 10 000):");
    for m in lat["deadline_misses"].as_array().into_iter().flatten() {
        let (n, of) = (
            m["misses"].as_u64().unwrap_or(0),
            m["of"].as_u64().unwrap_or(0),
        );
        println!(
            "  {:<44}{:>6}/{:<6} in {:>4} stalls{}  {:>7.1}",
            m["component"].as_str().unwrap_or(""),
            n,
            of,
            m["stalls"].as_u64().unwrap_or(0),
            m["worst_behind_us"]
                .as_f64()
                .map_or(String::new(), |w| format!(", worst {:>6.2} ms", w / 1e3)),
            per10k(n, of)
        );
    }
    let tl = timer.late;
    println!(
        "  {:<44}{:>6}/{:<6} in {:>4} stalls, worst {:>6.2} ms  {:>7.1}",
        "raw timer, no work (same rule)",
        tl.late,
        timer.ticks,
        tl.stalls,
        tl.worst_behind_ns as f64 / 1e6,
        per10k(tl.late, timer.ticks as u64)
    );
    let p_ns = period.as_nanos() as u64;
    let over = chain.iter().filter(|&&l| l > p_ns).count() as u64;
    println!(
        "  {:<44}{:>6}/{:<6}{:>32.1}",
        "raw chain, way round > 1 period",
        over,
        chain.len(),
        per10k(over, chain.len() as u64)
    );
    println!("{drift}");
    println!(
        "end-to-end p99 / raw chain p99 = {:.2} (target ≤ 1.5); jitter p99 / raw timer p99 = {:.2} (target ≤ 1.5)",
        e2e_p99 / c99,
        jit_p99 / t99
    );
}

fn main() {
    let args = <Args as clap::Parser>::parse();
    if let Some(m) = &args.ring_member {
        let domain = Domain::new(&m[0]).expect("domain");
        let me: usize = m[1].parse().expect("index");
        if let Some(p) = m.get(2) {
            sched::fifo(p.parse().expect("priority")).expect("SCHED_FIFO for a ring member");
        }
        RingMember::new(&domain, me, HOPS)
            .expect("member")
            .forward()
            .expect("forward");
        return;
    }
    let dir = std::env::temp_dir().join(format!("atitude-bench-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    // SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit: try it here
    let fifo = std::thread::spawn(|| sched::fifo(PRIORITY).map_err(|e| e.to_string()))
        .join()
        .expect("probe thread");
    println!(
        "realtime loop, nominal scenario, pace 1, {} s per rate and configuration; control every 10 base steps",
        args.seconds
    );
    let want = |c: &str| args.scheduling.iter().any(|s| s == c || s == "all");
    let mut configs: Vec<Config> = Vec::new();
    let plain = Config {
        prio: None,
        one_cpu: None,
    };
    if want("other") {
        configs.push(plain);
    }
    if want("fifo") {
        match &fifo {
            Ok(()) => configs.push(Config {
                prio: Some(PRIORITY),
                ..plain
            }),
            Err(e) => println!("SCHED_FIFO runs skipped: {e}"),
        }
    }
    if want("cpu") {
        let first = sched::allowed_cpus().expect("this process's CPUs")[0];
        configs.push(Config {
            one_cpu: Some(args.cpu.unwrap_or(first)),
            ..plain
        });
    }
    for &rate in &args.rates {
        for &cfg in &configs {
            measure(&dir, args.seconds, rate, cfg);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
