//! The Python mirror of the messages: `examples/python/atitude_msgs.py` is
//! generated from [`crate::layouts`] (ctypes structures with the iceoryx2
//! type names, the topic table with every service setting) and checked
//! against it by a test; regenerate with
//! `ATITUDE_BLESS=1 cargo test --release -p atitude-msgs`.

use core::fmt::Write;

use crate::graph::{LOOP, Use, service};
use crate::layout::Kind;
use crate::{bits, layouts};

fn ctype(k: Kind) -> &'static str {
    match k {
        Kind::F64 => "ctypes.c_double",
        Kind::U64 => "ctypes.c_uint64",
        Kind::U32 => "ctypes.c_uint32",
        Kind::U8 => "ctypes.c_uint8",
    }
}

/// The text of `examples/python/atitude_msgs.py`.
pub fn python_module() -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#""""The atitude messages as ctypes structures, and the topic table.

GENERATED from crates/msgs (atitude_msgs::python_module); do not edit.
Regenerate with `ATITUDE_BLESS=1 cargo test --release -p atitude-msgs`.
Layouts, units and frames: docs/icd.md.
"""

import ctypes

"#
    );
    // every bit field, as PREFIX_NAME constants
    for b in bits::BIT_FIELDS {
        let _ = writeln!(s, "# {}", b.field);
        for bit in b.bits {
            let _ = writeln!(
                s,
                "{}_{} = {}  # {}",
                b.prefix,
                bit.name,
                bit.value,
                bit.doc.trim_ascii().replace('\n', " ")
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(
        s,
        "# Truth.cmd_step before the plant has applied a command\nNO_COMMAND = {}",
        bits::NO_COMMAND
    );
    // the header, from the first message's header fields
    let all = layouts();
    let header: Vec<_> = all[0]
        .fields
        .iter()
        .filter(|f| f.name.starts_with("header."))
        .collect();
    let _ = writeln!(s, "\nclass Header(ctypes.Structure):");
    let _ = writeln!(s, "    \"\"\"`atitude::Header.v1`, 48 bytes.\"\"\"\n");
    let _ = writeln!(s, "    _fields_ = [");
    for f in &header {
        let _ = writeln!(
            s,
            "        (\"{}\", {}),  # {}",
            f.name.trim_start_matches("header."),
            ctype(f.kind),
            if f.unit.is_empty() { "-" } else { f.unit }
        );
    }
    let _ = writeln!(s, "    ]\n");
    for l in &all {
        let _ = writeln!(s, "\nclass {}(ctypes.Structure):", l.rust_name);
        let _ = writeln!(
            s,
            "    \"\"\"`{}` on `{}`, {} bytes, align {}.\"\"\"\n",
            l.type_name, l.topic.name, l.size, l.align
        );
        let _ = writeln!(s, "    _fields_ = [");
        let _ = writeln!(s, "        (\"header\", Header),");
        for f in l.fields.iter().filter(|f| !f.name.starts_with("header.")) {
            let t = if f.count == 1 {
                ctype(f.kind).to_string()
            } else {
                format!("{} * {}", ctype(f.kind), f.count)
            };
            let unit = if f.unit.is_empty() { "-" } else { f.unit };
            let _ = writeln!(s, "        (\"{}\", {t}),  # {unit}", f.name);
        }
        let _ = writeln!(s, "    ]\n");
        let _ = writeln!(s, "    TOPIC = \"{}\"\n", l.topic.name);
        let _ = writeln!(s, "    @staticmethod");
        let _ = writeln!(s, "    def type_name() -> str:");
        let _ = writeln!(s, "        \"\"\"The iceoryx2 type name.\"\"\"");
        let _ = writeln!(s, "        return \"{}\"\n", l.type_name);
    }
    let _ = writeln!(
        s,
        "\n# Service settings of every topic (docs/runtime.md §2). `depth_periods`\n\
         # > 0: subscriber buffer = depth_periods·Q + 4, Q = base steps per queue\n\
         # unit (the control period in lockstep); else `fixed_depth`.\n\
         TOPICS = {{"
    );
    for l in &all {
        let t = l.topic;
        let (depth_periods, fixed_depth) = t.depth_columns();
        let _ = writeln!(
            s,
            "    \"{}\": dict(type={}, max_publishers={}, max_subscribers={}, history={}, depth_periods={}, fixed_depth={}, event=\"{}\", event_max_notifiers={}, event_max_listeners={}),",
            t.name,
            l.rust_name,
            t.max_publishers,
            t.max_subscribers,
            t.history,
            depth_periods,
            fixed_depth,
            t.event_name(),
            t.event_max_notifiers(),
            t.event_max_listeners()
        );
    }
    let _ = writeln!(s, "}}\n");
    // the graph: who publishes and reads what
    let _ = writeln!(
        s,
        "# The loop's roles in start order (docs/icd.md): what each publishes, the\n\
         # inputs that drive it and those it samples, its exit code in `atitude run`.\n\
         ROLES = {{"
    );
    for r in LOOP.roles() {
        let list = |u: Option<Use>| {
            let v: Vec<String> = match u {
                None => r
                    .publishes
                    .iter()
                    .map(|t| format!("\"{}\"", t.name()))
                    .collect(),
                Some(u) => r
                    .reads
                    .iter()
                    .filter(|(_, x)| *x == u)
                    .map(|(t, _)| format!("\"{}\"", t.name()))
                    .collect(),
            };
            format!("[{}]", v.join(", "))
        };
        let _ = writeln!(
            s,
            "    \"{}\": dict(publishes={}, drives={}, samples={}, restartable={}, exit_code={}),",
            r.name,
            list(None),
            list(Some(Use::Drives)),
            list(Some(Use::Sampled)),
            if r.restartable { "True" } else { "False" },
            r.exit_code
        );
    }
    let _ = writeln!(s, "}}\n");
    let _ = writeln!(
        s,
        "# Settings shared by every topic.\nMAX_NODES = {}\nSUBSCRIBER_MAX_BORROWED_SAMPLES = {}\nSAFE_OVERFLOW = {}\n\n\n\
def depth(topic: str, q: int) -> int:\n    \"\"\"Subscriber buffer size of `topic` for Q base steps per queue unit.\"\"\"\n    t = TOPICS[topic]\n    return t[\"fixed_depth\"] if t[\"fixed_depth\"] > 0 else t[\"depth_periods\"] * max(q, 1) + 4",
        service::MAX_NODES,
        service::SUBSCRIBER_MAX_BORROWED_SAMPLES,
        if service::SAFE_OVERFLOW {
            "True"
        } else {
            "False"
        },
    );
    s
}

#[cfg(test)]
mod tests {
    /// `examples/python/atitude_msgs.py` is the generated text.
    #[test]
    fn python_module_matches_the_code() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../examples/python/atitude_msgs.py");
        let want = super::python_module();
        if std::env::var_os("ATITUDE_BLESS").is_some() {
            std::fs::write(&path, &want).expect("write examples/python/atitude_msgs.py");
            return;
        }
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            have == want,
            "examples/python/atitude_msgs.py is out of date with the message layouts: run ATITUDE_BLESS=1 cargo test --release -p atitude-msgs"
        );
    }
}
