"""Node ``replayer`` and ``clutch-twin replay``: publish a bag with its original timing.

Any rosbag2 bag that rosbags reads (mcap or sqlite3, metadata versions up to
9: bags of :class:`~clutch_twin.bag.writer.BagWriter`, of the recorder and of
``ros2 bag record``) is published on its topics, message ``i`` at
``t_start + (log_time_i - log_time_first) / rate`` on the wall clock.  The
messages are published **serialized** (rclpy publishers take the CDR bytes):
nothing is deserialized or re-serialized, so the payload, header stamps
included, is exactly what the bag holds.  Publishers use the bench QoS
(reliable, KEEP_LAST 10).

Options (node parameters, and the same as ``clutch-twin replay`` options):
``bag``, ``rate``, ``loop``, ``topics`` (absolute names, or a relative name
matching the end of exactly one bag topic), ``remap`` (``OLD:=NEW``),
``start`` and ``duration`` (bag time [s] from the bag's first message),
``clock`` (also publish ``/clock`` with the bag time, at ``clock_rate``; a
``/clock`` topic in the bag is then not replayed), ``wait_for_subscribers``
(wait up to that long until every topic has a matched subscriber, then
:data:`SETTLE_TIME` more), ``delay`` (before the first message).

Playback runs in a thread of its own, so the node also works composed with
others on one executor; ``done()`` turns True at the end of the bag.
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

from rclpy.node import Node
from rclpy.parameter import Parameter

from clutch_twin.bag.writer import BagError, default_typestore
from clutch_twin.nodes.common import (
    BENCH_QOS, NodeParamError, declare_dataclass_parameters, log_late, message_class,
    run_node)
from clutch_twin.physics.params import param

NODE_NAME = "replayer"
CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
#: Wait after every topic got a matched subscriber, before the first message [s].
SETTLE_TIME = 0.3


class ReplayError(BagError):
    """A bag cannot be replayed: the message names the bag and the reason.

    ``key`` is the option at fault (``bag``, ``topics`` or ``remap``).
    """

    def __init__(self, text: str, key: str = "bag") -> None:
        super().__init__(text)
        self.key = key


@dataclass
class ReplayerParams:
    """Parameters of ``replayer`` (params-file section ``/**/replayer``)."""

    bag: str = param("", "-", "rosbag2 bag to replay (directory, .mcap or .db3 file)")
    rate: float = param(1.0, "-", "playback speed factor (2 = twice as fast)", min=0.0,
                        min_exclusive=True, max=1000.0)
    loop: bool = param(False, "-", "start over at the end of the bag")
    topics: list[str] = param([], "-", "topics to replay; empty = all")
    remap: list[str] = param([], "-", "topic renames OLD:=NEW")
    start: float = param(0.0, "s", "skip this much bag time from the first message", min=0.0)
    duration: float = param(0.0, "s", "replay this much bag time (0 = to the end)", min=0.0)
    clock: bool = param(False, "-", "also publish /clock with the bag time")
    clock_rate: float = param(100.0, "Hz", "/clock rate with clock", min=0.0,
                              min_exclusive=True, max=10000.0)
    wait_for_subscribers: float = param(0.0, "s", "wait up to this long until every topic has "
                                        "a matched subscriber (0 = do not wait)", min=0.0)
    delay: float = param(0.0, "s", "wait this long before the first message (after the "
                         "subscribers matched)", min=0.0)


# ----------------------------------------------------------------------- bag


@dataclass(frozen=True)
class _Topic:
    source: str
    target: str
    msgtype: str
    connections: tuple[Any, ...]


def open_bag(path: str | Path) -> Any:
    """An open rosbags AnyReader on ``path``; :class:`ReplayError` naming the file."""
    from rosbags.highlevel import AnyReader

    if not str(path):
        raise ReplayError("no bag given")
    path = Path(path)
    if not path.exists():
        raise ReplayError(f"{path}: no such bag (neither a bag directory nor a file)")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise ReplayError(f"{path}: not a readable rosbag2 bag: metadata.yaml is missing "
                          "(an unfinished recording? `ros2 bag reindex` can recreate it)")
    if path.is_file() and path.suffix not in (".mcap", ".db3"):
        raise ReplayError(f"{path}: not a rosbag2 bag (expected a directory, .mcap or .db3)")
    try:
        reader = AnyReader([path], default_typestore=default_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for bad files
        raise ReplayError(f"{path}: cannot open bag: {exc}") from None
    return reader


def _match(name: str, topics: Sequence[str], bag: Path, what: str) -> str:
    if name in topics:
        return name
    if not name.startswith("/"):
        found = [t for t in topics if t.endswith("/" + name)]
        if len(found) == 1:
            return found[0]
    raise ReplayError(f"{bag}: {what} {name!r} is not a topic of the bag; it has "
                      f"{', '.join(sorted(topics)) or 'no topics'}",
                      "remap" if what.startswith("remap") else "topics")


def parse_remaps(remaps: Sequence[str], topics: Sequence[str], bag: Path) -> dict[str, str]:
    """``["OLD:=NEW", ...]`` as ``{bag topic: new name}``."""
    out: dict[str, str] = {}
    for item in remaps:
        old, sep, new = item.partition(":=")
        if not sep or not old.strip() or not new.strip():
            raise ReplayError(f"{bag}: remap {item!r} is not OLD:=NEW", "remap")
        out[_match(old.strip(), topics, bag, "remapped topic")] = new.strip()
    return out


def select_topics(reader: Any, bag: Path, topics: Sequence[str] = (),
                  remaps: Sequence[str] = (), skip: Sequence[str] = ()) -> list[_Topic]:
    """The bag's topics to replay, with their target names."""
    by_topic: dict[str, list[Any]] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    names = sorted(by_topic)
    chosen = [_match(t, names, bag, "topic") for t in topics] if topics else names
    renames = parse_remaps(remaps, names, bag)
    out = []
    for name in dict.fromkeys(chosen):
        if name in skip:
            continue
        types = sorted({c.msgtype for c in by_topic[name]})
        if len(types) > 1:
            raise ReplayError(f"{bag}: topic {name} holds several types ({', '.join(types)})",
                              "topics")
        out.append(_Topic(name, renames.get(name, name), types[0], tuple(by_topic[name])))
    return out


