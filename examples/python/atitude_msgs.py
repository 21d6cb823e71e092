"""The atitude messages as ctypes structures, and the topic table.

GENERATED from crates/msgs (atitude_msgs::python_module); do not edit.
Regenerate with `ATITUDE_BLESS=1 cargo test --release -p atitude-msgs`.
Layouts, units and frames: docs/icd.md.
"""

import ctypes


# Header.flags
FLAG_LAST = 1  # The last message of the run on this topic.
FLAG_EMPTY = 2  # A step marker that carries no data (a sensor between its samples); every payload field is zero.
FLAG_FLUSHED = 4  # On `progress` only: the recorder has found the loop idle and written its log out, so the file on disk holds every message published before `header.t_origin_mono_ns` (a restarted role of a lockstep run reads it to rebuild its state).

# Estimate.status
STATUS_INITIALISED = 1  # The filter has been initialised from a first measurement.
STATUS_HORIZON_USED = 2  # A horizon observation was used at this step.
STATUS_SUN_USED = 4  # A Sun observation was used at this step.
STATUS_GYRO_REJECTED = 8  # The gyro sample was rejected (non-finite or out of range); the filter propagated with the last good one.
STATUS_HORIZON_REJECTED = 16  # A horizon observation was rejected (non-finite, out of range or outside the NIS gate).
STATUS_SUN_REJECTED = 32  # A Sun observation was rejected.
STATUS_HORIZON_STALE = 64  # No horizon observation used for longer than `estimator.stale_after_s`: roll and pitch run on the gyro alone.
STATUS_SUN_STALE = 128  # No Sun observation used for that long (a dropout or an eclipse): yaw runs on the gyro alone.
STATUS_GYRO_MISSING = 256  # Gyro samples were missing before this one (realtime, the gyro was down): the filter coasted on the last good rate over the gap.
STATUS_INTEGRITY_ALARM = 512  # The integrity monitor tripped at this step: its step test found a gyro drift step and the state was corrected by it, or the innovations of the last `estimator.integrity_window` updates were too large for their covariance (the NIS test) or of one sign (the mean test) and the filter inflated its angle and drift covariance (docs/components/estimator.md).
STATUS_REACQUIRED = 1024  # An observation was used again after its sensor had sent nothing (not even an invalid sample, as in eclipse) for longer than `estimator.stale_after_s` (realtime, the sensor was down): the estimate may jump here.

# Command.status
CMD_SAFE = 1  # Safe mode: the estimate was not usable (not initialised, or not finite), so the command is zero torque.
CMD_RECOVERY = 2  # The bounded correction: after an estimate jump (an integrity alarm, a sensor back after an outage, the filter started again, missed estimates or gyro samples) the body is turned back to `Z_ref` at a bounded rate (docs/components/controller.md).

# Command.saturated
SATURATED_X = 1  # Body x clamped.
SATURATED_Y = 2  # Body y clamped.
SATURATED_Z = 4  # Body z clamped.

# Truth.cmd_step before the plant has applied a command
NO_COMMAND = 18446744073709551615

class Header(ctypes.Structure):
    """`atitude::Header.v1`, 48 bytes."""

    _fields_ = [
        ("seq", ctypes.c_uint64),  # 1
        ("step", ctypes.c_uint64),  # 1
        ("t_sim_ns", ctypes.c_uint64),  # ns
        ("t_pub_mono_ns", ctypes.c_uint64),  # ns
        ("t_origin_mono_ns", ctypes.c_uint64),  # ns
        ("flags", ctypes.c_uint32),  # bits
        ("_pad", ctypes.c_uint32),  # -
    ]


