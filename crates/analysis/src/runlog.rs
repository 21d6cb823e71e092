//! The outputs of a run, the same for `atitude sim` and `atitude run`: the
//! summary (printed, `summary.txt`, `summary.json`) and `trajectory.csv`.
//! A multi-process run produces them by replaying the recorder's log
//! through the same observers the in-process loop feeds.

use std::fs;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, bail};
use atitude_model::types as m;
use atitude_msgs::{FLAG_EMPTY, Message, Role, TopicId};
use atitude_runtime::convert::Wire;
use atitude_runtime::log::Record;
use atitude_scenario::Scenario;
use atitude_sim::Accumulator;
use atitude_sim::harness::{Observer, StepRecord};
use atitude_sim::summary::Summary;
use atitude_sim::trajectory::Trajectory;

use crate::latency::LatencyReport;

/// One line that says what ran.
pub fn header(sc: &Scenario) -> String {
    let swapped = sc
        .roles
        .get(Role::Controller.name())
        .and_then(|r| r.exec.as_ref())
        .map(|e| e.display().to_string());
    let mode = if let Some(exe) = swapped {
        format!("controller `{exe}`")
    } else if sc.open_loop.is_some() {
        "open loop (torque profile)".to_string()
    } else {
        format!(
            "law {:?}, Δt {} s",
            sc.controller.law, sc.controller.period_s
        )
    };
    format!(
        "{}: seed {}, {} s simulated, {mode}",
        sc.name, sc.seed, sc.duration_s
    )
}

/// Feed a run to the summary and, with `dir`, to `dir/trajectory.csv`;
/// write `dir/summary.txt` and `dir/summary.json`.
pub fn outputs(
    sc: &Scenario,
    dir: Option<&Path>,
    drive: impl FnOnce(&mut dyn Observer) -> anyhow::Result<()>,
) -> anyhow::Result<Summary> {
    let mut acc = Accumulator::new(&sc.summary, sc.n_steps() as usize + 1);
    match dir {
        Some(dir) => {
            fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            let path = dir.join("trajectory.csv");
            let f =
                fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
            let traj = Trajectory::new(BufWriter::with_capacity(1 << 20, f))?;
            let mut obs = (acc, traj);
            drive(&mut obs)?;
            let (a, traj) = obs;
            acc = a;
            traj.finish()
                .with_context(|| format!("writing {}", path.display()))?;
        }
        None => drive(&mut acc)?,
    }
    let summary = acc.summary();
    if let Some(dir) = dir {
        write_summary(dir, sc, &summary, None, &[])?;
    }
    Ok(summary)
}

/// Write `summary.txt` and `summary.json` (with the latency report, when
/// there is one, under `latency`).
pub fn write_summary(
    dir: &Path,
    sc: &Scenario,
    s: &Summary,
    latency: Option<&LatencyReport>,
    restarts: &[Restart],
) -> anyhow::Result<()> {
    let txt = dir.join("summary.txt");
    let mut text = format!("{}\n{s}\n", header(sc));
    for r in restarts {
        text += &format!("{r}\n");
    }
    if let Some(l) = latency {
        text += &format!("{l}");
    }
    fs::write(&txt, text).with_context(|| format!("writing {}", txt.display()))?;
    let mut v = serde_json::to_value(s)?;
    if let Some(obj) = v.as_object_mut() {
        obj.insert("restarts".into(), serde_json::to_value(restarts)?);
        if let Some(l) = latency {
            obj.insert("latency".into(), serde_json::to_value(l)?);
        }
    }
    let path = dir.join("summary.json");
    fs::write(&path, serde_json::to_string_pretty(&v)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

/// A role the launcher started again during the run (`summary.json`
/// `restarts`, one line each in `summary.txt`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Restart {
    pub role: String,
    /// How its process had ended.
    pub ended: String,
    /// The step the recorder had logged when it died.
    pub logged_step: u64,
    /// Lockstep: wall time from its death until the loop went past the step
    /// where it had stalled without it, the rebuilding of its state from
    /// the log included. `None` in realtime, where the loop does not wait
    /// for it, and if the run ended first.
    pub recovery_s: Option<f64>,
}

impl std::fmt::Display for Restart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "restart: `{}` ({}) at logged step {}",
            self.role, self.ended, self.logged_step
        )?;
        match self.recovery_s {
            Some(s) => write!(
                f,
                ", rebuilt from the log and rejoined: recovery {:.3} s wall",
                s
            ),
            None => Ok(()),
        }
    }
}

/// Write a summary as JSON.
pub fn write_json(path: &Path, s: &Summary) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(s)?;
    fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

