"""Message definitions and type hashes for the bags written (rosbags' Jazzy typestore).

A bag records, per message type, its ``ros2msg`` definition and RIHS01 hash;
:class:`~clutch_twin.bag.writer.BagWriter` takes them from the rosbags typestore,
which costs ~0.1-0.2 s to build per process, so those of the default (Jazzy)
store are also kept on disk (:data:`SCHEMA_CACHE_ENV`) and a new process writing
a bag of known types does not build it.
"""
from __future__ import annotations

import functools
import json
import os
import secrets
from pathlib import Path
from typing import Any


@functools.lru_cache(maxsize=1)
def default_typestore() -> Any:
    """The rosbags ROS 2 Jazzy typestore (built once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


_SCHEMAS: dict[tuple[int, str], tuple[Any, str, str]] = {}

SCHEMA_CACHE_ENV = "CLUTCH_TWIN_MSGDEF_CACHE"
"""Directory of the message-definition cache (default ``~/.cache/clutch_twin``, beside the
kernels' ``jit`` cache); an empty value turns the cache off."""


def _schema_cache_file() -> Path | None:
    """The cache file of the default typestore's message definitions, None if off."""
    root = os.environ.get(SCHEMA_CACHE_ENV)
    if root is None:
        root = os.path.join(os.path.expanduser("~"), ".cache", "clutch_twin")
    if not root:
        return None
    rosbags = _rosbags_version()
    if rosbags is None:
        return None
    return Path(root) / f"msgdefs-ros2_jazzy-rosbags{rosbags}.json"


@functools.lru_cache(maxsize=1)
def _rosbags_version() -> str | None:
    """rosbags' installed version, from its ``.dist-info`` directory name on ``sys.path``
    (importing importlib.metadata alone costs ~25 ms in a new process)."""
    import sys
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for name in names:
            if name.startswith("rosbags-") and name.endswith(".dist-info"):
                return name[len("rosbags-"):-len(".dist-info")]
    try:
        from importlib.metadata import version
        return version("rosbags")
    except Exception:                                   # noqa: BLE001 - no version, no cache
        return None


_DEFAULT_SCHEMAS: dict[str, tuple[str, str]] | None = None


def default_schema(msgtype: str) -> tuple[str, str] | None:
    """(message definition, RIHS01 hash) of ``msgtype`` in :func:`default_typestore`.

    Building the typestore costs ~0.1-0.2 s per process, so the definitions used are
    kept in a small JSON file per rosbags version (:data:`SCHEMA_CACHE_ENV`): a new
    process writing a bag of known types does not build it.  A missing, unreadable or
    unwritable cache only means the typestore is built.
    """
    global _DEFAULT_SCHEMAS
    if _DEFAULT_SCHEMAS is None:
        _DEFAULT_SCHEMAS = {}
        path = _schema_cache_file()
        if path is not None:
            try:
                raw = json.loads(path.read_text(encoding="utf-8"))
                _DEFAULT_SCHEMAS = {k: (v[0], v[1]) for k, v in raw.items()
                                    if isinstance(v, list) and len(v) == 2
                                    and all(isinstance(x, str) for x in v)}
            except (OSError, ValueError, AttributeError):
                pass
    hit = _DEFAULT_SCHEMAS.get(msgtype)
    if hit is not None:
        return hit
    schema = schema_of(default_typestore(), msgtype)
    if schema is None:
        return None
    _DEFAULT_SCHEMAS[msgtype] = schema
    path = _schema_cache_file()
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}")
            try:
                tmp.write_text(json.dumps({k: list(v) for k, v in sorted(_DEFAULT_SCHEMAS.items())}),
                               encoding="utf-8")
                os.replace(tmp, path)
            finally:
                tmp.unlink(missing_ok=True)
        except OSError:
            pass
    return schema


def schema_of(typestore: Any, msgtype: str) -> tuple[str, str] | None:
    """(message definition, RIHS01 hash) of ``msgtype`` in ``typestore``; None if unknown
    (cached per typestore, which the cache keeps alive)."""
    hit = _SCHEMAS.get((id(typestore), msgtype))
    if hit is not None and hit[0] is typestore:
        return hit[1], hit[2]
    if msgtype not in typestore.fielddefs:
        return None
    msgdef, _ = typestore.generate_msgdef(msgtype, ros_version=2)
    rihs01 = typestore.hash_rihs01(msgtype)
    if len(_SCHEMAS) > 1024:
        _SCHEMAS.clear()
    _SCHEMAS[(id(typestore), msgtype)] = (typestore, msgdef, rihs01)
    return msgdef, rihs01
