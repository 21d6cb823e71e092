//! `cargo bench -p atitude --bench realtime`: the realtime loop at 100 Hz
//! and at 1 kHz for 30 s each, side by side with a raw iceoryx2 chain of the
//! same number of hops and a raw timer wake-up measured in the same run.
//! Per-hop and end-to-end latency percentiles, period jitter, deadline misses.

use std::process::Command;
use std::time::Duration;

use atitude_runtime::domain::Domain;
use atitude_runtime::pingpong::{RingMember, timer_jitter};

const SECONDS: f64 = 30.0;
const HOPS: usize = 4;

fn pct(v: &[u64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_unstable();
    s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1] as f64 / 1e3
}

/// A raw ring of HOPS processes paced at `period`, `n` traversals: latencies, ns.
fn raw_chain(period: Duration, n: usize) -> Vec<u64> {
    let domain = Domain::unique();
    let driver = RingMember::new(&domain, 0, HOPS).expect("ring driver");
    let exe = std::env::current_exe().expect("bench exe");
    let kids: Vec<_> = (1..HOPS)
        .map(|i| {
            Command::new(&exe)
                .args(["--ring-member", domain.name(), &i.to_string()])
                .spawn()
                .expect("ring member")
        })
        .collect();
    let lat = driver.drive(n, period).expect("ring");
    for mut k in kids {
        let _ = k.wait();
    }
    drop(driver);
    domain.remove_all();
    lat
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--ring-member") {
        let domain = Domain::new(&args[i + 1]).expect("domain");
        let me: usize = args[i + 2].parse().expect("index");
        RingMember::new(&domain, me, HOPS)
            .expect("member")
            .forward()
            .expect("forward");
        return;
    }
    let dir = std::env::temp_dir().join(format!("atitude-bench-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    println!(
        "realtime loop, nominal scenario, pace 1, {SECONDS} s per rate; control every 10 base steps"
    );
    for rate in [100.0, 1000.0] {
        let period = Duration::from_secs_f64(1.0 / rate);
        let sc = dir.join(format!("rt{rate}.toml"));
        std::fs::write(
            &sc,
            format!(
                "name = \"rt{rate}\"\nseed = 101\nduration_s = {SECONDS}\nclock = \"realtime\"\n\
                 [plant]\nrate_hz = {rate}\n[controller]\nperiod_s = {}\n[summary]\nsteady_state_start_s = 0.0\n",
                10.0 / rate
            ),
        )
        .expect("scenario");
        let out = dir.join(format!("run{rate}"));
        let o = Command::new(env!("CARGO_BIN_EXE_atitude"))
            .arg("run")
            .arg(&sc)
            .arg("--out")
            .arg(&out)
            .output()
            .expect("atitude run");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("summary.json")).expect("summary"),
        )
        .expect("json");
        let lat = &s["latency"];
        let ticks = (SECONDS * rate) as usize;
        let timer = timer_jitter(period, ticks.min(10_000));
        let chain = raw_chain(period, (ticks / 10).max(300));
        println!("\n=== {rate} Hz base rate (tick {:.0} µs) ===", 1e6 / rate);
        println!(
            "{:<46}{:>8}{:>9}{:>9}{:>9}{:>9}{:>9}",
            "[µs]", "count", "p50", "p90", "p99", "p99.9", "max"
        );
        let row = |v: &serde_json::Value| {
            println!(
                "{:<46}{:>8}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>9.1}",
                v["name"].as_str().unwrap_or(""),
                v["count"],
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
        raw("raw timer wake-up |actual − nominal|, no work", &timer);
        let e2e_p99 = lat["end_to_end"][0]["p99_us"].as_f64().unwrap_or(f64::NAN);
        let jit_p99 = lat["jitter"][0]["p99_us"].as_f64().unwrap_or(f64::NAN);
        let (c99, t99) = (pct(&chain, 0.99), pct(&timer, 0.99));
        print!("deadline misses:");
        for m in lat["deadline_misses"].as_array().into_iter().flatten() {
            print!(
                " {} {}/{};",
                m["component"].as_str().unwrap_or(""),
                m["misses"],
                m["of"]
            );
        }
        println!();
        println!(
            "end-to-end p99 / raw chain p99 = {:.2} (target ≤ 1.5); jitter p99 / raw timer p99 = {:.2} (target ≤ 1.5)",
            e2e_p99 / c99,
            jit_p99 / t99
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
