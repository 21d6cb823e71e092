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
//! - [`role`]: the role toolkit every process of the loop is written on
//!   (start-up, the relay, join, clock and recorder loops);
//! - [`exit`]: exit codes, decided in one place;
//! - [`sched`]: realtime scheduling (`SCHED_FIFO`, locked memory) of a role;
//! - [`pingpong`]: the benchmarks' raw baselines.

pub mod convert;
pub mod cycle;
pub mod derive;
pub mod domain;
pub mod exit;
pub mod log;
pub mod pingpong;
pub mod port;
pub mod role;
pub mod sched;

pub use cycle::{CycleCfg, Flow, RunError};
pub use domain::Domain;
pub use port::{Input, Output};

/// The iceoryx2 release every process of a run is built with (`=0.10.0`
/// in Cargo.toml: iceoryx2 refuses services made by another version).
pub const ICEORYX2_VERSION: &str = "0.10.0";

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

/// Wait until CLOCK_MONOTONIC reaches `t_ns`: sleep until `spin_ns` before
/// it, then poll the clock, yielding the CPU between polls, for the rest.
/// `spin_ns` = 0 is [`sleep_until`] again after an early (signal) wake-up.
/// The spin costs the CPU its idle time, but no timer interrupt has to wake
/// the thread at `t_ns`: on a virtual machine, whose host delivers those
/// late now and then, that is the difference between a tick on time and a
/// stall of milliseconds (latency.md §5).
pub fn wait_until(t_ns: u64, spin_ns: u64) {
    if spin_ns < t_ns {
        while monotonic_ns() < t_ns - spin_ns {
            sleep_until(t_ns - spin_ns);
        }
    }
    while monotonic_ns() < t_ns {
        std::thread::yield_now();
    }
}

/// How far a periodic wake-up fell behind its schedule (see [`late_ticks`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Lateness {
    /// Ticks more than one period behind schedule: the deadline misses.
    pub late: u64,
    /// Stalls: maximal runs of late ticks, one after the other among the
    /// ticks given (a tick missing from them neither ends nor starts one).
    /// One 10 ms stall of a 1 kHz loop is 10 late ticks and one stall.
    pub stalls: u64,
    /// The most any tick was behind schedule, ns.
    pub worst_behind_ns: u64,
}

/// The deadline-miss rule of a periodic wake-up: `ticks` are (k, wake-up
/// time of tick k, ns) in increasing k, and the schedule is
/// s0 + k·`period_ns`, s0 being the earliest consistent with every tick
/// (min over k of t_k − k·P; the log does not carry the t0 the process
/// used). A tick is late when it is more than one period behind.
pub fn late_ticks(ticks: impl Iterator<Item = (u64, u64)> + Clone, period_ns: u64) -> Lateness {
    let behind = |(k, t): (u64, u64)| t as i128 - k as i128 * period_ns as i128;
    let Some(s0) = ticks.clone().map(behind).min() else {
        return Lateness::default();
    };
    let mut out = Lateness::default();
    let mut prev_late = false;
    for (k, t) in ticks {
        let b = (behind((k, t)) - s0) as u64;
        out.worst_behind_ns = out.worst_behind_ns.max(b);
        let late = b > period_ns;
        if late {
            out.late += 1;
            out.stalls += u64::from(!prev_late);
        }
        prev_late = late;
    }
    out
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
        let l = super::late_ticks(ticks.iter().copied(), p);
        assert_eq!((l.late, l.stalls, l.worst_behind_ns), (1, 1, 1500));
        assert_eq!(
            super::late_ticks(std::iter::empty(), p),
            super::Lateness::default()
        );
        // a stall of ticks 2-4 (each 2 P behind) and another at tick 7: 4 late
        // ticks in 2 stalls
        let t = |k: u64| k * p + if matches!(k, 2..=4 | 7) { 2 * p } else { 0 };
        let l = super::late_ticks((0..10).map(|k| (k, t(k))), p);
        assert_eq!((l.late, l.stalls, l.worst_behind_ns), (4, 2, 2 * p));
        // tick 3 missing from the log: ticks 2 and 4 are still one stall, as
        // a role's outputs are counted
        let l = super::late_ticks((0..10).filter(|&k| k != 3).map(|k| (k, t(k))), p);
        assert_eq!((l.late, l.stalls), (3, 2));
    }
}
