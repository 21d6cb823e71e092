//! Monte Carlo campaigns (method.md §10.2 T4 and T5) on the in-process loop.
//!
//! Each campaign draws its runs' initial attitude and rates, truth gyro
//! drift (from the filter's own prior N(0, σ_b0²)) and every noise stream
//! from the run's seed (method.md §8). "p99.7" is pooled over every 0.1 s
//! truth sample of the steady-state window of all runs (method.md §10.3).

use std::path::{Path, PathBuf};
use std::process::Command;

use atitude_sim::campaign::{InProcess, campaign};
mod common;

use common::{root, scenario};

/// method.md §10.2 T4's 95 % band of the run-averaged NEES for N = 20
/// runs (χ²(120)/20), as method.md prints it.
const NEES_BAND_20: [f64; 2] = [4.58, 7.61];

/// The T4 figures of a campaign recomputed from its epoch table against
/// method.md's own numbers (not the campaign's flags): the fraction of
/// window epochs (with every run) whose run-averaged NEES lies in `band`,
/// the grand mean NEES, and per state rms(e)/rms(√P) over those epochs.
fn t4_from_epochs(c: &atitude_sim::campaign::Campaign, band: [f64; 2]) -> (f64, f64, [f64; 6]) {
    let runs = c.runs_ok as u64;
    let win: Vec<_> = c
        .epochs
        .iter()
        .filter(|e| e.in_window && e.runs == runs)
        .collect();
    assert!(win.len() > 100, "{} window epochs", win.len());
    let n = win.len() as f64;
    let in_band = win
        .iter()
        .filter(|e| (band[0]..=band[1]).contains(&e.nees_mean))
        .count() as f64
        / n;
    let mean = win.iter().map(|e| e.nees_mean).sum::<f64>() / n;
    let ratio = std::array::from_fn(|i| {
        let e2: f64 = win.iter().map(|e| e.err_rms[i].powi(2)).sum();
        let s2: f64 = win.iter().map(|e| e.sigma_rms[i].powi(2)).sum();
        (e2 / s2).sqrt()
    });
    (in_band, mean, ratio)
}

/// T4 and T5 on the baseline, 20 runs, judged against method.md's numbers:
/// the run-averaged NEES in the χ²(120)/20 band [4.58, 7.61] at ≥ 90 % of
/// window epochs and its mean within 10 % of 6; ±1σ in [0.55, 0.80] and
/// ±3σ ≥ 0.99 per angle (Fig. 4); rms(e)/rms(√P) in [0.8, 1.25] per angle;
/// the pooled p99.7 within the §8 limits and no run above 2× them.
#[test]
fn t4_t5_baseline_twenty_runs() {
    let sc = scenario("launch/nominal.toml");
    let c = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    println!("{c}");
    assert_eq!((c.runs_ok, c.runs_failed), (20, 0));
    let t4 = c.consistency.as_ref().expect("T4 figures");
    // the band the campaign uses is method.md's, to its two decimals
    for i in 0..2 {
        assert!((t4.nees_band[i] - NEES_BAND_20[i]).abs() < 0.006, "{t4:?}");
    }
    let (in_band, mean, ratio) = t4_from_epochs(&c, NEES_BAND_20);
    assert!(in_band >= 0.90, "NEES in band at {in_band} of the epochs");
    assert!((mean - 6.0).abs() <= 0.6, "NEES mean {mean}");
    // and the campaign's own figures are those
    assert!((t4.nees_in_band_fraction - in_band).abs() < 0.01, "{t4:?}");
    assert!((t4.nees_mean - mean).abs() < 1e-9, "{t4:?}");
    let p = c.pooled.as_ref().expect("pooled");
    for i in 0..3 {
        let (w1, w3) = (p.within_1sigma_fraction[i], p.within_3sigma_fraction[i]);
        assert!((0.55..=0.80).contains(&w1), "axis {i}: ±1σ {w1}");
        assert!(w3 >= 0.99, "axis {i}: ±3σ {w3}");
        assert!(
            (0.8..=1.25).contains(&ratio[i]),
            "axis {i}: rms(e)/rms(√P) {}",
            ratio[i]
        );
        assert!((t4.rms_over_sigma[i] - ratio[i]).abs() < 1e-9, "{t4:?}");
    }
    // T5 against method.md §8, pooled and run by run
    let (pok, rok) = common::within_limits(p.pointing_p997_deg, p.rate_p997_deg_s);
    assert!(pok.iter().chain(&rok).all(|&ok| ok), "pooled: {p}");
    for r in &c.runs {
        let f = r.figures.as_ref().expect("a run's figures");
        for i in 0..3 {
            assert!(
                f.pointing_p997_deg[i] <= 2.0 * common::POINTING_LIMIT_DEG[i]
                    && f.rate_p997_deg_s[i] <= 2.0 * common::RATE_LIMIT_DEG_S[i],
                "run {} above 2× a limit: {f:?}",
                r.index
            );
        }
    }
}

