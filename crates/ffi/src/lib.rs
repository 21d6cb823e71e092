//! atitude-ffi: the role toolkit for components written in C and C++.
//!
//! A C program gives an entry point its `argc`/`argv`, an optional `init`
//! callback, a step function and a user pointer; the library does the rest
//! of what docs/runtime.md asks of a role, through the same code as the
//! Rust roles ([`atitude_runtime::role`]): the arguments, the domain and the
//! ports, `ready`, the order and sequence checks, header stamping, the
//! EMPTY/LAST markers, events, SIGTERM, the exit codes, the realtime policy
//! and the restart in lockstep from the flight log (the replayed inputs go
//! through the C step function like live ones).
//!
//! What C sees is `include/atitude.h`: the messages, generated from
//! `atitude_msgs` ([`atitude_msgs::c::c_messages`]), and this API
//! ([`API`]); a test fails when the file is out of date
//! (`ATITUDE_BLESS=1 cargo test --release -p atitude-ffi` writes it). The
//! reference is docs/c-api.md.
//!
//! Entry points:
//! - [`atitude_estimator_main`]: the join of the estimator (gyro, horizon
//!   and Sun messages of one step in, an estimate out);
//! - [`atitude_controller_main`]: an estimate in, a command at control
//!   instants out;
//! - [`atitude_horizon_main`], [`atitude_sun_main`]: the truth in, a sample
//!   or an empty step marker out;
//! - [`atitude_gyro_main`]: the truth in, the measured rate and the true
//!   drift out;
//! - [`atitude_monitor_main`]: a role of the scenario's own, one stream in,
//!   no stream out (the library says how far it has read);
//! - [`atitude_plant_main`]: the clock, the plant's step in C: the barrier,
//!   then lockstep or realtime, commands in, the truth out.

#![allow(non_camel_case_types)]

use std::ffi::{CStr, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use atitude_model::estimator::{
    FilterSettings, MAX_ANGLE_RAD, MAX_COAST_STEPS, MAX_RATE_RPS, REACQUIRE_AFTER,
};
use atitude_model::plant::{PlantModel, PlantSettings};
use atitude_model::rng::stream;
use atitude_msgs::graph::RoleSpec;
use atitude_msgs::{Command, Estimate, Gyro, GyroTruth, Horizon, Role, Sun, Truth};
use atitude_runtime::cycle::RunError;
use atitude_runtime::exit;
use atitude_runtime::port::Output;
use atitude_runtime::role::{self, CommonArgs, Ctx, Ipc, RoleError};

/// A call succeeded.
pub const ATITUDE_OK: c_int = 0;
/// A pointer argument was NULL.
pub const ATITUDE_ERR_NULL: c_int = -1;
/// No parameter of that name.
pub const ATITUDE_ERR_KEY: c_int = -2;
/// The parameter is not a number (or not an array of numbers).
pub const ATITUDE_ERR_TYPE: c_int = -3;
/// The array parameter has another length than the one given.
pub const ATITUDE_ERR_SIZE: c_int = -4;

/// The estimator's numbers as the scenario resolves them, in SI units
/// ([`FilterSettings`] and the estimator's keys and limits): a C filter
/// reads the same Q, R, δt and Δt as the Rust one.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct atitude_estimator_params {
    /// Orbit rate w0, rad/s.
    pub w0_rps: f64,
    /// Propagation step δt (the base step), s.
    pub dt_s: f64,
    /// Control period Δt, s.
    pub control_period_s: f64,
    /// Gyro white-noise density σv, rad/√s.
    pub arw_rad_sqrt_s: f64,
    /// Drift random-walk density σu, rad/s^1.5.
    pub drift_rw_rad_s15: f64,
    /// Scale of the process noise Qd.
    pub q_scale: f64,
    /// Observation variances: roll, pitch (horizon), yaw (Sun), rad².
    pub r_rad2: [f64; 3],
    /// Initial covariance diagonal: angles rad², drifts (rad/s)².
    pub p0_diag: [f64; 6],
    /// Outlier gate on ν²/S per observed angle (0: off).
    pub nis_gate: f64,
    /// A sensor not used for longer than this is stale, ns.
    pub stale_after_ns: u64,
    /// Propagate with the mean of two gyro samples (1) or the last (0).
    pub trapezoidal: u32,
    /// Gated observations in a row after which an angle is re-acquired.
    pub reacquire_after: u32,
    /// The longest gyro gap coasted over, base steps.
    pub max_coast_steps: u64,
    /// A gyro rate above this is not a measurement, rad/s.
    pub max_rate_rps: f64,
    /// An observed angle above this is not one, rad.
    pub max_angle_rad: f64,
}

/// The plant's numbers as the scenario resolves them, and its initial
/// state ([`PlantSettings`]): a C plant integrates with the same ones as the
/// Rust plant, from the same state.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct atitude_plant_params {
    /// Orbit rate w0, rad/s.
    pub w0_rps: f64,
    /// The base step, ns.
    pub step_ns: u64,
    /// RK4 sub-steps per base step.
    pub substeps: u32,
    /// 1: gravity gradient modelled.
    pub gravity_gradient: u32,
    /// `3 w0²`, rad²/s².
    pub gg_gain_rps2: f64,
    /// True inertia, row-major, kg m².
    pub inertia_kgm2: [f64; 9],
    /// Its inverse, row-major, 1/(kg m²).
    pub inertia_inv_per_kgm2: [f64; 9],
    /// Constant environmental torque, in B, N m.
    pub dist_const_b_nm: [f64; 3],
    /// Amplitude of the orbit-periodic environmental torque, N m.
    pub dist_amp_nm: f64,
    /// Torque limit per wheel, N m.
    pub max_torque_nm: f64,
    /// Momentum limit per wheel, N m s.
    pub max_momentum_nms: f64,
    /// Unit vector to the Sun, in I.
    pub sun_i: [f64; 3],
    /// 1: eclipses modelled.
    pub eclipse: u32,
    /// Explicit padding, 0.
    pub _pad: u32,
    /// `R_earth / r`, the sine of the shadow cone's half-angle.
    pub shadow_sin: f64,
    /// Initial attitude, Hamilton, scalar first.
    pub q_bi: [f64; 4],
    /// Initial body rate relative to I, in B, rad/s.
    pub omega_bi_b_rps: [f64; 3],
    /// Initial wheel momenta, in B, N m s.
    pub h_wheel_b_nms: [f64; 3],
}