# ---------------------------------------------------------------------- node


class Replayer(Node):
    """Publishes the messages of a bag on their topics (see module doc)."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: ReplayerParams = declare_dataclass_parameters(self, ReplayerParams)
        p = self.params
        self.bag = Path(p.bag)
        try:
            self._reader = open_bag(self.bag)
        except ReplayError as exc:
            raise NodeParamError("bag", str(exc)) from None
        try:
            topics = select_topics(self._reader, self.bag, p.topics, p.remap,
                                   skip=[CLOCK_TOPIC] if p.clock else [])
        except ReplayError as exc:
            self._reader.close()
            raise NodeParamError(exc.key, str(exc)) from None
        self._pubs: dict[str, Any] = {}
        self._conns: list[Any] = []
        for topic in topics:
            try:
                cls = message_class(topic.msgtype)
            except LookupError as exc:
                self.get_logger().warning(f"{topic.source}: not replayed: {exc}")
                continue
            target = self.resolve_topic_name(topic.target)
            self._pubs[topic.source] = self.create_publisher(cls, target, BENCH_QOS)
            self._conns.extend(topic.connections)
        if not self._pubs:
            self._reader.close()
            raise NodeParamError("topics", f"{self.bag}: nothing to replay (no topic with a "
                                 "message type known to rclpy)")
        self._clock_pub = None
        if p.clock:
            self._clock_pub = self.create_publisher(message_class(CLOCK_TYPE), CLOCK_TOPIC,
                                                    BENCH_QOS)
        start = self._reader.start_time
        self._t_first = start + round(p.start * 1e9)
        self._t_stop = self._t_first + round(p.duration * 1e9) if p.duration > 0 else None
        self.published = 0
        self.loops = 0
        self.exit_code = 0
        self._stop = threading.Event()
        self._finished = threading.Event()
        self._thread = threading.Thread(target=self._run, name="replayer", daemon=True)
        self._thread.start()

    # -- public ------------------------------------------------------------

    def done(self) -> bool:
        """True when the playback has ended (end of bag without loop, or stopped)."""
        return self._finished.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the playback ends; True if it did within ``timeout`` [s]."""
        return self._finished.wait(timeout)

    def stop(self) -> None:
        """End the playback (the thread finishes its current sleep at once)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)

    def destroy_node(self) -> None:
        self.stop()
        try:
            if getattr(self._reader, "stack", None):
                self._reader.close()
        finally:
            super().destroy_node()

    # -- playback ----------------------------------------------------------

    def _run(self) -> None:
        try:
            if self.params.wait_for_subscribers > 0:
                self._wait_for_subscribers(self.params.wait_for_subscribers)
            if self.params.delay > 0:
                self._sleep_until(time.monotonic_ns() + round(self.params.delay * 1e9))
            while not self._stop.is_set():
                self._play_once()
                self.loops += 1
                if not self.params.loop:
                    break
        except Exception as exc:  # noqa: BLE001 - reported, then the node ends
            if not self._stop.is_set() and self.context.ok():
                self.get_logger().error(f"{self.bag}: replay failed: {exc}")
                self.exit_code = 1
        finally:
            self._finished.set()
            log_late(self, f"replayed {self.published} message(s) from {self.bag}")

    def _wait_for_subscribers(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not self._stop.is_set() and time.monotonic() < deadline:
            if all(pub.get_subscription_count() > 0 for pub in self._pubs.values()):
                # the publisher's side of a match comes first; give the subscriber's side
                # (and a reliable writer's first heartbeat) time, or the first samples
                # arrive only with a repair ~0.1 s later
                self._stop.wait(SETTLE_TIME)
                return
            self._stop.wait(0.02)
        missing = [t for t, pub in self._pubs.items() if pub.get_subscription_count() == 0]
        if missing and not self._stop.is_set():
            self.get_logger().warning(f"no subscriber after {timeout:g} s on "
                                      f"{', '.join(missing)}; replaying anyway")

    def _messages(self) -> Iterator[tuple[Any, int, bytes]]:
        return self._reader.messages(connections=self._conns, start=self._t_first,
                                     stop=self._t_stop)

    def _play_once(self) -> None:
        rate = self.params.rate
        clock_period_ns = round(1e9 / self.params.clock_rate)
        wall0 = time.monotonic_ns()
        t0 = self._t_first
        next_clock = t0
        for conn, stamp, data in self._messages():
            due = wall0 + round((stamp - t0) / rate)
            if self._clock_pub is not None:
                while next_clock <= stamp:
                    self._sleep_until(wall0 + round((next_clock - t0) / rate))
                    if self._stop.is_set():
                        return
                    self._publish_clock(next_clock)
                    next_clock += clock_period_ns
            self._sleep_until(due)
            if self._stop.is_set():
                return
            self._pubs[conn.topic].publish(data)
            self.published += 1

    def _sleep_until(self, due_ns: int) -> None:
        while not self._stop.is_set():
            left = due_ns - time.monotonic_ns()
            if left <= 0:
                return
            self._stop.wait(min(left, 50_000_000) / 1e9)

    def _publish_clock(self, stamp_ns: int) -> None:
        msg = message_class(CLOCK_TYPE)()
        msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
        assert self._clock_pub is not None
        self._clock_pub.publish(msg)


def create_node(**node_kwargs: Any) -> Replayer:
    """The ``replayer`` node (see :mod:`clutch_twin.nodes.table`)."""
    return Replayer(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


# ----------------------------------------------------------------------- CLI


def replay(bag: str | Path, *, rate: float = 1.0, loop: bool = False,
           topics: Sequence[str] = (), remap: Sequence[str] = (), start: float = 0.0,
           duration: float = 0.0, clock: bool = False, clock_rate: float = 100.0,
           wait_for_subscribers: float = 0.0, delay: float = 0.0,
           ros_args: Sequence[str] = ()) -> int:
    """Replay ``bag`` in this process until its end (or SIGINT); returns the exit code.

    Checks the bag first (:class:`ReplayError` naming the file), then runs a
    ``replayer`` node with these options as its parameters; ``ros_args`` are
    further ``--ros-args`` arguments (e.g. ``["-r", "__ns:=/bench"]``).
    """
    path = Path(bag)
    reader = open_bag(path)
    try:
        select_topics(reader, path, topics, remap)
    finally:
        reader.close()
    overrides = [
        Parameter("bag", value=str(path)), Parameter("rate", value=float(rate)),
        Parameter("loop", value=bool(loop)), Parameter("start", value=float(start)),
        Parameter("duration", value=float(duration)), Parameter("clock", value=bool(clock)),
        Parameter("clock_rate", value=float(clock_rate)),
        Parameter("wait_for_subscribers", value=float(wait_for_subscribers)),
        Parameter("delay", value=float(delay)),
    ]
    if topics:
        overrides.append(Parameter("topics", value=list(topics)))
    if remap:
        overrides.append(Parameter("remap", value=list(remap)))
    args = ["clutch-twin replay", *(["--ros-args", *ros_args] if ros_args else [])]
    return run_node(lambda: Replayer(parameter_overrides=overrides), args)


def _replay_command(args: argparse.Namespace) -> int:
    try:
        return replay(args.bag, rate=args.rate, loop=args.loop, topics=args.topics or (),
                      remap=args.remap or (), start=args.start, duration=args.duration or 0.0,
                      clock=args.clock, clock_rate=args.clock_rate,
                      wait_for_subscribers=args.wait_for_subscribers, delay=args.delay)
    except ReplayError as exc:
        print(f"clutch-twin replay: error: {exc}", file=sys.stderr)
        return 2


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def add_replay_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``clutch-twin replay`` to ``subparsers``; its ``func`` returns the exit code."""
    p = subparsers.add_parser(
        "replay", help="publish a bag's messages with their original timing",
        description="Publish the messages of a rosbag2 bag on their topics, serialized, with "
                    "the original timing scaled by --rate.  Exit codes: 0 done, 1 failed while "
                    "replaying, 2 bad bag or options.")
    p.add_argument("bag", help="rosbag2 bag (directory, .mcap or .db3)")
    p.add_argument("--rate", type=_positive, default=1.0, help="speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="start over at the end")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics")
    p.add_argument("--remap", nargs="+", action="extend", metavar="OLD:=NEW",
                   help="publish topic OLD as NEW (repeatable)")
    p.add_argument("--start", type=_non_negative, default=0.0,
                   help="skip this much bag time [s] from the first message")
    p.add_argument("--duration", type=_non_negative, default=0.0,
                   help="replay this much bag time [s] (default: to the end)")
    p.add_argument("--clock", action="store_true", help="also publish /clock with the bag time")
    p.add_argument("--clock-rate", type=_positive, default=100.0, help="/clock rate [Hz]")
    p.add_argument("--wait-for-subscribers", type=_non_negative, default=0.0, metavar="S",
                   help="wait up to S seconds until every topic has a subscriber")
    p.add_argument("--delay", type=_non_negative, default=0.0, metavar="S",
                   help="wait S seconds before the first message")
    p.set_defaults(func=_replay_command)
    return p


if __name__ == "__main__":
    raise SystemExit(main())
