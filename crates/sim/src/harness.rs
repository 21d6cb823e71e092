//! The in-process closed loop: the same components the processes run,
//! wired by function calls.
//!
//! Order within base step `k` (time `t_k`), identical in every wiring:
//! 1. the plant's truth at `t_k`;
//! 2. gyro sample (every step), horizon and Sun samples (at their instants);
//! 3. estimator: propagate from `t_{k−1}`, update with the samples of `t_k`;
//! 4. controller, at control instants: a new command, held until the next;
//! 5. the plant advances to `t_{k+1}` with the held command.

use std::path::Path;

use atitude_model::control::ControllerModel;
use atitude_model::estimator::EstimatorModel;
use atitude_model::params::Params;
use atitude_model::plant::PlantModel;
use atitude_model::rng::stream;
use atitude_model::sensors::{GyroModel, HorizonModel, SunModel};
use atitude_model::types::{
    Estimate, GyroSample, GyroTruth, HorizonSample, SunSample, TorqueCmd, Truth,
};

use crate::profile::{ProfileError, TorqueProfile};
use atitude_scenario::Scenario;

/// Everything that happened at one base step.
#[derive(Debug, Clone, Copy)]
pub struct StepRecord<'a> {
    pub truth: &'a Truth,
    pub gyro: &'a GyroSample,
    pub gyro_truth: &'a GyroTruth,
    pub horizon: Option<&'a HorizonSample>,
    pub sun: Option<&'a SunSample>,
    pub estimate: &'a Estimate,
    /// A new command issued at this step (control instants only).
    pub command: Option<&'a TorqueCmd>,
}

/// Something that watches the loop (statistics, trajectory file).
pub trait Observer {
    fn on_step(&mut self, rec: &StepRecord<'_>);
}

impl<A: Observer, B: Observer> Observer for (A, B) {
    fn on_step(&mut self, rec: &StepRecord<'_>) {
        self.0.on_step(rec);
        self.1.on_step(rec);
    }
}

impl Observer for () {
    fn on_step(&mut self, _: &StepRecord<'_>) {}
}

/// Who computes the torque.
#[derive(Debug, Clone)]
pub enum Actuation {
    /// The kinematic controller (closed loop).
    Controller(Box<ControllerModel>),
    /// A torque profile (open loop).
    Profile(TorqueProfile),
}

/// The components of one run, built from a scenario. Each role's RNG
/// stream is derived from the seed and the role's name.
#[derive(Debug, Clone)]
pub struct Components {
    pub plant: PlantModel,
    pub gyro: GyroModel,
    pub horizon: HorizonModel,
    pub sun: SunModel,
    pub estimator: EstimatorModel,
    pub actuation: Actuation,
}

/// The plant with its stream (the initial conditions are drawn from it).
pub fn plant(p: &Params, seed: u64) -> PlantModel {
    PlantModel::new(p, &mut stream(seed, "plant"))
}

/// The gyro with its stream.
pub fn gyro(p: &Params, seed: u64) -> GyroModel {
    GyroModel::new(p, stream(seed, "gyro"))
}

/// The horizon sensor with its stream.
pub fn horizon(p: &Params, seed: u64) -> HorizonModel {
    HorizonModel::new(p, stream(seed, "horizon"))
}

/// The Sun sensor with its stream.
pub fn sun(p: &Params, seed: u64) -> SunModel {
    SunModel::new(p, stream(seed, "sun"))
}

impl Components {
    /// Build every component of `sc`.
    pub fn new(sc: &Scenario) -> Result<Self, ProfileError> {
        let p = sc.params();
        let actuation = match &sc.open_loop {
            Some(ol) => {
                Actuation::Profile(TorqueProfile::load(&sc.base_dir.join(&ol.torque_profile))?)
            }
            None => Actuation::Controller(Box::new(ControllerModel::new(&p))),
        };
        Ok(Self {
            plant: plant(&p, sc.seed),
            gyro: gyro(&p, sc.seed),
            horizon: horizon(&p, sc.seed),
            sun: sun(&p, sc.seed),
            estimator: EstimatorModel::new(&p),
            actuation,
        })
    }
}

/// Run `n_steps` base steps (the last truth sample is at `n_steps·δt`).
pub fn run(c: &mut Components, n_steps: u64, obs: &mut (impl Observer + ?Sized)) {
    let mut held = [0.0; 3];
    let mut k = 0;
    loop {
        let truth = c.plant.truth();
        let (g, gt) = c.gyro.sample(&truth);
        let h = c.horizon.sample(&truth);
        let s = c.sun.sample(&truth);
        let est = c.estimator.step(&g, h.as_ref(), s.as_ref());
        let cmd = match &mut c.actuation {
            Actuation::Controller(ctl) => ctl.on_estimate(&est),
            Actuation::Profile(p) => Some(TorqueCmd {
                k: truth.k,
                t_ns: truth.t_ns,
                torque_b_nm: p.at(atitude_model::ns_to_s(truth.t_ns)),
                ..TorqueCmd::default()
            }),
        };
        if let Some(cmd) = &cmd {
            held = cmd.torque_b_nm;
        }
        obs.on_step(&StepRecord {
            truth: &truth,
            gyro: &g,
            gyro_truth: &gt,
            horizon: h.as_ref(),
            sun: s.as_ref(),
            estimate: &est,
            command: cmd.as_ref(),
        });
        if k == n_steps {
            break;
        }
        c.plant.step(&held);
        k += 1;
    }
}

/// Load, build and run a scenario file with an observer.
pub fn run_file(
    path: &Path,
    obs: &mut impl Observer,
) -> Result<Scenario, Box<dyn std::error::Error>> {
    let sc = Scenario::load(path)?;
    let mut c = Components::new(&sc)?;
    run(&mut c, sc.n_steps(), obs);
    Ok(sc)
}
