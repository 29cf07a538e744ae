"""Summary of a rosbag2 bag: ``clutch-twin info BAG``.

Per topic it gives the message count and the mean rate over the topic's own
span, (count − 1) / (last − first) in Hz.  The spans come from the mcap
message indexes or an SQL query on the sqlite3 database, so no message data is
read; bags these do not cover (compressed files, unindexed mcap) are scanned
with rosbags.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path, PurePath
from typing import Any

import yaml

from clutch_twin.bag.reader import BagReadError, check_bag_path
from clutch_twin.bag.storage import MAX_NS as _MAX_NS
from clutch_twin.bag.storage import Span, add_span
from clutch_twin.bag.storage import mcap_layout, sqlite3_layout



@dataclass
class TopicStats:
    """One topic of a bag; times in seconds, ``rate_hz`` None below 2 messages."""

    name: str
    msgtype: str
    count: int
    first_s: float | None
    last_s: float | None
    rate_hz: float | None


@dataclass
class BagInfo:
    """What ``clutch-twin info`` shows.  Times in seconds (bag clock), size in bytes."""

    path: Path
    storage: str
    version: int | None
    ros_distro: str | None
    files: list[Path]
    size_bytes: int
    message_count: int
    start_s: float | None
    end_s: float | None
    duration_s: float
    topics: list[TopicStats] = field(default_factory=list)


# --------------------------------------------------------------------------- spans



def _mcap_spans(file: Path, spans: dict[str, Span]) -> bool:
    return mcap_layout.message_spans(file, spans)


def _sqlite_spans(file: Path, spans: dict[str, Span]) -> bool:
    return sqlite3_layout.message_spans(file, spans)



def _scan_spans(reader: Any, spans: dict[str, Span]) -> None:
    per: dict[str, list[int]] = {}
    for conn, stamp, _ in reader.messages():
        per.setdefault(conn.topic, []).append(stamp)
    for topic, stamps in per.items():
        add_span(spans, topic, len(stamps), min(stamps), max(stamps))


# --------------------------------------------------------------------------- bag_info

def _embedded_version(file: Path) -> tuple[int | None, str | None]:
    """Metadata version and distro stored inside a single storage file, if any."""
    try:
        layout = sqlite3_layout if file.suffix == ".db3" else mcap_layout
        return layout.embedded_version(file)
    except Exception:  # an old or foreign file: the version is simply unknown
        return None, None



def bag_info(path: Path | str) -> BagInfo:
    """Summarize the bag directory (or single .mcap/.db3 file) at ``path``."""
    from rosbags.rosbag2 import Reader

    path = Path(path)
    check_bag_path(path)
    version: int | None
    if path.is_dir():
        try:
            info = yaml.safe_load((path / "metadata.yaml").read_text())
            info = info["rosbag2_bagfile_information"]
            storage = str(info["storage_identifier"])
            version = int(info["version"])
            distro = info.get("ros_distro")
            files = [path / PurePath(p).name for p in info["relative_file_paths"]]
            plain = (info.get("compression_mode") or "").lower() in ("", "none")
        except Exception as exc:
            raise BagReadError(f"{path / 'metadata.yaml'}: invalid rosbag2 metadata: "
                               f"{exc!r}") from exc
    else:
        storage = "mcap" if path.suffix == ".mcap" else "sqlite3"
        version, distro = _embedded_version(path)
        files = [path]
        plain = True
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise BagReadError(f"{path}: cannot open bag: {exc}") from exc
    try:
        types: dict[str, str] = {}
        for conn in reader.connections:
            types.setdefault(conn.topic, conn.msgtype)
        spans: dict[str, Span] = {}
        fast = plain and storage in ("mcap", "sqlite3")
        if fast:
            try:
                for file in files:
                    done = (_mcap_spans if storage == "mcap" else _sqlite_spans)(file, spans)
                    if not done:
                        fast = False
                        break
            except Exception:
                fast = False
        if not fast:
            spans = {}
            try:
                _scan_spans(reader, spans)
            except Exception as exc:
                raise BagReadError(f"{path}: cannot read messages (corrupt or truncated "
                                   f"bag?): {exc}") from exc
    finally:
        reader.close()
    topics = []
    for name, msgtype in types.items():
        count, first, last = spans.get(name, [0, _MAX_NS, -1])
        rate = (count - 1) / ((last - first) * 1e-9) if count >= 2 and last > first else None
        topics.append(TopicStats(name, msgtype, count,
                                 first * 1e-9 if count else None,
                                 last * 1e-9 if count else None, rate))
    counted = [s for s in spans.values() if s[0]]
    start = min(s[1] for s in counted) if counted else None
    end = max(s[2] for s in counted) if counted else None
    size = sum(f.stat().st_size for f in (path.iterdir() if path.is_dir() else [path])
               if f.is_file())
    return BagInfo(path=path, storage=storage, version=version, ros_distro=distro, files=files,
                   size_bytes=size, message_count=sum(s[0] for s in counted),
                   start_s=start * 1e-9 if start is not None else None,
                   end_s=end * 1e-9 if end is not None else None,
                   duration_s=(end - start) * 1e-9 if start is not None and end is not None
                   else 0.0,
                   topics=topics)


# --------------------------------------------------------------------------- text

def _size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{n} B"


def _when(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    text = f"{seconds:.6f} s"
    if seconds > 1e8:  # wall-clock stamps (after 1973); sim time starts near 0
        stamp = datetime.fromtimestamp(seconds, tz=timezone.utc)
        text += f" ({stamp.isoformat(timespec='milliseconds').replace('+00:00', ' UTC')})"
    return text


def format_info(info: BagInfo) -> str:
    """``info`` as the text ``clutch-twin info`` prints."""
    lines = [
        f"Bag:              {info.path}",
        f"Files:            {', '.join(f.name for f in info.files)}",
        f"Size:             {_size(info.size_bytes)}",
        f"Storage:          {info.storage}",
        f"Metadata version: {info.version if info.version is not None else 'unknown'}",
        f"ROS distro:       {info.ros_distro or 'unknown'}",
        f"Start:            {_when(info.start_s)}",
        f"End:              {_when(info.end_s)}",
        f"Duration:         {info.duration_s:.6f} s",
        f"Messages:         {info.message_count}",
        f"Topics:           {len(info.topics)}",
    ]
    if info.topics:
        width_name = max(len(t.name) for t in info.topics)
        width_type = max(len(t.msgtype) for t in info.topics)
        for t in info.topics:
            rate = f"{t.rate_hz:10.2f} Hz" if t.rate_hz is not None else f"{'-':>10}   "
            lines.append(f"  {t.name:<{width_name}}  {t.msgtype:<{width_type}}  "
                         f"{t.count:>9} msgs  {rate}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- CLI

def run_info(args: argparse.Namespace) -> int:
    """``clutch-twin info``: print the summary; 2 if the bag cannot be read."""
    try:
        info = bag_info(args.bag)
    except BagReadError as exc:
        print(f"clutch-twin info: {exc}", file=sys.stderr)
        return 2
    print(format_info(info))
    return 0


def add_info_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``info`` sub-command on an argparse ``subparsers`` object."""
    parser = subparsers.add_parser(
        "info", help="summarize a rosbag2 bag (topics, counts, rates)",
        description="Summary of a rosbag2 bag (mcap or sqlite3, from clutch-twin or ros2 bag "
                    "record): storage, metadata version, start/end/duration and per topic its "
                    "type, message count and mean rate.")
    parser.add_argument("bag", type=Path, help="bag directory, or a single .mcap/.db3 file")
    parser.set_defaults(func=run_info)
    return parser
