//! Monte Carlo campaigns: N runs of one scenario, each with its own seed
//! (so its own initial attitude, rates, truth gyro drift and every noise
//! stream, drawn as in method.md §8), pooled into the statistics of
//! method.md §10.2 T4 (filter consistency) and T5 (requirements).
//!
//! Definitions (also in `docs/campaigns.md`):
//! - run `i` (0-based) uses seed `seed + i`; everything else is the scenario;
//! - an *epoch* is a base step at which the filter made an update (1 Hz with
//!   the baseline sensors); T4 uses the epochs of the steady-state window;
//! - run-averaged NEES at an epoch: the mean over the runs of `x̃ᵀP⁻¹x̃` over
//!   the 6 states; with N consistent runs it is distributed as χ²(6N)/N, and
//!   its two-sided 95 % band is `[χ²₀.₀₂₅(6N), χ²₀.₉₇₅(6N)]/N`;
//! - the run-averaged NIS likewise, with the dof of that epoch's updates;
//! - rms(e)/rms(√P) per state: the rms of the estimation error over every
//!   window epoch of every run, over the rms of √P_ii over the same epochs
//!   (method.md writes mean(√P); the two agree when √P is steady, as for the
//!   angles, but for the drifts, whose √P falls by 10× over an orbit, the
//!   mean would make a consistent filter look optimistic by Jensen's
//!   inequality);
//! - T5: the pooled p99.7 of the [`Summary`] (same definition as one run),
//!   and no single run above 2× a limit.
//!
//! The campaign runs on `jobs` threads. Every pooled figure comes from a
//! [`CampaignState`] whose merge is exact (integer counts, order-free
//! maxima, [`ExactSum`]s, an HDR sketch for the percentiles), so every
//! figure is the same bit for bit whatever `jobs` is, and whatever split
//! into shards (`atitude mc --shard`) and merge order made it.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};

use atitude_model::{DEG, DEG_PER_H};
use serde::{Deserialize, Serialize};

use crate::exact::ExactSum;
use crate::harness::{Observer, StepRecord};
use crate::pool::{Pool, Sketch, max_f64, min_f64};
use crate::summary::{Accumulator, Summary, quad_form_inv};
use atitude_scenario::Scenario;

/// State names, in the order of the filter state.
pub const STATES: [&str; 6] = ["roll", "pitch", "yaw", "drift_x", "drift_y", "drift_z"];

/// The two-sided 95 % quantiles of χ²(k), by the Wilson–Hilferty cube-root
/// normal approximation (relative error below 1e-3 for k ≥ 10; method.md's
/// bands for N = 10, 20 and 50 are reproduced to their two decimals).
pub fn chi2_band_95(k: f64) -> (f64, f64) {
    use atitude_model::integrity::chi2_upper;
    const Z975: f64 = 1.959_963_984_540_054;
    (chi2_upper(k, -Z975), chi2_upper(k, Z975))
}

/// The 95 % band of a mean over `n` runs of a χ²(`dof`) statistic.
pub fn mean_band_95(dof: f64, n: f64) -> (f64, f64) {
    let (lo, hi) = chi2_band_95(dof * n);
    (lo / n, hi / n)
}

/// The pooled distributions of the steady-state |angle| (deg) and |rate|
/// (deg/s) per axis, as the sketch's buckets: (bucket's top value, count).
pub type Distributions = ([Vec<(f64, u64)>; 3], [Vec<(f64, u64)>; 3]);

/// One filter-update epoch of one run.
#[derive(Debug, Clone, Copy)]
struct Epoch {
    step: u64,
    t_s: f64,
    in_window: bool,
    nees: f64,
    nis: f64,
    dof: u32,
    /// Estimation error, deg (angles) and deg/h (drifts).
    err: [f64; 6],
    /// P_ii in the same units squared.
    var: [f64; 6],
}

/// What the campaign needs from one run, beyond its [`Accumulator`]: the
/// update epochs, and the first non-finite value if the run diverged.
#[derive(Debug, Clone, Default)]
pub struct EpochSeries {
    epochs: Vec<Epoch>,
    start_ns: u64,
    end_ns: u64,
    diverged: Option<String>,
}