impl From<PlantSettings> for atitude_plant_params {
    fn from(s: PlantSettings) -> Self {
        let flat = |m: [[f64; 3]; 3]| std::array::from_fn(|i| m[i / 3][i % 3]);
        Self {
            w0_rps: s.w0_rps,
            step_ns: s.step_ns,
            substeps: s.substeps,
            gravity_gradient: u32::from(s.gravity_gradient),
            gg_gain_rps2: s.gg_gain_rps2,
            inertia_kgm2: flat(s.inertia_kgm2),
            inertia_inv_per_kgm2: flat(s.inertia_inv_per_kgm2),
            dist_const_b_nm: s.dist_const_b_nm,
            dist_amp_nm: s.dist_amp_nm,
            max_torque_nm: s.max_torque_nm,
            max_momentum_nms: s.max_momentum_nms,
            sun_i: s.sun_i,
            eclipse: u32::from(s.eclipse),
            _pad: 0,
            shadow_sin: s.shadow_sin,
            q_bi: s.q_bi,
            omega_bi_b_rps: s.omega_bi_b_rps,
            h_wheel_b_nms: s.h_wheel_b_nms,
        }
    }
}

/// The run, as a C component sees it during `init`.
pub struct atitude_ctx {
    role: &'static str,
    params: serde_json::Value,
    estimator: atitude_estimator_params,
    plant: atitude_plant_params,
    base_step_ns: u64,
    control_steps: u64,
    last_step: u64,
    seed: u64,
}

impl atitude_ctx {
    fn of(ctx: &Ctx) -> Result<Self, serde_json::Error> {
        let p = ctx.sc.params();
        let f = FilterSettings::of(&p);
        let e = &p.estimator;
        let base = p.base_step_ns();
        let ctl = ctx.sc.ctl_steps();
        Ok(Self {
            role: ctx.role.name,
            params: serde_json::to_value(&p)?,
            estimator: atitude_estimator_params {
                w0_rps: f.w0_rps,
                dt_s: f.dt_s,
                control_period_s: atitude_model::ns_to_s(base * ctl),
                arw_rad_sqrt_s: f.arw_rad_sqrt_s,
                drift_rw_rad_s15: f.drift_rw_rad_s15,
                q_scale: f.q_scale,
                r_rad2: f.r_rad2,
                p0_diag: f.p0_diag,
                nis_gate: e.nis_gate,
                stale_after_ns: atitude_model::s_to_ns(e.stale_after_s),
                trapezoidal: u32::from(e.trapezoidal),
                reacquire_after: REACQUIRE_AFTER,
                max_coast_steps: MAX_COAST_STEPS,
                max_rate_rps: MAX_RATE_RPS,
                max_angle_rad: MAX_ANGLE_RAD,
            },
            plant: PlantModel::new(&p, &mut stream(ctx.sc.seed, "plant"))
                .settings()
                .into(),
            base_step_ns: base,
            control_steps: ctl,
            last_step: ctx.n_steps,
            seed: ctx.sc.seed,
        })
    }

    fn param(&self, key: &str) -> Option<&serde_json::Value> {
        key.split('.').try_fold(&self.params, |v, k| v.get(k))
    }
}

/// `init(user, ctx)`: once, after the scenario is read and before any
/// input; `ctx` is valid during the call only. Nonzero stops the role.
pub type atitude_init_fn =
    unsafe extern "C" fn(user: *mut c_void, ctx: *const atitude_ctx) -> c_int;

/// The estimator's step: the gyro message of step k, the horizon and Sun
/// messages of the same step (NULL where the step has an empty marker),
/// and the estimate to fill (zeroed; its header is the library's). 0: the
/// estimate is published; anything else stops the role with that code.
pub type atitude_estimator_step_fn = unsafe extern "C-unwind" fn(
    user: *mut c_void,
    gyro: *const Gyro,
    horizon: *const Horizon,
    sun: *const Sun,
    estimate: *mut Estimate,
) -> c_int;

/// The controller's step: every estimate, in order, and the command to
/// fill (zeroed; its header is the library's). 1: the command is
/// published (a control instant); 0: nothing at this step; anything else
/// stops the role, naming the value and the step.
pub type atitude_controller_step_fn = unsafe extern "C-unwind" fn(
    user: *mut c_void,
    estimate: *const Estimate,
    command: *mut Command,
) -> c_int;

/// A sensor's step (horizon, Sun): the truth of step k and the sample to
/// fill (zeroed; its header is the library's). 1: the sample is published;
/// 0: an empty step marker (not one of the sensor's instants); anything
/// else stops the role.
pub type atitude_horizon_step_fn = unsafe extern "C-unwind" fn(
    user: *mut c_void,
    truth: *const Truth,
    horizon: *mut Horizon,
) -> c_int;
/// As [`atitude_horizon_step_fn`], for the Sun sensor.
pub type atitude_sun_step_fn =
    unsafe extern "C-unwind" fn(user: *mut c_void, truth: *const Truth, sun: *mut Sun) -> c_int;
/// The gyro block's step: the truth of step k, the measured rate and the
/// true drift to fill (both zeroed; their headers are the library's). 0:
/// both are published; anything else stops the role.
pub type atitude_gyro_step_fn = unsafe extern "C-unwind" fn(
    user: *mut c_void,
    truth: *const Truth,
    gyro: *mut Gyro,
    gyro_truth: *mut GyroTruth,
) -> c_int;

/// The plant's step: the truth of base step `step` to fill (zeroed; its
/// header and command fields are the library's). At step 0 the plant is at
/// its initial state and `torque_b_nm` is zero; at step k > 0 it integrates
/// from step k − 1 over the base step with the body torque `torque_b_nm`
/// (N m, as commanded: the plant applies its own limits) held. 0: the truth
/// is published; anything else stops the role.
pub type atitude_plant_step_fn = unsafe extern "C-unwind" fn(
    user: *mut c_void,
    step: u64,
    torque_b_nm: *const f64,
    truth: *mut Truth,
) -> c_int;

/// The step of a role of your own (`atitude_monitor_main`): the topic's
/// service name, one message of it (`size` bytes), 1 on the run's last.
/// 0: go on; anything else stops the role.
pub type atitude_monitor_step_fn = unsafe extern "C-unwind" fn(
    user: *mut c_void,
    topic: *const c_char,
    msg: *const c_void,
    size: usize,
    last: c_int,
) -> c_int;