/// Two borrowed observers fed the same steps.
pub struct Tee<'a, 'b>(pub &'a mut dyn Observer, pub &'b mut dyn Observer);

impl Observer for Tee<'_, '_> {
    fn on_step(&mut self, rec: &StepRecord<'_>) {
        self.0.on_step(rec);
        self.1.on_step(rec);
    }
}

/// The message of a record (of the type the caller's slot wants).
fn msg<T: Message>(r: &Record) -> anyhow::Result<T> {
    r.get::<T>()
        .with_context(|| format!("a `{}` record of the wrong size", r.topic))
}

/// Replay a log's records through `obs`, step by step from 0 to `n_steps`,
/// exactly as the in-process loop would have produced them. A step with a
/// message missing is an error, unless `lenient` (realtime, where a role
/// may have been down and restarted): then a step without its truth, gyro
/// or estimate is left out, a missing horizon or Sun message counts as no
/// observation, the messages of steps beyond `n_steps` are left out too
/// (a cut log's streams run ahead of its last truth by what was in
/// flight), and the number of steps left out is returned.
pub fn replay(
    records: &[Record],
    n_steps: u64,
    lenient: bool,
    obs: &mut dyn Observer,
) -> anyhow::Result<u64> {
    let n = n_steps as usize + 1;
    let mut truth = vec![None; n];
    let mut gyro = vec![None; n];
    let mut gyro_truth = vec![None; n];
    let mut horizon = vec![None; n];
    let mut sun = vec![None; n];
    let mut est = vec![None; n];
    let mut cmd: Vec<Option<m::TorqueCmd>> = vec![None; n];
    fn put<T>(v: &mut [Option<T>], k: u64, x: T) -> anyhow::Result<()> {
        match v.get_mut(k as usize) {
            Some(slot) => {
                *slot = Some(x);
                Ok(())
            }
            None => bail!(
                "log has step {k}, beyond the run's last step {}",
                v.len() - 1
            ),
        }
    }
    for r in records {
        let h = r.header();
        let k = h.step;
        if lenient && k > n_steps {
            continue;
        }
        let empty = h.flags & FLAG_EMPTY != 0;
        match r.topic {
            TopicId::Truth => put(&mut truth, k, m::Truth::from_msg(&msg(r)?))?,
            TopicId::Gyro => put(&mut gyro, k, m::GyroSample::from_msg(&msg(r)?))?,
            TopicId::GyroTruth => put(&mut gyro_truth, k, m::GyroTruth::from_msg(&msg(r)?))?,
            TopicId::Horizon => {
                let x = msg(r)?;
                put(
                    &mut horizon,
                    k,
                    (!empty).then(|| m::HorizonSample::from_msg(&x)),
                )?
            }
            TopicId::Sun => {
                let x = msg(r)?;
                put(&mut sun, k, (!empty).then(|| m::SunSample::from_msg(&x)))?
            }
            TopicId::Estimate => put(&mut est, k, m::Estimate::from_msg(&msg(r)?))?,
            TopicId::Command if !empty => put(&mut cmd, k, m::TorqueCmd::from_msg(&msg(r)?))?,
            TopicId::Command | TopicId::Ready | TopicId::Progress | TopicId::Consumed => {}
        }
    }
    let mut left_out = 0;
    for k in 0..n {
        let missing = |what: TopicId| {
            anyhow::anyhow!("log incomplete: no `{}` message for step {k}", what.short())
        };
        let (Some(t), Some(g), Some(gt), Some(e)) = (&truth[k], &gyro[k], &gyro_truth[k], &est[k])
        else {
            if lenient {
                left_out += 1;
                continue;
            }
            let what = [
                (TopicId::Truth, truth[k].is_none()),
                (TopicId::Gyro, gyro[k].is_none()),
                (TopicId::GyroTruth, gyro_truth[k].is_none()),
                (TopicId::Estimate, est[k].is_none()),
            ]
            .into_iter()
            .find_map(|(w, absent)| absent.then_some(w))
            .unwrap_or(TopicId::Estimate);
            return Err(missing(what));
        };
        let (h, s) = match (&horizon[k], &sun[k]) {
            (Some(h), Some(s)) => (h.as_ref(), s.as_ref()),
            _ if lenient => (
                horizon[k].as_ref().and_then(Option::as_ref),
                sun[k].as_ref().and_then(Option::as_ref),
            ),
            (None, _) => return Err(missing(TopicId::Horizon)),
            (_, None) => return Err(missing(TopicId::Sun)),
        };
        obs.on_step(&StepRecord {
            truth: t,
            gyro: g,
            gyro_truth: gt,
            horizon: h,
            sun: s,
            estimate: e,
            command: cmd[k].as_ref(),
        });
    }
    Ok(left_out)
}
