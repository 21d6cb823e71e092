//! The messages as ROS 2 types, for the MCAP flight log and the live view:
//! a `ros2msg` schema per payload, generated from its layout, and the CDR
//! encoding of a message.
//!
//! Every payload is `#[repr(C)]`, little-endian, with every field at an
//! offset that is a multiple of its size and every padding byte an explicit
//! field: that is exactly the XCDR1 layout of a struct of those fields (CDR
//! aligns each primitive to its size from the start of the data, after the
//! 4-byte encapsulation header, and fixed-size arrays carry no length). So
//! the CDR form of a message is [`CDR_LE`] followed by its raw bytes, and
//! decoders that know nothing of atitude (Foxglove, Lichtblick,
//! PlotJuggler, the `mcap-ros2-support` package) read it from the schema.
//! `tests/telemetry.rs` checks that with the Python decoder.
//!
//! Beside the loop's topics, the log carries a few derived channels for
//! viewers: the attitude as `tf2_msgs/msg/TFMessage` (orbit frame → body,
//! true and estimated), the paper's figures in degrees (the angles, the
//! body rates, the estimation error with the filter's ±3σ), and the
//! latency of every hop of the graph. Their encoders are here too.

use core::fmt::Write as _;

use crate::layout::Kind;
use crate::{TopicId, layout_of};

/// The CDR encapsulation header of little-endian plain CDR (XCDR1).
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The ROS 2 package the types are in.
pub const PACKAGE: &str = "atitude_msgs";

/// A schema: its name (`atitude_msgs/msg/Truth`) and its `ros2msg` text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schema {
    pub name: String,
    pub text: String,
}

fn ros2_type(k: Kind) -> &'static str {
    match k {
        Kind::F64 => "float64",
        Kind::U64 => "uint64",
        Kind::U32 => "uint32",
        Kind::U8 => "uint8",
    }
}

/// A field name as ROS 2 allows it (lowercase, starting with a letter):
/// the explicit padding `_pad` is `pad`.
fn ros2_name(rust: &str) -> &str {
    rust.trim_start_matches('_')
}

const SEPARATOR: &str =
    "================================================================================";

/// The `Header` type, shared by every message.
fn header_text() -> String {
    let mut s = String::new();
    for f in crate::Header::fields_at(0) {
        let name = f.name.trim_start_matches("header.");
        let _ = writeln!(
            s,
            "{} {}  # {}{}",
            ros2_type(f.kind),
            ros2_name(name),
            f.unit,
            if f.doc.is_empty() {
                String::new()
            } else {
                format!(" — {}", f.doc)
            }
        );
    }
    s
}

/// The schema of `topic`'s payload, generated from its layout: the fields
/// in order, the header as a nested `atitude_msgs/Header`, units and
/// meanings as comments.
pub fn schema(topic: TopicId) -> Schema {
    let l = layout_of(topic);
    let mut text = format!(
        "# {} on {} ({} bytes): docs/icd.md\n{PACKAGE}/Header header\n",
        l.type_name, l.topic.name, l.size
    );
    for f in l.fields.iter().filter(|f| !f.name.starts_with("header.")) {
        let ty = if f.count == 1 {
            ros2_type(f.kind).to_string()
        } else {
            format!("{}[{}]", ros2_type(f.kind), f.count)
        };
        let _ = writeln!(
            text,
            "{ty} {}  # [{}] {}",
            ros2_name(f.name),
            f.unit,
            f.doc.replace('\n', " ")
        );
    }
    let _ = write!(
        text,
        "{SEPARATOR}\nMSG: {PACKAGE}/Header\n{}",
        header_text()
    );
    Schema {
        name: format!("{PACKAGE}/msg/{}", l.rust_name),
        text,
    }
}

/// The CDR form of a message's raw bytes.
pub fn cdr(raw: &[u8]) -> Vec<u8> {
    let mut v = Vec::with_capacity(4 + raw.len());
    v.extend_from_slice(&CDR_LE);
    v.extend_from_slice(raw);
    v
}

/// The raw bytes of a CDR message written by [`cdr`], if it has the header.
pub fn raw(cdr: &[u8]) -> Option<&[u8]> {
    cdr.strip_prefix(&CDR_LE[..])
}

