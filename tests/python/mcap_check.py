"""Read an atitude flight log with the `mcap` and `mcap-ros2-support`
packages only (no atitude code), and print what it holds as JSON.

    mcap_check.py FLIGHT_MCAP [TRAJECTORY_CSV [FOXGLOVE_LAYOUT]]

Every message of every channel is decoded from its ros2msg schema and CDR.
With a trajectory, the decoded truth angles, estimated angles and commands
are compared with its columns, bit for bit. A file cut short (a crash) is
read up to its last whole record; what stopped the reader is reported as
`tail_error`. With a layout, every message path its panels plot
(`/topic.field[i]`) is looked up in the first decoded message of its
channel: the ones that do not resolve to a number are listed.
"""

import csv
import json
import math
import struct
import sys

from mcap.reader import NonSeekingReader
from mcap_ros2.decoder import DecoderFactory

DEG = math.pi / 180.0  # as atitude's model::DEG: π/180, divided by
NO_COMMAND = 2**64 - 1  # Truth.cmd_step before the first command
FLAG_EMPTY = 2


def bits(x):
    return struct.pack("<d", x)


def read(path):
    channels, metadata, by_topic = {}, {}, {}
    stamps_match, stamped = 0, 0
    tail_error = None
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            # file order: sorting by log time would read the whole file before
            # yielding anything, and a file cut short would yield nothing
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=False
            ):
                c = channels.setdefault(
                    channel.topic,
                    {
                        "count": 0,
                        "schema": schema.name,
                        "schema_encoding": schema.encoding,
                        "message_encoding": channel.message_encoding,
                        "last_log_time_s": 0.0,
                        "last_log_time_ns": 0,
                    },
                )
                c["count"] += 1
                c["last_log_time_s"] = max(c["last_log_time_s"], message.log_time / 1e9)
                c["last_log_time_ns"] = max(c["last_log_time_ns"], message.log_time)
                header = getattr(decoded, "header", None)
                if header is not None and hasattr(header, "t_sim_ns"):
                    stamped += 1
                    stamps_match += (
                        message.log_time == header.t_sim_ns
                        and message.publish_time == header.t_pub_mono_ns
                    )
                by_topic.setdefault(channel.topic, []).append(decoded)
        except Exception as e:  # a file cut short: report what stopped us
            tail_error = f"{type(e).__name__}: {e}"
    with open(path, "rb") as f:
        try:
            for m in NonSeekingReader(f).iter_metadata():
                metadata[m.name] = dict(m.metadata)
        except Exception:
            pass
    return channels, metadata, by_topic, stamped, stamps_match, tail_error


def compare(by_topic, trajectory):
    truth = {m.header.step: m for m in by_topic.get("/atitude/truth", [])}
    est = {m.header.step: m for m in by_topic.get("/atitude/estimate", [])}
    cmd = {
        m.header.step: m
        for m in by_topic.get("/atitude/command", [])
        if not m.header.flags & FLAG_EMPTY
    }
    out = {
        "rows": 0,
        "truth_angles": {"compared": 0, "different": 0},
        "estimated_angles": {"compared": 0, "different": 0},
        "commands": {"compared": 0, "different": 0, "momentum_limited": 0},
        "first_difference": None,
    }

    def check(what, row, col, decoded):
        o = out[what]
        o["compared"] += 1
        if bits(float(row[col])) != bits(decoded):
            o["different"] += 1
            if out["first_difference"] is None:
                out["first_difference"] = f"{what} {col} t={row['t_s']}: csv {row[col]} decoded {decoded!r}"

    with open(trajectory, newline="") as f:
        rows = list(csv.DictReader(f))
    out["rows"] = len(rows)
    for k, row in enumerate(rows):
        t = truth.get(k)
        e = est.get(k)
        if t is None or e is None:
            continue
        for i, axis in enumerate(["roll", "pitch", "yaw"]):
            check("truth_angles", row, f"{axis}_deg", t.angles_bo_rad[i] / DEG)
            check("estimated_angles", row, f"{axis}_est_deg", e.angles_rad[i] / DEG)
        c = cmd.get(t.cmd_step) if t.cmd_step != NO_COMMAND else None
        if c is None or k == 0:
            continue
        prev = rows[k - 1]
        for i, axis in enumerate("xyz"):
            applied = float(row[f"u{axis}_nm"])
            commanded = c.torque_b_nm[i]
            # the plant applies the command as it is, except on a wheel at
            # its momentum limit that the command would drive further (0)
            h = float(prev[f"h{axis}_nms"])
            if applied == 0.0 and commanded != 0.0 and h * commanded < 0.0:
                out["commands"]["momentum_limited"] += 1
                continue
            check("commands", row, f"u{axis}_nm", commanded)
    return out


def resolve(by_topic, path):
    """The number `path` (`/topic.field[i]`) names in the first message of
    its channel, or None."""
    topic, _, rest = path.partition(".")
    msgs = by_topic.get(topic)
    if not msgs:
        return None
    x = msgs[0]
    for part in rest.split("."):
        name, _, index = part.partition("[")
        x = getattr(x, name, None)
        if x is None:
            return None
        if index:
            i = int(index.rstrip("]"))
            if not isinstance(x, (list, tuple)) or i >= len(x):
                return None
            x = x[i]
    return x if isinstance(x, (int, float)) else None


def layout_paths(layout):
    with open(layout) as f:
        config = json.load(f)["configById"]
    return [p["value"] for panel in config.values() for p in panel.get("paths", [])]


def main():
    path = sys.argv[1]
    channels, metadata, by_topic, stamped, stamps_match, tail_error = read(path)
    report = {
        "channels": channels,
        "metadata": metadata,
        "stamped": stamped,
        "stamps_match": stamps_match,
        "tail_error": tail_error,
        "tf_frames": sorted(
            {
                (tr.header.frame_id, tr.child_frame_id)
                for m in by_topic.get("/atitude/tf", [])
                for tr in m.transforms
            }
        ),
    }
    if len(sys.argv) > 2:
        report["compare"] = compare(by_topic, sys.argv[2])
    if len(sys.argv) > 3:
        paths = layout_paths(sys.argv[3])
        report["layout_paths"] = len(paths)
        report["layout_unresolved"] = [p for p in paths if resolve(by_topic, p) is None]
    json.dump(report, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
