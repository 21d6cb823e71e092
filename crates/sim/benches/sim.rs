//! `cargo bench -p atitude-sim --bench sim`: simulated seconds per wall
//! second of the in-process loop on the nominal scenario, one orbit
//! (6180 s), with its summary; with and without the trajectory file.

use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use atitude_sim::trajectory::Trajectory;
use atitude_sim::{Accumulator, Components, Scenario};

const ORBIT_S: f64 = 6180.0;
const REPEATS: usize = 7;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let sc = Scenario::load(&root.join("launch/nominal.toml"))
        .expect("nominal scenario")
        .with_overrides(None, Some(ORBIT_S))
        .expect("valid");
    let n = sc.n_steps();
    let dir = std::env::temp_dir().join(format!("atitude-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut rows = Vec::new();
    for with_file in [false, true] {
        let mut walls = Vec::new();
        let mut summary_share = Vec::new();
        for _ in 0..REPEATS {
            let mut c = Components::new(&sc).expect("components");
            let t0 = Instant::now();
            let mut acc = Accumulator::new(&sc.summary, n as usize + 1);
            if with_file {
                let f = std::fs::File::create(dir.join("trajectory.csv")).expect("file");
                let traj = Trajectory::new(BufWriter::with_capacity(1 << 20, f)).expect("header");
                let mut obs = (acc, traj);
                atitude_sim::run(&mut c, n, &mut obs);
                obs.1.finish().expect("written");
                acc = obs.0;
            } else {
                atitude_sim::run(&mut c, n, &mut acc);
            }
            let t1 = Instant::now();
            let s = acc.summary();
            let t2 = Instant::now();
            std::hint::black_box(s);
            walls.push((t2 - t0).as_secs_f64());
            summary_share.push((t2 - t1).as_secs_f64());
        }
        let w = median(walls);
        rows.push((
            if with_file {
                "loop + summary + trajectory.csv"
            } else {
                "loop + summary, no file"
            },
            w,
            median(summary_share),
        ));
    }
    // the loop alone, no observer
    let mut walls = Vec::new();
    for _ in 0..REPEATS {
        let mut c = Components::new(&sc).expect("components");
        let t0 = Instant::now();
        atitude_sim::run(&mut c, n, &mut ());
        walls.push(t0.elapsed().as_secs_f64());
    }
    rows.push(("loop alone (no summary)", median(walls), 0.0));
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "in-process loop, nominal scenario, one orbit ({ORBIT_S} s, {} base steps), median of {REPEATS}",
        n
    );
    println!(
        "{:<34} {:>12} {:>14} {:>12}",
        "variant", "wall [ms]", "sim s / wall s", "summary [ms]"
    );
    for (name, w, s) in rows {
        println!(
            "{name:<34} {:>12.2} {:>14.0} {:>12.2}",
            w * 1e3,
            ORBIT_S / w,
            s * 1e3
        );
    }
    println!(
        "target: >= 500000 sim s / wall s without the file (independent C++ simulator: ~5200)"
    );
}
