//! `cargo bench --workspace --bench realtime`: the realtime loop at 100 Hz
//! and at 1 kHz for 30 s each, side by side with a raw iceoryx2 chain of the
//! same number of hops (4, truth to command), a raw graph of the loop's own
//! shape (8 hops: truth to three sensors, the three to the estimator, to the
//! controller, back to the plant) and a raw timer wake-up measured in the
//! same run (half just before the loop, half just after).
//! Per-hop and end-to-end latency percentiles, period jitter, deadline misses,
//! and at the end every run side by side (`--repeat N` runs it all N times).
//! Each rate runs three times, the baselines alike: at the default policy;
//! (where permitted) at `SCHED_FIFO` (`runtime.realtime_priority`); and on
//! one CPU with a spinning plant (`runtime.cpus = [c]`,
//! `runtime.plant_spin_us` = one period).

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use atitude_runtime::domain::Domain;
use atitude_runtime::pingpong::{Member, Shape, TimerRun, timer_jitter};
use atitude_runtime::sched;

/// The raw chain: a ring of 4 processes, as many hops as from truth to the
/// plant's command.
const CHAIN: Shape = Shape::Ring(4);
/// The plant's priority in the SCHED_FIFO runs.
const PRIORITY: i32 = 80;

fn pct(v: &[u64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_unstable();
    s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1] as f64 / 1e3
}

/// The shapes of the raw baselines by their `--member` names.
const SHAPES: [(&str, Shape); 2] = [("ring", CHAIN), ("loop", Shape::Loop)];

/// `shape`'s `--member` name.
fn shape_tag(shape: Shape) -> &'static str {
    SHAPES
        .iter()
        .find(|(_, s)| *s == shape)
        .map_or("?", |(t, _)| t)
}

/// Member `i`'s SCHED_FIFO priority when the driver is at `p`: as the role it
/// stands for (sensor P − 3, estimator P − 2, controller P − 1).
fn member_priority(shape: Shape, i: usize, p: i32) -> i32 {
    match (shape, i) {
        (Shape::Loop, 1..=3) => p - 3,
        (Shape::Loop, 4) => p - 2,
        (Shape::Loop, _) => p - 1,
        (Shape::Ring(n), _) => p - n as i32 + i as i32,
    }
}