impl EpochSeries {
    pub fn new(sc: &Scenario) -> Self {
        Self {
            epochs: Vec::with_capacity((sc.duration_s * sc.horizon.rate_hz.max(1.0)) as usize + 1),
            start_ns: atitude_model::s_to_ns(sc.summary.steady_state_start_s),
            end_ns: sc
                .summary
                .steady_state_end_s
                .map_or(u64::MAX, atitude_model::s_to_ns),
            diverged: None,
        }
    }

    /// Why the run is not usable, if it is not.
    pub fn diverged(&self) -> Option<&str> {
        self.diverged.as_deref()
    }
}

impl Observer for EpochSeries {
    fn on_step(&mut self, rec: &StepRecord<'_>) {
        let t = rec.truth;
        let e = rec.estimate;
        if self.diverged.is_none() {
            let finite = t
                .angles_bo_rad
                .iter()
                .chain(&t.omega_bo_b_rps)
                .all(|x| x.is_finite())
                && e.angles_rad
                    .iter()
                    .chain(&e.drift_b_rps)
                    .all(|x| x.is_finite())
                && e.p_row_major.iter().all(|x| x.is_finite());
            if !finite {
                self.diverged = Some(format!(
                    "non-finite state at t = {} s (step {})",
                    atitude_model::ns_to_s(t.t_ns),
                    t.k
                ));
            }
        }
        if e.n_obs == 0 {
            return;
        }
        let b = rec.gyro_truth.drift_b_rps;
        let x: [f64; 6] = std::array::from_fn(|i| {
            if i < 3 {
                e.angles_rad[i] - t.angles_bo_rad[i]
            } else {
                e.drift_b_rps[i - 3] - b[i - 3]
            }
        });
        let unit = |i: usize| if i < 3 { DEG } else { DEG_PER_H };
        self.epochs.push(Epoch {
            step: t.k,
            t_s: atitude_model::ns_to_s(t.t_ns),
            in_window: t.t_ns >= self.start_ns && t.t_ns <= self.end_ns,
            nees: quad_form_inv(&e.p_row_major, &x).unwrap_or(f64::NAN),
            nis: e.nis,
            dof: e.n_obs,
            err: std::array::from_fn(|i| x[i] / unit(i)),
            var: std::array::from_fn(|i| e.p_row_major[i * 7].max(0.0) / (unit(i) * unit(i))),
        });
    }
}

/// The campaign-wide figures of one epoch: exact sums, so the order in
/// which runs and shards are merged changes no bit.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct EpochAgg {
    t_s: f64,
    in_window: bool,
    runs: u64,
    nees_sum: ExactSum,
    nis_sum: ExactSum,
    dof_sum: u64,
    err_min: [f64; 6],
    err_max: [f64; 6],
    err_sq_sum: [ExactSum; 6],
    var_sum: [ExactSum; 6],
}

impl EpochAgg {
    fn new(t_s: f64, in_window: bool) -> Self {
        Self {
            t_s,
            in_window,
            runs: 0,
            nees_sum: ExactSum::new(),
            nis_sum: ExactSum::new(),
            dof_sum: 0,
            err_min: [f64::INFINITY; 6],
            err_max: [f64::NEG_INFINITY; 6],
            err_sq_sum: Default::default(),
            var_sum: Default::default(),
        }
    }

    fn add(&mut self, ep: &Epoch) {
        self.runs += 1;
        self.nees_sum.add(ep.nees);
        self.nis_sum.add(ep.nis);
        self.dof_sum += ep.dof as u64;
        for i in 0..6 {
            self.err_min[i] = min_f64(self.err_min[i], ep.err[i]);
            self.err_max[i] = max_f64(self.err_max[i], ep.err[i]);
            self.err_sq_sum[i].add(ep.err[i] * ep.err[i]);
            self.var_sum[i].add(ep.var[i]);
        }
    }

    fn merge(&mut self, o: &EpochAgg) {
        self.runs += o.runs;
        self.nees_sum.merge(&o.nees_sum);
        self.nis_sum.merge(&o.nis_sum);
        self.dof_sum += o.dof_sum;
        for i in 0..6 {
            self.err_min[i] = min_f64(self.err_min[i], o.err_min[i]);
            self.err_max[i] = max_f64(self.err_max[i], o.err_max[i]);
            self.err_sq_sum[i].merge(&o.err_sq_sum[i]);
            self.var_sum[i].merge(&o.var_sum[i]);
        }
    }
}

