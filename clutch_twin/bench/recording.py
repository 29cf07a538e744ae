"""Writing the bench's topics (DESIGN §3) into a bag.

The periodic topics (truth, sensors) and the commands (std_msgs/Float64) have
a fixed message layout, so their values are buffered per topic and serialized
in blocks with :class:`~clutch_twin.bag.bulk.FixedLayout` (byte-identical to
the scalar encoders); the other event topics (e-stop, status, temperature
fields) are encoded one by one.
Everything buffered is written at least every ``window`` device periods and
on :meth:`BenchRecording.flush`.  The log time written into the bag equals the
header stamp (simulated time in-process).

The file is in log-time order (issue 9, item 7): the blocks of a window and
the event messages are merged by log time
(:class:`~clutch_twin.bag.ordered.LogTimeQueue`); at equal log time the
messages follow the order of the topics in the bag's metadata (channel id:
the DESIGN §3 topic table's order), then the order recorded.  Messages at the
stamp of the window's last period wait for the next window, so this order
does not depend on where the windows fall.  A streaming reader (``mcap cat``,
``ros2 bag play``) never sees log time go backwards.

Blocks (issue 14 item 4): a compiled period loop hands many periods of one
topic at once to :meth:`BenchRecording.block` and applies the window rule with
:meth:`BenchRecording.end_block`; the bag is byte-identical to the one the same
samples written period by period give, whatever the block sizes (the windows
are cut at the same samples).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..bag.bulk import Deferred, FixedLayout
from ..bag.errors import BagError
from ..bag.ordered import LogTimeQueue
from ..bag.messages import (JointStateEncoder, encode_bool, encode_float64, encode_fluid_pressure,
                            encode_image_32fc1, encode_status, encode_temperature)
from ..bag.topics import STATUS_LEVELS, bench_topics, full_name, plate_topics
from ..bag.wrench import encode_wrench_stamped
from ..bag.writer import BagWriter


class _Buffered:
    """Stamps and float values of one fixed-layout topic awaiting serialization.

    Samples appended one by one go into the lists ``stamps`` / ``values``
    (flat, ``layout.n_values`` per sample); numpy blocks into ``blocks``.  A
    block first moves what the lists hold into ``blocks``, so the samples stay
    in the order recorded.
    """

    def __init__(self, layout: FixedLayout) -> None:
        self.layout = layout
        self.stamps: list[int] = []
        self.values: list[float] = []
        self.blocks: list[tuple[np.ndarray, np.ndarray]] = []

    def _lists_to_block(self) -> None:
        n = len(self.stamps)
        if n:
            self.blocks.append((np.array(self.stamps, dtype=np.int64),
                                np.array(self.values, dtype=np.float64).reshape(n, self.layout.n_values)))
            self.stamps.clear()           # in place: period() holds references to the lists
            self.values.clear()

    def take(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Every buffered sample as (stamps (N,) int64, values (N, n_values) float64), emptied."""
        self._lists_to_block()
        blocks = self.blocks
        if not blocks:
            return None
        if len(blocks) == 1:
            stamps, values = blocks[0]
        else:
            stamps = np.concatenate([b[0] for b in blocks])
            values = np.concatenate([b[1] for b in blocks])
        blocks.clear()
        return stamps, values


