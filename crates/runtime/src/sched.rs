//! Realtime scheduling of a role's process: `SCHED_FIFO` at a fixed
//! priority, its memory locked so that no page fault lands in a tick, and
//! the CPUs it may run on.
//!
//! Linux applies a policy per thread; [`fifo`] sets the calling thread's,
//! and threads it starts afterwards inherit it (the plant's command thread).

use std::io;

/// Why the process could not get the scheduling it was asked for.
#[derive(Debug, thiserror::Error)]
pub enum SchedError {
    #[error("cannot run at SCHED_FIFO priority {priority}: {source} ({hint})")]
    Fifo {
        priority: i32,
        source: io::Error,
        hint: String,
    },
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

/// The bare `SCHED_FIFO` call on the calling thread: no allocation, so it
/// may run between fork and exec (the launcher's `pre_exec`).
pub fn set_fifo_raw(priority: i32) -> io::Result<()> {
    set(libc::SCHED_FIFO, priority)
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
    set_fifo_raw(priority).map_err(|source| {
        let hint = match source.raw_os_error() {
            Some(libc::EINVAL) => "SCHED_FIFO priorities are 1 to 99".to_string(),
            Some(libc::EPERM) => format!(
                "needs CAP_SYS_NICE or an rtprio limit of at least {priority} (`ulimit -r`); \
                 in a container or a cgroup without a realtime budget (cpu.rt_runtime_us = 0) it is refused even to root"
            ),
            _ => "see sched_setscheduler(2)".to_string(),
        };
        SchedError::Fifo {
            priority,
            source,
            hint,
        }
    })
}

/// Back to the default time-sharing policy.
pub fn other() -> Result<(), SchedError> {
    set(libc::SCHED_OTHER, 0).map_err(SchedError::Other)
}

/// Why memory was not locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "memory not locked: the lock limit is {limit_bytes} bytes and the process lacks CAP_IPC_LOCK, so locking future mappings could make the shared memory fail to map (raise `ulimit -l` to unlimited)"
    )]
    Limit { limit_bytes: u64 },
    #[error("mlockall: {0}")]
    Call(io::Error),
}

/// The capability bit of CAP_IPC_LOCK (linux/capability.h).
const CAP_IPC_LOCK: u32 = 14;

/// Whether the effective capabilities include CAP_IPC_LOCK (from
/// /proc/self/status).
fn has_ipc_lock() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("CapEff:"))
                .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
        })
        .is_some_and(|caps| caps & (1 << CAP_IPC_LOCK) != 0)
}

/// Lock every current and future page of the process in memory, as each is
/// first touched (`MCL_ONFAULT`: shared-memory segments are not faulted in
/// whole). Only where nothing can run out of lock limit: with CAP_IPC_LOCK
/// or an unlimited `RLIMIT_MEMLOCK`; otherwise a later mapping (a port, a
/// thread's stack) could fail far from here.
pub fn lock_memory() -> Result<(), LockError> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the struct we own.
    unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) };
    if lim.rlim_cur != libc::RLIM_INFINITY && !has_ipc_lock() {
        return Err(LockError::Limit {
            limit_bytes: lim.rlim_cur,
        });
    }
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE | libc::MCL_ONFAULT) } == 0 {
        Ok(())
    } else {
        Err(LockError::Call(io::Error::last_os_error()))
    }
}

/// A set of CPUs for [`set_affinity_raw`], built before a fork.
#[derive(Clone, Copy)]
pub struct CpuSet(libc::cpu_set_t);

impl std::fmt::Debug for CpuSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CpuSet({})", cpu_list(&self.cpus()))
    }
}

/// The highest CPU number a [`CpuSet`] holds, plus one.
pub const MAX_CPUS: usize = libc::CPU_SETSIZE as usize;

impl CpuSet {
    /// The set of `cpus`; `None` if one is not below [`MAX_CPUS`].
    pub fn of(cpus: &[usize]) -> Option<Self> {
        // SAFETY: cpu_set_t is a plain bit array; all zeros is the empty set.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &c in cpus {
            if c >= MAX_CPUS {
                return None;
            }
            // SAFETY: c < CPU_SETSIZE, checked above.
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        Some(Self(set))
    }

    /// The CPUs in the set, in increasing order.
    pub fn cpus(&self) -> Vec<usize> {
        (0..MAX_CPUS)
            // SAFETY: c < CPU_SETSIZE.
            .filter(|&c| unsafe { libc::CPU_ISSET(c, &self.0) })
            .collect()
    }
}

/// Restrict the calling thread (and what it starts later) to `cpus`
/// ([`set_affinity_raw`] of [`CpuSet::of`]); `InvalidInput` when a CPU
/// number is [`MAX_CPUS`] or above.
pub fn pin_this_thread(cpus: &[usize]) -> io::Result<()> {
    let set = CpuSet::of(cpus).ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("CPUs {cpus:?}: CPU numbers must be below {MAX_CPUS}"),
        )
    })?;
    set_affinity_raw(&set)
}

/// The CPUs the calling thread may run on (`sched_getaffinity`).
pub fn allowed_cpus() -> io::Result<Vec<usize>> {
    // SAFETY: as in CpuSet::of.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: sched_getaffinity writes at most size_of::<cpu_set_t>() bytes
    // into the set we own.
    let r = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if r == 0 {
        Ok(CpuSet(set).cpus())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Restrict the calling thread (and the threads and processes it starts
/// later) to `set`. No allocation, so it may run between fork and exec.
pub fn set_affinity_raw(set: &CpuSet) -> io::Result<()> {
    // SAFETY: sched_setaffinity reads size_of::<cpu_set_t>() bytes from a
    // set we own.
    let r = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set.0) };
    if r == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// `[0, 1, 2, 5]` as `0-2,5`, the form of `taskset -c` and
/// `/proc/<pid>/status`.
pub fn cpu_list(cpus: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        out.push(if j == i {
            cpus[i].to_string()
        } else {
            format!("{}-{}", cpus[i], cpus[j])
        });
        i = j + 1;
    }
    out.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_set_to_sched_other_reports_it() {
        let h = std::thread::spawn(|| other().map(|()| current()).map_err(|e| e.to_string()));
        assert_eq!(h.join().expect("thread"), Ok(("SCHED_OTHER", 0)));
    }

    #[test]
    fn a_thread_pinned_to_one_of_its_cpus_reports_that_cpu() {
        let first = allowed_cpus().expect("affinity")[0];
        let got = std::thread::spawn(move || {
            pin_this_thread(&[first])?;
            allowed_cpus()
        })
        .join()
        .expect("thread")
        .expect("pinned");
        assert_eq!(got, [first]);
    }

    #[test]
    fn cpu_sets_and_lists_round_trip() {
        let set = CpuSet::of(&[5, 0, 1, 2, 9, 10]).expect("in range");
        assert_eq!(set.cpus(), [0, 1, 2, 5, 9, 10]);
        assert_eq!(cpu_list(&set.cpus()), "0-2,5,9-10");
        assert_eq!(cpu_list(&[]), "");
        assert!(CpuSet::of(&[MAX_CPUS]).is_none());
    }

    #[test]
    fn an_out_of_range_priority_is_refused_with_the_priority_named() {
        let e = std::thread::spawn(|| fifo(100))
            .join()
            .expect("thread")
            .expect_err("priority 100 does not exist");
        let msg = e.to_string();
        assert!(msg.contains("SCHED_FIFO priority 100"), "{msg}");
        assert!(msg.contains("priorities are 1 to 99"), "{msg}");
    }
}
