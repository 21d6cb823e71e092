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

/// Ticks more than one period behind schedule, the deadline-miss rule of a
/// periodic wake-up: `ticks` are (k, wake-up time of tick k, ns), and the
/// schedule is s0 + k·`period_ns`, s0 being the earliest consistent with
/// every tick (min over k of t_k − k·P; the log does not carry the t0 the
/// process used).
pub fn late_ticks(ticks: impl Iterator<Item = (u64, u64)> + Clone, period_ns: u64) -> u64 {
    let behind = |(k, t): (u64, u64)| t as i128 - k as i128 * period_ns as i128;
    let Some(s0) = ticks.clone().map(behind).min() else {
        return 0;
    };
    ticks
        .filter(|&kt| behind(kt) - s0 > period_ns as i128)
        .count() as u64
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

#[cfg(test)]
mod tests {
    #[test]
    fn late_ticks_are_judged_against_the_earliest_consistent_schedule() {
        let p = 1000;
        // every tick 300 ns after k·P, except tick 3 (1.5 P late) and tick 5
        // (exactly one period late, which is not more than one)
        let t = |k: u64| {
            k * p
                + 300
                + match k {
                    3 => 1500,
                    5 => 1000,
                    _ => 0,
                }
        };
        let ticks: Vec<(u64, u64)> = (0..8).map(|k| (k, t(k))).collect();
        assert_eq!(super::late_ticks(ticks.iter().copied(), p), 1);
        assert_eq!(super::late_ticks(std::iter::empty(), p), 0);
    }
}