/// T4 must fail on each side of the χ² band. A filter that believes its
/// gyro ten times better than it is (Q × 0.01) is overconfident: over one
/// orbit (window 500–6180 s), where the covariance has reached the level
/// that Q sets, its NEES lies above method.md's band (in the 1500 s
/// baseline window √P is still set by P₀ and the measurements, and Q × 0.01
/// moves the NEES by about 5 % only: docs/campaigns.md). A filter that
/// believes its sensors twice as noisy as they are and its gyro ten times
/// worse (R × 4, Q × 100) is underconfident: its NEES lies below the band.
/// Each is judged inconsistent, and the tuned filter is not.
#[test]
fn t4_detects_a_mistuned_filter() {
    let mut sc = scenario("launch/nominal.toml");
    sc.duration_s = 6180.0;
    let good = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    let mut over = sc.clone();
    over.estimator.q_scale = 0.01;
    let over = campaign(&over, 20, 2, &InProcess, &|_, _| {});
    let mut under = sc.clone();
    under.estimator.q_scale = 100.0;
    let p = sc.params();
    under.estimator.horizon_noise_deg = Some(2.0 * p.horizon.noise_deg);
    under.estimator.sun_noise_deg = Some(2.0 * p.sun.noise_deg);
    let under = campaign(&under, 20, 2, &InProcess, &|_, _| {});
    println!("tuned:\n{good}\nQ × 0.01:\n{over}\nR × 4, Q × 100:\n{under}");
    let t4 = |c: &atitude_sim::campaign::Campaign| c.consistency.clone().expect("T4 figures");
    let (g, o, u) = (t4(&good), t4(&over), t4(&under));
    // the tuned filter: NEES mean within 10 % of 6
    let (_, g_mean, _) = t4_from_epochs(&good, NEES_BAND_20);
    assert!((g_mean - 6.0).abs() <= 0.6, "tuned: NEES mean {g_mean}");
    assert!(g.nees_mean_ok, "{g:?}");
    // overconfident: mean above the whole band, in it at under half the
    // epochs, called inconsistent
    let (o_in, o_mean, _) = t4_from_epochs(&over, NEES_BAND_20);
    assert!(o_mean > NEES_BAND_20[1], "Q × 0.01: NEES mean {o_mean}");
    assert!(o_in < 0.5, "Q × 0.01: in band at {o_in}");
    assert!(
        o.nees_in_band_fraction < 0.5 && !o.nees_band_ok && !o.consistent,
        "{o:?}"
    );
    // underconfident: below the whole band, likewise
    let (u_in, u_mean, _) = t4_from_epochs(&under, NEES_BAND_20);
    assert!(
        u_mean < NEES_BAND_20[0],
        "R × 4, Q × 100: NEES mean {u_mean}"
    );
    assert!(u_in < 0.5, "R × 4, Q × 100: in band at {u_in}");
    assert!(
        u.nees_in_band_fraction < 0.5 && !u.nees_band_ok && !u.consistent,
        "{u:?}"
    );
}

