//! Exit codes, decided here and nowhere else. A role's process ends with
//! [`DONE`], [`FAILED`], [`CONFIG`] or [`INTERRUPTED`]; `atitude run` ends
//! with those, or with the exit code of the role that failed first, which
//! its row of the loop's graph gives (`atitude_msgs::graph::ROLES`: 3 the
//! recorder to 9 the controller; 10 a host's bridge).

use atitude_msgs::graph::RoleSpec;

/// Done (and, with `--check`, the requirements met).
pub const DONE: u8 = 0;
/// A runtime failure, or with `--check` the requirements not met.
pub const FAILED: u8 = 1;
/// A bad scenario, argument or file.
pub const CONFIG: u8 = 2;
/// Stopped by SIGINT or SIGTERM.
pub const INTERRUPTED: u8 = 130;

/// The exit code of `atitude run` when `role` failed first.
pub fn role_failed(role: &RoleSpec) -> u8 {
    role.exit_code
}

/// An error and its causes, outermost first, joined by `: ` (a cause whose
/// text its parent already shows is left out).
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !out.contains(&t) {
            out.push_str(": ");
            out.push_str(&t);
        }
        cur = c.source();
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_chain_shows_every_cause_once() {
        #[derive(Debug, thiserror::Error)]
        #[error("outer")]
        struct Outer(#[source] std::io::Error);
        let e = Outer(std::io::Error::other("disk full"));
        assert_eq!(super::chain(&e), "outer: disk full");
        #[derive(Debug, thiserror::Error)]
        #[error("outer: {0}")]
        struct Shown(#[source] std::io::Error);
        let e = Shown(std::io::Error::other("disk full"));
        assert_eq!(super::chain(&e), "outer: disk full");
    }
}
