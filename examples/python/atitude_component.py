"""What any atitude component written in Python needs: the run's iceoryx2
domain, the topics opened with the loop's exact service settings, the
readiness announcement and a checked, ordered input. The lockstep protocol
these helpers follow is docs/runtime.md §2-§7; the layouts are docs/icd.md.
"""

import ctypes
import os
import signal
import sys
import time

import iceoryx2 as iox2

import atitude_msgs as m

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib


class ComponentError(Exception):
    """A failure that ends the component with exit code 1 and one clear line."""


def monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def load_scenario(path: str) -> dict:
    """The run's resolved scenario (the launcher writes every key)."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ComponentError(f"scenario {path}: {e}") from e


def queue_steps(sc: dict) -> int:
    """Q of docs/runtime.md §8: base steps per queue unit."""
    rate_hz = sc["plant"]["rate_hz"]
    ctl = max(1, round(sc["controller"]["period_s"] * rate_hz))
    if sc.get("clock", "lockstep") == "realtime":
        ticks_per_wall_s = rate_hz * sc["runtime"]["pace"]
        ctl = max(ctl, int(-(-0.25 * ticks_per_wall_s // 1)))
    return ctl


class Component:
    """One process of the loop: a node named after its role in the run's domain."""

    def __init__(self, role: str, domain: str, sc: dict):
        self.role = role
        self.domain = domain
        self.q = queue_steps(sc)
        # realtime: gaps are counted, not fatal, as in the Rust roles
        self.realtime = sc.get("clock", "lockstep") == "realtime"
        self.timeout_s = sc["runtime"]["timeout_s"]
        self.startup_timeout_s = sc["runtime"]["startup_timeout_s"]
        self.terminated = False
        signal.signal(signal.SIGTERM, self._terminate)
        signal.signal(signal.SIGINT, self._terminate)
        iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
        cfg = iox2.config.default()
        cfg.global_cfg.prefix = iox2.FileName.new(f"{domain}_")
        cfg.global_cfg.root_path = iox2.Path.new(f"/tmp/atitude-iox/{domain}/")
        try:
            self.node = (
                iox2.NodeBuilder.new()
                .name(iox2.NodeName.new(role))
                .config(cfg)
                .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                .create(iox2.ServiceType.Ipc)
            )
        except Exception as e:
            raise ComponentError(f"creating node `{role}` in domain `{domain}`: {e!r}") from e

    def _terminate(self, signum, _frame):
        self.terminated = True

    def _service(self, topic: str):
        t = m.TOPICS[topic]
        d = m.depth(topic, self.q)
        try:
            svc = (
                self.node.service_builder(iox2.ServiceName.new(topic))
                .publish_subscribe(t["type"])
                .max_publishers(t["max_publishers"])
                .max_subscribers(t["max_subscribers"])
                .history_size(t["history"])
                .subscriber_max_buffer_size(d)
                .subscriber_max_borrowed_samples(m.SUBSCRIBER_MAX_BORROWED_SAMPLES)
                .enable_safe_overflow(m.SAFE_OVERFLOW)
                .max_nodes(m.MAX_NODES)
                .open_or_create()
            )
            ev = (
                self.node.service_builder(iox2.ServiceName.new(t["event"]))
                .event()
                .max_notifiers(t["event_max_notifiers"])
                .max_listeners(t["event_max_listeners"])
                .max_nodes(m.MAX_NODES)
                .open_or_create()
            )
        except Exception as e:
            raise ComponentError(
                f"topic `{topic}`: cannot open the service as `{t['type'].type_name()}` "
                f"({ctypes.sizeof(t['type'])} bytes): {e!r}"
            ) from e
        return svc, ev, d

    def input(self, topic: str) -> "Input":
        svc, ev, d = self._service(topic)
        return Input(
            topic,
            svc.subscriber_builder().buffer_size(d).create(),
            ev.listener_builder().create(),
            tolerate_gaps=self.realtime,
        )

    def output(self, topic: str) -> "Output":
        svc, ev, _ = self._service(topic)
        return Output(topic, svc.publisher_builder().create(), ev.notifier_builder().create())

    def announce_until_first(self, inp: "Input") -> None:
        """Publish Ready every 20 ms until the first message arrives on `inp`."""
        ready = self.output("atitude/ready")
        msg = m.Ready()
        name = self.role.encode()[:16]
        msg.role[: len(name)] = name
        msg.pid = os.getpid()
        deadline = time.monotonic() + self.startup_timeout_s
        while not inp.poll():
            if self.terminated:
                raise ComponentError(f"{self.role}: terminated during start-up")
            if time.monotonic() > deadline:
                raise ComponentError(
                    f"{self.role}: no message on topic `{inp.topic}` for step 0 within "
                    f"{self.startup_timeout_s} s (is its publisher alive?)"
                )
            ready.publish(msg)
            ready.flush()
            inp.wait(0.02)

    def next_message(self, inp: "Input"):
        """The next message of `inp` in order, waiting up to the run's timeout."""
        deadline = time.monotonic() + self.timeout_s
        while True:
            msg = inp.pop()
            if msg is not None:
                return msg
            if self.terminated:
                raise ComponentError(f"{self.role}: terminated")
            if time.monotonic() > deadline:
                raise ComponentError(
                    f"{self.role}: no message on topic `{inp.topic}` for step {inp.next_step} "
                    f"within {self.timeout_s} s (is its publisher alive?)"
                )
            inp.wait(0.1)
            inp.poll()


