//! The C mirror of the messages: the message part of `atitude.h` (the C
//! API's header, `crates/ffi/include/atitude.h`) is generated from
//! [`crate::layouts`], [`crate::bits`] and the topic table, as the ICD and
//! the Python mirror are: every message as a C struct with compile-time
//! checks of its size, alignment and every field's offset, every bit and
//! special value, and the topic table with every service setting. Valid
//! C99 and C++17. `atitude-ffi` adds its API and checks the file in a test.

use core::fmt::Write;

use crate::graph::service;
use crate::layout::Kind;
use crate::{bits, layouts};

fn ctype(k: Kind) -> &'static str {
    match k {
        Kind::F64 => "double",
        Kind::U64 => "uint64_t",
        Kind::U32 => "uint32_t",
        Kind::U8 => "uint8_t",
    }
}

/// `GyroTruth` → `gyro_truth`.
pub fn snake(rust_name: &str) -> String {
    let mut s = String::new();
    for (i, c) in rust_name.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                s.push('_');
            }
            s.push(c.to_ascii_lowercase());
        } else {
            s.push(c);
        }
    }
    s
}

/// The C struct name of a message type: `atitude_gyro_truth`.
pub fn struct_name(rust_name: &str) -> String {
    format!("atitude_{}", snake(rust_name))
}