/// A raw forwarding graph of `shape` paced at `period`, `n` traversals:
/// latencies, ns. The members inherit the calling thread's CPUs.
fn raw_graph(shape: Shape, period: Duration, n: usize, cfg: Config) -> Vec<u64> {
    let domain = Domain::unique();
    let driver = Member::new(&domain, shape, 0).expect("graph driver");
    let exe = std::env::current_exe().expect("bench exe");
    let kids: Vec<_> = (1..shape.members())
        .map(|i| {
            let mut c = Command::new(&exe);
            c.args(["--member", shape_tag(shape), domain.name(), &i.to_string()]);
            if let Some(p) = cfg.prio {
                c.arg(member_priority(shape, i, p).to_string());
            }
            c.spawn().expect("graph member")
        })
        .collect();
    let lat = driver.drive(n, period, cfg.spin(period)).expect("graph");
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
    /// controller; in the loop-shaped graph as the role each member stands
    /// for). `None`: the default policy.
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

/// The baselines of one half.
struct Baselines {
    timer: TimerRun,
    chain: Vec<u64>,
    graph: Vec<u64>,
}

/// The raw timer, the raw chain and the raw loop-shaped graph under `cfg`,
/// with the loop's processes gone: half of each baseline is taken before the
/// loop and half after, so that a machine whose speed drifts shows it.
fn baselines(period: Duration, n_timer: usize, n_chain: usize, cfg: Config) -> Baselines {
    let all = sched::allowed_cpus().expect("this thread's CPUs");
    if let Some(p) = cfg.prio {
        sched::fifo(p).expect("SCHED_FIFO for the baselines");
    }
    if let Some(c) = cfg.one_cpu {
        sched::pin_this_thread(&[c]).expect("pin the baselines");
    }
    let timer = timer_jitter(period, n_timer, cfg.spin(period));
    let chain = raw_graph(CHAIN, period, n_chain, cfg);
    let graph = raw_graph(Shape::Loop, period, n_chain, cfg);
    if cfg.prio.is_some() {
        sched::other().expect("back to SCHED_OTHER");
    }
    if cfg.one_cpu.is_some() {
        sched::pin_this_thread(&all).expect("unpin");
    }
    Baselines {
        timer,
        chain,
        graph,
    }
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
    /// Run every rate and configuration this many times (the closing table
    /// lists each run).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    repeat: u32,
    /// The CPU of the `cpu` configuration (default: the first this process
    /// may use).
    #[arg(long)]
    cpu: Option<usize>,
    /// Passed by `cargo bench`.
    #[arg(long, hide = true)]
    bench: bool,
    /// Internal: run as member of a raw graph (ring|loop, domain, index[,
    /// priority]).
    #[arg(long, hide = true, num_args = 3..=4)]
    member: Option<Vec<String>>,
}

/// One rate under one configuration: half of the baselines, the loop for
/// `seconds`, the other half; prints the table.
fn measure(dir: &Path, seconds: f64, rate: f64, cfg: Config) -> Row {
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
    // each role's wakes per base tick, from its `loop ended` line (the
    // plant ticks on its own timer: once per tick)
    let wakes: Vec<(&str, f64)> = atitude_msgs::graph::LOOP
        .roles()
        .iter()
        .filter(|r| r.kind != atitude_msgs::graph::Kind::Clock)
        .map(|r| r.name)
        .filter_map(|r| {
            let text = std::fs::read_to_string(out.join(format!("logs/{r}.log"))).ok()?;
            let line = text.lines().rev().find(|l| l.contains("loop ended"))?;
            let w = line
                .split("wakes=")
                .nth(1)?
                .split_whitespace()
                .next()?
                .parse::<f64>()
                .ok()?;
            Some((r, w / ticks.max(1) as f64))
        })
        .collect();
    let after = baselines(period, n_timer - n_timer / 2, n_chain - n_chain / 2, cfg);
    let drift = format!(
        "baselines before / after the loop, p99 µs: raw chain {:.1} / {:.1}, raw graph {:.1} / {:.1}, raw timer {:.1} / {:.1}",
        pct(&before.chain, 0.99),
        pct(&after.chain, 0.99),
        pct(&before.graph, 0.99),
        pct(&after.graph, 0.99),
        pct(&before.timer.jitter_ns, 0.99),
        pct(&after.timer.jitter_ns, 0.99)
    );
    let chain: Vec<u64> = before.chain.iter().chain(&after.chain).copied().collect();
    let graph: Vec<u64> = before.graph.iter().chain(&after.graph).copied().collect();
    let timer = TimerRun {
        jitter_ns: before
            .timer
            .jitter_ns
            .iter()
            .chain(&after.timer.jitter_ns)
            .copied()
            .collect(),
        late: atitude_runtime::Lateness {
            late: before.timer.late.late + after.timer.late.late,
            stalls: before.timer.late.stalls + after.timer.late.stalls,
            worst_behind_ns: before
                .timer
                .late
                .worst_behind_ns
                .max(after.timer.late.worst_behind_ns),
        },
        ticks: before.timer.ticks + after.timer.ticks,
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
        &format!("raw iceoryx2 chain, {} hops, blocking", CHAIN.hops()),
        &chain,
    );
    raw(
        &format!("raw graph of the loop's shape, {} hops", Shape::Loop.hops()),
        &graph,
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
    let (c99, g99, t99) = (
        pct(&chain, 0.99),
        pct(&graph, 0.99),
        pct(&timer.jitter_ns, 0.99),
    );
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
    for (name, v) in [("raw chain", &chain), ("raw loop-shaped graph", &graph)] {
        let over = v.iter().filter(|&&l| l > p_ns).count() as u64;
        println!(
            "  {:<44}{:>6}/{:<6}{:>32.1}",
            format!("{name}, way round > 1 period"),
            over,
            v.len(),
            per10k(over, v.len() as u64)
        );
    }
    println!("{drift}");
    println!(
        "wakes per base tick: {} (target: 1 each)",
        wakes
            .iter()
            .map(|(r, w)| format!("{r} {w:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "end-to-end p99 / raw chain p99 = {:.2} (target ≤ 1.5); / raw loop-shaped graph p99 = {:.2} (target ≤ 1.2); jitter p99 / raw timer p99 = {:.2} (target ≤ 1.5)",
        e2e_p99 / c99,
        e2e_p99 / g99,
        jit_p99 / t99
    );
    let plant = &lat["deadline_misses"][0];
    Row {
        rate,
        cfg,
        e2e_p99,
        chain_p99: c99,
        graph_p99: g99,
        jitter_p99: jit_p99,
        timer_p99: t99,
        plant_misses: plant["misses"].as_u64().unwrap_or(0),
        plant_stalls: plant["stalls"].as_u64().unwrap_or(0),
        timer_misses: tl.late,
        timer_stalls: tl.stalls,
        estimator_wakes: wakes
            .iter()
            .find(|(r, _)| *r == "estimator")
            .map_or(f64::NAN, |w| w.1),
        most_wakes: wakes.iter().map(|w| w.1).fold(f64::NAN, f64::max),
        roles_worst: lat["deadline_misses"]
            .as_array()
            .into_iter()
            .flatten()
            .skip(1)
            .filter_map(|m| m["misses"].as_u64())
            .max()
            .unwrap_or(0),
    }
}

/// One rate under one configuration, for the closing table.
struct Row {
    rate: f64,
    cfg: Config,
    e2e_p99: f64,
    chain_p99: f64,
    graph_p99: f64,
    jitter_p99: f64,
    timer_p99: f64,
    plant_misses: u64,
    plant_stalls: u64,
    timer_misses: u64,
    timer_stalls: u64,
    roles_worst: u64,
    /// Wakes per base tick: the estimator's, and the most of any role's.
    estimator_wakes: f64,
    most_wakes: f64,
}

/// Every run side by side; `*` marks a ratio above the 1.5 target.
fn print_rows(rows: &[Row]) {
    println!(
        "\n=== side by side (µs; a ratio above its target marked *: 1.5, against the graph 1.2) ==="
    );
    println!(
        "{:>6} {:<10}{:>9}{:>9}{:>9}{:>8}{:>8}{:>9}{:>9}{:>8}{:>14}{:>14}{:>7}{:>11}",
        "Hz",
        "config",
        "e2e p99",
        "chain",
        "graph",
        "/chain",
        "/graph",
        "jit p99",
        "timer",
        "/timer",
        "plant misses",
        "timer misses",
        "roles",
        "wakes/tick"
    );
    let mark_at = |r: f64, t: f64| format!("{r:.2}{}", if r > t { "*" } else { " " });
    let mark = |r: f64| mark_at(r, 1.5);
    for r in rows {
        println!(
            "{:>6} {:<10}{:>9.1}{:>9.1}{:>9.1}{:>8}{:>8}{:>9.1}{:>9.1}{:>8}{:>14}{:>14}{:>7}{:>11}",
            r.rate,
            r.cfg.tag(),
            r.e2e_p99,
            r.chain_p99,
            r.graph_p99,
            mark(r.e2e_p99 / r.chain_p99),
            mark_at(r.e2e_p99 / r.graph_p99, 1.2),
            r.jitter_p99,
            r.timer_p99,
            mark(r.jitter_p99 / r.timer_p99),
            format!("{} in {}", r.plant_misses, r.plant_stalls),
            format!("{} in {}", r.timer_misses, r.timer_stalls),
            r.roles_worst,
            format!("{:.2}/{:.2}", r.estimator_wakes, r.most_wakes)
        );
    }
    println!(
        "e2e: truth → command received by the plant; chain: raw {}-hop ring; graph: raw loop-shaped graph, {} hops; \
         misses: late ticks in stalls; roles: most late outputs of one role; wakes/tick: the estimator's, the most of any role's",
        CHAIN.hops(),
        Shape::Loop.hops()
    );
}

fn main() {
    let args = <Args as clap::Parser>::parse();
    if let Some(m) = &args.member {
        let Some(&(_, shape)) = SHAPES.iter().find(|(t, _)| *t == m[0]) else {
            panic!("--member: unknown shape `{}` (ring or loop)", m[0]);
        };
        let domain = Domain::new(&m[1]).expect("domain");
        let me: usize = m[2].parse().expect("index");
        if let Some(p) = m.get(3) {
            sched::fifo(p.parse().expect("priority")).expect("SCHED_FIFO for a graph member");
        }
        Member::new(&domain, shape, me)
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
    let mut rows = Vec::new();
    for _ in 0..args.repeat {
        for &rate in &args.rates {
            for &cfg in &configs {
                rows.push(measure(&dir, args.seconds, rate, cfg));
            }
        }
    }
    print_rows(&rows);
    let _ = std::fs::remove_dir_all(&dir);
}
