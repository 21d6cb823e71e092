//! The comparison behind `atitude replay`: a role's recorded outputs
//! against those it published when fed its recorded inputs again, field by
//! field, bit for bit, except the per-publisher sequence number and the
//! CLOCK_MONOTONIC stamps (they belong to the publisher instance and the
//! wall clock).

use std::collections::BTreeMap;

use atitude_msgs::layout::Kind;
use atitude_msgs::{Field, TopicId};
use atitude_runtime::log::Record;
use serde::Serialize;

/// One field that differs between the recorded and the replayed outputs.
#[derive(Debug, Clone, Serialize)]
pub struct FieldDiff {
    pub field: String,
    /// Messages in which this field differs.
    pub messages: u64,
    pub first_step: u64,
    /// Largest |recorded − replayed| (floating-point fields; integer
    /// fields give the difference as a number too).
    pub max_abs_diff: f64,
    pub max_at_step: u64,
}

/// The comparison of one output topic.
#[derive(Debug, Clone, Serialize)]
pub struct TopicDiff {
    pub topic: String,
    pub recorded: u64,
    pub replayed: u64,
    /// Outputs recorded at a step where the replayed program published
    /// nothing, and the other way round.
    pub missing: u64,
    pub extra: u64,
    pub differing_messages: u64,
    pub fields: Vec<FieldDiff>,
    pub identical: bool,
}

/// The outcome of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    pub role: String,
    pub executable: String,
    pub steps: u64,
    /// One comparison per output topic the log holds.
    pub outputs: Vec<TopicDiff>,
    pub identical: bool,
    pub wall_s: f64,
}

impl std::fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "replayed {} steps of `{}` into {} ({:.2} s)",
            self.steps, self.role, self.executable, self.wall_s
        )?;
        for o in &self.outputs {
            write!(
                f,
                "  `{}`: {} messages recorded, {} published: ",
                o.topic, o.recorded, o.replayed
            )?;
            if o.identical {
                writeln!(
                    f,
                    "identical, every message bit for bit (all fields but header.seq and the monotonic timestamps)"
                )?;
                continue;
            }
            writeln!(
                f,
                "DIFFERENT: {} of {} messages differ; {} missing, {} extra",
                o.differing_messages, o.recorded, o.missing, o.extra
            )?;
            writeln!(
                f,
                "    {:<28}{:>10}{:>12}{:>16}{:>12}",
                "field", "messages", "first step", "max |Δ|", "at step"
            )?;
            for d in &o.fields {
                writeln!(
                    f,
                    "    {:<28}{:>10}{:>12}{:>16.6e}{:>12}",
                    d.field, d.messages, d.first_step, d.max_abs_diff, d.max_at_step
                )?;
            }
        }
        writeln!(
            f,
            "{}",
            if self.identical {
                "identical"
            } else {
                "DIFFERENT"
            }
        )
    }
}

/// Fields a replay cannot reproduce: the per-publisher sequence number and
/// every CLOCK_MONOTONIC stamp.
pub fn compared(f: &Field) -> bool {
    f.name != "header.seq" && !f.name.contains("_mono_ns")
}

/// Compare the recorded messages of `topic` with the replayed ones, by step.
pub fn compare(topic: TopicId, want: &[&Record], got: &BTreeMap<u64, Record>) -> TopicDiff {
    let fields_of = atitude_msgs::layout_of(topic).fields;
    let mut fields: BTreeMap<&'static str, FieldDiff> = BTreeMap::new();
    let mut differing = 0;
    let mut missing = 0;
    for w in want {
        let step = w.header().step;
        let Some(g) = got.get(&step) else {
            missing += 1;
            continue;
        };
        let (ab, bb) = (w.bytes(), g.bytes());
        let mut any = false;
        for f in fields_of.iter().filter(|f| compared(f)) {
            let range = f.offset..f.offset + f.size();
            if ab[range.clone()] == bb[range] {
                continue;
            }
            any = true;
            let mut d = 0.0f64;
            for i in 0..f.count {
                let off = f.offset + i * f.kind.size();
                let delta = match f.kind {
                    Kind::F64 => (f.kind.read_f64(ab, off) - f.kind.read_f64(bb, off)).abs(),
                    _ => f.kind.read_u64(ab, off).abs_diff(f.kind.read_u64(bb, off)) as f64,
                };
                // NaN against a number counts as infinitely different
                d = d.max(if delta.is_nan() { f64::INFINITY } else { delta });
            }
            let e = fields.entry(f.name).or_insert(FieldDiff {
                field: f.name.to_string(),
                messages: 0,
                first_step: step,
                max_abs_diff: 0.0,
                max_at_step: step,
            });
            e.messages += 1;
            if d > e.max_abs_diff {
                e.max_abs_diff = d;
                e.max_at_step = step;
            }
        }
        differing += u64::from(any);
    }
    let wanted: std::collections::BTreeSet<u64> = want.iter().map(|m| m.header().step).collect();
    let extra = got.keys().filter(|k| !wanted.contains(k)).count() as u64;
    let fields: Vec<FieldDiff> = fields.into_values().collect();
    TopicDiff {
        topic: topic.name().to_string(),
        recorded: want.len() as u64,
        replayed: got.len() as u64,
        missing,
        extra,
        differing_messages: differing,
        identical: fields.is_empty() && missing == 0 && extra == 0,
        fields,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use atitude_msgs::{Command, Message};

    #[test]
    fn a_changed_field_is_found_and_the_stamps_are_not_compared() {
        let mut a = Command::zeroed();
        a.header.step = 10;
        a.torque_b_nm = [1e-3, 0.0, -2e-3];
        let mut b = a;
        b.header.seq = 99;
        b.header.t_pub_mono_ns = 12345;
        let want = Record::of(&a);
        let same: BTreeMap<u64, Record> = [(10, Record::of(&b))].into();
        let d = compare(Command::TOPIC, &[&want], &same);
        assert!(d.identical, "{d:?}");
        b.torque_b_nm[2] = -2.5e-3;
        let other: BTreeMap<u64, Record> = [(10, Record::of(&b)), (11, Record::of(&b))].into();
        let d = compare(Command::TOPIC, &[&want], &other);
        assert!(!d.identical);
        assert_eq!((d.differing_messages, d.missing, d.extra), (1, 0, 1));
        assert_eq!(d.fields.len(), 1);
        assert_eq!(d.fields[0].field, "torque_b_nm");
        assert!((d.fields[0].max_abs_diff - 0.5e-3).abs() < 1e-12);
        let d = compare(Command::TOPIC, &[&want], &BTreeMap::new());
        assert_eq!(d.missing, 1);
    }
}