/// The C text of this API: the part of `include/atitude.h` after the
/// messages.
pub fn api() -> String {
    use core::mem::{offset_of, size_of};
    /// The `ATITUDE_ASSERT`s of a struct's size and of each field's offset.
    macro_rules! checks {
        ($t:ty, $name:literal, [$($f:ident),* $(,)?]) => {{
            let mut c = format!(
                "ATITUDE_ASSERT(sizeof({0}) == {1}, \"{0}: size\");",
                $name,
                size_of::<$t>()
            );
            $(
                c += &format!(
                    "\nATITUDE_ASSERT(offsetof({0}, {1}) == {2}, \"{0}.{1}: offset\");",
                    $name,
                    stringify!($f),
                    offset_of!($t, $f)
                );
            )*
            c
        }};
    }
    let params = checks!(
        atitude_estimator_params,
        "atitude_estimator_params",
        [
            w0_rps,
            dt_s,
            control_period_s,
            arw_rad_sqrt_s,
            drift_rw_rad_s15,
            q_scale,
            r_rad2,
            p0_diag,
            nis_gate,
            stale_after_ns,
            trapezoidal,
            reacquire_after,
            max_coast_steps,
            max_rate_rps,
            max_angle_rad,
        ]
    );
    let plant = checks!(
        atitude_plant_params,
        "atitude_plant_params",
        [
            w0_rps,
            step_ns,
            substeps,
            gravity_gradient,
            gg_gain_rps2,
            inertia_kgm2,
            inertia_inv_per_kgm2,
            dist_const_b_nm,
            dist_amp_nm,
            max_torque_nm,
            max_momentum_nms,
            sun_i,
            eclipse,
            _pad,
            shadow_sin,
            q_bi,
            omega_bi_b_rps,
            h_wheel_b_nms,
        ]
    );
    API.replace("@PARAMS_CHECKS@", &params)
        .replace("@PLANT_CHECKS@", &plant)
}

/// [`api`] before the sizes are filled in.
pub const API: &str = r#"
/* ---- the C API of atitude-ffi (crates/ffi/src/lib.rs; docs/c-api.md) ---- */

#define ATITUDE_OK 0
#define ATITUDE_ERR_NULL (-1)
#define ATITUDE_ERR_KEY (-2)
#define ATITUDE_ERR_TYPE (-3)
#define ATITUDE_ERR_SIZE (-4)

/* The run as a component sees it during init; valid during that call only. */
typedef struct atitude_ctx atitude_ctx;

/* The estimator's numbers as the scenario resolves them, SI units. */
typedef struct atitude_estimator_params {
    double w0_rps;           /* orbit rate w0, rad/s */
    double dt_s;             /* propagation step (base step), s */
    double control_period_s; /* control period, s */
    double arw_rad_sqrt_s;   /* gyro white-noise density, rad/sqrt(s) */
    double drift_rw_rad_s15; /* drift random-walk density, rad/s^1.5 */
    double q_scale;          /* scale of the process noise Qd */
    double r_rad2[3];        /* observation variances: roll, pitch, yaw, rad^2 */
    double p0_diag[6];       /* initial covariance: angles rad^2, drifts (rad/s)^2 */
    double nis_gate;         /* outlier gate on nu^2/S per angle (0: off) */
    uint64_t stale_after_ns; /* a sensor unused this long is stale, ns */
    uint32_t trapezoidal;    /* 1: propagate with the mean of two gyro samples */
    uint32_t reacquire_after; /* gated observations in a row before re-acquiring */
    uint64_t max_coast_steps; /* longest gyro gap coasted over, base steps */
    double max_rate_rps;     /* a gyro rate above this is not a measurement */
    double max_angle_rad;    /* an observed angle above this is not one */
} atitude_estimator_params;
@PARAMS_CHECKS@

/* The plant's numbers as the scenario resolves them, SI units, and its
 * initial state: a C plant integrates as the Rust one does, from the same
 * state (docs/c-api.md §3 and §5). */
typedef struct atitude_plant_params {
    double w0_rps;            /* orbit rate w0, rad/s */
    uint64_t step_ns;         /* the base step, ns */
    uint32_t substeps;        /* RK4 sub-steps per base step */
    uint32_t gravity_gradient; /* 1: gravity gradient modelled */
    double gg_gain_rps2;      /* 3 w0^2, rad^2/s^2 */
    double inertia_kgm2[9];   /* true inertia, row-major, kg m^2 */
    double inertia_inv_per_kgm2[9]; /* its inverse, row-major */
    double dist_const_b_nm[3]; /* constant environmental torque, B, N m */
    double dist_amp_nm;       /* amplitude of the orbit-periodic torque, N m */
    double max_torque_nm;     /* torque limit per wheel, N m */
    double max_momentum_nms;  /* momentum limit per wheel, N m s */
    double sun_i[3];          /* unit vector to the Sun, I */
    uint32_t eclipse;         /* 1: eclipses modelled */
    uint32_t _pad;            /* 0 */
    double shadow_sin;        /* R_earth / r */
    double q_bi[4];           /* initial attitude, Hamilton, scalar first */
    double omega_bi_b_rps[3]; /* initial body rate relative to I, B, rad/s */
    double h_wheel_b_nms[3];  /* initial wheel momenta, B, N m s */
} atitude_plant_params;
@PLANT_CHECKS@

typedef int (*atitude_init_fn)(void *user, const atitude_ctx *ctx);
typedef int (*atitude_estimator_step_fn)(void *user, const atitude_gyro *gyro,
                                         const atitude_horizon *horizon, const atitude_sun *sun,
                                         atitude_estimate *estimate);
/* The estimator's step returns 0 (the estimate is published) or anything
 * else (the role stops, naming the value and the step). The controller's
 * returns 1 (the command is published: a control instant), 0 (nothing at
 * this step) or anything else (the role stops). The message to fill is
 * zeroed; its header is the library's. */
typedef int (*atitude_controller_step_fn)(void *user, const atitude_estimate *estimate,
                                          atitude_command *command);

/* The sensors' steps (horizon, Sun): 1 publishes the sample, 0 an empty
 * step marker (not one of the sensor's instants), anything else stops the
 * role. The gyro block's: 0 publishes both messages, anything else stops. */
typedef int (*atitude_horizon_step_fn)(void *user, const atitude_truth *truth,
                                       atitude_horizon *horizon);
typedef int (*atitude_sun_step_fn)(void *user, const atitude_truth *truth, atitude_sun *sun);
typedef int (*atitude_gyro_step_fn)(void *user, const atitude_truth *truth, atitude_gyro *gyro,
                                    atitude_gyro_truth *gyro_truth);
/* The plant's step: fill the truth of base step `step` (the message is
 * zeroed; its header, tick and command fields are the library's). At step
 * 0 the plant is at its initial state and `torque_b_nm` is zero; at step
 * k > 0 it integrates from step k - 1 over the base step holding the body
 * torque `torque_b_nm` (N m, as commanded: the plant applies its own
 * limits, and says what it applied in torque_applied_b_nm). Returns 0, or
 * anything else to stop the role. */
typedef int (*atitude_plant_step_fn)(void *user, uint64_t step, const double torque_b_nm[3],
                                     atitude_truth *truth);
/* A role of your own (the scenario's [roles.NAME] with `exec` and one
 * stream in `reads`): every message of that stream, in order. `topic` is
 * its service name (an ATITUDE_TOPIC_* value), `msg` the whole message
 * (cast it to the topic's struct), `size` its size in bytes, `last` 1 on
 * the run's last message. Returns 0, or anything else to stop the role. */
typedef int (*atitude_monitor_step_fn)(void *user, const char *topic, const void *msg,
                                       size_t size, int last);