fn comment(text: &str) -> String {
    text.trim_ascii()
        .replace('\n', " ")
        .replace("*/", "* /")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// The message part of `atitude.h`, from the layout checks' macros to the
/// topic table (no include guard, no `#include`: the caller puts
/// `<stddef.h>` and `<stdint.h>` before it, outside any `extern "C"`).
pub fn c_messages() -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "/* ---- messages: GENERATED from crates/msgs (atitude_msgs::c::c_messages) ---- */\n\
         /* compile-time checks of the layouts, in C99, C11 and C++ (in C99 the\n\
         \x20* alignment is checked with GNU __alignof__ where the compiler has it) */\n\
         #if defined(__cplusplus)\n\
         #define ATITUDE_ASSERT(c, m) static_assert(c, m)\n\
         #define ATITUDE_ASSERT_ALIGN(t, n) static_assert(alignof(t) == (n), #t \": alignment\")\n\
         #elif defined(__STDC_VERSION__) && __STDC_VERSION__ >= 201112L\n\
         #define ATITUDE_ASSERT(c, m) _Static_assert(c, m)\n\
         #define ATITUDE_ASSERT_ALIGN(t, n) _Static_assert(_Alignof(t) == (n), #t \": alignment\")\n\
         #else\n\
         #define ATITUDE_CAT_(a, b) a##b\n\
         #define ATITUDE_CAT(a, b) ATITUDE_CAT_(a, b)\n\
         #define ATITUDE_ASSERT(c, m) typedef char ATITUDE_CAT(atitude_assert_, __LINE__)[(c) ? 1 : -1]\n\
         #if defined(__GNUC__)\n\
         #define ATITUDE_ASSERT_ALIGN(t, n) ATITUDE_ASSERT(__alignof__(t) == (n), \"\")\n\
         #else\n\
         #define ATITUDE_ASSERT_ALIGN(t, n) ATITUDE_ASSERT(1, \"\")\n\
         #endif\n\
         #endif\n"
    );
    for b in bits::BIT_FIELDS {
        let _ = writeln!(s, "/* {} */", b.field);
        for bit in b.bits {
            let _ = writeln!(
                s,
                "#define ATITUDE_{}_{} {}u /* {} */",
                b.prefix,
                bit.name,
                bit.value,
                comment(bit.doc)
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(
        s,
        "/* Truth.cmd_step before the plant has applied a command */\n\
         #define ATITUDE_NO_COMMAND UINT64_C({})\n",
        bits::NO_COMMAND
    );
    let all = layouts();
    let header: Vec<_> = all[0]
        .fields
        .iter()
        .filter(|f| f.name.starts_with("header."))
        .collect();
    let hsize: usize = header.iter().map(|f| f.size()).sum();
    let _ = writeln!(
        s,
        "/** `atitude::Header.v1`, {hsize} bytes: the first field of every message. */\n\
         typedef struct atitude_header {{"
    );
    for f in &header {
        let _ = writeln!(
            s,
            "    {} {}; /* [{}] {} */",
            ctype(f.kind),
            f.name.trim_start_matches("header."),
            if f.unit.is_empty() { "-" } else { f.unit },
            comment(f.doc)
        );
    }
    let _ = writeln!(s, "}} atitude_header;");
    let _ = writeln!(
        s,
        "ATITUDE_ASSERT(sizeof(atitude_header) == {hsize}, \"atitude_header: size\");"
    );
    for f in &header {
        let n = f.name.trim_start_matches("header.");
        let _ = writeln!(
            s,
            "ATITUDE_ASSERT(offsetof(atitude_header, {n}) == {}, \"atitude_header.{n}: offset\");",
            f.offset
        );
    }
    for l in &all {
        let name = struct_name(l.rust_name);
        let _ = writeln!(
            s,
            "\n/** `{}` on `{}`, {} bytes, align {}. */\ntypedef struct {name} {{\n    atitude_header header;",
            l.type_name, l.topic.name, l.size, l.align
        );
        let body: Vec<_> = l
            .fields
            .iter()
            .filter(|f| !f.name.starts_with("header."))
            .collect();
        for f in &body {
            let arr = if f.count == 1 {
                String::new()
            } else {
                format!("[{}]", f.count)
            };
            let _ = writeln!(
                s,
                "    {} {}{arr}; /* [{}] {} */",
                ctype(f.kind),
                f.name,
                if f.unit.is_empty() { "-" } else { f.unit },
                comment(f.doc)
            );
        }
        let _ = writeln!(s, "}} {name};");
        let _ = writeln!(
            s,
            "ATITUDE_ASSERT(sizeof({name}) == {}, \"{name}: size\");\n\
             ATITUDE_ASSERT_ALIGN({name}, {});",
            l.size, l.align
        );
        for f in &body {
            let _ = writeln!(
                s,
                "ATITUDE_ASSERT(offsetof({name}, {0}) == {1}, \"{name}.{0}: offset\");",
                f.name, f.offset
            );
        }
        let _ = writeln!(
            s,
            "#define ATITUDE_TYPE_NAME_{} \"{}\"\n#define ATITUDE_TOPIC_{} \"{}\"",
            snake(l.rust_name).to_ascii_uppercase(),
            l.type_name,
            snake(l.rust_name).to_ascii_uppercase(),
            l.topic.name
        );
    }
    let _ = writeln!(
        s,
        "\n/* Service settings of every topic (docs/runtime.md §2). depth_periods > 0:\n\
         \x20* subscriber buffer = depth_periods * Q + 4, Q = base steps per queue unit\n\
         \x20* (the control period in lockstep); else fixed_depth. */\n\
         typedef struct atitude_topic {{\n\
         \x20   const char *name;\n\
         \x20   const char *type_name;\n\
         \x20   size_t payload_size;\n\
         \x20   size_t max_publishers;\n\
         \x20   size_t max_subscribers;\n\
         \x20   size_t history;\n\
         \x20   size_t depth_periods;\n\
         \x20   size_t fixed_depth;\n\
         \x20   const char *event;\n\
         \x20   size_t event_max_notifiers;\n\
         \x20   size_t event_max_listeners;\n\
         }} atitude_topic;\n\n\
         #define ATITUDE_TOPIC_COUNT {}\n\
         static const atitude_topic ATITUDE_TOPICS[ATITUDE_TOPIC_COUNT] = {{",
        all.len()
    );
    for l in &all {
        let t = l.topic;
        let (depth_periods, fixed_depth) = t.depth_columns();
        let _ = writeln!(
            s,
            "    {{\"{}\", \"{}\", {}, {}, {}, {}, {depth_periods}, {fixed_depth}, \"{}\", {}, {}}},",
            t.name,
            l.type_name,
            l.size,
            t.max_publishers,
            t.max_subscribers,
            t.history,
            t.event_name(),
            t.event_max_notifiers(),
            t.event_max_listeners()
        );
    }
    let _ = writeln!(
        s,
        "}};\n\n/* Settings shared by every topic's service. */\n\
         #define ATITUDE_MAX_NODES {}\n\
         #define ATITUDE_SUBSCRIBER_MAX_BORROWED_SAMPLES {}\n\
         #define ATITUDE_SAFE_OVERFLOW {}\n\
         /* ---- end of the generated messages ---- */",
        service::MAX_NODES,
        service::SUBSCRIBER_MAX_BORROWED_SAMPLES,
        u8::from(service::SAFE_OVERFLOW)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_snake_case() {
        assert_eq!(snake("GyroTruth"), "gyro_truth");
        assert_eq!(struct_name("Estimate"), "atitude_estimate");
    }

    #[test]
    fn every_message_and_field_is_there_with_its_checks() {
        let h = c_messages();
        for l in layouts() {
            let name = struct_name(l.rust_name);
            assert!(h.contains(&format!("}} {name};")), "{name}");
            assert!(
                h.contains(&format!("sizeof({name}) == {}", l.size)),
                "{name}"
            );
            for f in l.fields.iter().filter(|f| !f.name.starts_with("header.")) {
                assert!(
                    h.contains(&format!("offsetof({name}, {}) == {}", f.name, f.offset)),
                    "{name}.{}",
                    f.name
                );
            }
        }
        assert!(h.contains("#define ATITUDE_FLAG_FLUSHED 4u"), "{h}");
    }
}
