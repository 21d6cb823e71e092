//! Every message of the atitude loop, the bit fields they carry, and the
//! loop's graph: which role publishes and reads which topic ([`graph`]).
//!
//! Each payload is `#[repr(C)]`, fixed size, plain numbers and arrays, with
//! no implicit padding (padding is an explicit `_pad` field), an explicit
//! versioned iceoryx2 type name (`atitude::Truth.v1`), and the common
//! [`Header`] first. Field names carry frame and unit. Matrices are stored
//! row-major and say so. A layout change bumps the version in the type name,
//! so a process built against another layout is refused when it opens the
//! topic. `docs/icd.md` is generated from [`Layout::fields`] and checked
//! against it by a test.

use iceoryx2::prelude::*;

pub mod bits;
pub mod c;
pub mod graph;
pub mod layout;
pub mod python;
pub mod ros2;

use core::fmt::Debug;

pub use graph::{LOOP, Role, RoleSpec, TopicId, TopicSpec};
pub use layout::{Field, Layout, Scalar};

/// Header flag: the last message of the run on this topic.
pub const FLAG_LAST: u32 = bits::header_flags::LAST;
/// Header flag: a step marker that carries no data (e.g. a 1 Hz sensor
/// between its samples); every payload field is zero.
pub const FLAG_EMPTY: u32 = bits::header_flags::EMPTY;
/// On `progress`: the log on disk holds every message published before
/// `header.t_origin_mono_ns` (the recorder found the loop idle and wrote
/// its log out).
pub const FLAG_FLUSHED: u32 = bits::header_flags::FLUSHED;

/// A payload bound to its topic ([`graph`] binds every type to one).
pub trait Message:
    Layout + Copy + Debug + ZeroCopySend + bincode::Encode + bincode::Decode<()> + 'static
{
    /// The one topic this type travels on.
    const TOPIC: TopicId;
    /// The header.
    fn header(&self) -> &Header;
    /// The header, mutably.
    fn header_mut(&mut self) -> &mut Header;
    /// Every field zero (the payload of an empty step marker).
    fn zeroed() -> Self;
    /// This type's topic row.
    fn spec() -> &'static TopicSpec {
        Self::TOPIC.spec()
    }
}

/// The header every message starts with.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, bincode::Encode, bincode::Decode,
)]
#[repr(C)]
#[type_name("atitude::Header.v1")]
pub struct Header {
    /// Per-publisher sequence number, from 0, +1 per message.
    pub seq: u64,
    /// Base step index k of the data (t = k·δt).
    pub step: u64,
    /// Simulated time of the data, ns.
    pub t_sim_ns: u64,
    /// CLOCK_MONOTONIC when the message was published, ns.
    pub t_pub_mono_ns: u64,
    /// CLOCK_MONOTONIC of the truth sample that started this chain, ns
    /// (end-to-end latency = now − this, on any message).
    pub t_origin_mono_ns: u64,
    /// [`FLAG_LAST`], [`FLAG_EMPTY`].
    pub flags: u32,
    /// Explicit padding, 0.
    pub _pad: u32,
}