class Truth(ctypes.Structure):
    """`atitude::Truth.v2` on `atitude/truth`, 288 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("q_bi", ctypes.c_double * 4),  # 1
        ("omega_bi_b_rps", ctypes.c_double * 3),  # rad/s
        ("omega_bo_b_rps", ctypes.c_double * 3),  # rad/s
        ("angles_bo_rad", ctypes.c_double * 3),  # rad
        ("h_wheel_b_nms", ctypes.c_double * 3),  # N m s
        ("sun_b", ctypes.c_double * 3),  # 1
        ("torque_dist_b_nm", ctypes.c_double * 3),  # N m
        ("torque_applied_b_nm", ctypes.c_double * 3),  # N m
        ("tick_mono_ns", ctypes.c_uint64),  # ns
        ("cmd_step", ctypes.c_uint64),  # 1
        ("cmd_recv_mono_ns", ctypes.c_uint64),  # ns
        ("cmd_origin_mono_ns", ctypes.c_uint64),  # ns
        ("in_eclipse", ctypes.c_uint32),  # bool
        ("_pad", ctypes.c_uint32),  # -
    ]

    TOPIC = "atitude/truth"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Truth.v2"


class Gyro(ctypes.Structure):
    """`atitude::Gyro.v1` on `atitude/gyro`, 72 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("rate_b_rps", ctypes.c_double * 3),  # rad/s
    ]

    TOPIC = "atitude/gyro"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Gyro.v1"


class GyroTruth(ctypes.Structure):
    """`atitude::GyroTruth.v1` on `atitude/gyro_truth`, 72 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("drift_b_rps", ctypes.c_double * 3),  # rad/s
    ]

    TOPIC = "atitude/gyro_truth"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::GyroTruth.v1"


class Horizon(ctypes.Structure):
    """`atitude::Horizon.v1` on `atitude/horizon`, 72 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("roll_rad", ctypes.c_double),  # rad
        ("pitch_rad", ctypes.c_double),  # rad
        ("valid", ctypes.c_uint32),  # bool
        ("_pad", ctypes.c_uint32),  # -
    ]

    TOPIC = "atitude/horizon"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Horizon.v1"


class Sun(ctypes.Structure):
    """`atitude::Sun.v1` on `atitude/sun`, 88 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("yaw_rad", ctypes.c_double),  # rad
        ("sun_b", ctypes.c_double * 3),  # 1
        ("valid", ctypes.c_uint32),  # bool
        ("_pad", ctypes.c_uint32),  # -
    ]

    TOPIC = "atitude/sun"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Sun.v1"


class Estimate(ctypes.Structure):
    """`atitude::Estimate.v1` on `atitude/estimate`, 448 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("angles_rad", ctypes.c_double * 3),  # rad
        ("drift_b_rps", ctypes.c_double * 3),  # rad/s
        ("p_row_major", ctypes.c_double * 36),  # rad², rad²/s, rad²/s²
        ("rate_cal_b_rps", ctypes.c_double * 3),  # rad/s
        ("innovation_rad", ctypes.c_double * 3),  # rad
        ("nis", ctypes.c_double),  # 1
        ("n_obs", ctypes.c_uint32),  # 1
        ("status", ctypes.c_uint32),  # bits
    ]

    TOPIC = "atitude/estimate"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Estimate.v1"


class Command(ctypes.Structure):
    """`atitude::Command.v2` on `atitude/command`, 104 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("torque_b_nm", ctypes.c_double * 3),  # N m
        ("torque_unsat_b_nm", ctypes.c_double * 3),  # N m
        ("saturated", ctypes.c_uint32),  # bits
        ("status", ctypes.c_uint32),  # bits
    ]

    TOPIC = "atitude/command"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Command.v2"


class Ready(ctypes.Structure):
    """`atitude::Ready.v1` on `atitude/ready`, 72 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("role", ctypes.c_uint8 * 16),  # ascii
        ("pid", ctypes.c_uint32),  # 1
        ("_pad", ctypes.c_uint32),  # -
    ]

    TOPIC = "atitude/ready"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Ready.v1"


class Progress(ctypes.Structure):
    """`atitude::Progress.v1` on `atitude/progress`, 56 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("records", ctypes.c_uint64),  # 1
    ]

    TOPIC = "atitude/progress"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Progress.v1"


class Consumed(ctypes.Structure):
    """`atitude::Consumed.v1` on `atitude/consumed`, 64 bytes, align 8."""

    _fields_ = [
        ("header", Header),
        ("role", ctypes.c_uint8 * 16),  # ascii
    ]

    TOPIC = "atitude/consumed"

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name."""
        return "atitude::Consumed.v1"


