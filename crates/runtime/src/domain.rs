//! iceoryx2 domains: every run has its own prefix and root path, so
//! parallel runs never see each other's services, and a run's files can be
//! removed without touching anyone else's.

use std::path::PathBuf;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// Environment variable that carries the domain name to components started
/// by hand.
pub const DOMAIN_ENV: &str = "ATITUDE_DOMAIN";

/// Where per-run root paths live.
pub const ROOT_BASE: &str = "/tmp/atitude-iox";

/// A run's iceoryx2 domain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domain {
    name: String,
}

/// Why a domain or node could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum DomainError {
    #[error("domain name `{0}`: use 1 to 40 characters of [A-Za-z0-9_-]")]
    BadName(String),
    #[error("creating iceoryx2 node `{role}` in domain `{domain}`")]
    Node {
        role: String,
        domain: String,
        #[source]
        source: crate::port::Cause,
    },
}

impl Domain {
    /// A domain by name.
    pub fn new(name: &str) -> Result<Self, DomainError> {
        let ok = !name.is_empty()
            && name.len() <= 40
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if ok {
            Ok(Self {
                name: name.to_string(),
            })
        } else {
            Err(DomainError::BadName(name.to_string()))
        }
    }

    /// A fresh, unique domain for a run started by this process.
    pub fn unique() -> Self {
        // a campaign starts several runs from one process: the counter
        // keeps their names apart even within one clock tick
        static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        Self {
            name: format!("at{}x{:x}n{n}", std::process::id(), nanos),
        }
    }

    /// The domain from `--domain`, else `ATITUDE_DOMAIN`, else `default`.
    pub fn from_arg_or_env(arg: Option<&str>) -> Result<Self, DomainError> {
        match arg
            .map(str::to_owned)
            .or_else(|| std::env::var(DOMAIN_ENV).ok())
        {
            Some(n) => Self::new(&n),
            None => Self::new("default"),
        }
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The iceoryx2 file prefix of this domain.
    pub fn prefix(&self) -> String {
        format!("{}_", self.name)
    }

    /// The iceoryx2 root path of this domain.
    pub fn root_path(&self) -> PathBuf {
        PathBuf::from(format!("{ROOT_BASE}/{}/", self.name))
    }

    /// The iceoryx2 configuration of this domain.
    pub fn config(&self) -> Config {
        let mut cfg = Config::default();
        if let Ok(p) = FileName::new(self.prefix().as_bytes()) {
            cfg.global.prefix = p;
        }
        if let Ok(p) = Path::new(self.root_path().to_string_lossy().as_bytes()) {
            cfg.global.set_root_path(&p);
        }
        cfg
    }

    /// A node for `role` in this domain. iceoryx2's own log is kept to
    /// warnings (`IOX2_LOG_LEVEL` overrides).
    pub fn node<S: Service>(&self, role: &str) -> Result<Node<S>, DomainError> {
        set_log_level_from_env_or(LogLevel::Warn);
        let err = |source: crate::port::Cause| DomainError::Node {
            role: role.to_string(),
            domain: self.name.clone(),
            source,
        };
        let name: NodeName = role.try_into().map_err(|e| err(Box::new(e)))?;
        NodeBuilder::new()
            .name(&name)
            .config(&self.config())
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<S>()
            .map_err(|e| err(Box::new(e)))
    }

    /// Files of this domain in `/dev/shm`.
    pub fn shm_files(&self) -> Vec<PathBuf> {
        let prefix = self.prefix();
        std::fs::read_dir("/dev/shm")
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .map(|e| e.path())
                    .filter(|p| {
                        p.file_name()
                            .and_then(|n| n.to_str())
                            .is_some_and(|n| n.starts_with(&prefix))
                    })
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Remove every resource of this domain (shared memory and root path).
    /// Call only when no process of the domain runs any more. Returns how
    /// many entries were removed.
    pub fn remove_all(&self) -> usize {
        let mut n = 0;
        for f in self.shm_files() {
            if std::fs::remove_file(&f).is_ok() {
                n += 1;
            }
        }
        let root = self.root_path();
        if root.exists() && std::fs::remove_dir_all(&root).is_ok() {
            n += 1;
        }
        n
    }
}

/// A node whose process died without removing its resources.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeadNode {
    /// The node's name (atitude names nodes after their role).
    pub name: String,
    pub pid: i32,
    /// Its resources were removed.
    pub removed: bool,
}

impl Domain {
    /// iceoryx2's dead-node detection over this domain: every node whose
    /// process is gone, with its stale resources removed (so that a
    /// restarted role finds its port slots free).
    pub fn remove_dead_nodes<S: Service>(&self) -> Vec<DeadNode> {
        let mut dead = Vec::new();
        let _ = Node::<S>::list(&self.config(), |state| {
            if let NodeState::Dead(view) = state {
                let (name, pid) = view.details().as_ref().map_or((String::new(), 0), |d| {
                    (d.name().as_str().to_string(), d.process_id().value())
                });
                let removed = view.try_remove_stale_resources().is_ok();
                dead.push(DeadNode { name, pid, removed });
            }
            CallbackProgression::Continue
        });
        dead
    }
}

/// Domains that have files under the per-run root base or in `/dev/shm`
/// (for `atitude clean`).
pub fn existing_domains() -> Vec<Domain> {
    let mut names = std::collections::BTreeSet::new();
    if let Ok(rd) = std::fs::read_dir(ROOT_BASE) {
        for e in rd.filter_map(Result::ok) {
            if let Some(n) = e.file_name().to_str() {
                names.insert(n.to_string());
            }
        }
    }
    names
        .into_iter()
        .filter_map(|n| Domain::new(&n).ok())
        .collect()
}

/// The pid of the launcher that made a domain named by [`Domain::unique`].
fn owner_pid(d: &Domain) -> Option<i32> {
    let rest = d.name.strip_prefix("at")?;
    let (pid, _) = rest.split_once('x')?;
    pid.parse().ok()
}

fn alive(pid: i32) -> bool {
    // SAFETY: kill with signal 0 only checks that the process exists.
    unsafe { libc::kill(pid, 0) == 0 || *libc::__errno_location() == libc::EPERM }
}

/// Remove the resources of domains whose launcher is gone (a run that was
/// killed with `kill -9`), and with `all` every domain of atitude. Returns
/// the domains removed.
pub fn clean_stale(all: bool) -> Vec<Domain> {
    existing_domains()
        .into_iter()
        .filter(|d| all || owner_pid(d).is_some_and(|p| !alive(p)))
        .inspect(|d| {
            d.remove_all();
        })
        .collect()
}
