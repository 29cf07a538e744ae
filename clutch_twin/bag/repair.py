"""``clutch-twin repair BAG``: rebuild a readable bag from what a crashed recorder flushed.

A recorder killed (SIGKILL, power loss) leaves no ``BAG`` but its partial
directory ``.<BAG name>.partial-XXXXXXXX`` beside it
(:class:`clutch_twin.bag.writer.BagWriter`): an mcap file without summary and
footer, or a committed sqlite3 database, and no metadata.yaml.  :func:`repair`
reads every message that reached the disk -- mcap with a streaming reader
that stops at the first incomplete record (at most the last flush interval is
lost), sqlite3 with plain SQL -- and writes them, in file order, with their
topics, types and offered QoS, into a complete bag at ``BAG`` (or ``--out``)
through the public :class:`~clutch_twin.bag.writer.BagWriter` API.  The
partial directory is left as it is (nothing recorded is ever removed).
"""
from __future__ import annotations

import argparse
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import yaml

from clutch_twin.bag.writer import BagError, BagWriter

__all__ = ["RepairResult", "add_repair_parser", "find_partial", "read_partial", "repair"]


@dataclass
class RepairResult:
    """What :func:`repair` rebuilt: source, output, messages per topic, the reason it stopped."""

    source: Path
    output: Path
    storage: str
    counts: dict[str, int] = field(default_factory=dict)
    stopped: str = ""


def find_partial(bag: Path) -> Path:
    """The partial directory of ``bag``: ``bag`` itself when it holds a data file but no
    metadata.yaml, else the newest ``.<name>.partial-*`` beside it; BagError otherwise."""
    bag = Path(bag)
    if bag.is_dir() and not (bag / "metadata.yaml").is_file() and _data_file(bag) is not None:
        return bag
    if (bag / "metadata.yaml").is_file():
        raise BagError(f"{bag}: the bag is complete (metadata.yaml exists), nothing to repair")
    found = [p for p in bag.parent.glob(f".{bag.name}.partial-*")
             if p.is_dir() and _data_file(p) is not None]
    if not found:
        raise BagError(f"{bag}: no partial recording found (looked for "
                       f"{bag.parent}/.{bag.name}.partial-*)")
    return max(found, key=lambda p: _data_file(p).stat().st_mtime)


def _data_file(folder: Path) -> Path | None:
    files = sorted(folder.glob("*.mcap")) + sorted(folder.glob("*.db3"))
    return files[0] if files else None


def _qos(profiles_yaml: str) -> tuple[str, str]:
    """``(reliability, durability)`` of an offered_qos_profiles YAML text (default reliable)."""
    try:
        profiles = yaml.safe_load(profiles_yaml) or []
        first = profiles[0] if isinstance(profiles, list) and profiles else {}
    except yaml.YAMLError:
        first = {}
    reliability = first.get("reliability", "reliable")
    durability = first.get("durability", "volatile")
    return (reliability if reliability in ("reliable", "best_effort") else "reliable",
            durability if durability in ("volatile", "transient_local") else "volatile")


def read_partial(path: Path) -> Iterator[tuple[str, str, str, int, bytes]]:
    """``(topic, msgtype, qos yaml, log time ns, data)`` of every readable message, in file
    order; a generator whose ``stopped`` reason is returned at its end (StopIteration value)."""
    data = _data_file(path)
    if data is None:
        raise BagError(f"{path}: no .mcap or .db3 file")
    if data.suffix == ".mcap":
        return (yield from _read_mcap(data))
    return (yield from _read_sqlite(data))


def _read_mcap(path: Path) -> Iterator[tuple[str, str, str, int, bytes]]:
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str, str]] = {}
    with path.open("rb") as fh:
        reader = StreamReader(fh, skip_magic=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""),
                                        rec.metadata.get("offered_qos_profiles", ""))
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    topic, msgtype, qos = channels[rec.channel_id]
                    yield topic, msgtype, qos, rec.log_time, bytes(rec.data)
        except Exception as exc:  # noqa: BLE001 - a truncated record ends what was flushed
            return f"stopped at an incomplete record ({type(exc).__name__}: {exc})"
    return "end of file"


def _read_sqlite(path: Path) -> Iterator[tuple[str, str, str, int, bytes]]:
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise BagError(f"{path}: cannot open the sqlite3 database: {exc}") from None
    try:
        topics = {tid: (name, msgtype, qos) for tid, name, msgtype, qos in con.execute(
            "SELECT id, name, type, offered_qos_profiles FROM topics")}
        for tid, stamp, raw in con.execute(
                "SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
            if tid in topics:
                name, msgtype, qos = topics[tid]
                yield name, msgtype, qos, int(stamp), bytes(raw)
    except sqlite3.Error as exc:
        return f"stopped at a damaged table ({exc})"
    finally:
        con.close()
    return "end of database"


def repair(bag: str | Path, out: str | Path | None = None, force: bool = False) -> RepairResult:
    """Rebuild the bag a crashed recorder left at ``bag`` into ``out`` (default ``bag``)."""
    bag = Path(bag)
    source = find_partial(bag)
    if out is not None:
        target = Path(out)
    elif source != bag:
        target = bag
    elif bag.name.startswith(".") and ".partial-" in bag.name:
        target = bag.with_name(bag.name[1:].split(".partial-")[0])
    else:
        target = bag.with_name(bag.name + "_repaired")
    storage = "mcap" if _data_file(source).suffix == ".mcap" else "sqlite3"
    result = RepairResult(source, target, storage)
    with BagWriter(target, storage=storage, force=force) as writer:
        handles: dict[str, Any] = {}
        messages = read_partial(source)
        while True:
            try:
                topic, msgtype, qos, stamp, data = next(messages)
            except StopIteration as stop:
                result.stopped = stop.value or ""
                break
            handle = handles.get(topic)
            if handle is None:
                reliability, durability = _qos(qos)
                handle = handles[topic] = writer.add_topic(topic, msgtype, reliability,
                                                           durability=durability)
            writer.write(handle, stamp, data)
            result.counts[topic] = result.counts.get(topic, 0) + 1
    return result


def _repair_command(args: argparse.Namespace) -> int:
    result = repair(args.bag, args.out, args.force)
    total = sum(result.counts.values())
    print(f"repaired {total} message(s) on {len(result.counts)} topic(s) from {result.source} "
          f"into {result.output} ({result.storage}; {result.stopped}); the partial directory "
          "is kept")
    return 0


def add_repair_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``clutch-twin repair`` to ``subparsers``."""
    p = subparsers.add_parser(
        "repair", help="rebuild a readable bag from what a killed recorder flushed",
        description="Rebuild a complete bag (with metadata.yaml) from the partial directory a "
                    "crashed recorder left (.BAG.partial-*), losing at most the last flush "
                    "interval.  Exit 0 repaired, 2 nothing to repair or bad input.")
    p.add_argument("bag", help="the bag the recorder was writing (or its partial directory)")
    p.add_argument("--out", help="write the repaired bag here (default: BAG)")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    p.set_defaults(func=_repair_command)
    return p
