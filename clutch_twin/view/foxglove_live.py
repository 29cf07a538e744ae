"""``clutch-twin view --foxglove``: the live bench on the Foxglove WebSocket protocol.

The Foxglove app (desktop or web) connects to ``ws://127.0.0.1:8765`` without
ROS's C++ ``foxglove_bridge``: foxglove-sdk (PyPI) serves the protocol, one
channel per bench topic, message encoding ``cdr`` with the ``ros2msg`` schema of
its type (from the rosbags Jazzy typestore), so Foxglove decodes them as it
decodes a ROS 2 bag.  The view's subscriber node forwards the serialized
messages it takes (no re-encoding): the decimated stream while no Foxglove
client subscribes to a topic, every message once one does
(:meth:`FoxgloveBridge.has_sinks`).  Own context: nothing else logs to it.
"""
from __future__ import annotations

import threading
from typing import Any

from clutch_twin.view.server import ViewError

__all__ = ["FoxgloveBridge", "FoxgloveError"]


class FoxgloveError(ViewError):
    """foxglove-sdk is missing or its server cannot start (exit code 2)."""


class FoxgloveBridge:
    """A foxglove-sdk WebSocket server with one CDR channel per advertised topic."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765,
                 name: str = "clutch_twin view") -> None:
        try:
            import foxglove
        except ImportError as exc:
            raise FoxgloveError(f"--foxglove needs foxglove-sdk (pip install foxglove-sdk): "
                                f"{exc}") from None
        from clutch_twin.bag.writer import default_typestore

        self._foxglove = foxglove
        self._typestore = default_typestore()
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port,
                                                 context=self._context)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise FoxgloveError(f"cannot serve Foxglove on {host}:{port}: {exc}") from None
        self.port = int(self._server.port)

    def advertise(self, topic: str, msgtype: str) -> bool:
        """Create the channel of ``topic``; False if the type's definition is unknown."""
        with self._lock:
            if topic in self._channels:
                return self._channels[topic] is not None
            try:
                text, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
            except Exception:  # noqa: BLE001 - a type the typestore does not know
                self._channels[topic] = None
                return False
            schema = self._foxglove.Schema(name=msgtype, encoding="ros2msg",
                                           data=text.encode())
            self._channels[topic] = self._foxglove.Channel(
                topic, schema=schema, message_encoding="cdr", context=self._context)
            return True

    def has_sinks(self, topic: str) -> bool:
        """True while a Foxglove client subscribes to ``topic``."""
        channel = self._channels.get(topic)
        return bool(channel is not None and channel.has_sinks())

    def log(self, topic: str, raw: bytes, log_time_ns: int) -> None:
        """Forward one serialized message of an advertised topic."""
        channel = self._channels.get(topic)
        if channel is not None and channel.has_sinks():
            channel.log(bytes(raw), log_time=log_time_ns)

    def log_state(self, topic: str, msgtype: str, raw: bytes) -> None:
        """Forward a state message (``controller/status``), advertising its topic first."""
        if topic not in self._channels:
            self.advertise(topic, msgtype)
        channel = self._channels.get(topic)
        if channel is not None and channel.has_sinks():
            channel.log(bytes(raw))

    @property
    def topics(self) -> list[str]:
        return sorted(t for t, c in self._channels.items() if c is not None)

    def stop(self) -> None:
        self._server.stop()