/// One row of the per-epoch table (`epochs.csv`, the NEES and envelope plots).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochRow {
    pub t_s: f64,
    pub in_window: bool,
    pub runs: u64,
    pub nees_mean: f64,
    pub nees_band: [f64; 2],
    pub nis_mean: f64,
    pub nis_band: [f64; 2],
    /// Per state: min, max and rms of the error over the runs, and the rms
    /// of √P; deg for the angles, deg/h for the drifts.
    pub err_min: [f64; 6],
    pub err_max: [f64; 6],
    pub err_rms: [f64; 6],
    pub sigma_rms: [f64; 6],
}

/// T4 of method.md §10.2.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Consistency {
    pub runs: u64,
    /// 95 % band of the run-averaged 6-state NEES for this many runs.
    pub nees_band: [f64; 2],
    /// Window epochs with every run contributing.
    pub nees_epochs: u64,
    /// Fraction of those epochs with the run-averaged NEES inside the band (T4: ≥ 0.9).
    pub nees_in_band_fraction: f64,
    /// Mean of the run-averaged NEES over the window epochs (T4: within 10 % of 6).
    pub nees_mean: f64,
    /// Fraction of the window epochs with the run-averaged NIS in its band.
    pub nis_in_band_fraction: f64,
    pub nis_mean: f64,
    /// Mean dof of the NIS (3 with horizon and Sun, 2 in eclipse).
    pub nis_mean_dof: f64,
    /// Pooled fractions of 10 Hz window samples within ±1σ and ±3σ (angles).
    pub within_1sigma_fraction: [f64; 3],
    pub within_3sigma_fraction: [f64; 3],
    /// rms(e)/rms(√P) per state (roll, pitch, yaw, drift x, y, z).
    pub rms_over_sigma: [f64; 6],
    pub nees_band_ok: bool,
    pub nees_mean_ok: bool,
    /// ±1σ in [0.55, 0.80] and ±3σ ≥ 0.99 on every axis.
    pub fig4_ok: bool,
    /// rms(e)/rms(√P) in [0.8, 1.25] for the three angles.
    pub ratio_ok: bool,
    /// All four.
    pub consistent: bool,
}

/// T5 of method.md §10.2 over the campaign.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Requirements {
    /// Pooled p99.7 within the limits on every axis.
    pub pooled_ok: bool,
    /// Worst single run's p99.7 per axis.
    pub worst_pointing_p997_deg: [f64; 3],
    pub worst_rate_p997_deg_s: [f64; 3],
    /// No run above 2× a limit.
    pub worst_run_ok: bool,
    pub met: bool,
}

/// Distribution of the settling time over the runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Settling {
    pub settled_runs: u64,
    pub unsettled_runs: u64,
    pub min_s: Option<f64>,
    pub median_s: Option<f64>,
    pub p90_s: Option<f64>,
    pub max_s: Option<f64>,
}

/// What a campaign keeps of one run: its seed and figures (`runs.csv`,
/// the worst run, the settling distribution), a few hundred bytes.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRow {
    pub index: usize,
    pub seed: u64,
    /// The run's own figures, or why it failed.
    pub figures: Option<RunFigures>,
    pub error: Option<String>,
}

/// One run's figures, from its own summary (exact percentiles).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunFigures {
    pub pointing_p997_deg: [f64; 3],
    pub rate_p997_deg_s: [f64; 3],
    pub settling_s: Option<f64>,
    pub saturated_fraction: f64,
    pub max_wheel_momentum_nms: f64,
    pub nees_mean: f64,
    pub requirements_met: bool,
}

impl From<&Summary> for RunFigures {
    fn from(s: &Summary) -> Self {
        Self {
            pointing_p997_deg: s.pointing_p997_deg,
            rate_p997_deg_s: s.rate_p997_deg_s,
            settling_s: s.settling_s,
            saturated_fraction: s.saturated_fraction,
            max_wheel_momentum_nms: s.max_wheel_momentum_nms,
            nees_mean: s.nees_mean,
            requirements_met: s.requirements_met,
        }
    }
}

/// How the pooled percentiles are computed (written into `campaign.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PercentileMethod {
    pub sketch: String,
    /// `exact ≤ reported < exact·(1 + relative_error) + absolute_error`.
    pub relative_error: f64,
    /// rad (pointing) or rad/s (rate).
    pub absolute_error: f64,
}