/// With 200 runs the band is narrow ([5.53, 6.49]) and the figures settle:
/// the baseline filter is consistent on every T4 criterion.
#[test]
fn t4_baseline_two_hundred_runs() {
    let sc = scenario("launch/nominal.toml");
    let c = campaign(&sc, 200, 2, &InProcess, &|_, _| {});
    let t4 = c.consistency.as_ref().expect("T4 figures");
    println!("{c}");
    // the band for N = 200, χ²(1200)/200: [5.53, 6.49]
    let band = [5.53, 6.49];
    for i in 0..2 {
        assert!((t4.nees_band[i] - band[i]).abs() < 0.006, "{t4:?}");
    }
    let (in_band, mean, ratio) = t4_from_epochs(&c, t4.nees_band);
    assert!(in_band >= 0.90, "NEES in band at {in_band} of the epochs");
    assert!((mean - 6.0).abs() <= 0.6, "NEES mean {mean}");
    let p = c.pooled.as_ref().expect("pooled");
    for i in 0..3 {
        let (w1, w3) = (p.within_1sigma_fraction[i], p.within_3sigma_fraction[i]);
        assert!((0.55..=0.80).contains(&w1), "axis {i}: ±1σ {w1}");
        assert!(w3 >= 0.99, "axis {i}: ±3σ {w3}");
        assert!((0.8..=1.25).contains(&ratio[i]), "axis {i}: {}", ratio[i]);
    }
    assert!(t4.consistent, "{t4:?}");
    // and the integrity monitor never trips on them (issue 22: its false
    // alarms, docs/components/estimator.md)
    let pooled = c.pooled.as_ref().expect("pooled");
    assert_eq!(
        pooled.integrity_alarms, 0,
        "{:?}",
        pooled.first_integrity_alarm_s
    );
    for (i, r) in t4.rms_over_sigma.iter().enumerate() {
        assert!((0.8..=1.25).contains(r), "state {i}: rms(e)/rms(√P) {r}");
    }
}

/// The figures do not depend on the number of jobs.
#[test]
fn campaign_is_the_same_for_any_number_of_jobs() {
    let mut sc = scenario("launch/nominal.toml");
    sc.duration_s = 600.0;
    let a = campaign(&sc, 4, 1, &InProcess, &|_, _| {});
    let b = campaign(&sc, 4, 3, &InProcess, &|_, _| {});
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
}

use common::atitude;

/// A campaign command's deadline: the matrix (18 cases × 20 runs) and the
/// 40-run shards take minutes on a busy 2-core machine; a liveness bound.
const MC_DEADLINE: std::time::Duration = std::time::Duration::from_secs(1500);

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atitude-mc-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("json")
}

