"""Lazy access to the two bags of a comparison: topic list from metadata, fields by name."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from clutch_twin.bag.compare.spec import CompareError
from clutch_twin.bag.reader import BagReadError, TopicData, read_topics
from clutch_twin.bag.topics import full_name, pressure_topic, temperature_topic


TRUTH_PRESSURE_PREFIX = pressure_topic("", "truth")
SENSOR_PRESSURE_PREFIX = pressure_topic("", "sensors")
TRUTH_TEMPERATURE_PREFIX = temperature_topic("", "truth")
SENSOR_TEMPERATURE_PREFIX = temperature_topic("", "sensors")
"""Topic prefixes of the per-pack pressure and temperature topics."""


class Bag:
    """Lazy access to one bag's topics (relative names)."""

    def __init__(self, path: str | Path, namespace: str) -> None:
        self.path = str(path)
        self.namespace = namespace
        if not Path(path).exists():
            raise CompareError(f"{self.path}: bag not found")
        self.topics = _list_topics(self.path, namespace)
        self.data: dict[str, TopicData] = {}

    def has(self, topic: str) -> bool:
        return topic in self.topics

    def load(self, topics: Sequence[str]) -> None:
        want = [t for t in dict.fromkeys(topics) if t not in self.data and t in self.topics]
        if not want:
            return
        full = {full_name(t, self.namespace): t for t in want}
        try:
            got = read_topics(self.path, topics=list(full))
        except BagReadError as exc:
            raise CompareError(f"{self.path}: cannot read bag: {exc}") from None
        for name, td in got.items():
            self.data[full.get(name, name)] = td

    def joints(self, topic: str) -> list[str]:
        """Joint names of a JointState topic (loads it)."""
        self.load([topic])
        td = self.data.get(topic)
        return list(td.names) if td is not None and td.names is not None else []

    def finite(self, topic: str, fld: str, joint: str | None) -> bool:
        """Whether ``fld`` (of ``joint``) has any finite sample in the bag."""
        if topic not in self.topics:
            return False
        self.load([topic])
        td = self.data[topic]
        y = td.fields.get(fld)
        if y is None:
            return False
        if y.ndim == 2:
            names = list(td.names or [])
            if joint not in names:
                return False
            y = y[:, names.index(joint)]
        return bool(np.any(np.isfinite(y)))

    def series(self, topic: str, fld: str, joint: str | None,
               what: str) -> tuple[np.ndarray, np.ndarray]:
        """``(t, y)`` of one field, sorted by header stamp; raises :class:`CompareError`."""
        if topic not in self.topics:
            raise CompareError(f"{self.path}: {what}: topic {full_name(topic, self.namespace)} "
                               "is not in the bag")
        self.load([topic])
        td = self.data[topic]
        if fld not in td.fields:
            raise CompareError(f"{self.path}: {what}: {topic} has no field {fld!r} "
                               f"(fields: {', '.join(td.fields)})")
        y = np.asarray(td.fields[fld], dtype=np.float64)
        if y.ndim == 2:
            names = list(td.names or [])
            if joint is None:
                if y.shape[1] != 1:
                    raise CompareError(f"{self.path}: {what}: {topic} has joints {names}; name one")
                col = 0
            elif joint in names:
                col = names.index(joint)
            else:
                raise CompareError(f"{self.path}: {what}: joint {joint!r} not in {topic} "
                                   f"(joints: {', '.join(names)})")
            y = y[:, col]
        t = np.asarray(td.t, dtype=np.float64)
        if t.size < 2:
            raise CompareError(f"{self.path}: {what}: {topic} has {t.size} message(s); need >= 2")
        if np.any(np.diff(t) < 0.0):
            order = np.argsort(t, kind="stable")
            t, y = t[order], y[order]
        return t, y


def _metadata_topics(meta: Path) -> dict[str, str] | None:
    """Topic → type from a bag's metadata.yaml (fast C YAML loader), None if not usable."""
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        data = yaml.load(meta.read_text(encoding="utf-8"), Loader=loader)
        entries = data["rosbag2_bagfile_information"]["topics_with_message_count"]
        return {str(e["topic_metadata"]["name"]): str(e["topic_metadata"]["type"])
                for e in entries or []}
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError):
        return None


def _list_topics(path: str, namespace: str) -> dict[str, str]:
    """Relative topic name → message type of every topic under ``namespace``.

    Read from metadata.yaml for bag directories (cheap); single files and
    metadata this cannot parse go through rosbags.
    """
    p = Path(path)
    raw = None
    if p.is_dir():
        if not (p / "metadata.yaml").exists():
            raise CompareError(f"{path}: not a readable rosbag2 bag: metadata.yaml is missing")
        raw = _metadata_topics(p / "metadata.yaml")
    if raw is None:
        from rosbags.highlevel import AnyReader

        from clutch_twin.bag.writer import default_typestore
        try:
            with AnyReader([p], default_typestore=default_typestore()) as r:
                raw = {c.topic: c.msgtype for c in r.connections}
        except Exception as exc:  # rosbags raises several unrelated types for bad bags
            raise CompareError(f"{path}: cannot open bag: {' '.join(str(exc).split())}") from None
    ns = "/" + namespace.strip("/") + "/"
    return {name[len(ns):]: msgtype for name, msgtype in raw.items() if name.startswith(ns)}
