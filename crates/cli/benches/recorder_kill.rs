//! `cargo bench --workspace --bench recorder_kill [-- --kills N]`: the
//! recorder SIGKILLed at N moments (default 200) drawn with a seeded RNG,
//! half in lockstep runs of `launch/nominal.toml` (at 0.5–1500 s of
//! 2000 s), half in realtime ×50 runs of `launch/realtime.toml` (at
//! 0.5–30 s of 40 s), as the test
//! `a_recorder_killed_at_any_moment_leaves_a_log_every_reader_reads` does
//! at 22. Every cut file (`flight.cut.mcap`) is read by the Python `mcap`
//! stream reader (tests/python/mcap_cut.py) and `@mcap/core`'s
//! `McapStreamReader` (tests/node/mcap_stream.mjs), and every repaired
//! `flight.mcap` by the Python indexed reader; the table gives how many
//! read to their last whole record with the messages the launcher counted,
//! and the distribution of the simulated time lost (from the last logged
//! truth to where the loop was: `summary.json` `flight_log.lost_s`).

use rand::{RngExt, SeedableRng};
use serde_json::Value;

#[path = "../../../tests/common/mod.rs"]
mod common;

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

fn main() {
    let kills = common::arg("--kills").unwrap_or(200) as usize;
    let dir = std::env::temp_dir().join(format!("atitude-bench-kill-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let text = |rel: &str| std::fs::read_to_string(common::root().join(rel)).expect("scenario");
    let (lockstep, realtime) = (text("launch/nominal.toml"), text("launch/realtime.toml"));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    // per clock: lost seconds, cut files read whole by Python and by Node,
    // repaired files read whole, runs
    let mut lost: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let mut read = [[0usize; 3]; 2];
    let mut runs = [0usize; 2];
    let mut failures = Vec::new();
    for i in 0..kills {
        let rt = i % 2 == 1;
        let (base, duration, at_s) = if rt {
            (&realtime, "40", rng.random_range(0.5..30.0))
        } else {
            (&lockstep, "2000", rng.random_range(0.5..1500.0))
        };
        let sc = dir.join("kill.toml");
        std::fs::write(
            &sc,
            format!("{base}\n[[faults]]\nkind = \"kill\"\nrole = \"recorder\"\nat_s = {at_s}\n"),
        )
        .expect("scenario");
        let out = dir.join("run");
        let _ = std::fs::remove_dir_all(&out);
        let (o, _) = common::atitude_cmd(&[
            "run",
            &sc.to_string_lossy(),
            "--out",
            &out.to_string_lossy(),
            "--duration",
            duration,
        ]);
        let k = rt as usize;
        runs[k] += 1;
        let end = common::json(&out.join("summary.json"))["flight_log"].clone();
        let (Some(n), Some(l)) = (end["messages"].as_u64(), end["lost_s"].as_f64()) else {
            failures.push(format!(
                "kill {i} at {at_s:.2} s: no flight_log in summary.json: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ));
            continue;
        };
        lost[k].push(l);
        let (cut, repaired) = (out.join("flight.cut.mcap"), out.join("flight.mcap"));
        let p = common::mcap_cut("stream", &[&cut]);
        let r = common::mcap_cut("indexed", &[&repaired]);
        let j = common::mcap_stream(&[&cut]);
        let whole = |v: &[Value], ok: &dyn Fn(&Value) -> bool| {
            v.first()
                .is_some_and(|x| ok(x) && x["messages"].as_u64() == Some(n))
        };
        let checks = [
            whole(&p, &|x| x["end"] == "end of file"),
            whole(&j, &|x| x["error"].is_null()),
            whole(&r, &|x| x["error"].is_null()),
        ];
        for (c, ok) in checks.iter().enumerate() {
            read[k][c] += *ok as usize;
        }
        if checks.contains(&false) {
            failures.push(format!("kill {i} at {at_s:.2} s: {p:?} {j:?} {r:?}"));
        }
        if (i + 1) % 20 == 0 {
            eprintln!("{} of {kills} kills", i + 1);
        }
    }
    println!(
        "| clock | kills | cut read whole: Python stream | @mcap/core stream | repaired: Python indexed | lost (s): p50 | p90 | p99 | max |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (k, name) in ["lockstep", "realtime ×50"].iter().enumerate() {
        let mut l = lost[k].clone();
        println!(
            "| {name} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} |",
            runs[k],
            read[k][0],
            read[k][1],
            read[k][2],
            percentile(&mut l, 0.5),
            percentile(&mut l, 0.9),
            percentile(&mut l, 0.99),
            percentile(&mut l, 1.0),
        );
    }
    for f in &failures {
        println!("failure: {f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