impl Default for PercentileMethod {
    fn default() -> Self {
        Self {
            sketch: "HDR histogram, 3 significant digits (hdrhistogram crate), nearest rank, bucket's highest value".into(),
            relative_error: crate::pool::SKETCH_RELATIVE_ERROR,
            absolute_error: crate::pool::SKETCH_UNIT,
        }
    }
}

/// The result of a campaign.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Campaign {
    pub scenario: String,
    pub runs_requested: usize,
    pub runs_ok: usize,
    pub runs_failed: usize,
    pub seed: u64,
    /// The pooled summary of the successful runs (p99.7 from the sketch).
    pub pooled: Option<Summary>,
    pub percentiles: PercentileMethod,
    pub consistency: Option<Consistency>,
    pub requirements: Option<Requirements>,
    pub settling: Settling,
    /// Worst single run's saturated fraction.
    pub worst_saturated_fraction: f64,
    pub runs: Vec<RunRow>,
    #[serde(skip)]
    pub epochs: Vec<EpochRow>,
    /// The pooled distributions, for the histograms.
    #[serde(skip)]
    pub distributions: Option<Distributions>,
}

/// Runs one member of a campaign: drive the loop of `sc` (whose seed is the
/// run's) through `obs`, or say why it could not.
pub trait RunOne: Sync {
    fn run(&self, index: usize, sc: &Scenario, obs: &mut dyn Observer) -> Result<(), String>;
}

/// The in-process loop.
pub struct InProcess;

impl RunOne for InProcess {
    fn run(&self, _: usize, sc: &Scenario, obs: &mut dyn Observer) -> Result<(), String> {
        let mut c = crate::Components::new(sc).map_err(|e| e.to_string())?;
        crate::run(&mut c, sc.n_steps(), obs);
        Ok(())
    }
}

type RunResult = Result<(Accumulator, EpochSeries), String>;

fn one(runner: &dyn RunOne, index: usize, sc: &Scenario) -> RunResult {
    let mut obs = (
        Accumulator::new(&sc.summary, sc.n_steps() as usize + 1),
        EpochSeries::new(sc),
    );
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        runner.run(index, sc, &mut obs)
    }));
    match r {
        Ok(Ok(())) => match obs.1.diverged() {
            Some(why) => Err(why.to_string()),
            None => Ok(obs),
        },
        Ok(Err(e)) => Err(e),
        Err(p) => Err(format!(
            "panicked: {}",
            p.downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| p.downcast_ref::<&str>().copied())
                .unwrap_or("(no message)")
        )),
    }
}

/// The mergeable state of any set of runs of a campaign: the pooled
/// figures ([`Pool`]), the per-epoch sums, and one [`RunRow`] per run. Its
/// size grows with the runs only by their rows. Merging is exact:
/// any split of the runs into states, merged in any order, gives the same
/// [`Campaign`] bit for bit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct CampaignState {
    pool: Pool,
    epochs: BTreeMap<u64, EpochAgg>,
    rows: Vec<RunRow>,
}

impl CampaignState {
    /// Pool run `index` (seed `seed`).
    fn add(&mut self, index: usize, seed: u64, r: RunResult) -> &RunRow {
        let row = match r {
            Ok((mut acc, series)) => {
                // the runs' epochs are mostly the same steps, in order: walk
                // both in step, and insert only the new ones
                let mut new = Vec::new();
                if let Some(first) = series.epochs.first() {
                    let mut have = self.epochs.range_mut(first.step..).peekable();
                    for ep in &series.epochs {
                        while have.next_if(|(k, _)| **k < ep.step).is_some() {}
                        match have.next_if(|(k, _)| **k == ep.step) {
                            Some((_, a)) => a.add(ep),
                            None => new.push(ep),
                        }
                    }
                }
                for ep in new {
                    self.epochs
                        .entry(ep.step)
                        .or_insert_with(|| EpochAgg::new(ep.t_s, ep.in_window))
                        .add(ep);
                }
                // the sums of squares in sample order, before the summary
                // reorders the samples
                let settling = acc.settling();
                self.pool.add_run(&acc, settling);
                RunRow {
                    index,
                    seed,
                    figures: Some(RunFigures::from(&acc.summary())),
                    error: None,
                }
            }
            Err(e) => RunRow {
                index,
                seed,
                figures: None,
                error: Some(e),
            },
        };
        self.rows.push(row);
        self.rows.last().expect("just pushed")
    }

