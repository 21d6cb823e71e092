//! The hosts' side of the bridge protocol, without Zenoh: which peers have
//! joined (their liveliness tokens, with their layout fingerprint), which
//! have said they are done, which have gone before that, and where a data
//! key goes.
//!
//! Keys under the run's prefix `<key>`:
//! - `<key>/host/<name>/<fingerprint>/<instance>`: a bridge's liveliness
//!   token (instance: its Zenoh session id);
//! - `<key>/t/<topic>`: one message of a topic (its short name);
//! - `<key>/done/<name>`: host `name` has passed every last-of-run message.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use crate::BridgeError;

/// Where a data key goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route<'a> {
    /// A message of the topic with this short name.
    Topic(&'a str),
    /// Host `name` is done.
    Done(&'a str),
    /// Not ours.
    Other,
}

/// What this bridge knows of its peers.
#[derive(Debug, Clone)]
pub struct Peers {
    host: String,
    key: String,
    fingerprint: String,
    instance: String,
    /// The other hosts of the scenario.
    expected: BTreeSet<String>,
    seen: BTreeSet<String>,
    /// The sessions of each peer whose token is up: a restarted bridge is
    /// a new session, and the old one's token may go after the new one's
    /// has come.
    live: BTreeMap<String, BTreeSet<String>>,
    done: BTreeSet<String>,
    /// Peers whose token went away, since when (not done yet).
    gone_since: BTreeMap<String, Instant>,
}

impl Peers {
    /// The peers of `host` (this bridge, session `instance`, layouts
    /// `fingerprint`) under the run's key: the scenario's other hosts.
    pub fn new(
        host: &str,
        key: &str,
        fingerprint: &str,
        instance: &str,
        expected: BTreeSet<String>,
    ) -> Self {
        Self {
            host: host.into(),
            key: key.into(),
            fingerprint: fingerprint.into(),
            instance: instance.into(),
            expected,
            seen: BTreeSet::new(),
            live: BTreeMap::new(),
            done: BTreeSet::new(),
            gone_since: BTreeMap::new(),
        }
    }

    /// This bridge's own token key.
    pub fn token_key(&self) -> String {
        format!(
            "{}/host/{}/{}/{}",
            self.key, self.host, self.fingerprint, self.instance
        )
    }

    /// A liveliness token appeared (`put`) or went away. A second bridge
    /// for this host, or a peer with other message layouts, is an error.
    pub fn token(&mut self, token_key: &str, put: bool, now: Instant) -> Result<(), BridgeError> {
        let rest = token_key
            .strip_prefix(&format!("{}/host/", self.key))
            .unwrap_or("");
        let mut parts = rest.splitn(3, '/');
        let (name, fp, id) = (
            parts.next().unwrap_or(""),
            parts.next().unwrap_or(""),
            parts.next().unwrap_or(""),
        );
        if name == self.host {
            if put && id != self.instance {
                return Err(BridgeError::Peers(format!(
                    "another bridge already serves host `{name}` under key `{}` (two `atitude run --host {name}` on one Zenoh network?)",
                    self.key
                )));
            }
            return Ok(());
        }
        if !put {
            let sessions = self.live.entry(name.to_string()).or_default();
            sessions.remove(id);
            if sessions.is_empty()
                && !self.done.contains(name)
                && !self.gone_since.contains_key(name)
            {
                tracing::warn!(peer = name, "host's bridge went away before the run's end");
                self.gone_since.insert(name.to_string(), now);
            }
            return Ok(());
        }
        if fp != self.fingerprint {
            return Err(BridgeError::Peers(format!(
                "host `{name}` carries other message layouts (fingerprint {fp}, here {}): build every host from the same atitude-msgs (docs/icd.md)",
                self.fingerprint
            )));
        }
        self.live
            .entry(name.to_string())
            .or_default()
            .insert(id.to_string());
        if self.gone_since.remove(name).is_some() {
            tracing::warn!(
                peer = name,
                "host is back: its bridge came up again (a restart); what it carried meanwhile is lost"
            );
        }
        if self.seen.insert(name.to_string()) {
            tracing::info!(peer = name, "host joined");
        }
        Ok(())
    }

    /// Where the data key `k` goes.
    pub fn route<'k>(&self, k: &'k str) -> Route<'k> {
        let Some(rest) = k.strip_prefix(&self.key).and_then(|r| r.strip_prefix('/')) else {
            return Route::Other;
        };
        if let Some(t) = rest.strip_prefix("t/") {
            Route::Topic(t)
        } else if let Some(h) = rest.strip_prefix("done/") {
            Route::Done(h)
        } else {
            Route::Other
        }
    }

    /// Host `name` said it is done.
    pub fn done(&mut self, name: &str) {
        self.done.insert(name.to_string());
        self.gone_since.remove(name);
    }

    /// Hosts done so far.
    pub fn done_count(&self) -> usize {
        self.done.len()
    }

    /// Every other host has said it is done.
    pub fn all_done(&self) -> bool {
        self.expected.iter().all(|p| self.done.contains(p))
    }

    /// A peer whose token went away at least `grace` before `now` without
    /// its `done` (Zenoh sends the token's removal on its control lane,
    /// ahead of data still in flight, so a peer is judged gone only if its
    /// `done` has not come within a grace period).
    pub fn gone(&self, now: Instant, grace: Duration) -> Option<&str> {
        self.gone_since
            .iter()
            .find(|(_, t)| now.saturating_duration_since(**t) >= grace)
            .map(|(g, _)| g.as_str())
    }

    /// The other hosts not seen yet.
    pub fn missing(&self) -> Vec<&str> {
        self.expected
            .iter()
            .filter(|p| !self.seen.contains(*p))
            .map(String::as_str)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peers() -> Peers {
        Peers::new(
            "sim",
            "atitude/run",
            "00ff",
            "id-sim",
            ["fsw".to_string()].into(),
        )
    }

    #[test]
    fn a_peer_with_other_layouts_or_a_second_bridge_for_this_host_is_refused() {
        let now = Instant::now();
        let mut p = peers();
        assert_eq!(p.token_key(), "atitude/run/host/sim/00ff/id-sim");
        // our own token: nothing to say
        p.token("atitude/run/host/sim/00ff/id-sim", true, now)
            .expect("ours");
        let e = p
            .token("atitude/run/host/sim/00ff/id-other", true, now)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("another bridge already serves host `sim`"),
            "{e}"
        );
        let e = p
            .token("atitude/run/host/fsw/beef/id-fsw", true, now)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("host `fsw` carries other message layouts (fingerprint beef, here 00ff)"),
            "{e}"
        );
        assert_eq!(p.missing(), ["fsw"]);
        p.token("atitude/run/host/fsw/00ff/id-fsw", true, now)
            .expect("same layouts");
        assert!(p.missing().is_empty());
    }

    #[test]
    fn the_run_ends_when_every_peer_is_done_and_a_peer_gone_without_done_fails_it() {
        let t0 = Instant::now();
        let grace = Duration::from_secs(1);
        let mut p = peers();
        p.token("atitude/run/host/fsw/00ff/id-fsw", true, t0)
            .expect("joins");
        assert!(!p.all_done());
        // the token goes, its `done` comes within the grace: not gone
        p.token("atitude/run/host/fsw/00ff/id-fsw", false, t0)
            .expect("goes");
        assert_eq!(p.gone(t0 + grace / 2, grace), None);
        assert_eq!(p.route("atitude/run/done/fsw"), Route::Done("fsw"));
        p.done("fsw");
        assert_eq!(p.gone(t0 + 2 * grace, grace), None);
        assert!(p.all_done());
        assert_eq!(p.done_count(), 1);
        // without its `done`: gone once the grace has passed
        let mut q = peers();
        q.token("atitude/run/host/fsw/00ff/id-fsw", true, t0)
            .expect("joins");
        q.token("atitude/run/host/fsw/00ff/id-fsw", false, t0)
            .expect("goes");
        assert_eq!(q.gone(t0 + grace / 2, grace), None);
        assert_eq!(q.gone(t0 + grace, grace), Some("fsw"));
        assert!(!q.all_done());
        // a restarted bridge (a new session) within the grace: back, not gone
        q.token("atitude/run/host/fsw/00ff/id-fsw-2", true, t0 + grace / 2)
            .expect("back");
        assert_eq!(q.gone(t0 + 2 * grace, grace), None);
        // the new session's token came before the old one's went: still there
        let mut r = peers();
        r.token("atitude/run/host/fsw/00ff/id-1", true, t0)
            .expect("joins");
        r.token("atitude/run/host/fsw/00ff/id-2", true, t0)
            .expect("again");
        r.token("atitude/run/host/fsw/00ff/id-1", false, t0)
            .expect("old goes");
        assert_eq!(r.gone(t0 + 2 * grace, grace), None);
        r.token("atitude/run/host/fsw/00ff/id-2", false, t0)
            .expect("new goes");
        assert_eq!(r.gone(t0 + 2 * grace, grace), Some("fsw"));
    }

    #[test]
    fn data_keys_are_routed_by_their_prefix() {
        let p = peers();
        assert_eq!(p.route("atitude/run/t/gyro"), Route::Topic("gyro"));
        assert_eq!(p.route("atitude/run/done/fsw"), Route::Done("fsw"));
        assert_eq!(p.route("atitude/run/host/fsw/x/y"), Route::Other);
        assert_eq!(p.route("atitude/other/t/gyro"), Route::Other);
        assert_eq!(p.route("atitude/runner/t/gyro"), Route::Other);
    }
}