class BenchRecording:
    """Topic handles, encoders and block buffers of every bench topic for one writer."""

    def __init__(self, writer: BagWriter, packs: Sequence[str], joint_names: Sequence[str],
                 namespace: str = "/bench", window: int = 1000, actuated: Sequence[str] = ()) -> None:
        self.writer = writer
        self.window = window
        self.handles = {}
        self.actuated = [k for k in packs if k in set(actuated)]
        packs = [k for k in packs if k not in set(actuated)]
        for spec in bench_topics([*packs, *self.actuated], self.actuated):
            if spec.direction == "clock":
                continue
            self.handles[spec.name] = writer.add_topic(full_name(spec.name, namespace), spec.msgtype)
        n = len(joint_names)
        truth = JointStateEncoder(list(joint_names))
        shaft_in, shaft_out = JointStateEncoder(["input_shaft"]), JointStateEncoder(["output_shaft"])
        joints = FixedLayout(lambda t, v: truth.encode(t, v[:n], v[n:2 * n], v[2 * n:]), 3 * n)
        pressure = FixedLayout(lambda t, v: encode_fluid_pressure(t, v[0], v[1]), 2)
        temperature = FixedLayout(lambda t, v: encode_temperature(t, v[0], v[1]), 2)
        self._buf: dict[str, _Buffered] = {"truth/joint_states": _Buffered(joints)}
        self._buf["sensors/torque_speed/input"] = _Buffered(
            FixedLayout(lambda t, v: shaft_in.encode(t, (), v[:1], v[1:]), 2))
        self._buf["sensors/torque_speed/output"] = _Buffered(
            FixedLayout(lambda t, v: shaft_out.encode(t, (), v[:1], v[1:]), 2))
        for k in packs:
            for kind in ("truth", "sensors"):
                self._buf[f"{kind}/pressure/{k}"] = _Buffered(pressure)
                self._buf[f"{kind}/temperature/{k}"] = _Buffered(temperature)
        for k in self.actuated:
            self._buf[f"sensors/clamp_load/{k}"] = _Buffered(FixedLayout(
                lambda t, v, k=k: encode_wrench_stamped(t, (0.0, 0.0, v[0]), frame_id=k), 1))
        self._clamp_bufs = [(self._buf[f"sensors/clamp_load/{k}"], k) for k in self.actuated]
        self._js_buf = self._buf["truth/joint_states"]
        self._float64 = FixedLayout(lambda t, v: encode_float64(v[0]), 1, stamped=False,
                                    flush_denormals=False)
        self._commands: dict[str, tuple[list[int], list[float]]] = {}
        self._status_cache: dict[tuple, bytes] = {}     # a status repeats at 10 Hz: encoded once
        self._queue = LogTimeQueue(writer)
        self._namespace = namespace
        self.packs = list(packs)
        self._periodic: tuple | None = None
        self._js_extra = 0
        """truth/joint_states samples since the last window not in the period() list
        (in blocks, or queued at or after the last cut)."""
        self.count = 0

    # ------------------------------------------------------------ periodic
    def period(self, stamp_ns: int, truth, readings, pressures: Sequence[float], fast: bool,
               pressure: bool, truth_temp: bool, ir: bool) -> None:
        """Everything periodic of one device period in one call (the in-process runner's hot path).

        ``truth``: :class:`~clutch_twin.physics.drivetrain.Truth`; ``readings``:
        :class:`~clutch_twin.bench.devices.Readings`; ``pressures``: true piston
        pressure per pack [Pa] in pack order; the flags say which sampled topics
        are due in this period.
        """
        bufs = self._periodic
        if bufs is None:
            bufs = self._periodic = self._bind()
        (js_s, js_v, tp, si_s, si_v, so_s, so_v, sp, tt, st) = bufs
        if len(js_s) + self._js_extra >= self.window:
            # a window: everything before this period, merged by log time; what comes at
            # this stamp (an e-stop recorded just before) waits for the next window
            self._windows(stamp_ns)
        js_s.append(stamp_ns)
        js_v += truth.position
        js_v += truth.velocity
        js_v += truth.effort
        for (stamps, vals), p in zip(tp, pressures):
            stamps.append(stamp_ns)
            vals += (p, 0.0)
        if fast:
            for b, k in self._clamp_bufs:
                b.stamps.append(stamp_ns)
                b.values.append(readings.clamp_load[k])
            speed, torque = readings.speed, readings.torque
            si_s.append(stamp_ns)
            si_v += (speed["input"], torque["input"])
            so_s.append(stamp_ns)
            so_v += (speed["output"], torque["output"])
        if pressure:
            source = readings.pressure
            for stamps, vals, k in sp:
                stamps.append(stamp_ns)
                vals += (source[k], 0.0)
        if truth_temp:
            source = truth.temperature
            for stamps, vals, k in tt:
                stamps.append(stamp_ns)
                vals += (source[k], 0.0)
        if ir:
            source = readings.temperature
            for stamps, vals, k in st:
                stamps.append(stamp_ns)
                vals += (source[k], 0.0)

    def _bind(self) -> tuple:
        b = self._buf
        ks = self.packs

        def per_pack(kind: str) -> list[tuple[list[int], list[float], str]]:
            return [(b[f"{kind}/{k}"].stamps, b[f"{kind}/{k}"].values, k) for k in ks]
        js, si, so = b["truth/joint_states"], b["sensors/torque_speed/input"], b["sensors/torque_speed/output"]
        return (js.stamps, js.values,
                [(b[f"truth/pressure/{k}"].stamps, b[f"truth/pressure/{k}"].values) for k in ks],
                si.stamps, si.values, so.stamps, so.values,
                per_pack("sensors/pressure"), per_pack("truth/temperature"),
                per_pack("sensors/temperature"))

    # -------------------------------------------------------------- blocks
    def block(self, rel: str, stamps_ns: np.ndarray, values: np.ndarray, copy: bool = True) -> None:
        """Append ``m`` samples of the periodic topic ``rel`` (a fixed-layout topic such as
        ``truth/joint_states``, ``sensors/torque_speed/input``, ``truth/pressure/k1``,
        ``sensors/clamp_load/k1``, ``truth/plates/k1``) at once.

        ``stamps_ns`` (m,) [ns] increasing, after the samples of ``rel`` buffered so
        far; ``values`` (m, n_values) float64, each row laid out as :meth:`period`
        / :meth:`plates` fill it (joint states: positions, velocities, efforts;
        torque_speed: speed, torque; pressure and temperature: value, variance 0.0;
        clamp_load: the axial force).  Equivalent to ``m`` per-sample appends.  The
        arrays are copied unless ``copy`` is False: then int64 / float64 arrays are kept
        as they are until written, and must not be changed after the call (pass fresh
        arrays; a block of a window or more saves the copy's time).  Call :meth:`end_block`
        before the next period is recorded.  About a microsecond per call: hand over
        many periods per call.
        """
        b = self._buf.get(rel)
        if b is None:
            raise BagError(f"{self.writer.path}: {rel!r} is not a periodic topic of this "
                           f"recording (one of {', '.join(self._buf)})")
        if type(stamps_ns) is np.ndarray and stamps_ns.dtype == np.int64 and stamps_ns.ndim == 1:
            stamps = stamps_ns.copy() if copy else stamps_ns
        else:
            stamps = np.array(stamps_ns, dtype=np.int64).reshape(-1)
        if type(values) is np.ndarray and values.dtype == np.float64:
            vals = values.copy() if copy else values
        else:
            vals = np.array(values, dtype=np.float64)
        m = len(stamps)
        if vals.shape != (m, b.layout.n_values):
            raise BagError(f"{self.writer.path}: a block of {rel} needs values of shape "
                           f"({m}, {b.layout.n_values}) for {m} stamps, got {vals.shape}")
        if not m:
            return
        if b.stamps:
            b._lists_to_block()
        b.blocks.append((stamps, vals))
        if b is self._js_buf:
            self._js_extra += m

    def end_block(self, next_stamp_ns: int) -> None:
        """The window rule of :meth:`period` after blocks: ``next_stamp_ns`` [ns] is the stamp of
        the next period, not recorded yet.

        Call it once every period before ``next_stamp_ns`` (blocks or :meth:`period`) and
        every event before ``next_stamp_ns`` (commands, status at the last period's stamp)
        are recorded, before the period at ``next_stamp_ns``.  The windows are cut where
        recording period by period would cut them: after every ``window`` joint-state
        samples, at the stamp of the sample that follows.
        """
        if len(self._js_buf.stamps) + self._js_extra >= self.window:
            self._windows(int(next_stamp_ns))

    def _windows(self, next_stamp_ns: int | None) -> None:
        """Cut every window due before the period at ``next_stamp_ns`` [ns] (None: the end of
        the recording, where a full last window is written by :meth:`flush`)."""
        if not self._js_extra and next_stamp_ns is not None:
            # only period() samples: exactly one window, ending before this period
            self.flush_periodic()
            self._queue.write_before(next_stamp_ns)
            return
        self.flush_periodic()
        stamps = self._queue.queued_stamps(self.handles["truth/joint_states"])
        if next_stamp_ns is not None and stamps.size and int(stamps[-1]) >= next_stamp_ns:
            raise BagError(f"{self.writer.path}: end_block({next_stamp_ns}) after a joint-state "
                           f"sample at {int(stamps[-1])} ns (the next period must not be recorded yet)")
        w = self.window
        p = stamps.shape[0]
        for i in range(w, p, w):
            self._queue.write_before(int(stamps[i]))
        if p % w == 0 and next_stamp_ns is not None:
            self._queue.write_before(next_stamp_ns)
            self._js_extra = 0
        else:
            self._js_extra = p % w if p % w else min(p, w)

    def add_plates(self, k: str, joint_names: Sequence[str]) -> None:
        """Register ``truth/plates/<k>`` and ``truth/temperature_field/<k>`` (a stacked pack)."""
        for spec in plate_topics([k]):
            self.handles[spec.name] = self.writer.add_topic(full_name(spec.name, self._namespace),
                                                            spec.msgtype)
        n = len(joint_names)
        enc = JointStateEncoder(list(joint_names))
        self._buf[f"truth/plates/{k}"] = _Buffered(
            FixedLayout(lambda t, v: enc.encode(t, v[:n], v[n:2 * n], v[2 * n:]), 3 * n))

    def plates(self, stamp_ns: int, k: str, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> None:
        """One ``truth/plates/<k>`` sample."""
        b = self._buf[f"truth/plates/{k}"]
        b.stamps.append(stamp_ns)
        b.values.extend(position)
        b.values.extend(velocity)
        b.values.extend(effort)

    def temperature_field(self, stamp_ns: int, k: str, field: np.ndarray) -> None:
        """One ``truth/temperature_field/<k>`` image (32FC1, rows = radius, columns = z)."""
        self._event(stamp_ns, f"truth/temperature_field/{k}", encode_image_32fc1(stamp_ns, field, k))

    def flush_periodic(self) -> None:
        """Serialize the buffered periodic topics into the queue (written in log-time order)."""
        for rel, b in self._buf.items():
            self._write_block(rel, b)

    # -------------------------------------------------------------- events
    def _event(self, stamp_ns: int, rel: str, data: bytes) -> None:
        self._queue.message(self.handles[rel], stamp_ns, data)
        self.count += 1

    def command(self, rel: str, stamp_ns: int, value: float) -> None:
        """One std_msgs/Float64 command of topic ``rel`` (buffered like a periodic topic)."""
        try:
            stamps, values = self._commands[rel]
        except KeyError:
            if rel not in self.handles:
                raise BagError(f"{self.writer.path}: {rel!r} is not a topic of this recording") from None
            b = self._buf[rel] = _Buffered(self._float64)
            stamps, values = self._commands[rel] = (b.stamps, b.values)
        stamps.append(stamp_ns)
        values.append(value)

    def estop(self, stamp_ns: int, value: bool) -> None:
        self._event(stamp_ns, "estop", encode_bool(value))

    def status(self, stamp_ns: int, program: str, state: str, step: int, step_name: str,
               reason: str, hardware_id: str = "controller", extra: Mapping[str, str] | None = None) -> None:
        key = (program, state, str(step), step_name, reason, hardware_id,
               tuple(extra.items()) if extra else ())
        try:
            data = self._status_cache.get(key)
        except TypeError:                   # an unhashable argument: encode_status names it
            key, data = None, None
        if data is None:
            level = STATUS_LEVELS["ERROR"] if state == "aborted" else STATUS_LEVELS["OK"]
            values = {"step": str(step), "step_name": step_name, "state": state, "reason": reason}
            if extra:
                values.update(extra)
            data = encode_status(program, level, state, hardware_id, values)
            if key is not None:
                if len(self._status_cache) > 256:
                    self._status_cache.clear()
                self._status_cache[key] = data
        self._event(stamp_ns, "controller/status", data)

    # --------------------------------------------------------------- output
    def _write_block(self, rel: str, b: _Buffered) -> None:
        taken = b.take()
        if taken is None:
            return
        stamps, values = taken
        self._queue.block(self.handles[rel], stamps, Deferred(b.layout, stamps, values))
        self.count += stamps.shape[0]

    def flush(self) -> None:
        """Serialize and write everything buffered (the end of the recording)."""
        if self._js_extra:
            self._windows(None)        # the windows inside the last blocks
        self.flush_periodic()
        self._queue.write_all()
        self._js_extra = 0
