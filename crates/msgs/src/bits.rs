//! Every bit field and special value that crosses a process boundary,
//! defined once: the code uses the constants, `docs/icd.md` and the Python
//! mirror list the tables ([`BIT_FIELDS`], [`VALUES`]).

/// One bit of a bit field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bit {
    pub name: &'static str,
    pub value: u32,
    pub doc: &'static str,
}

/// A bit field of a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BitField {
    /// `Message.field`.
    pub field: &'static str,
    /// The Python mirror's prefix for its constants.
    pub prefix: &'static str,
    pub bits: &'static [Bit],
}

macro_rules! bits {
    ($(
        $(#[doc = $mdoc:expr])*
        pub mod $m:ident ($field:literal, $prefix:literal) {
            $( $(#[doc = $doc:expr])* $name:ident = $v:expr ),* $(,)?
        }
    )*) => {
        $(
            $(#[doc = $mdoc])*
            pub mod $m {
                $( $(#[doc = $doc])* pub const $name: u32 = $v; )*
                /// This bit field, for documents and other languages.
                pub const FIELD: super::BitField = super::BitField {
                    field: $field,
                    prefix: $prefix,
                    bits: &[$(super::Bit {
                        name: stringify!($name),
                        value: $v,
                        doc: concat!($($doc),*),
                    }),*],
                };
            }
        )*

        /// Every bit field.
        pub const BIT_FIELDS: &[BitField] = &[$($m::FIELD),*];
    };
}

bits! {
    /// `Header.flags`.
    pub mod header_flags ("Header.flags", "FLAG") {
        /// The last message of the run on this topic.
        LAST = 1,
        /// A step marker that carries no data (a sensor between its
        /// samples); every payload field is zero.
        EMPTY = 2,
        /// On `progress` only: the recorder has found the loop idle and
        /// written its log out, so the file on disk holds every message
        /// published before `header.t_origin_mono_ns` (a restarted role of a
        /// lockstep run reads it to rebuild its state).
        FLUSHED = 4,
    }

    /// `Estimate.status`: what the filter did at this step.
    pub mod estimate_status ("Estimate.status", "STATUS") {
        /// The filter has been initialised from a first measurement.
        INITIALISED = 1,
        /// A horizon observation was used at this step.
        HORIZON_USED = 2,
        /// A Sun observation was used at this step.
        SUN_USED = 4,
        /// The gyro sample was rejected (non-finite or out of range); the
        /// filter propagated with the last good one.
        GYRO_REJECTED = 8,
        /// A horizon observation was rejected (non-finite, out of range or
        /// outside the NIS gate).
        HORIZON_REJECTED = 16,
        /// A Sun observation was rejected.
        SUN_REJECTED = 32,
        /// No horizon observation used for longer than
        /// `estimator.stale_after_s`: roll and pitch run on the gyro alone.
        HORIZON_STALE = 64,
        /// No Sun observation used for that long (a dropout or an eclipse):
        /// yaw runs on the gyro alone.
        SUN_STALE = 128,
        /// Gyro samples were missing before this one (realtime, the gyro was
        /// down): the filter coasted on the last good rate over the gap.
        GYRO_MISSING = 256,
        /// The integrity monitor tripped at this step: its step test found a
        /// gyro drift step and the state was corrected by it, or the
        /// innovations of the last `estimator.integrity_window` updates were
        /// too large for their covariance (the NIS test) or of one sign (the
        /// mean test) and the filter inflated its angle and drift covariance
        /// (docs/components/estimator.md).
        INTEGRITY_ALARM = 512,
        /// An observation was used again after its sensor had sent nothing
        /// (not even an invalid sample, as in eclipse) for longer than
        /// `estimator.stale_after_s` (realtime, the sensor was down): the
        /// estimate may jump here.
        REACQUIRED = 1024,
    }

    /// `Command.status`.
    pub mod command_status ("Command.status", "CMD") {
        /// Safe mode: the estimate was not usable (not initialised, or not
        /// finite), so the command is zero torque.
        SAFE = 1,
        /// The bounded correction: after an estimate jump (an integrity
        /// alarm, a sensor back after an outage, the filter started again,
        /// missed estimates or gyro samples) the body is turned back to
        /// `Z_ref` at a bounded rate (docs/components/controller.md).
        RECOVERY = 2,
    }

    /// `Command.saturated`: bit i set when axis i was clamped to the torque
    /// limit.
    pub mod command_saturated ("Command.saturated", "SATURATED") {
        /// Body x clamped.
        X = 1,
        /// Body y clamped.
        Y = 2,
        /// Body z clamped.
        Z = 4,
    }
}

/// A field that carries one of a few values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Value {
    /// `Message.field`.
    pub field: &'static str,
    /// The value, as a reader compares it.
    pub value: &'static str,
    pub meaning: &'static str,
}

/// `Truth.cmd_step` before the plant has applied a command.
pub const NO_COMMAND: u64 = u64::MAX;

/// Fields with special or enumerated values (the booleans are `u32` 0 or 1;
/// `Ready.role` carries a role name, one of [`crate::graph::ROLES`]).
pub const VALUES: &[Value] = &[
    Value {
        field: "Truth.in_eclipse",
        value: "0 / 1",
        meaning: "sunlit / in the Earth's shadow (when eclipses are modelled)",
    },
    Value {
        field: "Truth.cmd_step",
        value: "18446744073709551615 (u64::MAX)",
        meaning: "no command applied yet",
    },
    Value {
        field: "Truth.tick_mono_ns",
        value: "0",
        meaning: "lockstep (no clock tick)",
    },
    Value {
        field: "Horizon.valid",
        value: "0 / 1",
        meaning: "no observation / a valid roll and pitch",
    },
    Value {
        field: "Sun.valid",
        value: "0 / 1",
        meaning: "no observation (eclipse, dropout) / a valid yaw",
    },
];