    /// Pool the runs of `o` too.
    pub fn merge(&mut self, o: CampaignState) {
        self.pool.merge(&o.pool);
        for (step, a) in o.epochs {
            match self.epochs.entry(step) {
                std::collections::btree_map::Entry::Vacant(v) => {
                    v.insert(a);
                }
                std::collections::btree_map::Entry::Occupied(mut e) => e.get_mut().merge(&a),
            }
        }
        self.rows.extend(o.rows);
    }

    /// How many of its runs failed.
    pub fn failed_runs(&self) -> usize {
        self.rows.iter().filter(|r| r.error.is_some()).count()
    }

    /// The state holds exactly the runs `range`, once each.
    pub fn holds_exactly(&self, range: std::ops::Range<usize>) -> bool {
        if self.rows.len() != range.len() {
            return false;
        }
        let mut v: Vec<usize> = self.rows.iter().map(|r| r.index).collect();
        v.sort_unstable();
        v.into_iter().eq(range)
    }
}

/// Run `runs` members of the campaign of `sc` (seeds `sc.seed + i`) on
/// `jobs` threads; `done(i, &row)` is called as each run finishes, in
/// completion order.
pub fn campaign(
    sc: &Scenario,
    runs: usize,
    jobs: usize,
    runner: &dyn RunOne,
    done: &(dyn Fn(usize, &RunRow) + Sync),
) -> Campaign {
    finish(sc, runs, run_state(sc, 0..runs, jobs, runner, done))
}

/// Run the members `range` of the campaign of `sc` on `jobs` threads, into
/// their mergeable state. Each thread pools the runs it ran; the threads'
/// states are merged at the end (exactly, so which thread ran which run
/// changes nothing).
pub fn run_state(
    sc: &Scenario,
    range: std::ops::Range<usize>,
    jobs: usize,
    runner: &dyn RunOne,
    done: &(dyn Fn(usize, &RunRow) + Sync),
) -> CampaignState {
    let jobs = jobs.clamp(1, range.len().max(1));
    let next = AtomicUsize::new(range.start);
    let seed_of = |i: usize| sc.seed.wrapping_add(i as u64);
    let states: Vec<CampaignState> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                let (next, end) = (&next, range.end);
                scope.spawn(move || {
                    let mut state = CampaignState::default();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= end {
                            break;
                        }
                        let mut s = sc.clone();
                        s.seed = seed_of(i);
                        let r = one(runner, i, &s);
                        done(i, state.add(i, s.seed, r));
                    }
                    state
                })
            })
            .collect();
        // a panic outside a run (the pooling, `done`) is a bug: it goes on
        // up, rather than leave that thread's runs out unsaid
        workers
            .into_iter()
            .map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    let mut all = CampaignState::default();
    for s in states {
        all.merge(s);
    }
    all
}

