"""The centrifugal-clutch dynamometer in one process (DESIGN §1, PHYSICS 1.3, 2.12, 3.4).

The bench is its params file (``config/centrifugal_dyno.yaml``): the driveline
network in ``clutch_plant`` (drive motor -> CVT reduction -> spider with the shoe
clutch -> drum -> torsional compliance -> load motor), the speed-controlled
``drive_motor`` (its torque on channel ``motor_torque``), the torque-controlled
``load_motor`` (channel ``load_torque``), the torque meter and tachometers
(``torque_speed_sensor``: ``output_at`` is the load shaft), the IR thermometer on
the drum (``temperature_sensor``) and the ``accelerometer.<name>`` sections.
Loading and validation: :mod:`clutch_twin.bench.centrifugal_config` (re-exported here).
The common section has ``bench: centrifugal_dyno`` and no ``packs`` (the DDS nodes take
``packs`` as empty on this bench kind, :data:`clutch_twin.nodes.base.PACKLESS_BENCHES`).
The same file runs over DDS (``clutch-twin launch``): nodes ``drive_motor``,
``clutch_plant``, ``load_motor``, ``torque_speed_sensor`` (tachometers, torque meter),
``temperature_sensor`` (IR, keys ``at``/``label``) and ``accelerometer``.

Devices step at the device period (1 ms) in the order drive motor -> load motor
-> plant (0.1 ms substeps) -> sensors -> accelerometers, with the program's
commands in force (``motor_speed`` [rad/s of the drive motor],
``load_motor_torque`` [N*m absorbed]).  The executor sees the drive
tachometer as the input speed and the drum tachometer as the output speed.

Topics written (relative to ``/bench``; :func:`clutch_twin.bag.topics.centrifugal_topics`):
``truth/joint_states`` (inertias, then the clutch joint: velocity = slip, effort =
friction torque), ``truth/temperature/<clutch>`` (drum), ``sensors/tachometers``
(JointState drive/spider/drum speeds), ``sensors/torque_speed/load`` (load speed,
torque meter), ``sensors/temperature/drum`` (IR), ``sensors/acceleration/<name>``
(Imu at 5120 Hz, unless ``record_accelerometers`` is false), ``motor/speed_command``,
``load_motor/torque_command``, ``controller/status``.  A repeat block's ``log_every``
(:mod:`clutch_twin.programs.schema`): during the steps of unlogged cycles only the commands
and ``controller/status`` are written, no truth, sensor or accelerometer sample (the
models run on as ever).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..bag.bulk import FixedLayout
from ..bag.imu import encode_imu_block, imu_size
from ..bag.messages import (JointStateEncoder, encode_float64, encode_status, encode_temperature)
from ..bag.ordered import LogTimeQueue
from ..bag.topics import STATUS_LEVELS, centrifugal_topics, full_name
from ..bag.writer import BagWriter
from ..physics.accelerometer import Accelerometer
from ..physics.drivetrain import Drivetrain
from ..physics.load_motor import LoadMotor
from ..physics.motor import DriveMotor
from ..physics.sensors import speed_sensor, temperature_sensor, torque_sensor
from ..programs.executor import Commands, Measurements, ProgramExecutor
from ..programs.schema import Program, load_program
from .centrifugal_config import (  # noqa: F401 - re-exported: the dyno's loader lives there
    BENCH_NAME, DEVICES, EXTRA_SECTIONS, DynoCommon, DynoConfig, DynoTachometers,
    DynoThermometer, dyno_yaml, is_centrifugal, load_dyno_config, load_params)

NS = 1_000_000_000

class DynoDevices:
    """Every device model of the dyno, stepped together at the device period."""

    def __init__(self, cfg: DynoConfig, seed: int = 0) -> None:
        self.cfg = cfg
        self.period = cfg.common.device_period
        self.plant = Drivetrain(cfg.plant, cfg.network, self.period)
        self.motor = DriveMotor(cfg.motor)
        self.load = LoadMotor(cfg.load_motor)
        tc = cfg.tachometers
        names = self.plant.truth().names
        self.names = names
        self.idx = {k: names.index(getattr(tc, k + "_at")) for k in ("drive", "spider", "drum")}
        self.idx["load"] = names.index(cfg.torque_speed_sensor.output_at)
        self.idx["clutch"] = names.index(tc.clutch)
        ts = cfg.torque_speed_sensor
        self.tach = {k: speed_sensor(ts, f"tachometer/{k}", seed) for k in ("drive", "spider", "drum")}
        self.load_speed = speed_sensor(ts, "load_shaft", seed)
        self.torque_meter = torque_sensor(ts, "load_shaft", seed)
        self.ir = temperature_sensor(cfg.temperature_sensor, "temperature/drum", seed)
        self.clutch_name = tc.clutch
        self.ir_at = cfg.thermometer.at
        self.accel = ({n: Accelerometer(p, n, seed) for n, p in cfg.accelerometers.items()}
                      if cfg.common.record_accelerometers else {})
        self.truth = self.plant.truth()
        self._w_drum = self.truth.velocity[self.idx["drum"]]
        self.readings: dict[str, float] = {}
        self.estopped = False
        self._update_sensors(self.period)
        self.read()

    @property
    def t(self) -> float:
        return self.plant.t

    def step(self, cmd: Commands) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """One device period; returns the accelerometer samples of the period."""
        dt = self.period
        v = self.truth.velocity
        tm = self.motor.step(dt, v[self.idx["drive"]], cmd.motor_speed, cmd.motor_torque_limit)
        tl = self.load.step(dt, v[self.idx["load"]], cmd.load_motor_torque)
        self.plant.step(tm, 0.0, {}, inputs={"load_torque": tl})
        tr = self.truth = self.plant.truth()
        self._update_sensors(dt)
        w = tr.velocity
        wd = w[self.idx["drum"]]
        alpha = (wd - self._w_drum) / dt
        self._w_drum = wd
        pos = tr.position
        out = {}
        for name, acc in self.accel.items():
            out[name] = acc.advance(tr.t, alpha, w[self.idx["spider"]], pos[self.idx["spider"]],
                                    w[self.idx["drive"]], pos[self.idx["drive"]])
        return out

    def _update_sensors(self, dt: float) -> None:
        tr = self.truth
        for k, s in self.tach.items():
            s.update(dt, tr.velocity[self.idx[k]])
        self.load_speed.update(dt, tr.velocity[self.idx["load"]])
        self.torque_meter.update(dt, tr.effort[self.idx["load"]])
        self.ir.update(dt, tr.temperature[self.ir_at])

    def read(self) -> dict[str, float]:
        """One reading of the 1 kHz sensors."""
        r = self.readings
        for k, s in self.tach.items():
            r[k] = s.read()
        r["load_speed"] = self.load_speed.read()
        r["load_torque"] = self.torque_meter.read()
        return r

    def measurements(self) -> Measurements:
        r = self.readings
        return Measurements(self.plant.t, r["drive"], r["drum"], 0.0, r["load_torque"], {},
                            {"drum": r.get("ir", math.nan)} if "ir" in r else {})

    def estop(self) -> None:
        self.estopped = True
        self.motor.estop()
        self.load.estop()


def run_dyno(cfg: DynoConfig, program: Program, out: Path | str | None, *, storage: str = "mcap",
             seed: int = 0, force: bool = False, max_duration: float = 36000.0) -> dict[str, Any]:
    """Run ``program`` on the in-process dyno; write a bag to ``out`` (None: no bag)."""
    dev = DynoDevices(cfg, seed)
    period = cfg.common.device_period
    ctl = cfg.controller
    ex = ProgramExecutor(program, [], {}, Commands({}, 0.0, None, 0.0,
                                                   load_motor_torque=cfg.load_motor.torque_command))
    ir_every = max(1, int(round(1.0 / (cfg.temperature_sensor.rate * period))))
    fast_every = max(1, int(round(1.0 / (cfg.torque_speed_sensor.rate * period))))
    tt_every = max(1, int(round(0.01 / period)))
    status_every = max(1, int(round(1.0 / (ctl.status_rate * period))))
    ctl_every = max(1, int(round(1.0 / (ctl.rate * period))))
    max_steps = int(math.ceil(max_duration / period))
    writer = BagWriter(out, storage=storage, force=force) if out is not None else None
    rec = _DynoRecording(writer, dev, cfg.common.record_accelerometers) if writer else None
    n = 0
    stats = {"max_drum_temperature": dev.truth.temperature[dev.clutch_name]}
    steps = program.steps
    logging = True          # the step in force logs (a repeat block's log_every)
    windows = [[0.0, math.inf]]     # logged time spans [s]: accelerometer samples come in batches

    def kept(samples: dict[str, tuple[np.ndarray, np.ndarray]]
             ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        if len(windows) == 1 and windows[0][1] == math.inf:
            return samples
        out = {}
        for name, (ts, xs) in samples.items():
            keep = np.zeros(len(ts), bool)
            for a, b in windows:
                keep |= (ts > a - 1e-9) & (ts <= b + 1e-9)
            out[name] = (ts[keep], xs[keep])
        return out
    try:
        ex.start(0.0)
        cmds = ex.update(dev.measurements())
        prev = None
        while True:
            stamp = int(round(dev.t * NS)) if n else 0
            if n % ctl_every == 0 and n:
                cmds = ex.update(dev.measurements())
            if rec is not None:
                if cmds != prev or n % 20 == 0:
                    rec.command("motor/speed_command", stamp, cmds.motor_speed)
                    if cmds.load_motor_torque is not None:
                        rec.command("load_motor/torque_command", stamp, cmds.load_motor_torque)
                    prev = cmds
                if ex.status_changed or n % status_every == 0:
                    st = ex.status
                    rec.status(stamp, st.program, st.state, st.step_index, st.step_name, st.reason)
                    i = st.step_index
                    now = steps[i].log if 0 <= i < len(steps) else True
                    if now != logging:
                        if now:
                            windows.append([dev.t, math.inf])
                        else:
                            windows[-1][1] = dev.t
                        logging = now
            if ex.finished or n >= max_steps:
                break
            samples = dev.step(cmds)
            n += 1
            tr = dev.truth
            if n % fast_every == 0:
                dev.read()
            if n % ir_every == 0:
                dev.readings["ir"] = dev.ir.read()
            temp = tr.temperature[dev.clutch_name]
            if temp > stats["max_drum_temperature"]:
                stats["max_drum_temperature"] = temp
            if rec is not None and logging:
                rec.period(int(round(tr.t * NS)), tr, dev.readings, kept(samples),
                           n % fast_every == 0, n % tt_every == 0, n % ir_every == 0)
            elif rec is not None and samples and any(len(ts) for ts, _ in samples.values()):
                rec.samples(kept(samples))
        if rec is not None:
            rec.samples(kept({name: a.flush() for name, a in dev.accel.items()}))
            rec.flush()
            writer.close()
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    st = ex.status
    clutch = dev.plant.elements[dev.clutch_name]
    return {"bag": str(out) if out is not None else None, "duration": dev.t, "status": st.state,
            "reason": st.reason, "messages": rec.count if rec else 0,
            "friction_work": clutch.heat_in, "lining": clutch.lining.code,
            "final_drum_temperature": clutch.drum_temperature,
            "final_lining_temperature": clutch.lining_temperature, **stats}


#: bytes of messages the recording hands the bag writer at a time, in periods at most
#: WINDOW_MAX and at least WINDOW_MIN: about the writer's chunk.  With the 5120 Hz
#: accelerometers (4 kB per period) 2000 periods made 8 MB temporaries: a one-cycle run
#: spent 0.6-0.8 s of system time on page faults and writing them, 0.1-0.2 s at 250
WINDOW_BYTES = 1 << 20
WINDOW_MIN, WINDOW_MAX = 50, 2000


class _DynoRecording:
    """Block-buffered topics of the dyno (same approach as :mod:`.recording`), written in
    log-time order (:class:`~clutch_twin.bag.ordered.LogTimeQueue`): a window goes out up to
    the current period or the accelerometers' next sample, whichever is earlier."""

    def __init__(self, writer: BagWriter, dev: DynoDevices, accelerometers: bool,
                 namespace: str = "/bench", window: int | None = None) -> None:
        self.writer = writer
        self.queue = LogTimeQueue(writer)
        self.dev = dev
        self.count = 0
        clutch = dev.clutch_name
        self.h = {}
        for spec in centrifugal_topics(clutch, list(dev.accel) if accelerometers else []):
            self.h[spec.name] = writer.add_topic(full_name(spec.name, namespace), spec.msgtype)
        names = list(dev.names)
        n = len(names)
        truth = JointStateEncoder(names)
        tach = JointStateEncoder(["drive", "spider", "drum"])
        load = JointStateEncoder(["load"])
        self.layouts = {
            "truth/joint_states": FixedLayout(lambda t, v: truth.encode(t, v[:n], v[n:2 * n],
                                                                         v[2 * n:]), 3 * n),
            "sensors/tachometers": FixedLayout(lambda t, v: tach.encode(t, (), v, ()), 3),
            "sensors/torque_speed/load": FixedLayout(lambda t, v: load.encode(t, (), v[:1], v[1:]),
                                                     2),
            f"truth/temperature/{clutch}": FixedLayout(lambda t, v: encode_temperature(t, v[0]), 1),
            "sensors/temperature/drum": FixedLayout(lambda t, v: encode_temperature(t, v[0]), 1),
        }
        self.buf: dict[str, tuple[list[int], list[float]]] = {k: ([], []) for k in self.layouts}
        if window is None:      # about WINDOW_BYTES of messages per window (see WINDOW_BYTES)
            per_period = 31 + self.layouts["truth/joint_states"].size
            per_period += 2 * (31 + self.layouts["sensors/tachometers"].size)
            if accelerometers:
                per_period += sum((31 + imu_size(name)) * a.params.sample_rate * dev.period
                                  for name, a in dev.accel.items())
            window = int(min(WINDOW_MAX, max(WINDOW_MIN, WINDOW_BYTES / per_period)))
        self.window = window
        self.acc = {name: ([], []) for name in dev.accel} if accelerometers else {}
        self.clutch = clutch

    def period(self, stamp: int, tr: Any, r: dict[str, float],
               samples: dict[str, tuple[np.ndarray, np.ndarray]], fast: bool, tt: bool,
               ir: bool) -> None:
        b = self.buf
        s, v = b["truth/joint_states"]
        s.append(stamp)
        v.extend(tr.position)
        v.extend(tr.velocity)
        v.extend(tr.effort)
        if fast:
            s, v = b["sensors/tachometers"]
            s.append(stamp)
            v.extend((r["drive"], r["spider"], r["drum"]))
            s, v = b["sensors/torque_speed/load"]
            s.append(stamp)
            v.extend((r["load_speed"], r["load_torque"]))
        if tt:
            s, v = b[f"truth/temperature/{self.clutch}"]
            s.append(stamp)
            v.append(tr.temperature[self.clutch])
        if ir:
            s, v = b["sensors/temperature/drum"]
            s.append(stamp)
            v.append(r["ir"])
        self.samples(samples)
        if len(b["truth/joint_states"][0]) >= self.window:
            self.flush_periodic()
            self.queue.write_before(self._cut(stamp))

    def _cut(self, stamp: int) -> int:
        """Log time [ns] before which nothing more can come: this period (its events may still
        follow) or the accelerometers' next sample (they come in batches)."""
        cut = stamp
        for name in self.acc:
            t = self.dev.accel[name].next_sample_time()
            if t is not None:
                cut = min(cut, int(round(t * NS)))
        return cut

    def samples(self, samples: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """Queue accelerometer samples (times [s], readings) per sensor."""
        for name, (ts, xs) in self.acc.items():
            t_s, x_s = samples[name]
            if len(t_s):
                ts.append(t_s)
                xs.append(x_s)

    def flush_periodic(self) -> None:
        for rel, (s, v) in self.buf.items():
            if s:
                lay = self.layouts[rel]
                st = np.array(s, dtype=np.int64)
                vals = np.array(v, dtype=np.float64).reshape(len(s), lay.n_values)
                self.queue.block(self.h[rel], st, lay.encode_many(st, vals))
                self.count += len(s)
                s.clear()
                v.clear()
        for name, (ts, xs) in self.acc.items():
            if ts:
                t = np.concatenate(ts)
                stamps = np.round(t * NS).astype(np.int64)
                self.queue.block(self.h[f"sensors/acceleration/{name}"], stamps,
                                 encode_imu_block(stamps, np.concatenate(xs), name))
                self.count += len(t)
                ts.clear()
                xs.clear()

    def command(self, rel: str, stamp: int, value: float) -> None:
        self.queue.message(self.h[rel], stamp, encode_float64(value))
        self.count += 1

    def status(self, stamp: int, program: str, state: str, step: int, step_name: str,
               reason: str) -> None:
        level = STATUS_LEVELS["ERROR"] if state == "aborted" else STATUS_LEVELS["OK"]
        values = {"step": str(step), "step_name": step_name, "state": state, "reason": reason}
        self.queue.message(self.h["controller/status"], stamp,
                           encode_status(program, level, state, "controller", values))
        self.count += 1

    def flush(self) -> None:
        """Write everything still buffered (the end of the run)."""
        self.flush_periodic()
        self.queue.write_all()


def run_cli(args: Any) -> int:
    """``clutch-twin run`` for a centrifugal-dyno params file."""
    from ..bag.writer import BagError
    cfg = load_dyno_config(args.config, args.set or [])
    program = load_program(args.program, [])
    out = Path(args.out)
    if out.exists() and not args.force:
        raise BagError(f"{out}: output exists; refusing to overwrite it (use --force to replace it)")
    result = run_dyno(cfg, program, out, storage=args.storage, seed=args.seed, force=args.force,
                      max_duration=args.max_duration)
    (out / "clutch_twin_config.yaml").write_text(dyno_yaml(cfg))
    (out / "clutch_twin_summary.json").write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(f"program {result['status']} after {result['duration']:.3f} s simulated; lining "
          f"{result['lining']}; friction work {result['friction_work'] / 1e3:.2f} kJ; drum "
          f"{result['final_drum_temperature']:.1f} degC at the end -> {out}")
    return 0 if result["status"] == "done" else 1
