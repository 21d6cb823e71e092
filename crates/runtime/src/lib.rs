//! The runtime of atitude: the only crate that touches iceoryx2.
//!
//! - [`domain`]: one iceoryx2 domain (prefix + root path) per run, node
//!   creation, removal of a run's shared-memory files;
//! - [`port`]: typed inputs and outputs bound to the topic table, with
//!   header stamping, sequence and step checks;
//! - [`cycle`]: the component loop, written once (drain, step, publish,
//!   notify, wait with timeout, optional brief spin), generic over the
//!   iceoryx2 service type;
//! - [`convert`]: model values ↔ messages (lossless copies);
//! - [`log`]: the recorder's crash-tolerant log;
//! - [`supervisor`]: starting, watching and stopping the processes of a run;
//! - [`sched`]: realtime scheduling (`SCHED_FIFO`, locked memory) of a role.

pub mod convert;
pub mod cycle;
pub mod domain;
pub mod log;
pub mod pingpong;
pub mod port;
pub mod sched;
pub mod supervisor;

pub use cycle::{CycleCfg, Flow, RunError};
pub use domain::Domain;
pub use port::{Input, Output};

/// CLOCK_MONOTONIC, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleep until CLOCK_MONOTONIC reaches `t_ns` (absolute, so periodic
/// wake-ups do not drift). Returns early only if a signal interrupts it.
pub fn sleep_until(t_ns: u64) -> bool {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: clock_nanosleep reads the timespec we own; no remainder is needed
    // with TIMER_ABSTIME.
    let r = unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
    r == 0
}

/// Install the tracing subscriber of a process (binaries only): to stderr,
/// filtered by `ATITUDE_LOG` (default `info`).
pub fn init_tracing(role: &str) {
    init_tracing_with(role, "info");
}

/// [`init_tracing`] with another default filter (`ATITUDE_LOG` still
/// overrides it): the bridge keeps Zenoh's own log to warnings.
pub fn init_tracing_with(role: &str, default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("ATITUDE_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
    tracing::debug!(role, "tracing ready");
}
