//! Sensor models: gyro block, horizon sensor, Sun sensor (yaw). Each owns
//! its seeded stream and its sample period; `sample` is called with every
//! truth sample and returns `None` between the sensor's instants.

use rand_distr::{Distribution, Normal, StandardNormal};

use crate::faults::{Injector, Sensor};
use crate::params::Params;
use crate::rng::Stream;
use crate::schedule::Instants;
use crate::types::{GyroSample, GyroTruth, HorizonSample, SunSample, Truth};
use crate::{DEG, DEG_PER_H, ns_to_s};

/// Draw three standard normals.
#[inline]
fn n3(rng: &mut Stream) -> [f64; 3] {
    [
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    ]
}

/// Period in ns of a rate in Hz.
pub fn period_ns(rate_hz: f64) -> u64 {
    crate::Nanos::period_of_hz(rate_hz).get()
}

/// Gyro: `w̄ = ω + b + n`, `n` white with density σv (std σv/√δt per
/// sample), `b` a random walk of density σu, `b₀ ~ N(0, σ_b0²)`.
#[derive(Debug, Clone)]
pub struct GyroModel {
    rng: Stream,
    drift: [f64; 3],
    sigma_n: f64,
    sigma_rw: f64,
    faults: Injector,
}

impl GyroModel {
    /// A gyro sampled at every base step.
    pub fn new(p: &Params, mut rng: Stream) -> Self {
        let dt = ns_to_s(p.base_step_ns());
        let s0 = p.gyro.initial_drift_sigma_deg_h * DEG_PER_H;
        let z = n3(&mut rng);
        let drift = match p.gyro.initial_drift_deg_h {
            Some(d) => d.map(|x| x * DEG_PER_H),
            None => z.map(|x| x * s0),
        };
        Self {
            rng,
            drift,
            sigma_n: p.gyro.arw_rad_sqrt_s / dt.sqrt(),
            sigma_rw: p.gyro.drift_rw_rad_s15 * dt.sqrt(),
            faults: Injector::new(&p.faults, Sensor::Gyro),
        }
    }

    /// The sample at this truth instant, and the drift it carried. Advances
    /// the drift random walk to the next step.
    pub fn sample(&mut self, truth: &Truth) -> (GyroSample, GyroTruth) {
        let n = n3(&mut self.rng);
        let w = n3(&mut self.rng);
        let mut rate = [0.0; 3];
        for i in 0..3 {
            rate[i] = truth.omega_bi_b_rps[i] + self.drift[i] + self.sigma_n * n[i];
        }
        let mut drift = self.drift;
        for i in 0..3 {
            self.drift[i] += self.sigma_rw * w[i];
        }
        if !self.faults.is_empty() {
            let b = self.faults.gyro_bias(truth.t_ns);
            for i in 0..3 {
                rate[i] += b[i];
                drift[i] += b[i];
            }
            self.faults.gyro(truth.t_ns, &mut rate);
        }
        (
            GyroSample {
                k: truth.k,
                t_ns: truth.t_ns,
                rate_b_rps: rate,
            },
            GyroTruth {
                k: truth.k,
                t_ns: truth.t_ns,
                drift_b_rps: drift,
            },
        )
    }
}

/// Horizon sensor: roll and pitch of B relative to O, with white noise and
/// an optional constant bias.
#[derive(Debug, Clone)]
pub struct HorizonModel {
    rng: Stream,
    instants: Instants,
    noise: Normal<f64>,
    bias: [f64; 2],
    faults: Injector,
}

impl HorizonModel {
    pub fn new(p: &Params, rng: Stream) -> Self {
        Self {
            rng,
            instants: Instants::new(period_ns(p.horizon.rate_hz)),
            noise: Normal::new(0.0, p.horizon.noise_deg * DEG).expect("validated σ"),
            bias: p.horizon.bias_deg.map(|b| b * DEG),
            faults: Injector::new(&p.faults, Sensor::Horizon),
        }
    }

    /// A sample at the sensor's instants (t multiple of its period).
    pub fn sample(&mut self, truth: &Truth) -> Option<HorizonSample> {
        if !self.instants.is_instant(truth.t_ns) {
            return None;
        }
        let nr = self.noise.sample(&mut self.rng);
        let np = self.noise.sample(&mut self.rng);
        let mut a = [
            truth.angles_bo_rad[0] + self.bias[0] + nr,
            truth.angles_bo_rad[1] + self.bias[1] + np,
        ];
        if !self.faults.is_empty() && !self.faults.observation(truth.t_ns, &mut a) {
            return None;
        }
        Some(HorizonSample {
            k: truth.k,
            t_ns: truth.t_ns,
            roll_rad: a[0],
            pitch_rad: a[1],
            valid: true,
        })
    }
}

/// Sun sensor reduced to a yaw observation; invalid in eclipse.
#[derive(Debug, Clone)]
pub struct SunModel {
    rng: Stream,
    instants: Instants,
    noise: Normal<f64>,
    faults: Injector,
}

impl SunModel {
    pub fn new(p: &Params, rng: Stream) -> Self {
        Self {
            rng,
            instants: Instants::new(period_ns(p.sun.rate_hz)),
            noise: Normal::new(0.0, p.sun.noise_deg * DEG).expect("validated σ"),
            faults: Injector::new(&p.faults, Sensor::Sun),
        }
    }

    /// A sample at the sensor's instants.
    pub fn sample(&mut self, truth: &Truth) -> Option<SunSample> {
        if !self.instants.is_instant(truth.t_ns) {
            return None;
        }
        let ny = self.noise.sample(&mut self.rng);
        let valid = !truth.in_eclipse;
        let mut yaw = [if valid {
            truth.angles_bo_rad[2] + ny
        } else {
            0.0
        }];
        if !self.faults.is_empty() && !self.faults.observation(truth.t_ns, &mut yaw) {
            return None;
        }
        Some(SunSample {
            k: truth.k,
            t_ns: truth.t_ns,
            yaw_rad: yaw[0],
            sun_b: if valid { truth.sun_b } else { [0.0; 3] },
            valid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn gyro_noise_has_the_stated_density() {
        let p = Params::default();
        let mut g = GyroModel::new(&p, stream(7, "gyro"));
        let t = Truth::default();
        let first = g.sample(&t).0.rate_b_rps;
        let n = 200_000;
        let mut s2 = 0.0;
        let mut prev = first;
        let mut cnt = 0.0;
        for _ in 0..n {
            let r = g.sample(&t).0.rate_b_rps;
            // differences remove the (slowly varying) drift
            let d = r[0] - prev[0];
            s2 += d * d;
            cnt += 1.0;
            prev = r;
        }
        let sigma = (s2 / cnt / 2.0).sqrt();
        let expect = 1e-6 / 0.1f64.sqrt();
        assert!(
            (sigma / expect - 1.0).abs() < 0.01,
            "σ {sigma:e} vs {expect:e}"
        );
    }

    #[test]
    fn streams_are_independent_of_other_components() {
        let p = Params::default();
        let a = GyroModel::new(&p, stream(7, "gyro")).sample(&Truth::default());
        let b = GyroModel::new(&p, stream(7, "gyro")).sample(&Truth::default());
        let c = GyroModel::new(&p, stream(8, "gyro")).sample(&Truth::default());
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
