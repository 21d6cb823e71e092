//! Fault injection, from the scenario's `[[faults]]` list: each fault acts
//! inside the sensor model it concerns, so it is the same in process and
//! over shared memory. Noise streams are drawn as without the fault (a
//! dropped sample still draws its noise), so a fault changes nothing but
//! what it is meant to change.

use serde::{Deserialize, Serialize};

use crate::params::ParamError;

/// A sensor that a fault can affect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sensor {
    Gyro,
    Horizon,
    Sun,
}

/// A body axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// One injected fault. Times are simulated seconds; windows are
/// `[start_s, end_s)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Fault {
    /// The horizon or Sun sensor gives no observation in the window (the
    /// process publishes step markers only).
    Dropout {
        sensor: Sensor,
        start_s: f64,
        end_s: f64,
    },
    /// `magnitude_deg` added to every angle of the horizon or Sun sample at
    /// `start_s`, `start_s + every_s`, … before `end_s`.
    Outliers {
        sensor: Sensor,
        start_s: f64,
        end_s: f64,
        every_s: f64,
        magnitude_deg: f64,
    },
    /// The first sample of `sensor` at or after `at_s` carries NaN.
    Nan { sensor: Sensor, at_s: f64 },
    /// A gyro bias step of `bias_deg_h` on `axis` from `start_s` on.
    GyroBias {
        axis: Axis,
        bias_deg_h: f64,
        start_s: f64,
    },
    /// Gyro `axis` stuck at its last output in the window.
    GyroFreeze {
        axis: Axis,
        start_s: f64,
        end_s: f64,
    },
    /// `atitude run` only: the launcher sends SIGKILL to `role` once the
    /// recorder has logged `at_s` (it looks every 50 ms of wall time).
    Kill { role: String, at_s: f64 },
    /// `atitude run` only: the launcher sends SIGSTOP to `role` once the
    /// recorder has logged `at_s`: the process stays alive but stops
    /// answering (a hung component).
    Hang { role: String, at_s: f64 },
    /// `atitude run` only: the messages of `topic` whose simulated time is
    /// in the window are published `delay_ms` of wall time late (by the
    /// shipped components' output port; order is kept).
    Delay {
        topic: String,
        delay_ms: f64,
        start_s: f64,
        end_s: f64,
    },
}

/// A delay of wall time on one topic, for a window of simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicDelay {
    pub delay_ns: u64,
    pub start_ns: u64,
    pub end_ns: u64,
}

/// The delay faults of `list` on `topic` (its short name, e.g. "gyro").
pub fn topic_delays(list: &[Fault], topic: &str) -> Vec<TopicDelay> {
    list.iter()
        .filter_map(|f| match f {
            Fault::Delay {
                topic: t,
                delay_ms,
                start_s,
                end_s,
            } if t == topic => Some(TopicDelay {
                delay_ns: crate::Nanos::from_ms(*delay_ms).get(),
                start_ns: crate::s_to_ns(*start_s),
                end_ns: crate::s_to_ns(*end_s),
            }),
            _ => None,
        })
        .collect()
}

fn bad(i: usize, key: &str, v: f64, reason: &str) -> ParamError {
    ParamError {
        key: format!("faults[{i}].{key}"),
        value: format!("{v}"),
        reason: reason.into(),
    }
}

impl Fault {
    /// The sensor it acts on (none for a kill).
    pub fn sensor(&self) -> Option<Sensor> {
        match self {
            Fault::Dropout { sensor, .. }
            | Fault::Outliers { sensor, .. }
            | Fault::Nan { sensor, .. } => Some(*sensor),
            Fault::GyroBias { .. } | Fault::GyroFreeze { .. } => Some(Sensor::Gyro),
            Fault::Kill { .. } | Fault::Hang { .. } | Fault::Delay { .. } => None,
        }
    }

    /// Check fault `i` of the list.
    pub fn validate(&self, i: usize) -> Result<(), ParamError> {
        let time = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(bad(i, key, v, "must be a finite time ≥ 0 s"))
            }
        };
        let window = |s: f64, e: f64| {
            time("start_s", s)?;
            time("end_s", e)?;
            if e > s {
                Ok(())
            } else {
                Err(bad(i, "end_s", e, "must be after start_s"))
            }
        };
        match self {
            Fault::Dropout {
                sensor,
                start_s,
                end_s,
            } => {
                if *sensor == Sensor::Gyro {
                    return Err(bad(
                        i,
                        "sensor",
                        f64::NAN,
                        "a dropout applies to horizon or sun (a gyro sample is needed every step; use gyro_freeze)",
                    ));
                }
                window(*start_s, *end_s)
            }
            Fault::Outliers {
                sensor,
                start_s,
                end_s,
                every_s,
                magnitude_deg,
            } => {
                if *sensor == Sensor::Gyro {
                    return Err(bad(
                        i,
                        "sensor",
                        f64::NAN,
                        "outliers apply to horizon or sun",
                    ));
                }
                window(*start_s, *end_s)?;
                if !(every_s.is_finite() && *every_s > 0.0) {
                    return Err(bad(i, "every_s", *every_s, "must be > 0 s"));
                }
                if !(magnitude_deg.is_finite() && magnitude_deg.abs() <= 90.0) {
                    return Err(bad(
                        i,
                        "magnitude_deg",
                        *magnitude_deg,
                        "must be within ±90 deg",
                    ));
                }
                Ok(())
            }
            Fault::Nan { at_s, .. } => time("at_s", *at_s),
            Fault::GyroBias {
                bias_deg_h,
                start_s,
                ..
            } => {
                time("start_s", *start_s)?;
                if bias_deg_h.is_finite() && bias_deg_h.abs() <= 3600.0 {
                    Ok(())
                } else {
                    Err(bad(
                        i,
                        "bias_deg_h",
                        *bias_deg_h,
                        "must be within ±3600 deg/h",
                    ))
                }
            }
            Fault::GyroFreeze { start_s, end_s, .. } => window(*start_s, *end_s),
            Fault::Kill { at_s, .. } | Fault::Hang { at_s, .. } => time("at_s", *at_s),
            // the topic is checked against the loop's graph by the scenario
            Fault::Delay {
                delay_ms,
                start_s,
                end_s,
                ..
            } => {
                window(*start_s, *end_s)?;
                if delay_ms.is_finite() && *delay_ms > 0.0 && *delay_ms <= 10_000.0 {
                    Ok(())
                } else {
                    Err(bad(i, "delay_ms", *delay_ms, "must be in (0, 10000] ms"))
                }
            }
        }
    }
}