/// The campaign's figures from the state of all its runs (`runs`
/// requested).
pub fn finish(sc: &Scenario, runs: usize, mut m: CampaignState) -> Campaign {
    m.rows.sort_by_key(|r| r.index);
    let ok: Vec<&RunFigures> = m.rows.iter().filter_map(|r| r.figures.as_ref()).collect();
    let n_ok = ok.len();
    let n = n_ok as f64;
    let mut epochs = Vec::with_capacity(m.epochs.len());
    let (nees_band_n, mut in_band, mut nees_acc, mut nis_in, mut nis_acc, mut dof_acc, mut n_win) =
        (mean_band_95(6.0, n), 0u64, 0.0, 0u64, 0.0, 0.0, 0u64);
    let mut sq = [0.0f64; 6];
    let mut sig = [0.0f64; 6];
    for a in m.epochs.values() {
        let r = a.runs as f64;
        let nees_mean = a.nees_sum.value() / r;
        let nees_band = mean_band_95(6.0, r);
        let nis_mean = a.nis_sum.value() / r;
        let nis_band = mean_band_95(a.dof_sum as f64 / r, r);
        let err_sq: [f64; 6] = std::array::from_fn(|i| a.err_sq_sum[i].value());
        let var: [f64; 6] = std::array::from_fn(|i| a.var_sum[i].value());
        if a.in_window && a.runs as usize == n_ok {
            n_win += 1;
            nees_acc += nees_mean;
            nis_acc += nis_mean;
            dof_acc += a.dof_sum as f64 / r;
            if (nees_band.0..=nees_band.1).contains(&nees_mean) {
                in_band += 1;
            }
            if (nis_band.0..=nis_band.1).contains(&nis_mean) {
                nis_in += 1;
            }
            for i in 0..6 {
                sq[i] += err_sq[i];
                sig[i] += var[i];
            }
        }
        epochs.push(EpochRow {
            t_s: a.t_s,
            in_window: a.in_window,
            runs: a.runs,
            nees_mean,
            nees_band: [nees_band.0, nees_band.1],
            nis_mean,
            nis_band: [nis_band.0, nis_band.1],
            err_min: a.err_min,
            err_max: a.err_max,
            err_rms: std::array::from_fn(|i| (err_sq[i] / r).sqrt()),
            sigma_rms: std::array::from_fn(|i| (var[i] / r).sqrt()),
        });
    }
    let pooled = (m.pool.runs() > 0).then(|| m.pool.summary(&sc.summary));
    let distributions = pooled.as_ref().map(|_| {
        let (a, r) = m.pool.sketches();
        let deg = |s: &Sketch| -> Vec<(f64, u64)> {
            s.buckets().into_iter().map(|(v, c)| (v / DEG, c)).collect()
        };
        (
            std::array::from_fn(|i| deg(&a[i])),
            std::array::from_fn(|i| deg(&r[i])),
        )
    });
    let consistency = pooled.as_ref().filter(|_| n_win > 0).map(|p| {
        let w = n_win as f64;
        let rms_over_sigma: [f64; 6] = std::array::from_fn(|i| (sq[i] / sig[i]).sqrt());
        let nees_mean = nees_acc / w;
        let in_band_fraction = in_band as f64 / w;
        let nees_band_ok = in_band_fraction >= 0.9;
        let nees_mean_ok = (nees_mean - 6.0).abs() <= 0.6;
        let fig4_ok = (0..3).all(|i| {
            (0.55..=0.80).contains(&p.within_1sigma_fraction[i])
                && p.within_3sigma_fraction[i] >= 0.99
        });
        let ratio_ok = rms_over_sigma[..3].iter().all(|r| (0.8..=1.25).contains(r));
        Consistency {
            runs: n_ok as u64,
            nees_band: [nees_band_n.0, nees_band_n.1],
            nees_epochs: n_win,
            nees_in_band_fraction: in_band_fraction,
            nees_mean,
            nis_in_band_fraction: nis_in as f64 / w,
            nis_mean: nis_acc / w,
            nis_mean_dof: dof_acc / w,
            within_1sigma_fraction: p.within_1sigma_fraction,
            within_3sigma_fraction: p.within_3sigma_fraction,
            rms_over_sigma,
            nees_band_ok,
            nees_mean_ok,
            fig4_ok,
            ratio_ok,
            consistent: nees_band_ok && nees_mean_ok && fig4_ok && ratio_ok,
        }
    });
    let requirements = pooled.as_ref().map(|p| {
        let worst = |f: fn(&RunFigures) -> [f64; 3]| -> [f64; 3] {
            std::array::from_fn(|i| ok.iter().map(|s| f(s)[i]).fold(0.0, max_f64))
        };
        let wp = worst(|s| s.pointing_p997_deg);
        let wr = worst(|s| s.rate_p997_deg_s);
        let worst_run_ok = (0..3).all(|i| {
            wp[i] <= 2.0 * p.pointing_limit_deg[i] && wr[i] <= 2.0 * p.rate_limit_deg_s[i]
        });
        Requirements {
            pooled_ok: p.requirements_met,
            worst_pointing_p997_deg: wp,
            worst_rate_p997_deg_s: wr,
            worst_run_ok,
            met: p.requirements_met && worst_run_ok,
        }
    });
    let mut settled: Vec<f64> = ok.iter().filter_map(|s| s.settling_s).collect();
    settled.sort_by(f64::total_cmp);
    let q = |f: f64| -> Option<f64> {
        (!settled.is_empty()).then(|| {
            settled[((f * settled.len() as f64).ceil() as usize).clamp(1, settled.len()) - 1]
        })
    };
    let settling = Settling {
        settled_runs: settled.len() as u64,
        unsettled_runs: (n_ok - settled.len()) as u64,
        min_s: settled.first().copied(),
        median_s: q(0.5),
        p90_s: q(0.9),
        max_s: settled.last().copied(),
    };
    Campaign {
        scenario: sc.name.clone(),
        runs_requested: runs,
        runs_ok: n_ok,
        runs_failed: runs - n_ok,
        seed: sc.seed,
        worst_saturated_fraction: ok.iter().map(|s| s.saturated_fraction).fold(0.0, max_f64),
        pooled,
        consistency,
        requirements,
        settling,
        runs: m.rows,
        epochs,
        distributions,
        percentiles: PercentileMethod::default(),
    }
}