/// A little-endian CDR writer: every primitive aligned to its size from the
/// start of the data (after the encapsulation header).
#[derive(Debug, Default)]
struct Cdr(Vec<u8>);

impl Cdr {
    fn new() -> Self {
        Self(CDR_LE.to_vec())
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn u32(&mut self, x: u32) {
        self.align(4);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn i32(&mut self, x: i32) {
        self.align(4);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.align(8);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u64(&mut self, x: u64) {
        self.align(8);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
}

/// `tf2_msgs/msg/TFMessage`, as Foxglove's 3D panel reads it.
pub fn tf_schema() -> Schema {
    let text = format!(
        "geometry_msgs/TransformStamped[] transforms\n\
{SEPARATOR}\nMSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n\
{SEPARATOR}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
{SEPARATOR}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n\
{SEPARATOR}\nMSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n\
{SEPARATOR}\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n\
{SEPARATOR}\nMSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    );
    Schema {
        name: "tf2_msgs/msg/TFMessage".into(),
        text,
    }
}

/// The frame of the orbit (the parent of the bodies).
pub const ORBIT_FRAME: &str = "orbit";
/// The true body.
pub const BODY_FRAME: &str = "body";
/// The body as the filter estimates it.
pub const BODY_ESTIMATED_FRAME: &str = "body_estimated";

/// A TFMessage: each `(parent, child, q_wxyz)` a transform of `child`
/// relative to `parent` at `t_ns` (simulated), rotated by the unit
/// quaternion `q_wxyz` (scalar first), with no translation.
pub fn tf(t_ns: u64, transforms: &[(&str, &str, [f64; 4])]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.u32(transforms.len() as u32);
    for (parent, child, q) in transforms {
        c.i32((t_ns / 1_000_000_000) as i32);
        c.u32((t_ns % 1_000_000_000) as u32);
        c.string(parent);
        c.string(child);
        for x in [0.0; 3] {
            c.f64(x);
        }
        for x in [q[1], q[2], q[3], q[0]] {
            c.f64(x);
        }
    }
    c.0
}

/// `atitude_msgs/msg/Figures`: one base step of the paper's figures in
/// its units (degrees), so that a viewer plots them with no conversion:
/// the true angles (Fig. 2), the true body rates relative to I (Fig. 3),
/// the filter's estimation error with its ±3σ (Fig. 4).
pub fn figures_schema() -> Schema {
    Schema {
        name: format!("{PACKAGE}/msg/Figures"),
        text: "# one base step of the paper's figures, in degrees\n\
uint64 step\nfloat64 t_s  # [s] simulated time\n\
float64[3] angles_deg  # [deg] true roll, pitch, yaw of B relative to O (Fig. 2)\n\
float64[3] rate_bi_deg_s  # [deg/s] true body rate relative to I, in B (Fig. 3)\n\
float64[3] angles_estimated_deg  # [deg] the filter's roll, pitch, yaw\n\
float64[3] error_deg  # [deg] estimate − truth (Fig. 4)\n\
float64[3] sigma_deg  # [deg] the filter's √P of the angles\n\
float64[3] three_sigma_deg  # [deg] +3·√P\n\
float64[3] minus_three_sigma_deg  # [deg] −3·√P\n"
            .into(),
    }
}

/// One step of [`figures_schema`], from the truth's angles and body rate
/// and the estimate's angles and √P (radians, rad/s).
pub fn figures(
    step: u64,
    t_s: f64,
    angles_rad: [f64; 3],
    rate_bi_rps: [f64; 3],
    estimated_rad: [f64; 3],
    sigma_rad: [f64; 3],
) -> Vec<u8> {
    let deg = 180.0 / core::f64::consts::PI;
    let mut c = Cdr::new();
    c.u64(step);
    c.f64(t_s);
    let groups: [[f64; 3]; 7] = [
        angles_rad.map(|a| a * deg),
        rate_bi_rps.map(|w| w * deg),
        estimated_rad.map(|a| a * deg),
        core::array::from_fn(|i| (estimated_rad[i] - angles_rad[i]) * deg),
        sigma_rad.map(|s| s * deg),
        sigma_rad.map(|s| 3.0 * s * deg),
        sigma_rad.map(|s| -3.0 * s * deg),
    ];
    for g in groups {
        for x in g {
            c.f64(x);
        }
    }
    c.0
}

/// The name of a hop (the graph's edge from `input` into `role`) in
/// [`latency_schema`]: `truth_to_gyro`, …
pub fn hop_name(input: TopicId, role: &str) -> String {
    format!("{}_to_{role}", input.short())
}

/// `atitude_msgs/msg/Latency`: the latency of every hop of the graph over
/// one control period, and the end to end; `hops` names them
/// (`truth_to_gyro`, …).
pub fn latency_schema(hops: &[String]) -> Schema {
    let mut text = String::from(
        "# the latency of every hop of the loop's graph over one control period \
(publish time of the output − publish time of the input, CLOCK_MONOTONIC); NaN: no sample\n\
uint64 step  # the period's first base step\nfloat64 t_s  # [s] simulated time\n",
    );
    for h in hops {
        let _ = writeln!(text, "float64 {h}_max_us  # [µs] the period's largest");
        let _ = writeln!(text, "float64 {h}_mean_us  # [µs] the period's mean");
    }
    text.push_str(
        "float64 end_to_end_max_us  # [µs] truth → command received by the clock, the period's largest\n",
    );
    Schema {
        name: format!("{PACKAGE}/msg/Latency"),
        text,
    }
}

/// A Latency message: per hop its max and mean, in [`latency_schema`]'s
/// order, then the end to end.
pub fn latency(step: u64, t_s: f64, max: &[f64], mean: &[f64], end_to_end: f64) -> Vec<u8> {
    let mut c = Cdr::new();
    c.u64(step);
    c.f64(t_s);
    for (a, b) in max.iter().zip(mean) {
        c.f64(*a);
        c.f64(*b);
    }
    c.f64(end_to_end);
    c.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Estimate, Layout};

    #[test]
    fn a_schema_lists_every_field_and_the_cdr_form_is_the_raw_bytes() {
        let s = schema(TopicId::Estimate);
        assert_eq!(s.name, "atitude_msgs/msg/Estimate");
        assert!(
            s.text.contains("atitude_msgs/Header header\n"),
            "{}",
            s.text
        );
        assert!(s.text.contains("float64[36] p_row_major"), "{}", s.text);
        assert!(
            s.text.contains("\nMSG: atitude_msgs/Header\nuint64 seq"),
            "{}",
            s.text
        );
        // padding has a ROS 2 name
        let t = schema(TopicId::Truth);
        assert!(t.text.contains("uint32 pad  #"), "{}", t.text);
        assert!(!t.text.contains(" _pad"), "{}", t.text);
        let mut e = Estimate::zeroed();
        e.header.step = 9;
        e.nis = 1.5;
        let c = cdr(e.as_bytes());
        assert_eq!(&c[..4], &CDR_LE);
        assert_eq!(raw(&c), Some(e.as_bytes()));
        assert_eq!(c.len(), 4 + Estimate::size());
    }

    #[test]
    fn a_tf_message_aligns_its_doubles_after_the_strings() {
        let m = tf(
            1_500_000_000,
            &[(ORBIT_FRAME, BODY_FRAME, [1.0, 0.0, 0.0, 0.0])],
        );
        // count, sec, nanosec, "orbit\0" (4 + 6), pad to 4, "body\0" (4 + 5),
        // pad to 8, 7 doubles
        let data = &m[4..];
        assert_eq!(u32::from_le_bytes(data[0..4].try_into().unwrap()), 1);
        assert_eq!(i32::from_le_bytes(data[4..8].try_into().unwrap()), 1);
        assert_eq!(
            u32::from_le_bytes(data[8..12].try_into().unwrap()),
            500_000_000
        );
        assert_eq!(&data[16..22], b"orbit\0");
        assert_eq!(u32::from_le_bytes(data[24..28].try_into().unwrap()), 5);
        assert_eq!(&data[28..33], b"body\0");
        assert_eq!(data.len(), 40 + 7 * 8);
        let w = f64::from_le_bytes(data[data.len() - 8..].try_into().unwrap());
        assert_eq!(w, 1.0);
    }
}
