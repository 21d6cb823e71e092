//! `cargo bench --workspace --bench sim`: simulated seconds per wall
//! second of the in-process loop on the nominal scenario, one orbit
//! (6180 s), with its summary; with and without the trajectory file; then
//! where the time of a step goes, component by component. `-- breakdown`
//! prints only that table.

use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use atitude_model::types::{
    Estimate, GyroSample, GyroTruth, HorizonSample, SunSample, TorqueCmd, Truth,
};
use atitude_sim::harness::{Actuation, Observer, StepRecord};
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
    if std::env::args().any(|a| a == "breakdown") {
        // `cargo bench --workspace --bench sim -- breakdown`: the profile
        // table alone (for `perf record`)
        breakdown(&sc, n);
        return;
    }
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
    breakdown(&sc, n);
}

/// Everything one run passed between its components, to replay each
/// component alone on the same inputs.
#[derive(Default)]
struct Tape {
    truth: Vec<Truth>,
    gyro: Vec<(GyroSample, GyroTruth)>,
    horizon: Vec<Option<HorizonSample>>,
    sun: Vec<Option<SunSample>>,
    estimate: Vec<Estimate>,
    command: Vec<Option<TorqueCmd>>,
    held: Vec<[f64; 3]>,
}

impl Observer for Tape {
    fn on_step(&mut self, r: &StepRecord<'_>) {
        self.truth.push(*r.truth);
        self.gyro.push((*r.gyro, *r.gyro_truth));
        self.horizon.push(r.horizon.copied());
        self.sun.push(r.sun.copied());
        self.estimate.push(*r.estimate);
        self.command.push(r.command.copied());
        let last = self.held.last().copied().unwrap_or([0.0; 3]);
        self.held.push(r.command.map_or(last, |c| c.torque_b_nm));
    }
}

/// Where the time of one loop step goes: each component replayed alone on
/// the inputs recorded from one run, ns per base step (median of REPEATS).
/// The replay goes in chunks of CHUNK steps whose inputs are read once,
/// untimed, before the chunk is timed: in the loop a component finds its
/// inputs in cache, just produced, and so it does here.
fn breakdown(sc: &Scenario, n: u64) {
    const CHUNK: usize = 64;
    let mut tape = Tape::default();
    atitude_sim::run(&mut Components::new(sc).expect("components"), n, &mut tape);
    let steps = tape.truth.len();
    let warm = |i: usize| {
        std::hint::black_box((
            tape.truth[i],
            tape.gyro[i],
            tape.horizon[i],
            tape.sun[i],
            tape.estimate[i],
            tape.command[i],
            tape.held[i],
        ));
    };
    let fresh = || Components::new(sc).expect("components");
    // run `f(c, i)` for every step on fresh components, timing only `f`
    let time = |f: &dyn Fn(&mut Components, &mut Accumulator, usize)| -> f64 {
        let mut w = Vec::new();
        for _ in 0..REPEATS {
            let mut c = fresh();
            let mut acc = Accumulator::new(&sc.summary, steps);
            let mut total = 0.0;
            for start in (0..steps).step_by(CHUNK) {
                let end = (start + CHUNK).min(steps);
                (start..end).for_each(warm);
                let t0 = Instant::now();
                for i in start..end {
                    f(&mut c, &mut acc, i);
                }
                total += t0.elapsed().as_secs_f64();
            }
            let t0 = Instant::now();
            std::hint::black_box(acc.summary());
            total += t0.elapsed().as_secs_f64();
            std::hint::black_box(&c);
            w.push(total);
        }
        median(w) * 1e9 / steps as f64
    };
    let rows: Vec<(&str, f64)> = vec![
        (
            "plant step (RK4)",
            time(&|c, _, i| {
                c.plant.step(&tape.held[i]);
            }),
        ),
        (
            "plant truth sample",
            time(&|c, _, _| {
                std::hint::black_box(c.plant.truth());
            }),
        ),
        (
            "gyro, horizon, Sun sensors",
            time(&|c, _, i| {
                let t = &tape.truth[i];
                std::hint::black_box((c.gyro.sample(t), c.horizon.sample(t), c.sun.sample(t)));
            }),
        ),
        (
            "estimator (KF)",
            time(&|c, _, i| {
                std::hint::black_box(c.estimator.step(
                    &tape.gyro[i].0,
                    tape.horizon[i].as_ref(),
                    tape.sun[i].as_ref(),
                ));
            }),
        ),
        (
            "controller",
            time(&|c, _, i| {
                if let Actuation::Controller(ctl) = &mut c.actuation {
                    std::hint::black_box(ctl.on_estimate(&tape.estimate[i]));
                }
            }),
        ),
        (
            "summary (accumulate + finish)",
            time(&|_, acc, i| {
                acc.on_step(&StepRecord {
                    truth: &tape.truth[i],
                    gyro: &tape.gyro[i].0,
                    gyro_truth: &tape.gyro[i].1,
                    horizon: tape.horizon[i].as_ref(),
                    sun: tape.sun[i].as_ref(),
                    estimate: &tape.estimate[i],
                    command: tape.command[i].as_ref(),
                });
            }),
        ),
    ];
    println!();
    println!("where a step goes: each component alone on the recorded inputs, ns per base step");
    let total: f64 = rows.iter().map(|r| r.1).sum();
    for (name, ns) in &rows {
        println!("{name:<34} {ns:>8.1} ns {:>6.1} %", 100.0 * ns / total);
    }
    println!("{:<34} {total:>8.1} ns", "sum");
}