macro_rules! messages {
    ($(
        $(#[doc = $doc:expr])*
        $name:ident = $tname:literal {
            $( $(#[doc = $fdoc:expr])* $field:ident : $ty:ty => $unit:literal ),* $(,)?
        }
    )*) => {$(
        $(#[doc = $doc])*
        #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, bincode::Encode, bincode::Decode)]
        #[repr(C)]
        #[type_name($tname)]
        pub struct $name {
            /// Common header.
            pub header: Header,
            $( $(#[doc = $fdoc])* pub $field: $ty, )*
        }

        impl $name {
            /// Every field zero.
            pub fn zeroed() -> Self {
                Self { header: Header::default(), $( $field: <$ty as Scalar>::ZERO, )* }
            }
        }

        // SAFETY: #[repr(C)], every field a `Scalar` (plain numbers and
        // arrays of them), the header's padding explicit; the test
        // `layouts_are_packed_and_aligned` checks that the fields cover every byte.
        unsafe impl Layout for $name {
            const TYPE_NAME: &'static str = $tname;
            fn fields() -> Vec<Field> {
                let mut v = Header::fields_at(core::mem::offset_of!($name, header));
                $( v.push(Field {
                    name: stringify!($field),
                    offset: core::mem::offset_of!($name, $field),
                    kind: <$ty as Scalar>::KIND,
                    count: <$ty as Scalar>::COUNT,
                    unit: $unit,
                    doc: concat!($($fdoc),*).trim_ascii(),
                }); )*
                v
            }
        }
    )*};
}

messages! {
    /// Truth state from the plant, every base step (topic `truth`).
    Truth = "atitude::Truth.v2" {
        /// Attitude quaternion, Hamilton, scalar first, v_B = R(q_bi) v_I.
        q_bi: [f64; 4] => "1",
        /// Body rate relative to I, in B.
        omega_bi_b_rps: [f64; 3] => "rad/s",
        /// Body rate relative to O, in B.
        omega_bo_b_rps: [f64; 3] => "rad/s",
        /// Small angles of B relative to O (roll, pitch, yaw).
        angles_bo_rad: [f64; 3] => "rad",
        /// Wheel absolute axial momenta, in B.
        h_wheel_b_nms: [f64; 3] => "N m s",
        /// Unit vector to the Sun, in B.
        sun_b: [f64; 3] => "1",
        /// Environmental + gravity-gradient torque, in B.
        torque_dist_b_nm: [f64; 3] => "N m",
        /// Control torque applied over the step that ended here, in B.
        torque_applied_b_nm: [f64; 3] => "N m",
        /// Realtime: CLOCK_MONOTONIC when the plant's tick for this step woke
        /// (0 in lockstep).
        tick_mono_ns: u64 => "ns",
        /// Step of the command applied over the step that ended here
        /// (u64::MAX before the first command).
        cmd_step: u64 => "1",
        /// CLOCK_MONOTONIC when the plant received that command.
        cmd_recv_mono_ns: u64 => "ns",
        /// Chain origin of that command (its truth sample's publish time).
        cmd_origin_mono_ns: u64 => "ns",
        /// 1 in the Earth's shadow (when eclipses are modelled), else 0.
        in_eclipse: u32 => "bool",
        /// Explicit padding, 0.
        _pad: u32 => "",
    }

    /// Gyro measurement, every base step (topic `gyro`).
    Gyro = "atitude::Gyro.v1" {
        /// Measured rate w̄ = ω_BI + b + n, in B.
        rate_b_rps: [f64; 3] => "rad/s",
    }

    /// The gyro's true drift, every base step (topic `gyro_truth`; truth,
    /// for the recorder only: flight software must not read it).
    GyroTruth = "atitude::GyroTruth.v1" {
        /// True drift b, in B.
        drift_b_rps: [f64; 3] => "rad/s",
    }

    /// Horizon sensor, every base step; FLAG_EMPTY between samples (topic `horizon`).
    Horizon = "atitude::Horizon.v1" {
        /// Measured roll of B relative to O.
        roll_rad: f64 => "rad",
        /// Measured pitch of B relative to O.
        pitch_rad: f64 => "rad",
        /// 1 if the observation is valid.
        valid: u32 => "bool",
        /// Explicit padding, 0.
        _pad: u32 => "",
    }

    /// Sun sensor reduced to yaw, every base step; FLAG_EMPTY between
    /// samples; invalid in eclipse (topic `sun`).
    Sun = "atitude::Sun.v1" {
        /// Yaw observation of B relative to O.
        yaw_rad: f64 => "rad",
        /// Measured Sun unit vector, in B.
        sun_b: [f64; 3] => "1",
        /// 1 if the observation is valid.
        valid: u32 => "bool",
        /// Explicit padding, 0.
        _pad: u32 => "",
    }

    /// Estimator output, every base step (topic `estimate`).
    Estimate = "atitude::Estimate.v1" {
        /// Estimated small angles (roll, pitch, yaw).
        angles_rad: [f64; 3] => "rad",
        /// Estimated gyro drifts, in B.
        drift_b_rps: [f64; 3] => "rad/s",
        /// Covariance of [angles, drifts], 6×6 row-major.
        p_row_major: [f64; 36] => "rad², rad²/s, rad²/s²",
        /// Calibrated rate ω̃ = w̄ − b̂, in B.
        rate_cal_b_rps: [f64; 3] => "rad/s",
        /// Innovation of the observations used at this step (0 where unused).
        innovation_rad: [f64; 3] => "rad",
        /// Normalised innovation squared of this step's update (0 without one).
        nis: f64 => "1",
        /// Number of scalar observations used at this step.
        n_obs: u32 => "1",
        /// Status bits (`bits::estimate_status`, listed below).
        status: u32 => "bits",
    }

    /// Body torque command, at control instants (topic `command`).
    Command = "atitude::Command.v2" {
        /// Commanded body torque (u = −ḣ), in B.
        torque_b_nm: [f64; 3] => "N m",
        /// The law's torque before saturation, in B.
        torque_unsat_b_nm: [f64; 3] => "N m",
        /// Bit i: axis i clamped to the torque limit (`bits::command_saturated`).
        saturated: u32 => "bits",
        /// Status bits (`bits::command_status`): safe mode (the estimate was not usable and the torque is zero), the bounded correction after an estimate jump.
        status: u32 => "bits",
    }

    /// A component announces that its ports exist (topic `ready`).
    Ready = "atitude::Ready.v1" {
        /// Role name, NUL-padded ASCII.
        role: [u8; 16] => "ascii",
        /// Process id.
        pid: u32 => "1",
        /// Explicit padding, 0.
        _pad: u32 => "",
    }

    /// The recorder's progress: every topic is written up to `header.step`
    /// (topic `progress`). With `FLAG_FLUSHED` in `header.flags`, the file
    /// on disk holds every message published before
    /// `header.t_origin_mono_ns`.
    Progress = "atitude::Progress.v1" {
        /// Messages written so far.
        records: u64 => "1",
    }

    /// How far a role that publishes no stream (a monitor) has read: every
    /// input that drives it, up to `header.step` (topic `consumed`). The
    /// lockstep clock runs at most `runtime.recorder_lag_periods` ahead of
    /// it, as of the recorder, so that it loses nothing however late it is
    /// scheduled.
    Consumed = "atitude::Consumed.v1" {
        /// Role name, NUL-padded ASCII.
        role: [u8; 16] => "ascii",
    }
}

// SAFETY: #[repr(C)], five u64 and two u32 (the second explicit padding):
// every byte is a field.
unsafe impl Layout for Header {
    const TYPE_NAME: &'static str = "atitude::Header.v1";
    fn fields() -> Vec<Field> {
        Header::fields_at(0)
    }
}

impl Header {
    fn fields_at(base: usize) -> Vec<Field> {
        let f = |name, offset, kind, unit, doc| Field {
            name,
            offset: base + offset,
            kind,
            count: 1,
            unit,
            doc,
        };
        use core::mem::offset_of;
        vec![
            f(
                "header.seq",
                offset_of!(Header, seq),
                layout::Kind::U64,
                "1",
                "Per-publisher sequence number, from 0.",
            ),
            f(
                "header.step",
                offset_of!(Header, step),
                layout::Kind::U64,
                "1",
                "Base step index k of the data.",
            ),
            f(
                "header.t_sim_ns",
                offset_of!(Header, t_sim_ns),
                layout::Kind::U64,
                "ns",
                "Simulated time of the data.",
            ),
            f(
                "header.t_pub_mono_ns",
                offset_of!(Header, t_pub_mono_ns),
                layout::Kind::U64,
                "ns",
                "CLOCK_MONOTONIC at publish.",
            ),
            f(
                "header.t_origin_mono_ns",
                offset_of!(Header, t_origin_mono_ns),
                layout::Kind::U64,
                "ns",
                "CLOCK_MONOTONIC of the truth sample that started this chain.",
            ),
            f(
                "header.flags",
                offset_of!(Header, flags),
                layout::Kind::U32,
                "bits",
                "Bits (`bits::header_flags`, listed below).",
            ),
            f(
                "header._pad",
                offset_of!(Header, _pad),
                layout::Kind::U32,
                "",
                "Explicit padding, 0.",
            ),
        ]
    }
}

/// One message type's layout, for documents and other languages.
#[derive(Debug, Clone)]
pub struct TypeLayout {
    /// Rust type name.
    pub rust_name: &'static str,
    /// Versioned iceoryx2 type name.
    pub type_name: &'static str,
    /// Topic.
    pub topic: &'static TopicSpec,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<Field>,
}

/// The layout of `topic`'s message type.
pub fn layout_of(topic: TopicId) -> TypeLayout {
    struct V;
    impl graph::Visit for V {
        type Out = TypeLayout;
        fn visit<T: Message>(self) -> TypeLayout {
            let full = core::any::type_name::<T>();
            TypeLayout {
                rust_name: full.rsplit("::").next().unwrap_or(full),
                type_name: T::TYPE_NAME,
                topic: T::spec(),
                size: T::size(),
                align: T::align(),
                fields: T::fields(),
            }
        }
    }
    topic.visit(V)
}

/// Every message type, in topic-table order.
pub fn layouts() -> Vec<TypeLayout> {
    TopicId::ALL.iter().map(|t| layout_of(*t)).collect()
}

/// A fingerprint of every message layout (type names with their version,
/// sizes, alignments, field names and kinds) and of the byte order: two
/// hosts whose bridges carry raw payloads must agree on it.
pub fn layout_fingerprint() -> u64 {
    // FNV-1a, 64 bit: stable across builds and platforms, unlike std's hasher
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    eat(if cfg!(target_endian = "little") {
        b"le"
    } else {
        b"be"
    });
    for l in layouts() {
        eat(l.type_name.as_bytes());
        eat(&(l.size as u64).to_le_bytes());
        eat(&(l.align as u64).to_le_bytes());
        for f in &l.fields {
            eat(f.name.as_bytes());
            eat(f.kind.rust().as_bytes());
            eat(&(f.count as u64).to_le_bytes());
        }
    }
    h
}

/// The generated part of `docs/icd.md`: the topic table, the role table
/// (the loop's graph), one table per message (name, offset, type, size,
/// unit, meaning), the bit fields and the special values.
pub fn icd_markdown() -> String {
    use core::fmt::Write;
    use graph::{Depth, Rate, Use};
    let mut s = String::new();
    let names = |v: Vec<&str>| {
        if v.is_empty() {
            "—".to_string()
        } else {
            v.join(", ")
        }
    };
    let _ = writeln!(
        s,
        "| topic | payload type (iceoryx2 type name) | size [B] | align [B] | rate | published by | read by | max publishers | max subscribers | history | queue depth |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for l in layouts() {
        let t = l.topic;
        let depth = match t.depth {
            Depth::Fixed(n) => format!("{n}"),
            Depth::Periods(n) => format!("{n}·Q + 4"),
        };
        let rate = match t.rate {
            Rate::Step => "every base step",
            Rate::Control => "control instants",
            Rate::Signal => "signal",
        };
        let _ = writeln!(
            s,
            "| `{}` | `{}` | {} | {} | {rate} | {} | {} | {} | {} | {} | {} |",
            t.name,
            l.type_name,
            l.size,
            l.align,
            names(LOOP.publishers(t.id).map(|r| r.name).collect()),
            names(LOOP.readers(t.id).map(|r| r.name).collect()),
            t.max_publishers,
            t.max_subscribers,
            t.history,
            depth
        );
    }
    let _ = writeln!(
        s,
        "\nThe roles, in start order (`atitude_msgs::graph::ROLES`). An input that *drives* a role decides when it steps; a *sampled* one is read as it comes.\n"
    );
    let _ = writeln!(
        s,
        "| role | what it does | publishes | reads (drives) | reads (sampled) | restartable | exit code of `atitude run` | realtime priority |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for r in LOOP.roles() {
        let reads = |u: Use| {
            names(
                r.reads
                    .iter()
                    .filter(|(_, x)| *x == u)
                    .map(|(t, _)| t.short())
                    .collect(),
            )
        };
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            r.doc.trim_ascii(),
            names(r.publishes.iter().map(|t| t.short()).collect()),
            reads(Use::Drives),
            reads(Use::Sampled),
            if r.restartable { "yes" } else { "no" },
            r.exit_code,
            r.priority_below
                .map_or("default policy".to_string(), |d| if d == 0 {
                    "P".to_string()
                } else {
                    format!("P − {d}")
                })
        );
    }
    for l in layouts() {
        let _ = writeln!(
            s,
            "\n### `{}` — `{}`, {} bytes, align {}\n",
            l.rust_name, l.type_name, l.size, l.align
        );
        let _ = writeln!(s, "| offset | field | type | unit | meaning |");
        let _ = writeln!(s, "|---|---|---|---|---|");
        for f in &l.fields {
            let _ = writeln!(
                s,
                "| {} | `{}` | `{}` | {} | {} |",
                f.offset,
                f.name,
                f.rust_type(),
                f.unit,
                f.doc
            );
        }
    }
    let _ = writeln!(s, "\n### Bit fields\n");
    let _ = writeln!(s, "| field | bit | value | meaning |");
    let _ = writeln!(s, "|---|---|---|---|");
    for b in bits::BIT_FIELDS {
        for bit in b.bits {
            let _ = writeln!(
                s,
                "| `{}` | `{}` | {} | {} |",
                b.field,
                bit.name,
                bit.value,
                bit.doc.trim_ascii()
            );
        }
    }
    let _ = writeln!(s, "\n### Special values\n");
    let _ = writeln!(s, "| field | value | meaning |");
    let _ = writeln!(s, "|---|---|---|");
    for v in bits::VALUES {
        let _ = writeln!(s, "| `{}` | {} | {} |", v.field, v.value, v.meaning);
    }
    let _ = writeln!(
        s,
        "| `Ready.role` | {} | the role names |",
        names(LOOP.awaited().map(|r| r.name).collect())
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every bit field has its table in [`bits::BIT_FIELDS`] (which the ICD,
    /// the Python mirror and the C header list), and its description points
    /// there instead of listing bits by hand.
    #[test]
    fn every_bit_field_has_its_table() {
        for l in layouts() {
            for f in l.fields.iter().filter(|f| f.unit == "bits") {
                let (owner, name) = match f.name.strip_prefix("header.") {
                    Some(n) => ("Header", n),
                    None => (l.rust_name, f.name),
                };
                let field = format!("{owner}.{name}");
                let table = bits::BIT_FIELDS.iter().find(|b| b.field == field);
                assert!(table.is_some(), "{field}: no table in bits::BIT_FIELDS");
                assert!(
                    f.doc.contains("`bits::"),
                    "{field}: its description does not point at its table: {}",
                    f.doc
                );
            }
        }
    }

    /// Size, alignment and offsets: fields are contiguous (no implicit
    /// padding), in declaration order, and fill the struct exactly.
    #[test]
    fn layouts_are_packed_and_aligned() {
        for l in layouts() {
            assert_eq!(l.align, 8, "{}", l.rust_name);
            let mut next = 0;
            for f in &l.fields {
                assert_eq!(
                    f.offset, next,
                    "{}.{}: implicit padding before it",
                    l.rust_name, f.name
                );
                assert_eq!(
                    f.offset % f.kind.size(),
                    0,
                    "{}.{} misaligned",
                    l.rust_name,
                    f.name
                );
                next = f.offset + f.size();
            }
            assert_eq!(next, l.size, "{}: trailing padding", l.rust_name);
            assert_eq!(l.size % 8, 0);
        }
    }

    /// The bridge's wire form: raw bytes back to the same message, and a
    /// payload of another size refused.
    #[test]
    fn raw_bytes_round_trip_and_a_wrong_size_is_refused() {
        let mut e = Estimate::zeroed();
        e.header.step = 42;
        e.header.flags = FLAG_LAST;
        e.angles_rad = [1e-3, -2e-3, f64::MIN_POSITIVE];
        let bytes = e.as_bytes().to_vec();
        assert_eq!(bytes.len(), Estimate::size());
        assert_eq!(Estimate::from_bytes(&bytes), Some(e));
        // unaligned input is fine
        let mut shifted = vec![0u8];
        shifted.extend_from_slice(&bytes);
        assert_eq!(Estimate::from_bytes(&shifted[1..]), Some(e));
        assert_eq!(Estimate::from_bytes(&bytes[1..]), None);
        assert_eq!(Gyro::from_bytes(&bytes), None);
    }

    #[test]
    fn sizes_are_the_documented_ones() {
        let sizes: Vec<(&str, usize)> = layouts().iter().map(|l| (l.rust_name, l.size)).collect();
        assert_eq!(
            sizes,
            [
                ("Truth", 48 + 8 * 25 + 32 + 8),
                ("Gyro", 48 + 24),
                ("GyroTruth", 48 + 24),
                ("Horizon", 48 + 24),
                ("Sun", 48 + 40),
                ("Estimate", 48 + 8 * 49 + 8),
                ("Command", 48 + 56),
                ("Ready", 48 + 24),
                ("Progress", 56),
                ("Consumed", 48 + 16),
            ]
        );
        assert_eq!(core::mem::size_of::<Header>(), 48);
        assert_eq!(core::mem::offset_of!(Estimate, p_row_major), 48 + 48);
    }

    #[test]
    fn type_names_are_versioned_and_unique() {
        let mut names: Vec<&str> = layouts().iter().map(|l| l.type_name).collect();
        for n in &names {
            assert!(n.starts_with("atitude::") && n.contains(".v"), "{n}");
        }
        names.sort();
        names.dedup();
        assert_eq!(names.len(), layouts().len());
    }

    #[test]
    fn bincode_round_trip() {
        let mut e = Estimate::zeroed();
        e.header.step = 7;
        e.p_row_major[35] = 1.5;
        e.nis = f64::NAN;
        let cfg = bincode::config::standard().with_fixed_int_encoding();
        let bytes = bincode::encode_to_vec(e, cfg).expect("encodes");
        let (d, n): (Estimate, usize) = bincode::decode_from_slice(&bytes, cfg).expect("decodes");
        assert_eq!(n, bytes.len());
        assert_eq!(d.header, e.header);
        assert_eq!(d.p_row_major, e.p_row_major);
        assert!(d.nis.is_nan());
    }

    /// `docs/icd.md` carries the generated tables; regenerate with
    /// `ATITUDE_BLESS=1 cargo test -p atitude-msgs`.
    #[test]
    fn icd_document_matches_the_code() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/icd.md");
        let doc = std::fs::read_to_string(&path).expect("docs/icd.md exists");
        let (begin, end) = (
            "<!-- BEGIN GENERATED: do not edit, see crates/msgs -->\n",
            "<!-- END GENERATED -->",
        );
        let b = doc.find(begin).expect("BEGIN marker") + begin.len();
        let e = doc.find(end).expect("END marker");
        let want = icd_markdown();
        if std::env::var_os("ATITUDE_BLESS").is_some() {
            let new = format!("{}{}{}", &doc[..b], want, &doc[e..]);
            std::fs::write(&path, new).expect("write docs/icd.md");
            return;
        }
        assert!(
            doc[b..e] == want,
            "docs/icd.md is out of date with the message layouts: run ATITUDE_BLESS=1 cargo test -p atitude-msgs"
        );
    }
}
