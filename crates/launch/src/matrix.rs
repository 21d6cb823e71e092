//! The robustness matrix of method.md §10.2 T8 (`atitude mc --matrix`):
//! every case is a campaign, and one table compares each with method.md
//! §9's verdict.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use atitude_scenario::Scenario;
use atitude_sim::campaign::Campaign;
use serde::{Deserialize, Serialize};

use crate::campaign::{Plan, run_campaign};

/// What a case of the matrix should do against the requirements (T5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Pass,
    Fail,
}

/// `launch/matrix.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MatrixFile {
    /// Runs per case (`--runs` overrides).
    #[serde(default = "default_runs")]
    pub runs: usize,
    /// First seed of every case (else each scenario's own seed).
    pub seed: Option<u64>,
    #[serde(rename = "case")]
    pub cases: Vec<Case>,
}

fn default_runs() -> usize {
    20
}

/// One row of the matrix.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    pub name: String,
    /// Scenario file, relative to the matrix file.
    pub scenario: PathBuf,
    /// method.md §9's verdict against the requirements.
    pub paper: Verdict,
    /// §9's words.
    pub paper_text: String,
    /// What this implementation is expected to give, when it differs from
    /// `paper` (then `note` says why).
    pub expect: Option<Verdict>,
    pub note: Option<String>,
}

/// One computed row.
#[derive(Debug, Clone, Serialize)]
pub struct MatrixRow {
    pub name: String,
    pub scenario: String,
    pub runs_ok: usize,
    pub runs_failed: usize,
    pub pointing_p997_deg: [f64; 3],
    pub rate_p997_deg_s: [f64; 3],
    pub pointing_ok: [bool; 3],
    pub rate_ok: [bool; 3],
    pub worst_run_ok: bool,
    pub saturated_fraction: f64,
    pub settling_max_s: Option<f64>,
    pub nees_mean: f64,
    pub verdict: Verdict,
    pub paper: Verdict,
    pub paper_text: String,
    pub expect: Verdict,
    /// `verdict == expect`.
    pub as_expected: bool,
    pub note: Option<String>,
}

/// Why a matrix file was refused.
#[derive(Debug, thiserror::Error)]
pub enum MatrixError {
    #[error("{path}: {reason}")]
    Read { path: String, reason: String },
    #[error("{path}: case `{case}`: {reason}")]
    Case {
        path: String,
        case: String,
        reason: String,
    },
}

/// Load a matrix file and every scenario it names.
pub fn load_matrix(path: &Path) -> Result<(MatrixFile, Vec<Scenario>), MatrixError> {
    let p = path.display().to_string();
    let text = fs::read_to_string(path).map_err(|e| MatrixError::Read {
        path: p.clone(),
        reason: e.to_string(),
    })?;
    let m: MatrixFile = toml::from_str(&text).map_err(|e| MatrixError::Read {
        path: p.clone(),
        reason: e.to_string().trim_end().to_string(),
    })?;
    if m.cases.is_empty() {
        return Err(MatrixError::Read {
            path: p,
            reason: "no [[case]]".into(),
        });
    }
    if m.runs == 0 {
        return Err(MatrixError::Read {
            path: p,
            reason: "runs = 0: at least one run per case".into(),
        });
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut scs = Vec::new();
    for c in &m.cases {
        let case_err = |reason: String| MatrixError::Case {
            path: p.clone(),
            case: c.name.clone(),
            reason,
        };
        if c.expect.is_some_and(|e| e != c.paper) && c.note.is_none() {
            return Err(case_err(
                "`expect` differs from `paper`: add a `note` saying why".into(),
            ));
        }
        let sc = Scenario::load(&base.join(&c.scenario)).map_err(|e| case_err(e.to_string()))?;
        scs.push(sc);
    }
    Ok((m, scs))
}

/// The row of a finished case.
pub fn matrix_row(case: &Case, sc: &Scenario, c: &Campaign) -> MatrixRow {
    let nan3 = [f64::NAN; 3];
    let s = c.pooled.as_ref();
    let met = c.requirements.as_ref().is_some_and(|r| r.met) && c.runs_failed == 0;
    let verdict = if met { Verdict::Pass } else { Verdict::Fail };
    let expect = case.expect.unwrap_or(case.paper);
    MatrixRow {
        name: case.name.clone(),
        scenario: case.scenario.display().to_string(),
        runs_ok: c.runs_ok,
        runs_failed: c.runs_failed,
        pointing_p997_deg: s.map_or(nan3, |s| s.pointing_p997_deg),
        rate_p997_deg_s: s.map_or(nan3, |s| s.rate_p997_deg_s),
        pointing_ok: s.map_or([false; 3], |s| s.pointing_ok),
        rate_ok: s.map_or([false; 3], |s| s.rate_ok),
        worst_run_ok: c.requirements.as_ref().is_some_and(|r| r.worst_run_ok),
        saturated_fraction: s.map_or(f64::NAN, |s| s.saturated_fraction),
        settling_max_s: c.settling.max_s,
        nees_mean: c.consistency.as_ref().map_or(f64::NAN, |t| t.nees_mean),
        verdict,
        paper: case.paper,
        paper_text: case.paper_text.clone(),
        expect,
        as_expected: verdict == expect,
        note: case.note.clone(),
    }
    .with_name_of(sc)
}

impl MatrixRow {
    fn with_name_of(mut self, sc: &Scenario) -> Self {
        if self.name.is_empty() {
            self.name = sc.name.clone();
        }
        self
    }
}

fn v(ok: bool) -> &'static str {
    if ok { "" } else { "✗" }
}