/* Run the estimator role: returns the process exit code (0 done, 1 failed,
 * 2 configuration error, 130 terminated). Once per process. */
int atitude_estimator_main(int argc, char **argv, atitude_init_fn init,
                           atitude_estimator_step_fn step, void *user);
/* Run the controller role; the same. */
int atitude_controller_main(int argc, char **argv, atitude_init_fn init,
                            atitude_controller_step_fn step, void *user);
/* Run the horizon sensor, the Sun sensor, the gyro block; the same. */
int atitude_horizon_main(int argc, char **argv, atitude_init_fn init,
                         atitude_horizon_step_fn step, void *user);
int atitude_sun_main(int argc, char **argv, atitude_init_fn init, atitude_sun_step_fn step,
                     void *user);
int atitude_gyro_main(int argc, char **argv, atitude_init_fn init, atitude_gyro_step_fn step,
                      void *user);
/* Run the plant, the clock of the loop: the barrier at start-up, then
 * lockstep or realtime as the scenario says; the same. */
int atitude_plant_main(int argc, char **argv, atitude_init_fn init, atitude_plant_step_fn step,
                       void *user);
/* Run a role of your own, the one `atitude run` names in $ATITUDE_ROLE;
 * the same. It publishes no stream: the library says how far it has read,
 * and the lockstep loop waits for it. */
int atitude_monitor_main(int argc, char **argv, atitude_init_fn init,
                         atitude_monitor_step_fn step, void *user);
/* During init: the run's seed (for a component's own noise streams). */
int atitude_seed(const atitude_ctx *ctx, uint64_t *seed);

/* During init: the estimator's numbers. */
int atitude_estimator_params_get(const atitude_ctx *ctx, atitude_estimator_params *out);
/* During init: the plant's numbers and initial state. */
int atitude_plant_params_get(const atitude_ctx *ctx, atitude_plant_params *out);
/* During init: a number of the scenario by its key ("estimator.q_scale"),
 * resolved as the Rust roles read it (defaults applied); a boolean reads as
 * 1 or 0; a key without a value (an optional one left out) is ATITUDE_ERR_TYPE. */
int atitude_param_f64(const atitude_ctx *ctx, const char *key, double *out);
int atitude_param_f64_array(const atitude_ctx *ctx, const char *key, double *out, size_t n);
/* During init: a text parameter ("controller.law"), NUL-terminated into out[len]. */
int atitude_param_str(const atitude_ctx *ctx, const char *key, char *out, size_t len);
/* During init: the base step (ns), the control period (base steps), the
 * index of the run's last base step. */
int atitude_timing(const atitude_ctx *ctx, uint64_t *base_step_ns, uint64_t *control_steps,
                   uint64_t *last_step);
/* A line in the role's log (0 error, 1 warn, 2 info, 3 debug); before the
 * entry point has set the log up, on stderr. */
void atitude_log(int level, const char *text);
"#;

static STARTED: AtomicBool = AtomicBool::new(false);

/// A line on stderr that never panics (a C program may have closed it, or
/// not ignore SIGPIPE).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

/// Say what a call did wrong: in the role's log once it runs, on stderr
/// before (a call outside a role's run).
fn complain(text: &str) {
    if tracing::dispatcher::has_been_set() {
        tracing::error!("{text}");
    } else {
        say!("{text}");
    }
}

/// The arguments as strings, or why not.
///
/// # Safety
///
/// `argv` is NULL or points at `argc` pointers, each NULL or a C string.
unsafe fn strings(argc: c_int, argv: *const *const c_char) -> Result<Vec<String>, String> {
    if argv.is_null() {
        return Err("argv is NULL".into());
    }
    let n = usize::try_from(argc).map_err(|_| format!("argc is {argc}"))?;
    (0..n)
        .map(|i| {
            // SAFETY: the caller's contract: argc pointers
            let p = unsafe { *argv.add(i) };
            if p.is_null() {
                return Err(format!("argv[{i}] is NULL"));
            }
            // SAFETY: a C string, by the contract
            Ok(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
        })
        .collect()
}

/// The shared body of the entry points: the arguments, the set-up, `init`,
/// then `body`; never unwinds into C.
///
/// # Safety
///
/// As [`strings`]; `init` is called with `user`.
unsafe fn run<F>(
    entry: &str,
    spec: Option<&'static RoleSpec>,
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    step: Option<F>,
    user: *mut c_void,
    body: impl FnOnce(Ctx, F) -> Result<(), RoleError>,
) -> c_int {
    // refused before anything else: it does not use up the process's run
    let Some(step) = step else {
        say!("{entry}: the step function is NULL");
        return c_int::from(exit::CONFIG);
    };
    // SAFETY: the caller's contract
    let args = match unsafe { strings(argc, argv) } {
        Ok(a) => a,
        Err(why) => {
            say!("{entry}: {why}");
            return c_int::from(exit::CONFIG);
        }
    };
    if STARTED.swap(true, Ordering::SeqCst) {
        say!("{entry}: called again after the role's run: a process runs one role, once");
        return c_int::from(exit::CONFIG);
    }
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        use clap::{Args, FromArgMatches};
        // held by statics, not leaked: a C program's leak checker sees none
        static NAME: OnceLock<String> = OnceLock::new();
        static ABOUT: OnceLock<String> = OnceLock::new();
        let name = NAME.get_or_init(|| match spec {
            Some(spec) => format!("atitude-{}", spec.name),
            None => "atitude-role".into(),
        });
        let about = ABOUT.get_or_init(|| match spec {
            Some(spec) => role::about(spec),
            None => role::OWN_ABOUT.into(),
        });
        let cmd = CommonArgs::augment_args(clap::Command::new(name.as_str()))
            .version(env!("CARGO_PKG_VERSION"))
            .about(about.as_str());
        let a = match cmd
            .try_get_matches_from(args)
            .and_then(|m| CommonArgs::from_arg_matches(&m))
        {
            Ok(a) => a,
            Err(e) => {
                let _ = e.print();
                return if e.use_stderr() {
                    exit::CONFIG
                } else {
                    exit::DONE
                };
            }
        };
        // a role of the scenario's own: its row is the scenario's
        let spec = match spec.map_or_else(|| role::declared(&a), Ok) {
            Ok(spec) => spec,
            Err(e) => {
                say!("{entry}: error: {}", exit::chain(&e));
                return e.exit_code();
            }
        };
        role::run_with(spec, || {
            let ctx = role::setup(spec, &a)?;
            // kept for the whole run: a component that (against the rules)
            // keeps the pointer reads numbers, not freed memory
            let c = atitude_ctx::of(&ctx).map_err(|e| RoleError::Setup {
                role: spec.name,
                what: format!("the scenario's parameters as values: {e}"),
                source: None,
            })?;
            if let Some(init) = init {
                // SAFETY: the component's own function, given its pointer
                let rc = unsafe { init(user, &c) };
                if rc != 0 {
                    return Err(RoleError::Setup {
                        role: spec.name,
                        what: format!("the component's init returned {rc}"),
                        source: None,
                    });
                }
            }
            let out = body(ctx, step);
            drop(c);
            out
        })
    }));
    match outcome {
        Ok(code) => c_int::from(code),
        Err(_) => {
            say!("{entry}: internal error (a panic in atitude-ffi)");
            c_int::from(exit::FAILED)
        }
    }
}

