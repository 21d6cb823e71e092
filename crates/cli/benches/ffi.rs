//! `cargo bench --workspace --bench ffi [-- --repeat R]`: what a component
//! in C or C++ costs (issue 29). The nominal loop with the shipped roles,
//! with the C99 estimator (examples/c-estimator) and with the C++17
//! controller (examples/cpp-controller), R times each (default 3),
//! interleaved: in lockstep (seed 7, one orbit) the loop rate and in
//! realtime (launch/realtime.toml, ×50, 120 s) the estimator's and the
//! controller's input hops (each includes that role's step) and the
//! end-to-end latency, medians over the repeats. The C programs are
//! built by launch/test.sh (CMake). docs/c-api.md, "Cost".

use std::path::{Path, PathBuf};

#[path = "../../../tests/common/mod.rs"]
mod common;

struct Variant {
    name: &'static str,
    role: Option<(&'static str, &'static str)>,
}

const VARIANTS: [Variant; 3] = [
    Variant {
        name: "Rust (shipped)",
        role: None,
    },
    Variant {
        name: "C99 estimator",
        role: Some(("estimator", "target/c-estimator/atitude-c-estimator")),
    },
    Variant {
        name: "C++17 controller",
        role: Some(("controller", "target/cpp-controller/atitude-cpp-controller")),
    },
];

fn scenario(dir: &Path, base: &str, v: &Variant, tag: &str) -> PathBuf {
    let mut text = std::fs::read_to_string(common::root().join(base)).expect("scenario");
    if let Some((role, exe)) = v.role {
        text += &format!(
            "\n[roles.{role}]\nexec = \"{}\"\n",
            common::root().join(exe).display()
        );
    }
    let p = dir.join(format!("{tag}.toml"));
    std::fs::write(&p, text).expect("scenario");
    p
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The `(p50, p99)` of hop `name` (or the end-to-end figure) in µs.
fn hop(summary: &serde_json::Value, name: &str) -> (f64, f64) {
    let lat = &summary["latency"];
    let all = lat["hops"]
        .as_array()
        .into_iter()
        .flatten()
        .chain(lat["end_to_end"].as_array().into_iter().flatten());
    all.filter(|h| h["name"] == name)
        .map(|h| {
            (
                h["p50_us"].as_f64().unwrap_or(f64::NAN),
                h["p99_us"].as_f64().unwrap_or(f64::NAN),
            )
        })
        .next()
        .unwrap_or((f64::NAN, f64::NAN))
}

fn main() {
    let repeat = common::arg("--repeat").unwrap_or(3) as usize;
    for v in &VARIANTS {
        if let Some((_, exe)) = v.role
            && !common::root().join(exe).exists()
        {
            eprintln!("{exe} is missing: run launch/test.sh (it builds the C programs)");
            std::process::exit(1);
        }
    }
    let dir = common::scratch("bench-ffi");
    // per variant: lockstep sim s / wall s; realtime (p50, p99) of the
    // estimator's and the controller's input hops and of the end to end
    let mut rate = vec![Vec::new(); VARIANTS.len()];
    let mut hops = vec![Vec::new(); VARIANTS.len()];
    for r in 0..repeat {
        for (i, v) in VARIANTS.iter().enumerate() {
            let out = dir.join(format!("lock-{i}-{r}"));
            let sc = scenario(&dir, "launch/nominal.toml", v, &format!("lock-{i}"));
            let (code, stdout, stderr, _) =
                common::run_args(&sc, &out, &["--seed", "7", "--duration", "6180"]);
            assert_eq!(code, Some(0), "{}: {stdout}\n{stderr}", v.name);
            let per_wall = stdout
                .split(" simulated s per wall s")
                .next()
                .and_then(|s| s.rsplit('(').next())
                .and_then(|s| s.trim().parse::<f64>().ok())
                .unwrap_or(f64::NAN);
            rate[i].push(per_wall);
            let _ = std::fs::remove_dir_all(&out);
            let out = dir.join(format!("rt-{i}-{r}"));
            let sc = scenario(&dir, "launch/realtime.toml", v, &format!("rt-{i}"));
            let (code, stdout, stderr, _) =
                common::run_args(&sc, &out, &["--seed", "7", "--duration", "120"]);
            assert_eq!(code, Some(0), "{}: {stdout}\n{stderr}", v.name);
            let s = common::json(&out.join("summary.json"));
            hops[i].push([
                hop(&s, "gyro → estimator"),
                hop(&s, "estimate → controller"),
                hop(&s, "truth → command received by the plant"),
            ]);
            let _ = std::fs::remove_dir_all(&out);
            eprint!(".");
        }
    }
    eprintln!();
    println!(
        "{repeat} repeats, medians. Lockstep: seed 7, 6180 s. Realtime: launch/realtime.toml (×50), 120 s; est hop = gyro → estimator, ctl hop = estimate → controller, µs."
    );
    println!(
        "{:<18} {:>14} {:>12} {:>12} {:>12} {:>12} {:>12} {:>12}",
        "loop",
        "lockstep s/s",
        "est hop p50",
        "est hop p99",
        "ctl hop p50",
        "ctl hop p99",
        "e2e p50 µs",
        "e2e p99 µs"
    );
    for (i, v) in VARIANTS.iter().enumerate() {
        let med = |k: usize, p99: bool| {
            median(
                hops[i]
                    .iter()
                    .map(|h| if p99 { h[k].1 } else { h[k].0 })
                    .collect(),
            )
        };
        println!(
            "{:<18} {:>14.0} {:>12.1} {:>12.1} {:>12.1} {:>12.1} {:>12.1} {:>12.1}",
            v.name,
            median(rate[i].clone()),
            med(0, false),
            med(0, true),
            med(1, false),
            med(1, true),
            med(2, false),
            med(2, true),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
