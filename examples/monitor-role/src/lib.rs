//! A role of your own, added to the loop without touching atitude: an
//! attitude monitor that reads every estimate and, at the end of the run,
//! says how often the estimated pointing was beyond a limit.
//!
//! Adding a role is its row of the graph ([`MONITOR`], here) and its
//! binary (`src/bin/atitude-monitor.rs`); the launcher runs
//! `atitude_msgs::LOOP.with(MONITOR)` (docs/architecture.md, "Add a role",
//! and `tests/graph.rs`, which runs it). Everything else (its process spec,
//! the clock's start-up barrier, the watchdog's table, the topics that
//! cross between hosts, the ICD) follows from the row.

use atitude_msgs::TopicId;
use atitude_msgs::graph::{Kind, RoleSpec, Use};

/// The monitor's row of the graph: it reads the estimate, which drives it,
/// and publishes no stream: only how far it has read (`consumed`, which
/// holds the lockstep clock back for it) and its announcement.
pub const MONITOR: RoleSpec = RoleSpec {
    name: "monitor",
    doc: "An attitude monitor: counts the steps whose estimated pointing is beyond a limit.",
    kind: Kind::Loop,
    reads: &[(TopicId::Estimate, Use::Drives)],
    publishes: &[TopicId::Consumed, TopicId::Ready],
    restartable: true,
    exit_code: 11,
    priority_below: None,
};

/// What the monitor counts.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Tally {
    /// Estimates read.
    pub estimates: u64,
    /// Estimates with an estimated angle beyond the limit.
    pub beyond: u64,
    /// The largest estimated |angle|, deg.
    pub max_angle_deg: f64,
}

impl Tally {
    /// Count one estimate's angles (rad) against `limit_deg`.
    pub fn add(&mut self, angles_rad: [f64; 3], limit_deg: f64) {
        let worst = angles_rad
            .iter()
            .map(|a| a.abs().to_degrees())
            .fold(0.0, f64::max);
        self.estimates += 1;
        self.beyond += u64::from(worst > limit_deg);
        self.max_angle_deg = self.max_angle_deg.max(worst);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_tally_counts_the_estimates_beyond_the_limit() {
        let mut t = super::Tally::default();
        t.add([0.0, 0.02_f64.to_radians(), 0.0], 1.0);
        t.add([-2.0_f64.to_radians(), 0.0, 0.0], 1.0);
        assert_eq!((t.estimates, t.beyond), (2, 1));
        assert!((t.max_angle_deg - 2.0).abs() < 1e-12);
    }
}
