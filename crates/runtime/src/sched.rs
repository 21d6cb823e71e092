//! Realtime scheduling of a role's process: `SCHED_FIFO` at a fixed
//! priority, and its memory locked so that no page fault lands in a tick.
//!
//! Linux applies a policy per thread; [`fifo`] sets the calling thread's,
//! and threads it starts afterwards inherit it (the plant's command thread).

use std::io;

/// Why the process could not get the scheduling it was asked for.
#[derive(Debug, thiserror::Error)]
pub enum SchedError {
    #[error(
        "cannot run at SCHED_FIFO priority {priority}: {source} (needs CAP_SYS_NICE, which root has, or an rtprio limit of at least {priority}: `ulimit -r`)"
    )]
    Fifo { priority: i32, source: io::Error },
    #[error("cannot go back to SCHED_OTHER: {0}")]
    Other(io::Error),
}

/// The calling thread's policy and priority, e.g. `("SCHED_FIFO", 80)`.
pub fn current() -> (&'static str, i32) {
    // SAFETY: sched_getscheduler and sched_getparam only read the calling
    // thread's attributes; the param struct is ours.
    let (policy, prio) = unsafe {
        let policy = libc::sched_getscheduler(0);
        let mut p = libc::sched_param { sched_priority: 0 };
        libc::sched_getparam(0, &mut p);
        (policy, p.sched_priority)
    };
    let name = match policy {
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    };
    (name, prio)
}

fn set(policy: libc::c_int, priority: i32) -> io::Result<()> {
    let p = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: a plain system call on the calling thread with a valid pointer.
    if unsafe { libc::sched_setscheduler(0, policy, &p) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Run the calling thread (and the threads it starts later) at
/// `SCHED_FIFO` `priority` (1–99).
pub fn fifo(priority: i32) -> Result<(), SchedError> {
    set(libc::SCHED_FIFO, priority).map_err(|source| SchedError::Fifo { priority, source })
}

/// Back to the default time-sharing policy.
pub fn other() -> Result<(), SchedError> {
    set(libc::SCHED_OTHER, 0).map_err(SchedError::Other)
}

/// Lock every current and future page of the process in memory.
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ordinary_thread_reports_sched_other() {
        let h = std::thread::spawn(current);
        assert_eq!(h.join().expect("thread"), ("SCHED_OTHER", 0));
    }

    #[test]
    fn an_out_of_range_priority_is_refused_with_the_priority_named() {
        let e = std::thread::spawn(|| fifo(100))
            .join()
            .expect("thread")
            .expect_err("priority 100 does not exist");
        let msg = e.to_string();
        assert!(msg.contains("SCHED_FIFO priority 100"), "{msg}");
        assert!(msg.contains("ulimit -r"), "{msg}");
    }
}