class Input:
    """A stream input: messages queued in arrival order, checked for sequence and step.

    In lockstep a gap in the sequence or the steps is an error. In realtime
    (`tolerate_gaps`), as in the Rust roles (docs/runtime.md §17.5): messages
    lost to a full queue or a dead publisher are counted in `lost`, steps may
    jump forward, and a publisher whose sequence starts again at a later step
    (a restarted component rejoining the loop) is counted in `restarts`.
    """

    def __init__(self, topic, subscriber, listener, tolerate_gaps=False):
        self.topic = topic
        self.type = m.TOPICS[topic]["type"]
        self.subscriber = subscriber
        self.listener = listener
        self.queue = []
        self.next_step = 0
        self.next_seq = None
        self.tolerate_gaps = tolerate_gaps
        self.lost = 0
        self.restarts = 0

    def wait(self, seconds: float) -> None:
        self.listener.timed_wait(iox2.Duration.from_secs_f64(seconds))

    def poll(self) -> int:
        """Take every pending event and every received message; how many arrived."""
        self.listener.try_wait()
        n = 0
        while True:
            sample = self.subscriber.receive()
            if sample is None:
                return n
            msg = self.type()
            ctypes.memmove(ctypes.byref(msg), sample.payload_ptr, ctypes.sizeof(msg))
            sample.delete()
            self._check(msg)
            self.queue.append(msg)
            n += 1

    def _check(self, msg) -> None:
        h = msg.header
        if self.next_seq is not None and h.seq != self.next_seq:
            if self.tolerate_gaps and h.seq > self.next_seq:
                self.lost += h.seq - self.next_seq
            elif self.tolerate_gaps and h.step >= self.next_step:
                self.restarts += 1
                print(
                    f"topic `{self.topic}`: publisher restarted: sequence starts again at seq {h.seq}, step {h.step}",
                    file=sys.stderr,
                )
            else:
                raise ComponentError(
                    f"topic `{self.topic}`: sequence gap: expected seq {self.next_seq}, got {h.seq}"
                )
        self.next_seq = h.seq + 1
        if h.step != self.next_step and not (self.tolerate_gaps and h.step > self.next_step):
            raise ComponentError(
                f"topic `{self.topic}`: message out of order: expected step {self.next_step}, got step {h.step}"
            )
        self.next_step = h.step + 1

    def pop(self):
        return self.queue.pop(0) if self.queue else None


class Output:
    """A typed output: stamps seq and the publish time, notifies once per batch."""

    def __init__(self, topic, publisher, notifier):
        self.topic = topic
        self.publisher = publisher
        self.notifier = notifier
        self.seq = 0
        self.dirty = False

    def publish(self, msg) -> None:
        msg.header.seq = self.seq
        msg.header.t_pub_mono_ns = monotonic_ns()
        try:
            self.publisher.send_copy(msg)
        except Exception as e:
            raise ComponentError(f"topic `{self.topic}`: send failed at step {msg.header.step}: {e!r}") from e
        self.seq += 1
        self.dirty = True

    def flush(self) -> None:
        if self.dirty:
            self.notifier.notify()
            self.dirty = False


def main_with(role: str, body) -> None:
    """Run `body()`; exit 0, or 1 with one line on stderr (2 for a bad scenario)."""
    try:
        body()
    except ComponentError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(130 if "terminated" in str(e) else 1)
    sys.exit(0)
