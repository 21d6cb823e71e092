"""A Foxglove WebSocket client that knows nothing of atitude: the
`websockets` package for the protocol (subprotocol foxglove.sdk.v1), the
`mcap-ros2-support` decoder for the ros2msg schemas the server advertises.

    foxglove_client.py URL MIN_MESSAGES TOPIC...

Connects (retrying until the server is up, at most 60 s), subscribes to
TOPICs, decodes messages until it has MIN_MESSAGES of each, disconnects, and prints
JSON: what was advertised, what was decoded per topic, the steps of the
estimates, the frames of the transforms.
"""

import json
import struct
import sys
import time

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from websockets.sync.client import connect

OP_MESSAGE_DATA = 0x01


def open_connection(url, deadline_s=60.0):
    t0 = time.monotonic()
    while True:
        try:
            return connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=5)
        except OSError:
            if time.monotonic() - t0 > deadline_s:
                raise
            time.sleep(0.05)  # the server is not listening yet


def main():
    url, want = sys.argv[1], int(sys.argv[2])
    topics = sys.argv[3:]
    factory = DecoderFactory()
    out = {
        "subprotocol": None,
        "server_name": None,
        "advertised": [],
        "decoded": {t: 0 for t in topics},
        "estimate_steps": [],
        "frames": [],
        "log_times_s": [],
    }
    decoders, topic_of = {}, {}
    with open_connection(url) as ws:
        run(ws, want, topics, factory, out, decoders, topic_of)
    out["log_times_s"] = [min(out["log_times_s"] or [0]), max(out["log_times_s"] or [0])]
    json.dump(out, sys.stdout, indent=1)
    print()


def run(ws, want, topics, factory, out, decoders, topic_of):
    out["subprotocol"] = ws.subprotocol
    subscribed = False
    t0 = time.monotonic()
    while min(out["decoded"].values()) < want:
        if time.monotonic() - t0 > 60:
            out["error"] = f"only {out['decoded']} messages in 60 s"
            break
        msg = ws.recv(timeout=60)
        if isinstance(msg, str):
            m = json.loads(msg)
            if m.get("op") == "serverInfo":
                out["server_name"] = m.get("name")
            elif m.get("op") == "advertise":
                subs = []
                for ch in m["channels"]:
                    out["advertised"].append(
                        {
                            "topic": ch["topic"],
                            "encoding": ch["encoding"],
                            "schemaName": ch["schemaName"],
                            "schemaEncoding": ch.get("schemaEncoding"),
                        }
                    )
                    if ch["topic"] in topics:
                        schema = Schema(
                            id=ch["id"],
                            name=ch["schemaName"],
                            encoding=ch["schemaEncoding"],
                            data=ch["schema"].encode(),
                        )
                        sub = len(decoders) + 1
                        decoders[sub] = factory.decoder_for(ch["encoding"], schema)
                        topic_of[sub] = ch["topic"]
                        subs.append({"id": sub, "channelId": ch["id"]})
                if subs and not subscribed:
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    subscribed = True
            continue
        if msg[0] != OP_MESSAGE_DATA:
            continue
        sub, log_time = struct.unpack_from("<IQ", msg, 1)
        if sub not in decoders:
            continue
        d = decoders[sub](msg[13:])
        topic = topic_of[sub]
        out["decoded"][topic] += 1
        out["log_times_s"].append(log_time / 1e9)
        if topic == "/atitude/estimate":
            out["estimate_steps"].append(d.header.step)
        if topic == "/atitude/tf":
            for tr in d.transforms:
                pair = [tr.header.frame_id, tr.child_frame_id]
                if pair not in out["frames"]:
                    out["frames"].append(pair)


if __name__ == "__main__":
    main()