/// The pointer C is given for an input that may be an empty marker.
fn ptr<T>(m: Option<&T>) -> *const T {
    m.map_or(std::ptr::null(), |m| m as *const T)
}

/// The error of a step that returned `rc` for step `k`.
fn returned(role: &str, rc: c_int, k: u64) -> RunError {
    component(
        role,
        format!("the component's step returned {rc} at step {k}"),
    )
}

fn component(role: &str, reason: String) -> RunError {
    RunError::Component {
        role: role.to_string(),
        reason,
    }
}

/// The first field of `e` that is not a finite number, if any.
fn not_finite(e: &Estimate) -> Option<String> {
    let groups: [(&str, &[f64]); 5] = [
        ("angles_rad", &e.angles_rad),
        ("drift_b_rps", &e.drift_b_rps),
        ("p_row_major", &e.p_row_major),
        ("rate_cal_b_rps", &e.rate_cal_b_rps),
        ("innovation_rad", &e.innovation_rad),
    ];
    for (name, v) in groups {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Some(format!("{name}[{i}] = {}", v[i]));
        }
    }
    (!e.nis.is_finite()).then(|| format!("nis = {}", e.nis))
}

/// Run the estimator role with a C step function. Returns the process's
/// exit code.
///
/// # Safety
///
/// `argv` points at `argc` C strings; `init` and `step` are functions of
/// the signatures in `atitude.h`, called with `user` from this thread only.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_estimator_main(
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    step: Option<atitude_estimator_step_fn>,
    user: *mut c_void,
) -> c_int {
    const ENTRY: &str = "atitude_estimator_main";
    let spec = Role::Estimator.spec();
    // SAFETY: the caller's contract
    unsafe {
        run(
            ENTRY,
            Some(spec),
            argc,
            argv,
            init,
            step,
            user,
            |ctx, step| {
                role::estimator_role_wire(ctx, |g, h, s, header| {
                    let mut e = Estimate::zeroed();
                    // SAFETY: the component's own function; every pointer is
                    // valid for the call
                    let rc = step(user, g, ptr(h), ptr(s), &mut e);
                    let k = g.header.step;
                    if rc != 0 {
                        return Err(returned(spec.name, rc, k));
                    }
                    if let Some(what) = not_finite(&e) {
                        return Err(component(
                            spec.name,
                            format!("the component's estimate of step {k} is not finite: {what}"),
                        ));
                    }
                    e.header = header;
                    Ok(e)
                })
                .map(|_| ())
            },
        )
    }
}

/// Run the controller role with a C step function. Returns the process's
/// exit code.
///
/// # Safety
///
/// As [`atitude_estimator_main`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_controller_main(
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    step: Option<atitude_controller_step_fn>,
    user: *mut c_void,
) -> c_int {
    const ENTRY: &str = "atitude_controller_main";
    let spec = Role::Controller.spec();
    // SAFETY: the caller's contract
    unsafe {
        run(
            ENTRY,
            Some(spec),
            argc,
            argv,
            init,
            step,
            user,
            |ctx, step| {
                role::try_relay_role::<Estimate, Output<Ipc, Command>>(ctx, |m, last| {
                    let mut c = Command::zeroed();
                    // SAFETY: the component's own function; both pointers are
                    // valid for the call
                    let rc = step(user, m, &mut c);
                    let k = m.header.step;
                    match rc {
                        1 => {
                            if let Some(i) = c.torque_b_nm.iter().position(|x| !x.is_finite()) {
                                return Err(component(
                                    spec.name,
                                    format!(
                                        "the component's command of step {k} is not finite: torque_b_nm[{i}] = {}",
                                        c.torque_b_nm[i]
                                    ),
                                ));
                            }
                            c.header = role::answer(&m.header);
                            Ok(Some(c))
                        }
                        0 if last => Ok(Some(role::marker(&m.header, true))),
                        0 => Ok(None),
                        rc => Err(returned(spec.name, rc, k)),
                    }
                })
            },
        )
    }
}

/// A sensor's loop (horizon, Sun) with a C step: a sample or an empty
/// step marker per truth message.
///
/// # Safety
///
/// As [`atitude_estimator_main`]; `step` is called with `user`.
unsafe fn sensor<V: atitude_msgs::Message>(
    entry: &str,
    role: Role,
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    user: *mut c_void,
    step: Option<unsafe extern "C-unwind" fn(*mut c_void, *const Truth, *mut V) -> c_int>,
) -> c_int {
    let spec = role.spec();
    // SAFETY: the caller's contract
    unsafe {
        run(
            entry,
            Some(spec),
            argc,
            argv,
            init,
            step,
            user,
            |ctx, step| {
                role::try_relay_role::<Truth, Output<Ipc, V>>(ctx, |m, last| {
                    let mut v = V::zeroed();
                    // SAFETY: the component's own function; both pointers are
                    // valid for the call
                    match step(user, m, &mut v) {
                        1 => {
                            *v.header_mut() = role::answer(&m.header);
                            Ok(Some(v))
                        }
                        0 => Ok(Some(role::marker(&m.header, last))),
                        rc => Err(returned(spec.name, rc, m.header.step)),
                    }
                })
            },
        )
    }
}

/// Run the horizon sensor with a C step function. Returns the process's
/// exit code.
///
/// # Safety
///
/// As [`atitude_estimator_main`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_horizon_main(
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    step: Option<atitude_horizon_step_fn>,
    user: *mut c_void,
) -> c_int {
    // SAFETY: the caller's contract
    unsafe {
        sensor(
            "atitude_horizon_main",
            Role::Horizon,
            argc,
            argv,
            init,
            user,
            step,
        )
    }
}

/// Run the Sun sensor with a C step function. Returns the process's exit
/// code.
///
/// # Safety
///
/// As [`atitude_estimator_main`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_sun_main(
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    step: Option<atitude_sun_step_fn>,
    user: *mut c_void,
) -> c_int {
    // SAFETY: the caller's contract
    unsafe { sensor("atitude_sun_main", Role::Sun, argc, argv, init, user, step) }
}