# Service settings of every topic (docs/runtime.md §2). `depth_periods`
# > 0: subscriber buffer = depth_periods·Q + 4, Q = base steps per queue
# unit (the control period in lockstep); else `fixed_depth`.
TOPICS = {
    "atitude/truth": dict(type=Truth, max_publishers=2, max_subscribers=8, history=0, depth_periods=3, fixed_depth=0, event="atitude/truth.ev", event_max_notifiers=6, event_max_listeners=10),
    "atitude/gyro": dict(type=Gyro, max_publishers=2, max_subscribers=6, history=0, depth_periods=3, fixed_depth=0, event="atitude/gyro.ev", event_max_notifiers=6, event_max_listeners=8),
    "atitude/gyro_truth": dict(type=GyroTruth, max_publishers=2, max_subscribers=4, history=0, depth_periods=3, fixed_depth=0, event="atitude/gyro_truth.ev", event_max_notifiers=6, event_max_listeners=6),
    "atitude/horizon": dict(type=Horizon, max_publishers=2, max_subscribers=6, history=0, depth_periods=3, fixed_depth=0, event="atitude/horizon.ev", event_max_notifiers=6, event_max_listeners=8),
    "atitude/sun": dict(type=Sun, max_publishers=2, max_subscribers=6, history=0, depth_periods=3, fixed_depth=0, event="atitude/sun.ev", event_max_notifiers=6, event_max_listeners=8),
    "atitude/estimate": dict(type=Estimate, max_publishers=2, max_subscribers=6, history=0, depth_periods=3, fixed_depth=0, event="atitude/estimate.ev", event_max_notifiers=6, event_max_listeners=8),
    "atitude/command": dict(type=Command, max_publishers=2, max_subscribers=6, history=0, depth_periods=3, fixed_depth=0, event="atitude/command.ev", event_max_notifiers=6, event_max_listeners=8),
    "atitude/ready": dict(type=Ready, max_publishers=12, max_subscribers=12, history=16, depth_periods=0, fixed_depth=16, event="atitude/ready.ev", event_max_notifiers=14, event_max_listeners=14),
    "atitude/progress": dict(type=Progress, max_publishers=12, max_subscribers=12, history=1, depth_periods=0, fixed_depth=4, event="atitude/progress.ev", event_max_notifiers=14, event_max_listeners=14),
    "atitude/consumed": dict(type=Consumed, max_publishers=12, max_subscribers=4, history=0, depth_periods=3, fixed_depth=0, event="atitude/consumed.ev", event_max_notifiers=14, event_max_listeners=6),
}

# The loop's roles in start order (docs/icd.md): what each publishes, the
# inputs that drive it and those it samples, its exit code in `atitude run`.
ROLES = {
    "recorder": dict(publishes=["atitude/progress", "atitude/ready"], drives=["atitude/truth", "atitude/gyro", "atitude/gyro_truth", "atitude/horizon", "atitude/sun", "atitude/estimate", "atitude/command"], samples=[], restartable=False, exit_code=3),
    "plant": dict(publishes=["atitude/truth"], drives=["atitude/command"], samples=["atitude/progress", "atitude/ready", "atitude/consumed"], restartable=False, exit_code=4),
    "gyro": dict(publishes=["atitude/gyro", "atitude/gyro_truth", "atitude/ready"], drives=["atitude/truth"], samples=[], restartable=True, exit_code=5),
    "horizon": dict(publishes=["atitude/horizon", "atitude/ready"], drives=["atitude/truth"], samples=[], restartable=True, exit_code=6),
    "sun": dict(publishes=["atitude/sun", "atitude/ready"], drives=["atitude/truth"], samples=[], restartable=True, exit_code=7),
    "estimator": dict(publishes=["atitude/estimate", "atitude/ready"], drives=["atitude/gyro", "atitude/horizon", "atitude/sun"], samples=[], restartable=True, exit_code=8),
    "controller": dict(publishes=["atitude/command", "atitude/ready"], drives=["atitude/estimate"], samples=[], restartable=True, exit_code=9),
}

# Settings shared by every topic.
MAX_NODES = 32
SUBSCRIBER_MAX_BORROWED_SAMPLES = 2
SAFE_OVERFLOW = True


def depth(topic: str, q: int) -> int:
    """Subscriber buffer size of `topic` for Q base steps per queue unit."""
    t = TOPICS[topic]
    return t["fixed_depth"] if t["fixed_depth"] > 0 else t["depth_periods"] * max(q, 1) + 4
