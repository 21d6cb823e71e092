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

/// T4 and T5 on the baseline, 20 runs: the run-averaged NEES lies in the
/// χ²(120)/20 band [4.58, 7.61] at ≥ 90 % of window epochs and its mean is
/// within 10 % of 6; ±1σ in [0.55, 0.80], ±3σ ≥ 0.99; rms(e)/mean(√P) in
/// [0.8, 1.25]; pooled p99.7 within the §8 limits, no run above 2×.
#[test]
fn t4_t5_baseline_twenty_runs() {
    let sc = scenario("launch/nominal.toml");
    let c = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    println!("{c}");
    assert_eq!(c.runs_failed, 0);
    let t4 = c.consistency.as_ref().expect("T4 figures");
    assert!(t4.nees_in_band_fraction >= 0.90, "{t4:?}");
    assert!((t4.nees_mean - 6.0).abs() <= 0.6, "{t4:?}");
    assert!(t4.fig4_ok && t4.ratio_ok, "{t4:?}");
    let t5 = c.requirements.as_ref().expect("T5 figures");
    assert!(t5.pooled_ok && t5.worst_run_ok, "{t5:?}");
}

/// A filter that believes its gyro ten times better than it is (Q × 0.01)
/// is overconfident, and the same statistics flag it. Over one orbit
/// (window 500–6180 s), where the covariance has reached the level that Q
/// sets; in the 1500 s baseline window √P is still set by P₀ and the
/// measurements, and Q × 0.01 moves the NEES by about 5 % only (see
/// docs/campaigns.md).
#[test]
fn t4_detects_a_mistuned_filter() {
    let mut sc = scenario("launch/nominal.toml");
    sc.duration_s = 6180.0;
    let good = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    sc.estimator.q_scale = 0.01;
    let bad = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    println!("tuned:\n{good}\nQ × 0.01:\n{bad}");
    let (g, b) = (
        good.consistency.as_ref().expect("T4 figures"),
        bad.consistency.as_ref().expect("T4 figures"),
    );
    // the tuned filter: NEES mean within 10 % of 6
    assert!(g.nees_mean_ok, "{g:?}");
    // the mistuned one: NEES mean above the whole 95 % band, in the band at
    // fewer than half the epochs, and the campaign is called inconsistent
    assert!(b.nees_mean > b.nees_band[1], "{b:?}");
    assert!(b.nees_in_band_fraction < 0.5, "{b:?}");
    assert!(!b.consistent, "{b:?}");
}

/// With 200 runs the band is narrow ([5.53, 6.49]) and the figures settle:
/// the baseline filter is consistent on every T4 criterion.
#[test]
fn t4_baseline_two_hundred_runs() {
    let sc = scenario("launch/nominal.toml");
    let c = campaign(&sc, 200, 2, &InProcess, &|_, _| {});
    let t4 = c.consistency.as_ref().expect("T4 figures");
    println!("{c}");
    assert!(t4.consistent, "{t4:?}");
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

fn atitude() -> Command {
    Command::new(env!("CARGO_BIN_EXE_atitude"))
}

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
    let o = atitude()
        .args(["mc", "--matrix"])
        .arg(root().join("launch/matrix.toml"))
        .arg("--out")
        .arg(&dir)
        .arg("--check")
        .output()
        .expect("atitude mc runs");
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
    let o = atitude()
        .args(["mc"])
        .arg(root().join("launch/nominal.toml"))
        .args(["--runs", "4", "--duration", "600", "--out"])
        .arg(&dir)
        .output()
        .expect("atitude mc runs");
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
/// in-process campaign's, and nothing is left behind.
#[test]
fn multiprocess_campaign_equals_the_in_process_one() {
    let dir = scratch("mp");
    let run = |extra: &[&str], out: &Path| {
        let child = atitude()
            .arg("mc")
            .arg(root().join("launch/nominal.toml"))
            .args(["--runs", "3", "--jobs", "2", "--duration", "120", "--out"])
            .arg(out)
            .args(extra)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("atitude mc starts");
        let pid = child.id();
        let o = child.wait_with_output().expect("atitude mc ends");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        pid
    };
    let pid = run(&["--multiprocess"], &dir.join("mp"));
    run(&[], &dir.join("ip"));
    let a = std::fs::read_to_string(dir.join("mp/campaign.json")).expect("campaign.json");
    let b = std::fs::read_to_string(dir.join("ip/campaign.json")).expect("campaign.json");
    assert_eq!(a, b, "multi-process and in-process campaigns differ");
    for i in 0..3 {
        assert!(dir.join(format!("mp/runs/run-{i:04}/flight.mcap")).exists());
    }
    common::nothing_left(pid, &dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `atitude mc --matrix FILE` with `text` in FILE: exit 2, and the message.
fn refused(m: &Path, text: &str) -> String {
    std::fs::write(m, text).expect("write the matrix file");
    let o = atitude()
        .args(["mc", "--matrix"])
        .arg(m)
        .output()
        .expect("atitude mc runs");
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