/// Run the gyro block with a C step function. Returns the process's exit
/// code.
///
/// # Safety
///
/// As [`atitude_estimator_main`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_gyro_main(
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    step: Option<atitude_gyro_step_fn>,
    user: *mut c_void,
) -> c_int {
    const ENTRY: &str = "atitude_gyro_main";
    let spec = Role::Gyro.spec();
    // SAFETY: the caller's contract
    unsafe {
        run(
            ENTRY,
            Some(spec),
            argc,
            argv,
            init,
            step,
            user,
            |ctx, step| {
                role::try_relay_role::<Truth, (Output<Ipc, Gyro>, Output<Ipc, GyroTruth>)>(
                    ctx,
                    |m, _| {
                        let (mut g, mut gt) = (Gyro::zeroed(), GyroTruth::zeroed());
                        // SAFETY: the component's own function; every pointer
                        // is valid for the call
                        let rc = step(user, m, &mut g, &mut gt);
                        if rc != 0 {
                            return Err(returned(spec.name, rc, m.header.step));
                        }
                        g.header = role::answer(&m.header);
                        gt.header = g.header;
                        Ok((g, gt))
                    },
                )
            },
        )
    }
}

/// Run a role of the scenario's own (`[roles.NAME]` with `exec` and
/// `reads`, the name in `$ATITUDE_ROLE`) with a C step function that gets
/// every message of the one stream it reads. Returns the process's exit
/// code.
///
/// # Safety
///
/// As [`atitude_estimator_main`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_monitor_main(
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    step: Option<atitude_monitor_step_fn>,
    user: *mut c_void,
) -> c_int {
    const ENTRY: &str = "atitude_monitor_main";
    // the service names as C strings, made once
    static NAMES: OnceLock<Vec<std::ffi::CString>> = OnceLock::new();
    let names = NAMES.get_or_init(|| {
        atitude_msgs::TopicId::ALL
            .iter()
            .map(|t| std::ffi::CString::new(t.name()).unwrap_or_default())
            .collect()
    });
    // SAFETY: the caller's contract
    unsafe {
        run(ENTRY, None, argc, argv, init, step, user, |ctx, step| {
            let role = ctx.role.name;
            role::sink_role(ctx, |topic, bytes, last| {
                let name = names[topic as usize].as_ptr();
                // SAFETY: the component's own function; the pointers are
                // valid for the call
                let rc = step(
                    user,
                    name,
                    bytes.as_ptr().cast(),
                    bytes.len(),
                    c_int::from(last),
                );
                if rc != 0 {
                    let k = bytes
                        .get(..std::mem::size_of::<atitude_msgs::Header>())
                        .and_then(<atitude_msgs::Header as atitude_msgs::Layout>::from_bytes)
                        .map_or(0, |h| h.step);
                    return Err(returned(role, rc, k));
                }
                Ok(())
            })
        })
    }
}

/// A plant whose step is a C function ([`atitude_plant_step_fn`]): the
/// truth of the step it is at, as C filled it.
struct CPlant {
    step: atitude_plant_step_fn,
    user: *mut c_void,
    step_ns: u64,
    k: u64,
    truth: Truth,
}

impl CPlant {
    /// Call the C step for step `k` holding `torque_b_nm`, and check what
    /// it wrote.
    fn call(&mut self, k: u64, torque_b_nm: &[f64; 3]) -> Result<(), RunError> {
        const ROLE: &str = "plant";
        let mut t = Truth::zeroed();
        // SAFETY: the component's own function; both pointers are valid for
        // the call
        let rc = unsafe { (self.step)(self.user, k, torque_b_nm.as_ptr(), &mut t) };
        if rc != 0 {
            return Err(returned(ROLE, rc, k));
        }
        if let Some(what) = truth_not_finite(&t) {
            return Err(component(
                ROLE,
                format!("the component's truth of step {k} is not finite: {what}"),
            ));
        }
        if t.in_eclipse > 1 {
            return Err(component(
                ROLE,
                format!(
                    "the component's truth of step {k} has in_eclipse = {} (0 or 1)",
                    t.in_eclipse
                ),
            ));
        }
        self.k = k;
        self.truth = t;
        Ok(())
    }
}

impl role::clock::Plant for CPlant {
    fn k(&self) -> u64 {
        self.k
    }
    fn t_ns(&self) -> u64 {
        self.k * self.step_ns
    }
    fn truth_msg(&self, h: atitude_msgs::Header) -> Truth {
        // the clock's fields are the clock's, whatever C wrote in them
        Truth {
            header: h,
            tick_mono_ns: 0,
            cmd_step: 0,
            cmd_recv_mono_ns: 0,
            cmd_origin_mono_ns: 0,
            _pad: 0,
            ..self.truth
        }
    }
    fn advance(&mut self, torque_b_nm: &[f64; 3]) -> Result<(), RunError> {
        self.call(self.k + 1, torque_b_nm)
    }
}

/// The first field of a truth message that is not a finite number, if any.
fn truth_not_finite(t: &Truth) -> Option<String> {
    let groups: [(&str, &[f64]); 8] = [
        ("q_bi", &t.q_bi),
        ("omega_bi_b_rps", &t.omega_bi_b_rps),
        ("omega_bo_b_rps", &t.omega_bo_b_rps),
        ("angles_bo_rad", &t.angles_bo_rad),
        ("h_wheel_b_nms", &t.h_wheel_b_nms),
        ("sun_b", &t.sun_b),
        ("torque_dist_b_nm", &t.torque_dist_b_nm),
        ("torque_applied_b_nm", &t.torque_applied_b_nm),
    ];
    groups.iter().find_map(|(name, v)| {
        v.iter()
            .position(|x| !x.is_finite())
            .map(|i| format!("{name}[{i}] = {}", v[i]))
    })
}

/// Run the plant (the clock) with a C step function. Returns the process's
/// exit code.
///
/// # Safety
///
/// As [`atitude_estimator_main`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_plant_main(
    argc: c_int,
    argv: *const *const c_char,
    init: Option<atitude_init_fn>,
    step: Option<atitude_plant_step_fn>,
    user: *mut c_void,
) -> c_int {
    const ENTRY: &str = "atitude_plant_main";
    // SAFETY: the caller's contract
    unsafe {
        run(
            ENTRY,
            Some(Role::Plant.spec()),
            argc,
            argv,
            init,
            step,
            user,
            |ctx, step| {
                let mut plant = CPlant {
                    step,
                    user,
                    step_ns: ctx.sc.params().base_step_ns(),
                    k: 0,
                    truth: Truth::zeroed(),
                };
                plant.call(0, &[0.0; 3])?;
                role::clock::run(&ctx, plant).map(|_| ())
            },
        )
    }
}

/// The plant's numbers and initial state, during `init`.
///
/// # Safety
///
/// As [`atitude_estimator_params_get`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_plant_params_get(
    ctx: *const atitude_ctx,
    out: *mut atitude_plant_params,
) -> c_int {
    // SAFETY: the caller's contract
    let (Some(c), Some(out)) = (unsafe { ctx.as_ref() }, unsafe { out.as_mut() }) else {
        complain("atitude_plant_params_get: a NULL argument");
        return ATITUDE_ERR_NULL;
    };
    *out = c.plant;
    ATITUDE_OK
}