impl Campaign {
    /// T4 and T5 both hold, and no run failed.
    pub fn passed(&self) -> bool {
        self.runs_failed == 0
            && self.consistency.as_ref().is_some_and(|c| c.consistent)
            && self.requirements.as_ref().is_some_and(|r| r.met)
    }
}

fn mark(ok: bool) -> &'static str {
    if ok { "pass" } else { "FAIL" }
}

impl std::fmt::Display for Campaign {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "campaign `{}`: {} runs (seeds {}–{}), {} ok, {} failed",
            self.scenario,
            self.runs_requested,
            self.seed,
            self.seed + self.runs_requested.saturating_sub(1) as u64,
            self.runs_ok,
            self.runs_failed
        )?;
        for r in self.runs.iter().filter(|r| r.error.is_some()) {
            writeln!(
                f,
                "  run {} (seed {}) failed: {}",
                r.index,
                r.seed,
                r.error.as_deref().unwrap_or("")
            )?;
        }
        if let Some(p) = &self.pooled {
            writeln!(f, "{p}")?;
        }
        if let Some(r) = &self.requirements {
            writeln!(
                f,
                "T5 requirements: pooled {}, worst run pointing p99.7 {:.4}/{:.4}/{:.4} deg, rate p99.7 {:.3e}/{:.3e}/{:.3e} deg/s (≤ 2× limit: {}) → {}",
                mark(r.pooled_ok),
                r.worst_pointing_p997_deg[0],
                r.worst_pointing_p997_deg[1],
                r.worst_pointing_p997_deg[2],
                r.worst_rate_p997_deg_s[0],
                r.worst_rate_p997_deg_s[1],
                r.worst_rate_p997_deg_s[2],
                mark(r.worst_run_ok),
                mark(r.met)
            )?;
        }
        if let Some(c) = &self.consistency {
            writeln!(f, "T4 filter consistency over {} runs:", c.runs)?;
            writeln!(
                f,
                "  run-averaged NEES: mean {:.3} (6 ± 10 %: {}), inside the 95 % band [{:.2}, {:.2}] at {:.1} % of {} epochs (≥ 90 %: {})",
                c.nees_mean,
                mark(c.nees_mean_ok),
                c.nees_band[0],
                c.nees_band[1],
                100.0 * c.nees_in_band_fraction,
                c.nees_epochs,
                mark(c.nees_band_ok)
            )?;
            writeln!(
                f,
                "  run-averaged NIS: mean {:.3} ({:.2} dof), inside its band at {:.1} % of epochs",
                c.nis_mean,
                c.nis_mean_dof,
                100.0 * c.nis_in_band_fraction
            )?;
            writeln!(
                f,
                "  within ±1σ {:.1}/{:.1}/{:.1} %, ±3σ {:.2}/{:.2}/{:.2} % (Fig. 4 check: {})",
                100.0 * c.within_1sigma_fraction[0],
                100.0 * c.within_1sigma_fraction[1],
                100.0 * c.within_1sigma_fraction[2],
                100.0 * c.within_3sigma_fraction[0],
                100.0 * c.within_3sigma_fraction[1],
                100.0 * c.within_3sigma_fraction[2],
                mark(c.fig4_ok)
            )?;
            let r = c.rms_over_sigma;
            writeln!(
                f,
                "  rms(e)/rms(√P): roll {:.3}, pitch {:.3}, yaw {:.3} ([0.8, 1.25]: {}); drifts {:.3}/{:.3}/{:.3}",
                r[0],
                r[1],
                r[2],
                mark(c.ratio_ok),
                r[3],
                r[4],
                r[5]
            )?;
            writeln!(
                f,
                "  → {}",
                if c.consistent {
                    "consistent"
                } else {
                    "INCONSISTENT"
                }
            )?;
        }
        let s = &self.settling;
        let o = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.1}"));
        writeln!(
            f,
            "settling: {} runs settled, {} not; min {} s, median {} s, p90 {} s, max {} s",
            s.settled_runs,
            s.unsettled_runs,
            o(s.min_s),
            o(s.median_s),
            o(s.p90_s),
            o(s.max_s)
        )?;
        writeln!(
            f,
            "saturation: worst run {:.2} %",
            100.0 * self.worst_saturated_fraction
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// method.md §10.2 T4 and §9 give the bands for 10, 20 and 50 runs.
    #[test]
    fn chi2_bands_match_method_md() {
        for (n, lo, hi) in [(10.0, 4.05, 8.33), (20.0, 4.58, 7.61), (50.0, 5.08, 7.00)] {
            let (l, h) = mean_band_95(6.0, n);
            assert!((l - lo).abs() < 0.006, "N = {n}: low {l} vs {lo}");
            assert!((h - hi).abs() < 0.006, "N = {n}: high {h} vs {hi}");
        }
        // NIS, 3 dof, N = 20: [2.02, 4.17]
        let (l, h) = mean_band_95(3.0, 20.0);
        assert!(
            (l - 2.02).abs() < 0.006 && (h - 4.17).abs() < 0.006,
            "{l} {h}"
        );
    }

    /// A small campaign of the baseline scenario (10 runs, its own
    /// duration), with `tune` applied to its filter.
    fn small(tune: impl Fn(&mut Scenario)) -> Consistency {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch/nominal.toml");
        let mut sc = Scenario::load(&path).expect("launch/nominal.toml");
        tune(&mut sc);
        let c = campaign(&sc, 10, 2, &InProcess, &|_, _| {});
        assert_eq!(c.runs_ok, 10, "{c}");
        c.consistency.expect("T4 figures")
    }

    /// T4 judges each side of the χ² band (method.md §10.2, N = 10:
    /// [4.05, 8.33]). A filter that assumes its sensors twice as noisy as
    /// they are and its gyro ten times worse (R × 4, Q × 100) has a NEES
    /// below the band; one that assumes them twice as good and its gyro ten
    /// times better (R / 4, Q / 100) has it above. Either is inconsistent;
    /// the tuned filter is in the band at ≥ 90 % of the epochs.
    #[test]
    fn t4_judges_both_sides_of_the_band() {
        let tuned = small(|_| {});
        assert!(tuned.nees_band_ok && tuned.nees_mean_ok, "tuned: {tuned:?}");
        assert!(tuned.nees_in_band_fraction >= 0.9, "tuned: {tuned:?}");
        let noise = |sc: &mut Scenario, r: f64| {
            let p = sc.params();
            sc.estimator.horizon_noise_deg = Some(r * p.horizon.noise_deg);
            sc.estimator.sun_noise_deg = Some(r * p.sun.noise_deg);
        };
        let under = small(|sc| {
            sc.estimator.q_scale = 100.0;
            noise(sc, 2.0);
        });
        assert!(under.nees_mean < 4.05, "R × 4, Q × 100: {under:?}");
        assert!(
            under.nees_in_band_fraction < 0.5,
            "R × 4, Q × 100: {under:?}"
        );
        assert!(!under.nees_band_ok && !under.consistent, "{under:?}");
        let over = small(|sc| {
            sc.estimator.q_scale = 0.01;
            noise(sc, 0.5);
        });
        assert!(over.nees_mean > 8.33, "R / 4, Q / 100: {over:?}");
        assert!(over.nees_in_band_fraction < 0.5, "R / 4, Q / 100: {over:?}");
        assert!(!over.nees_band_ok && !over.consistent, "{over:?}");
    }

    /// Exact χ² quantiles (tables): k = 120 → 91.573, 152.211; k = 30 → 16.791, 46.979.
    #[test]
    fn chi2_quantiles_against_tables() {
        for (k, lo, hi) in [(120.0, 91.573, 152.211), (30.0, 16.791, 46.979)] {
            let (l, h) = chi2_band_95(k);
            assert!(((l - lo) / lo).abs() < 1e-3, "k {k}: {l} vs {lo}");
            assert!(((h - hi) / hi).abs() < 1e-3, "k {k}: {h} vs {hi}");
        }
    }
}