/// The matrix as a Markdown table (printed and written to `matrix.md`).
pub fn matrix_table(rows: &[MatrixRow], runs: usize) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "Robustness matrix (method.md §10.2 T8), {runs} runs per case; p99.7 pooled over the runs' steady-state samples; ✗ = above the limit (1° pointing; 3e-3/3e-3/5e-3 °/s rate)\n"
    );
    let _ = writeln!(
        t,
        "| case | pointing p99.7 r/p/y [deg] | rate p99.7 r/p/y [deg/s] | sat. | verdict | method.md §9 | as expected |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|");
    for r in rows {
        let p = r.pointing_p997_deg;
        let q = r.rate_p997_deg_s;
        let verdict = match r.verdict {
            Verdict::Pass => "pass",
            Verdict::Fail => "FAIL",
        };
        let expected = match (r.as_expected, r.expect == r.paper) {
            (true, true) => "yes".to_string(),
            (true, false) => "yes, differs from §9 (note)".to_string(),
            (false, _) => "**NO**".to_string(),
        };
        let _ = writeln!(
            t,
            "| {} | {:.3}{} / {:.3}{} / {:.3}{} | {:.2e}{} / {:.2e}{} / {:.2e}{} | {:.1} % | {verdict}{} | {} | {expected} |",
            r.name,
            p[0],
            v(r.pointing_ok[0]),
            p[1],
            v(r.pointing_ok[1]),
            p[2],
            v(r.pointing_ok[2]),
            q[0],
            v(r.rate_ok[0]),
            q[1],
            v(r.rate_ok[1]),
            q[2],
            v(r.rate_ok[2]),
            100.0 * r.saturated_fraction,
            if r.runs_failed > 0 {
                format!(" ({} runs failed)", r.runs_failed)
            } else {
                String::new()
            },
            r.paper_text,
        );
    }
    let notes: Vec<&MatrixRow> = rows.iter().filter(|r| r.note.is_some()).collect();
    if !notes.is_empty() {
        let _ = writeln!(t, "\nNotes:");
        for r in notes {
            let _ = writeln!(t, "- {}: {}", r.name, r.note.as_deref().unwrap_or(""));
        }
    }
    t
}

/// What a run of the matrix gave.
pub struct MatrixRun {
    pub rows: Vec<MatrixRow>,
    /// Ctrl-C stopped it.
    pub interrupted: bool,
    pub wall_s: f64,
}

/// Run every case of `file` (its scenarios `scs`, overrides applied) into
/// `dir/NN-<name>`, `runs` runs each with the plan `plan(runs, case dir)`;
/// write `matrix.md` and `matrix.json`. `say` gets one line per case.
pub fn run_matrix(
    file: &MatrixFile,
    scs: Vec<Scenario>,
    dir: &Path,
    runs: usize,
    plan: &dyn Fn(usize, &Path) -> Plan,
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<MatrixRun> {
    let t0 = Instant::now();
    let mut rows = Vec::new();
    for (i, (case, sc)) in file.cases.iter().zip(scs).enumerate() {
        let case_dir: PathBuf = dir.join(format!("{i:02}-{}", sc.name));
        say(&format!(
            "[{}/{}] {} ({}, {runs} runs)",
            i + 1,
            file.cases.len(),
            case.name,
            case.scenario.display()
        ));
        let ran = run_campaign(&sc, &plan(runs, &case_dir));
        if ran.interrupted {
            return Ok(MatrixRun {
                rows,
                interrupted: true,
                wall_s: t0.elapsed().as_secs_f64(),
            });
        }
        atitude_analysis::campaign::write_outputs(&case_dir, &sc, &ran.campaign)?;
        rows.push(matrix_row(case, &sc, &ran.campaign));
    }
    fs::create_dir_all(dir)?;
    fs::write(dir.join("matrix.md"), matrix_table(&rows, runs))?;
    fs::write(
        dir.join("matrix.json"),
        serde_json::to_string_pretty(&rows)? + "\n",
    )?;
    Ok(MatrixRun {
        rows,
        interrupted: false,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}