/// The run's seed, during `init`.
///
/// # Safety
///
/// `ctx` as [`atitude_estimator_params_get`]; `seed` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_seed(ctx: *const atitude_ctx, seed: *mut u64) -> c_int {
    // SAFETY: the caller's contract
    let (Some(c), Some(out)) = (unsafe { ctx.as_ref() }, unsafe { seed.as_mut() }) else {
        complain("atitude_seed: a NULL argument");
        return ATITUDE_ERR_NULL;
    };
    *out = c.seed;
    ATITUDE_OK
}

/// The estimator's numbers, during `init`.
///
/// # Safety
///
/// `ctx` is the one `init` was given, or NULL; `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_estimator_params_get(
    ctx: *const atitude_ctx,
    out: *mut atitude_estimator_params,
) -> c_int {
    // SAFETY: the caller's contract
    let (Some(c), Some(out)) = (unsafe { ctx.as_ref() }, unsafe { out.as_mut() }) else {
        complain("atitude_estimator_params_get: a NULL argument");
        return ATITUDE_ERR_NULL;
    };
    *out = c.estimator;
    ATITUDE_OK
}

/// # Safety
///
/// `key` is NULL or a C string.
unsafe fn lookup<'a>(
    entry: &str,
    c: &'a atitude_ctx,
    key: *const c_char,
) -> Result<&'a serde_json::Value, c_int> {
    if key.is_null() {
        complain(&format!("{entry}: the key is NULL"));
        return Err(ATITUDE_ERR_NULL);
    }
    // SAFETY: the caller's contract
    let k = unsafe { CStr::from_ptr(key) }.to_string_lossy();
    match c.param(&k) {
        None => {
            complain(&format!("{entry}: no parameter `{k}` (role {})", c.role));
            Err(ATITUDE_ERR_KEY)
        }
        // an optional key the scenario leaves out: no value, and no error
        // in the log (a component asks to know whether it is set)
        Some(serde_json::Value::Null) => {
            tracing::debug!("{entry}: `{k}` is not set");
            Err(ATITUDE_ERR_TYPE)
        }
        Some(v) => Ok(v),
    }
}

/// The context and the value of `key` for an accessor whose out pointer is
/// `out_null` or not.
///
/// # Safety
///
/// `ctx` is NULL or the one `init` was given; `key` NULL or a C string.
unsafe fn keyed<'a>(
    entry: &str,
    ctx: *const atitude_ctx,
    key: *const c_char,
    out_null: bool,
) -> Result<(&'a atitude_ctx, &'a serde_json::Value), c_int> {
    // SAFETY: the caller's contract
    let Some(c) = (unsafe { ctx.as_ref() }) else {
        complain(&format!("{entry}: ctx is NULL"));
        return Err(ATITUDE_ERR_NULL);
    };
    if out_null {
        complain(&format!("{entry}: out is NULL"));
        return Err(ATITUDE_ERR_NULL);
    }
    // SAFETY: the caller's contract
    Ok((c, unsafe { lookup(entry, c, key) }?))
}

/// A number of the scenario by its key, during `init` (a boolean reads as
/// 1 or 0).
///
/// # Safety
///
/// `ctx` as [`atitude_estimator_params_get`]; `key` a C string; `out`
/// writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_param_f64(
    ctx: *const atitude_ctx,
    key: *const c_char,
    out: *mut f64,
) -> c_int {
    const ENTRY: &str = "atitude_param_f64";
    // SAFETY: the caller's contract
    let (Some(c), Some(out)) = (unsafe { ctx.as_ref() }, unsafe { out.as_mut() }) else {
        complain(&format!("{ENTRY}: a NULL argument"));
        return ATITUDE_ERR_NULL;
    };
    // SAFETY: the caller's contract
    match unsafe { lookup(ENTRY, c, key) } {
        Ok(v) => match v
            .as_f64()
            .or_else(|| v.as_bool().map(|b| f64::from(u8::from(b))))
        {
            Some(x) => {
                *out = x;
                ATITUDE_OK
            }
            None => {
                // SAFETY: a C string: the look-up took it
                let k = unsafe { CStr::from_ptr(key) }.to_string_lossy();
                complain(&format!("{ENTRY}: `{k}` is not a number: {v}"));
                ATITUDE_ERR_TYPE
            }
        },
        Err(rc) => rc,
    }
}

/// An array of numbers of the scenario by its key, during `init`.
///
/// # Safety
///
/// As [`atitude_param_f64`]; `out` has room for `n` numbers.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_param_f64_array(
    ctx: *const atitude_ctx,
    key: *const c_char,
    out: *mut f64,
    n: usize,
) -> c_int {
    const ENTRY: &str = "atitude_param_f64_array";
    // SAFETY: the caller's contract
    let (c, v) = match unsafe { keyed(ENTRY, ctx, key, out.is_null()) } {
        Ok(cv) => cv,
        Err(rc) => return rc,
    };
    let Some(xs) = v.as_array().and_then(|a| {
        a.iter()
            .map(serde_json::Value::as_f64)
            .collect::<Option<Vec<_>>>()
    }) else {
        // SAFETY: a C string: the look-up took it
        let k = unsafe { CStr::from_ptr(key) }.to_string_lossy();
        complain(&format!("{ENTRY}: `{k}` is not an array of numbers: {v}"));
        return ATITUDE_ERR_TYPE;
    };
    if xs.len() != n {
        complain(&format!(
            "{ENTRY}: `{}` has {} numbers, not {n} (role {})",
            // SAFETY: a C string: the look-up took it
            unsafe { CStr::from_ptr(key) }.to_string_lossy(),
            xs.len(),
            c.role
        ));
        return ATITUDE_ERR_SIZE;
    }
    // SAFETY: room for n numbers, by the contract
    unsafe { std::ptr::copy_nonoverlapping(xs.as_ptr(), out, n) };
    ATITUDE_OK
}

/// A text parameter of the scenario by its key ("controller.law"), during
/// `init`: copied into `out` (`len` bytes with the terminating NUL).
///
/// # Safety
///
/// As [`atitude_param_f64`]; `out` has room for `len` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_param_str(
    ctx: *const atitude_ctx,
    key: *const c_char,
    out: *mut c_char,
    len: usize,
) -> c_int {
    const ENTRY: &str = "atitude_param_str";
    // SAFETY: the caller's contract
    let v = match unsafe { keyed(ENTRY, ctx, key, out.is_null()) } {
        Ok((_, v)) => v,
        Err(rc) => return rc,
    };
    let Some(text) = v.as_str() else {
        // SAFETY: a C string: the look-up took it
        let k = unsafe { CStr::from_ptr(key) }.to_string_lossy();
        complain(&format!("{ENTRY}: `{k}` is not a text: {v}"));
        return ATITUDE_ERR_TYPE;
    };
    if text.len() + 1 > len {
        complain(&format!(
            "{ENTRY}: the text needs {} bytes, not {len}",
            text.len() + 1
        ));
        return ATITUDE_ERR_SIZE;
    }
    // SAFETY: room for len ≥ text.len() + 1 bytes, by the contract
    unsafe {
        std::ptr::copy_nonoverlapping(text.as_ptr().cast::<c_char>(), out, text.len());
        *out.add(text.len()) = 0;
    }
    ATITUDE_OK
}