/// T8: `atitude mc --matrix launch/matrix.toml --check`, 20 runs per case:
/// every case's T5 verdict is the one method.md §9 gives, except the one
/// case whose difference the matrix file states (law B, inertia × 0.75).
#[test]
fn robustness_matrix_matches_method_md_section_9() {
    let dir = scratch("matrix");
    let o = common::output_within(
        atitude()
            .args(["mc", "--matrix"])
            .arg(root().join("launch/matrix.toml"))
            .arg("--out")
            .arg(&dir)
            .arg("--check"),
        MC_DEADLINE,
        "atitude mc --matrix",
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    println!("{stdout}");
    assert!(
        o.status.success(),
        "exit {:?}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let rows = json(&dir.join("matrix.json"));
    let rows = rows.as_array().expect("rows");
    assert_eq!(rows.len(), 18);
    let mut differs = Vec::new();
    for r in rows {
        assert_eq!(r["as_expected"], true, "{r}");
        assert_eq!(r["runs_ok"], 20, "{r}");
        if r["expect"] != r["paper"] {
            assert!(r["note"].is_string(), "{r}");
            differs.push(r["name"].as_str().unwrap_or_default().to_string());
        }
    }
    assert_eq!(differs, ["B, true inertia × 0.75"]);
    let fails: Vec<&str> = rows
        .iter()
        .filter(|r| r["verdict"] == "fail")
        .map(|r| r["name"].as_str().unwrap_or_default())
        .collect();
    assert_eq!(
        fails,
        [
            "A (exact-ramp deadbeat)",
            "A, true inertia × 0.75",
            "T8: sensor noise × 2 (degraded sensors)",
            "T9: eclipse at acquisition"
        ]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A plot that shows its series: the expected size, and more pixels in each
/// series' own colour than its legend's sample line (20 × 2 px) draws (empty
/// axes with labels would pass a count of colours, not this).
fn assert_plot(path: &Path, series: &[[u8; 3]]) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    assert!(
        img.width() >= 1000 && img.height() >= 500,
        "{}",
        path.display()
    );
    for &c in series {
        let n = common::pixels_of(&img, c);
        assert!(n > 200, "{}: only {n} pixels of {c:?}", path.display());
    }
}

/// `atitude mc` writes the campaign folder: JSON, CSV, report and plots.
#[test]
fn mc_command_writes_the_campaign_folder() {
    let dir = scratch("folder");
    let o = common::output(
        atitude()
            .args(["mc"])
            .arg(root().join("launch/nominal.toml"))
            .args(["--runs", "4", "--duration", "600", "--out"])
            .arg(&dir),
        "atitude mc",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = json(&dir.join("campaign.json"));
    assert_eq!(c["runs_ok"], 4);
    assert_eq!(c["runs"].as_array().map(Vec::len), Some(4));
    let runs_csv = std::fs::read_to_string(dir.join("runs.csv")).expect("runs.csv");
    assert_eq!(runs_csv.lines().count(), 5);
    let epochs = std::fs::read_to_string(dir.join("epochs.csv")).expect("epochs.csv");
    assert_eq!(epochs.lines().count(), 1 + 600, "one row per 1 Hz update");
    let md = std::fs::read_to_string(dir.join("report.md")).expect("report.md");
    let axes = common::axis_colours();
    for (png, series) in [
        ("nees.png", &axes[..1]),
        ("envelopes.png", &axes[..]),
        ("histograms.png", &axes[..]),
    ] {
        assert!(md.contains(png), "report.md links {png}");
        assert_plot(&dir.join(png), series);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--multiprocess`: each run is the seven-process loop in its own
/// iceoryx2 domain, two at a time; lockstep makes every figure equal to the
/// in-process campaign's, and nothing is left behind. The multi-process
/// campaign is run as two shards (issue 21), merged, and compared with the
/// unsharded in-process one.
#[test]
fn multiprocess_campaign_equals_the_in_process_one() {
    let dir = scratch("mp");
    let run = |extra: &[&str], out: &Path| {
        let child = common::spawn(
            atitude()
                .arg("mc")
                .arg(root().join("launch/nominal.toml"))
                .args(["--runs", "3", "--jobs", "2", "--duration", "120", "--out"])
                .arg(out)
                .args(extra),
            "atitude mc --multiprocess",
        );
        let pid = child.id();
        let o = common::wait_or_kill(child, MC_DEADLINE, "atitude mc --multiprocess");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        pid
    };
    let pids = [
        run(&["--multiprocess", "--shard", "1/2"], &dir.join("mp")),
        run(&["--multiprocess", "--shard", "0/2"], &dir.join("mp")),
    ];
    let (code, _, err) = mc_in(&["merge", path(&dir.join("mp"))], &[], None);
    assert_eq!(code, 0, "{err}");
    run(&[], &dir.join("ip"));
    let a = std::fs::read_to_string(dir.join("mp/campaign.json")).expect("campaign.json");
    let b = std::fs::read_to_string(dir.join("ip/campaign.json")).expect("campaign.json");
    assert_eq!(a, b, "multi-process and in-process campaigns differ");
    for i in 0..3 {
        assert!(dir.join(format!("mp/runs/run-{i:04}/flight.mcap")).exists());
    }
    for pid in pids {
        common::nothing_left(pid, &dir);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `atitude mc --matrix FILE` with `text` in FILE: exit 2, and the message.
fn refused(m: &Path, text: &str) -> String {
    std::fs::write(m, text).expect("write the matrix file");
    let o = common::output(
        atitude().args(["mc", "--matrix"]).arg(m),
        "atitude mc --matrix",
    );
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{err}");
    err
}

/// A matrix file with a bad case is refused with exit 2, naming the file and
/// the case, or the line of a bad value.
#[test]
fn bad_matrix_file_is_refused_with_file_and_case() {
    let dir = scratch("badmatrix");
    let m = dir.join("matrix.toml");
    let case = |scenario: &str, paper: &str| {
        format!(
            "runs = 2\n[[case]]\nname = \"nowhere\"\nscenario = \"{scenario}\"\npaper = \"{paper}\"\npaper_text = \"-\"\n"
        )
    };
    let err = refused(&m, &case("missing.toml", "pass"));
    assert!(
        err.contains("matrix.toml") && err.contains("`nowhere`") && err.contains("missing.toml"),
        "{err}"
    );
    let err = refused(&m, &case("a.toml", "maybe"));
    assert!(err.contains("line 5") && err.contains("`maybe`"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `atitude mc …` in `dir` (the repository root when `None`): its exit
/// code, stdout and stderr.
fn mc_in(args: &[&str], envs: &[(&str, &str)], dir: Option<&Path>) -> (i32, String, String) {
    let o = common::output_within(
        atitude()
            .arg("mc")
            .args(args)
            .envs(envs.iter().copied())
            .current_dir(dir.map_or_else(root, Path::to_owned)),
        MC_DEADLINE,
        &format!("atitude mc {}", args.join(" ")),
    );
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    );
    assert!(!err.contains("panicked"), "a panic: {err}");
    (o.status.code().unwrap_or(-1), out, err)
}

fn path(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

/// Issue 21: a 40-run campaign run as 4 shards, each in its own process at
/// the same time, merged in a shuffled order, and as 3 shards merged in
/// reverse, gives the unsharded campaign's `campaign.json` byte for byte
/// (and the same runs.csv and epochs.csv); every bad set of shards is
/// refused with exit code 2 and a message that names the shard and why.
#[test]
fn sharded_campaign_merges_to_the_unsharded_one_byte_for_byte() {
    let dir = scratch("shards");
    let nominal = root().join("launch/nominal.toml");
    let common_args = |out: &Path| -> Vec<String> {
        vec![
            path(&nominal).into(),
            "--runs".into(),
            "40".into(),
            "--jobs".into(),
            "1".into(),
            "--out".into(),
            path(out).into(),
        ]
    };
    let whole = dir.join("whole");
    let (code, _, err) = mc_in(
        &common_args(&whole)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
        &[],
        None,
    );
    assert_eq!(code, 0, "{err}");
    let want = std::fs::read(whole.join("campaign.json")).expect("campaign.json");
    // 4 shards, 4 processes at once
    let shards4 = dir.join("k4");
    let children: Vec<_> = (0..4)
        .map(|i| {
            common::spawn(
                atitude()
                    .arg("mc")
                    .args(common_args(&shards4))
                    .args(["--shard", &format!("{i}/4")]),
                "a shard",
            )
        })
        .collect();
    for c in children {
        let o = common::wait_or_kill(c, MC_DEADLINE, "a shard of 4");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let shard = |k: usize, i: usize| {
        shards4
            .with_file_name(format!("k{k}"))
            .join(format!("shard-{i:04}-of-{k:04}.mcshard"))
    };
    let merged = dir.join("merged4");
    let order = [2usize, 0, 3, 1];
    let mut args = vec!["merge".to_string()];
    args.extend(order.iter().map(|&i| path(&shard(4, i)).to_string()));
    args.extend(["--out".into(), path(&merged).into()]);
    let (code, out, err) = mc_in(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        &[],
        None,
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("4 shards merged"), "{out}");
    let got = std::fs::read(merged.join("campaign.json")).expect("merged campaign.json");
    assert!(
        got == want,
        "4 shards merged as {order:?}: campaign.json differs"
    );
    for f in ["runs.csv", "epochs.csv"] {
        assert_eq!(
            std::fs::read(merged.join(f)).expect("merged"),
            std::fs::read(whole.join(f)).expect("whole"),
            "{f}"
        );
    }
    // 3 shards (blocks of 13, 13, 14 runs), merged from their folder in
    // reverse, with two jobs each
    for i in 0..3 {
        let mut a = common_args(&dir.join("k3"));
        a[4] = "2".into();
        a.extend(["--shard".into(), format!("{i}/3")]);
        let (code, _, err) = mc_in(&a.iter().map(String::as_str).collect::<Vec<_>>(), &[], None);
        assert_eq!(code, 0, "{err}");
    }
    let m3 = dir.join("merged3");
    let (code, _, err) = mc_in(
        &[
            "merge",
            path(&shard(3, 2)),
            path(&shard(3, 1)),
            path(&shard(3, 0)),
            "--out",
            path(&m3),
        ],
        &[],
        None,
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        std::fs::read(m3.join("campaign.json")).expect("campaign.json") == want,
        "3 shards merged in reverse: campaign.json differs"
    );

    // the refusals
    let refuse = |files: &[&Path], says: &[&str]| {
        let mut a = vec!["merge".to_string()];
        a.extend(files.iter().map(|p| path(p).to_string()));
        a.extend(["--out".into(), path(&dir.join("refused")).into()]);
        let (code, out, err) = mc_in(&a.iter().map(String::as_str).collect::<Vec<_>>(), &[], None);
        assert_eq!(code, 2, "{files:?} accepted: {out}{err}");
        for s in says {
            assert!(err.contains(s), "{files:?}: `{s}` not in: {err}");
        }
        assert!(
            !dir.join("refused/campaign.json").exists(),
            "a refused merge wrote campaign.json"
        );
    };
    let (s0, s1, s2, s3) = (shard(4, 0), shard(4, 1), shard(4, 2), shard(4, 3));
    refuse(&[&s0, &s2, &s3], &["shard 1/4 is missing", "runs 10–19"]);
    refuse(&[&s0, &s1, &s1, &s2, &s3], &["shard 1/4 is given twice"]);
    // a shard of another seed, and of another scenario (another duration)
    for (name, extra) in [
        ("seed", ["--seed", "999"]),
        ("scenario", ["--duration", "1400"]),
    ] {
        let d = dir.join(name);
        let mut a = common_args(&d);
        a.extend(["--shard".into(), "1/4".into()]);
        a.extend(extra.iter().map(|x| x.to_string()));
        let (code, _, err) = mc_in(&a.iter().map(String::as_str).collect::<Vec<_>>(), &[], None);
        assert_eq!(code, 0, "{err}");
        let foreign = d.join("shard-0001-of-0004.mcshard");
        let why = if name == "seed" {
            "was run with seed 999"
        } else {
            "was run with another scenario"
        };
        refuse(&[&s0, &foreign, &s2, &s3], &["shard 1/4", why]);
    }
    // another atitude version: the header's version rewritten
    let text = std::fs::read(&s1).expect("shard");
    let version = env!("CARGO_PKG_VERSION");
    let at = text
        .windows(version.len() + 2)
        .position(|w| w == format!("\"{version}\"").as_bytes())
        .expect("the version in the header");
    let mut other = text.clone();
    other.splice(
        at..at + version.len() + 2,
        b"\"9.9.9-other\"".iter().copied(),
    );
    let other_path = dir.join("other-version.mcshard");
    std::fs::write(&other_path, &other).expect("write");
    refuse(
        &[&s0, &other_path, &s2, &s3],
        &["shard 1/4", "made by atitude 9.9.9-other"],
    );
    refuse(
        &[&other_path],
        &["shard 1/4", "made by atitude 9.9.9-other"],
    );
    // cut short, a byte changed, not a shard at all
    let cut = dir.join("cut.mcshard");
    std::fs::write(&cut, &text[..text.len() * 2 / 3]).expect("write");
    refuse(
        &[&s0, &cut, &s2, &s3],
        &["cut.mcshard", "shard 1/4 is cut short"],
    );
    let mut flipped = text.clone();
    let n = flipped.len();
    flipped[n - 100] ^= 0x40;
    let bad = dir.join("flipped.mcshard");
    std::fs::write(&bad, &flipped).expect("write");
    refuse(
        &[&s0, &bad, &s2, &s3],
        &["flipped.mcshard", "shard 1/4 is corrupt", "CRC-32"],
    );
    let junk = dir.join("junk.mcshard");
    std::fs::write(&junk, b"hello\n").expect("write");
    refuse(&[&junk], &["junk.mcshard", "not an atitude campaign shard"]);
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).expect("mkdir");
    refuse(&[&empty], &["no shard file"]);
    // a bad --shard is refused before anything runs
    for (spec, says) in [
        ("4/4", "must be below 4"),
        ("auto/4", "none of $ATITUDE_SHARD_INDEX"),
    ] {
        let (code, _, err) = mc_in(
            &[
                path(&nominal),
                "--runs",
                "4",
                "--shard",
                spec,
                "--out",
                path(&dir.join("x")),
            ],
            &[],
            None,
        );
        assert_eq!(code, 2, "{spec}: {err}");
        assert!(err.contains(says), "{spec}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 21: the pooled p99.7 from the sketch against the exact
/// nearest-rank p99.7 of every steady-state sample of the same 20 runs,
/// per axis: exact ≤ sketch < exact·(1 + 2⁻¹⁰) + 1e-15 rad (the bound
/// campaign.json states). The other pooled figures agree with the exact
/// pooling to 1e-12 (the sums are rounded once instead of run after run).
#[test]
fn pooled_p997_from_the_sketch_is_within_its_stated_error() {
    let sc = scenario("launch/nominal.toml");
    let c = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    let (exact, _) = common::pooled(&sc, (0..20).map(|i| sc.seed + i));
    let p = c.pooled.as_ref().expect("pooled");
    let (rel, abs_rad) = (c.percentiles.relative_error, c.percentiles.absolute_error);
    assert_eq!(rel, 1.0 / 1024.0);
    let abs_deg = abs_rad.to_degrees();
    for i in 0..3 {
        for (what, s, x) in [
            (
                "pointing",
                p.pointing_p997_deg[i],
                exact.pointing_p997_deg[i],
            ),
            ("rate", p.rate_p997_deg_s[i], exact.rate_p997_deg_s[i]),
        ] {
            println!(
                "{what} axis {i}: sketch {s:.9e}, exact {x:.9e}, {:.2e} relative",
                s / x - 1.0
            );
            assert!(
                s >= x && s < x * (1.0 + rel) + abs_deg,
                "{what} axis {i}: sketch {s}, exact {x}"
            );
        }
        assert_eq!(p.pointing_max_deg[i], exact.pointing_max_deg[i]);
        assert_eq!(p.within_1sigma_fraction[i], exact.within_1sigma_fraction[i]);
        let close = |a: f64, b: f64| ((a - b) / b).abs() < 1e-12;
        assert!(close(p.pointing_rms_deg[i], exact.pointing_rms_deg[i]));
        assert!(close(p.rate_rms_deg_s[i], exact.rate_rms_deg_s[i]));
        assert!(close(
            p.estimation_error_rms_deg[i],
            exact.estimation_error_rms_deg[i]
        ));
    }
    assert_eq!(p.steady_state_samples, exact.steady_state_samples);
    assert!(((p.nees_mean - exact.nees_mean) / exact.nees_mean).abs() < 1e-12);
    assert_eq!(p.settling_s, exact.settling_s);
}

/// Issue 21: launch/campaign-parallel.sh runs a campaign as shards under
/// GNU parallel and merges them; the result is the unsharded campaign.
#[test]
fn gnu_parallel_script_runs_a_sharded_campaign() {
    if !common::prerequisite(
        "gnu_parallel_script_runs_a_sharded_campaign",
        common::tool_runs(Command::new("parallel").arg("--version")),
        "GNU parallel is not installed (launch/setup.sh installs it)",
    ) {
        return;
    }
    let dir = scratch("parallel");
    let out = dir.join("mc");
    let o = common::output_within(
        Command::new(root().join("launch/campaign-parallel.sh"))
            .args(["launch/nominal.toml", "12", "4"])
            .arg(&out)
            .args(["--duration", "700"])
            .env("ATITUDE", env!("CARGO_BIN_EXE_atitude"))
            .current_dir(root()),
        MC_DEADLINE,
        "launch/campaign-parallel.sh",
    );
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    for i in 0..4 {
        assert!(out.join(format!("shard-{i:04}-of-0004.mcshard")).exists());
    }
    let (code, _, err) = mc_in(
        &[
            "launch/nominal.toml",
            "--runs",
            "12",
            "--duration",
            "700",
            "--out",
            path(&dir.join("whole")),
        ],
        &[],
        None,
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        std::fs::read(out.join("campaign.json")).expect("merged")
            == std::fs::read(dir.join("whole/campaign.json")).expect("whole"),
        "the GNU parallel campaign differs from the unsharded one"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 21: the Slurm and Kubernetes files cannot run here. Their syntax
/// is checked (bash -n; the YAML parsed by PyYAML), the shard count agrees
/// with the array size and with `completions`, and their atitude command
/// runs as is, but for fewer and shorter runs, with the engine's index
/// variable set.
#[test]
fn slurm_and_kubernetes_scripts_are_valid_and_their_command_runs() {
    let dir = scratch("engines");
    let slurm =
        std::fs::read_to_string(root().join("launch/campaign-slurm.sh")).expect("slurm script");
    let o = common::output(
        Command::new("bash")
            .args(["-n", "launch/campaign-slurm.sh"])
            .current_dir(root()),
        "bash -n launch/campaign-slurm.sh",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let last = slurm
        .lines()
        .find_map(|l| l.strip_prefix("#SBATCH --array=0-"))
        .and_then(|n| n.trim().parse::<usize>().ok())
        .expect("#SBATCH --array=0-N");
    let k = last + 1;
    let line = slurm
        .lines()
        .find(|l| l.starts_with("atitude mc "))
        .expect("the atitude line");
    assert!(line.contains(&format!("--shard auto/{k} ")), "{line}");
    // the same line, with 16 runs of 600 s, run by bash as Slurm would
    let small = line
        .replace("--runs 10000", &format!("--runs {}", 2 * k))
        .replace("--duration 6180", "--duration 600")
        .replace("runs/mc-slurm", path(&dir.join("slurm")))
        .replacen("atitude", env!("CARGO_BIN_EXE_atitude"), 1);
    let o = common::output_within(
        Command::new("bash")
            .args(["-c", &small])
            .envs([("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_CPUS_PER_TASK", "1")])
            .current_dir(root()),
        MC_DEADLINE,
        "the Slurm script's atitude line",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        dir.join(format!("slurm/shard-0003-of-{k:04}.mcshard"))
            .exists()
    );

    // Kubernetes: the Indexed Job's container command
    let Some(py) =
        common::python_for("slurm_and_kubernetes_scripts_are_valid_and_their_command_runs")
    else {
        return;
    };
    let o = common::output(
        Command::new(py)
            .args([
                "-c",
                "import json, sys, yaml; print(json.dumps(yaml.safe_load(open(sys.argv[1]))))",
                "launch/campaign-k8s.yaml",
            ])
            .current_dir(root()),
        "python: the Kubernetes Job parsed",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let job: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(job["kind"], "Job");
    assert_eq!(job["spec"]["completionMode"], "Indexed");
    let k = job["spec"]["completions"].as_u64().expect("completions") as usize;
    let container = &job["spec"]["template"]["spec"]["containers"][0];
    let mut cmd: Vec<String> = container["command"]
        .as_array()
        .expect("command")
        .iter()
        .map(|v| v.as_str().expect("a string").to_string())
        .collect();
    assert_eq!(cmd[..2], ["atitude".to_string(), "mc".to_string()]);
    let shard_at = cmd.iter().position(|a| a == "--shard").expect("--shard");
    assert_eq!(cmd[shard_at + 1], format!("auto/{k}"));
    for (flag, value) in [
        ("--runs", (2 * k).to_string()),
        ("--duration", "600".into()),
        ("--out", path(&dir.join("k8s")).into()),
    ] {
        let at = cmd
            .iter()
            .position(|a| a == flag)
            .unwrap_or_else(|| panic!("{flag}"));
        cmd[at + 1] = value;
    }
    let o = common::output_within(
        atitude()
            .args(&cmd[1..])
            .env("JOB_COMPLETION_INDEX", "5")
            .current_dir(root()),
        MC_DEADLINE,
        "the Kubernetes Job's atitude command",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        dir.join(format!("k8s/shard-0005-of-{k:04}.mcshard"))
            .exists()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