/// The faults of one sensor, with what they need to remember.
#[derive(Debug, Clone, Default)]
pub struct Injector {
    faults: Vec<(Fault, bool)>,
    frozen: [Option<f64>; 3],
    /// Samples a fault changed so far.
    pub injected: u64,
}

impl Injector {
    /// The faults of `list` that act on `sensor`.
    pub fn new(list: &[Fault], sensor: Sensor) -> Self {
        Self {
            faults: list
                .iter()
                .filter(|f| f.sensor() == Some(sensor))
                .map(|f| (f.clone(), false))
                .collect(),
            ..Self::default()
        }
    }

    /// No fault for this sensor.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Apply the faults to a horizon or Sun sample at `t_ns` whose angles are
    /// `angles` (rad); `false` if the sample is dropped.
    pub fn observation(&mut self, t_ns: u64, angles: &mut [f64]) -> bool {
        let mut keep = true;
        for (f, fired) in &mut self.faults {
            match f {
                Fault::Dropout { start_s, end_s, .. } => {
                    if (crate::s_to_ns(*start_s)..crate::s_to_ns(*end_s)).contains(&t_ns) {
                        keep = false;
                    }
                }
                Fault::Outliers {
                    start_s,
                    end_s,
                    every_s,
                    magnitude_deg,
                    ..
                } => {
                    let (s, e) = (crate::s_to_ns(*start_s), crate::s_to_ns(*end_s));
                    if (s..e).contains(&t_ns)
                        && (t_ns - s).is_multiple_of(crate::s_to_ns(*every_s).max(1))
                    {
                        for a in angles.iter_mut() {
                            *a += magnitude_deg.to_radians();
                        }
                        self.injected += 1;
                    }
                }
                Fault::Nan { at_s, .. } => {
                    if !*fired && t_ns >= crate::s_to_ns(*at_s) {
                        *fired = true;
                        angles[0] = f64::NAN;
                        self.injected += 1;
                    }
                }
                Fault::GyroBias { .. }
                | Fault::GyroFreeze { .. }
                | Fault::Kill { .. }
                | Fault::Hang { .. }
                | Fault::Delay { .. } => {}
            }
        }
        keep
    }

    /// The injected gyro bias at `t_ns` (rad/s, in B): part of the gyro's
    /// true drift from then on.
    pub fn gyro_bias(&self, t_ns: u64) -> [f64; 3] {
        let mut b = [0.0; 3];
        for (f, _) in &self.faults {
            if let Fault::GyroBias {
                axis,
                bias_deg_h,
                start_s,
            } = f
                && t_ns >= crate::s_to_ns(*start_s)
            {
                b[axis.index()] += *bias_deg_h * crate::DEG_PER_H;
            }
        }
        b
    }

    /// Apply the freeze and NaN faults to a gyro output at `t_ns` (rad/s, in B).
    pub fn gyro(&mut self, t_ns: u64, rate: &mut [f64; 3]) {
        for (f, fired) in &mut self.faults {
            match f {
                Fault::GyroFreeze {
                    axis,
                    start_s,
                    end_s,
                } => {
                    let i = axis.index();
                    if (crate::s_to_ns(*start_s)..crate::s_to_ns(*end_s)).contains(&t_ns) {
                        let held = *self.frozen[i].get_or_insert(rate[i]);
                        rate[i] = held;
                        self.injected += 1;
                    } else if t_ns < crate::s_to_ns(*start_s) {
                        // remember the last output before the window
                        self.frozen[i] = None;
                        *fired = false;
                    }
                }
                Fault::Nan { at_s, .. } => {
                    if !*fired && t_ns >= crate::s_to_ns(*at_s) {
                        *fired = true;
                        rate[0] = f64::NAN;
                        self.injected += 1;
                    }
                }
                Fault::Dropout { .. }
                | Fault::Outliers { .. }
                | Fault::GyroBias { .. }
                | Fault::Kill { .. }
                | Fault::Hang { .. }
                | Fault::Delay { .. } => {}
            }
        }
    }
}