/// The run's timing, during `init`.
///
/// # Safety
///
/// `ctx` as [`atitude_estimator_params_get`]; each out pointer NULL (not
/// wanted) or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_timing(
    ctx: *const atitude_ctx,
    base_step_ns: *mut u64,
    control_steps: *mut u64,
    last_step: *mut u64,
) -> c_int {
    // SAFETY: the caller's contract
    let Some(c) = (unsafe { ctx.as_ref() }) else {
        complain("atitude_timing: ctx is NULL");
        return ATITUDE_ERR_NULL;
    };
    for (p, v) in [
        (base_step_ns, c.base_step_ns),
        (control_steps, c.control_steps),
        (last_step, c.last_step),
    ] {
        // SAFETY: NULL or writable, by the contract
        if let Some(p) = unsafe { p.as_mut() } {
            *p = v;
        }
    }
    ATITUDE_OK
}

/// A line in the role's log.
///
/// # Safety
///
/// `text` is NULL or a C string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn atitude_log(level: c_int, text: *const c_char) {
    if text.is_null() {
        complain("atitude_log: the text is NULL");
        return;
    }
    // SAFETY: the caller's contract
    let t = unsafe { CStr::from_ptr(text) }.to_string_lossy();
    if !tracing::dispatcher::has_been_set() {
        // before the entry point has set the log up (or without one)
        say!("{t}");
        return;
    }
    match level {
        i32::MIN..=0 => tracing::error!("{t}"),
        1 => tracing::warn!("{t}"),
        2 => tracing::info!("{t}"),
        _ => tracing::debug!("{t}"),
    }
}

/// The whole text of `include/atitude.h`.
pub fn header() -> String {
    format!(
        "/* atitude.h: the C and C++ API of atitude (crates/ffi) and its messages.\n\
         \x20* GENERATED by `ATITUDE_BLESS=1 cargo test --release -p atitude-ffi`; do not edit.\n\
         \x20* Valid C99 and C++17. Layouts, units and frames: docs/icd.md; the API: docs/c-api.md. */\n\
         #ifndef ATITUDE_H\n#define ATITUDE_H\n\n\
         #include <stddef.h>\n#include <stdint.h>\n\n\
         #ifdef __cplusplus\nextern \"C\" {{\n#endif\n\n{}{}\n\
         #ifdef __cplusplus\n}}\n#endif\n\n#endif /* ATITUDE_H */\n",
        atitude_msgs::c::c_messages(),
        api()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `include/atitude.h` is the generated text.
    #[test]
    fn the_header_matches_the_code() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("include/atitude.h");
        let want = header();
        if std::env::var_os("ATITUDE_BLESS").is_some() {
            std::fs::write(&path, &want).expect("write include/atitude.h");
            return;
        }
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            have == want,
            "crates/ffi/include/atitude.h is out of date: run ATITUDE_BLESS=1 cargo test --release -p atitude-ffi"
        );
    }

    #[test]
    fn bad_calls_return_a_status() {
        // SAFETY: NULL arguments are what is tested
        unsafe {
            let mut x = 0.0;
            assert_eq!(
                atitude_param_f64(std::ptr::null(), c"a".as_ptr(), &mut x),
                ATITUDE_ERR_NULL
            );
            assert_eq!(
                atitude_estimator_params_get(std::ptr::null(), std::ptr::null_mut()),
                ATITUDE_ERR_NULL
            );
            assert_eq!(
                atitude_timing(
                    std::ptr::null(),
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    std::ptr::null_mut()
                ),
                ATITUDE_ERR_NULL
            );
            atitude_log(2, std::ptr::null());
        }
        let c = atitude_ctx {
            role: "estimator",
            params: serde_json::json!({"estimator": {"q_scale": 1.5, "r": [1.0, 2.0]}, "s": "x"}),
            estimator: atitude_estimator_params::default(),
            plant: atitude_plant_params::default(),
            base_step_ns: 100_000_000,
            control_steps: 10,
            last_step: 9,
            seed: 7,
        };
        let mut x = 0.0;
        let mut v = [0.0; 2];
        // SAFETY: valid pointers, C strings
        unsafe {
            assert_eq!(
                atitude_param_f64(&c, c"estimator.q_scale".as_ptr(), &mut x),
                ATITUDE_OK
            );
            assert_eq!(x, 1.5);
            assert_eq!(
                atitude_param_f64(&c, c"estimator.nope".as_ptr(), &mut x),
                ATITUDE_ERR_KEY
            );
            assert_eq!(
                atitude_param_f64(&c, c"s".as_ptr(), &mut x),
                ATITUDE_ERR_TYPE
            );
            assert_eq!(
                atitude_param_f64(&c, std::ptr::null(), &mut x),
                ATITUDE_ERR_NULL
            );
            assert_eq!(
                atitude_param_f64_array(&c, c"estimator.r".as_ptr(), v.as_mut_ptr(), 2),
                ATITUDE_OK
            );
            assert_eq!(v, [1.0, 2.0]);
            assert_eq!(
                atitude_param_f64_array(&c, c"estimator.r".as_ptr(), v.as_mut_ptr(), 3),
                ATITUDE_ERR_SIZE
            );
            let mut text = [0 as c_char; 4];
            assert_eq!(
                atitude_param_str(&c, c"s".as_ptr(), text.as_mut_ptr(), 4),
                ATITUDE_OK
            );
            assert_eq!(CStr::from_ptr(text.as_ptr()), c"x");
            assert_eq!(
                atitude_param_str(&c, c"s".as_ptr(), text.as_mut_ptr(), 1),
                ATITUDE_ERR_SIZE
            );
            assert_eq!(
                atitude_param_str(&c, c"estimator.q_scale".as_ptr(), text.as_mut_ptr(), 4),
                ATITUDE_ERR_TYPE
            );
            let mut k = 0;
            assert_eq!(
                atitude_timing(&c, std::ptr::null_mut(), &mut k, std::ptr::null_mut()),
                ATITUDE_OK
            );
            assert_eq!(k, 10);
        }
    }

    #[test]
    fn a_non_finite_estimate_is_named() {
        let mut e = Estimate::zeroed();
        assert_eq!(not_finite(&e), None);
        e.p_row_major[7] = f64::NAN;
        assert_eq!(not_finite(&e).as_deref(), Some("p_row_major[7] = NaN"));
    }
}
