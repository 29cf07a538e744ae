"""The deterministic in-process runner behind ``clutch-twin run``.

Simulated time, fixed device period (1 ms) with physics substeps (0.1 ms), the
shift program executed by the same executor the controller node uses, on
measured sensor values only.  Every topic of DESIGN §3 is written at its
default rate into a rosbag2 bag whose header stamps and log times are the
simulated time.  Same config, program and seed give identical payloads.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..bag.writer import BagWriter
from ..programs.executor import Commands, ProgramExecutor
from ..progress import progress
from ..programs.schema import Program
from .config_model import BenchConfig
from .devices import BenchDevices
from .drive import DriveTraces
from .recording import BenchRecording

NS = 1_000_000_000


@dataclass
class PackSummary:
    """Clutch metrics of one pack over a run."""
    peak_torque: float = 0.0            # max |friction torque| at the 1 kHz truth samples [N·m]
    peak_time: float = math.nan         # s
    torque_rise_time: float = math.nan  # first time the friction torque exceeded 1 % of its peak [s]
    lock_up_time: float = math.nan      # first lock-up after the torque rose [s]
    slip_time: float = math.nan         # lock_up_time - torque_rise_time [s]
    friction_work: float = 0.0          # J
    peak_friction_power: float = 0.0    # W
    max_temperature: float = -math.inf  # steel plate, degC
    heat_to_oil: float = 0.0            # J
    heat_stored: float = 0.0            # J


@dataclass
class RunResult:
    bag: Path | None
    duration: float
    status: str
    reason: str
    packs: dict[str, PackSummary]
    messages: int
    warnings: list[str] = field(default_factory=list)

    def format(self) -> str:
        lines = [f"program {self.status}{' (' + self.reason + ')' if self.reason else ''} "
                 f"after {self.duration:.3f} s simulated; {self.messages} messages"
                 + (f" -> {self.bag}" if self.bag else "")]
        lines.append(f"{'pack':<6}{'peak torque':>14}{'at':>9}{'torque rise':>13}{'lock-up':>10}"
                     f"{'slip time':>11}{'friction work':>15}{'peak power':>12}{'max plate T':>13}")
        for k, s in self.packs.items():
            def f(x: float, unit: str, fmt: str = ".3f") -> str:
                return "-" if not math.isfinite(x) else f"{x:{fmt}} {unit}"
            lines.append(f"{k:<6}{f(s.peak_torque, 'N·m', '.1f'):>14}{f(s.peak_time, 's'):>9}"
                         f"{f(s.torque_rise_time, 's'):>13}{f(s.lock_up_time, 's'):>10}"
                         f"{f(s.slip_time, 's'):>11}{f(s.friction_work / 1e3, 'kJ', '.2f'):>15}"
                         f"{f(s.peak_friction_power / 1e3, 'kW', '.1f'):>12}"
                         f"{f(s.max_temperature, '°C', '.1f'):>13}")
        lines.extend(f"warning: {w}" for w in self.warnings)
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        return {"bag": str(self.bag) if self.bag else None, "duration": self.duration,
                "status": self.status, "reason": self.reason, "messages": self.messages,
                "warnings": list(self.warnings),
                "packs": {k: vars(s).copy() for k, s in self.packs.items()}}


def _initial_commands(cfg: BenchConfig) -> Commands:
    return Commands({k: 0.0 for k in cfg.packs}, 0.0, None, 0.0,
                    {k: a.initial_command for k, a in cfg.actuators.items()})


def run_program(cfg: BenchConfig, program: Program, out: Path | str | None, *, storage: str = "mcap",
                seed: int = 0, force: bool = False, max_duration: float = 3600.0,
                devices: BenchDevices | None = None, drive: DriveTraces | None = None,
                progress_bar: bool = False, study: bool = False) -> RunResult:
    """Run ``program`` on the in-process bench; write a bag to ``out`` (None: no bag).

    ``progress_bar``: show simulated seconds on a terminal once the run has
    taken 2 s of wall time (:func:`clutch_twin.progress.progress`).
    ``study``: a point of a sweep or fit: the compiled period loop
    (:mod:`.compiled`) runs unless ``CLUTCH_TWIN_JIT=0`` (a single run uses it with
    ``CLUTCH_TWIN_JIT=1``, :func:`clutch_twin.physics.jit.loop_enabled`); the results
    are the same either way.

    The bag is written into a temporary directory and moved to ``out`` only
    when complete; an existing ``out`` is kept unless ``force``.
    """
    dev = devices or BenchDevices(cfg, seed=seed)
    if drive is not None:
        dev.drive = drive
    packs = cfg.packs
    period = cfg.common.device_period
    ctl = cfg.controller
    ex = ProgramExecutor(program, packs, cfg.ratios, _initial_commands(cfg))
    summary = {k: PackSummary() for k in packs}
    # schedule in device periods
    every = {name: max(1, int(round(1.0 / (rate * period))))
             for name, rate in (("fast", 1000.0), ("truth_temp", 100.0),
                                ("ir", cfg.temperature_sensor.rate), ("status", ctl.status_rate),
                                ("heartbeat", ctl.command_rate))}
    every["fast"] = max(1, int(round(1.0 / (cfg.torque_speed_sensor.rate * period))))
    every["pressure"] = max(1, int(round(1.0 / (cfg.pressure_sensor.rate * period))))
    ctl_every = max(1, int(round(1.0 / (ctl.rate * period))))
    max_steps = int(math.ceil(max_duration / period))
    writer = BagWriter(out, storage=storage, force=force) if out is not None else None
    rec = (BenchRecording(writer, packs, dev.truth.names, actuated=list(cfg.actuators))
           if writer is not None else None)
    stacked = [(k, el) for k, el in dev.plant.elements.items() if hasattr(el, "plate_joints")]
    field_every = max(1, int(round(0.1 / period)))          # truth/temperature_field at 10 Hz
    if rec is not None:
        for k, el in stacked:
            rec.add_plates(k, el.plate_joints()[0])
    last_sent: dict[str, float] = {}
    fast_every, ir_every, p_every = every["fast"], every["ir"], every["pressure"]
    tt_every, status_every, hb_every = every["truth_temp"], every["status"], every["heartbeat"]
    valves = [(k, dev.valves[k]) for k in cfg.valve_packs]
    plant = dev.plant
    readings = dev.readings
    efforts: dict[str, list[float]] = {k: [] for k in packs}
    powers: dict[str, float] = {k: 0.0 for k in packs}
    max_temp: dict[str, float] = dict(dev.truth.temperature)
    pack_cols = [(k, dev.truth.names.index(k), efforts[k]) for k in packs]
    fast = _fast_loop(dev, drive, every, ctl_every, study)
    fast_wait = 0                   # periods to run in Python before trying the kernel again
    fast_miss = 0
    block_open = False              # blocks recorded since the last window check (end_block due)
    n = 0
    bar = progress(total=None, desc=f"run {program.name}", unit="s simulated",
                   quiet=not progress_bar, delay=2.0)
    bar_every = max(1, int(round(0.1 / period)))
    try:
        ex.start(0.0)
        cmds = ex.update(dev.measurements())
        prev_cmds = None
        while True:
            if fast is not None and n and not dev.estopped:
                if fast_wait:
                    fast_wait -= 1
                else:
                    w = ex.watch()
                    done = 0
                    if w is not None:
                        t_start = dev.t
                        done, _ = fast.run(n, min(max_steps - n, CHUNK), cmds, w, ex)
                        if done:
                            _record_chunk(fast, rec, n, done, t_start, cmds, ex, last_sent, every,
                                          pack_cols, powers, max_temp, block_open)
                            block_open = rec is not None
                            n += done
                            bar.update((n // bar_every - (n - done) // bar_every) * bar_every * period)
                    if done:
                        fast_miss = 0
                    else:               # nothing quiet here: back off (1, 2, 4 .. 64 periods)
                        fast_wait = min(64, 1 << fast_miss)
                        fast_miss += 1
            stamp = int(round(dev.t * NS)) if n else 0
            # -- controller side (at t): commands as sent
            if n % ctl_every == 0 and n:
                cmds = ex.update(dev.measurements())
            if rec is not None:
                heartbeat = n % hb_every == 0
                if heartbeat or cmds != prev_cmds:
                    _record_commands(rec, stamp, cmds, last_sent, heartbeat)
                    prev_cmds = cmds
                if ex.status_changed or n % status_every == 0:
                    st = ex.status
                    rec.status(stamp, st.program, st.state, st.step_index, st.step_name, st.reason)
            if ex.finished or n >= max_steps:
                break
            # -- bench side: one device period
            dev.step(cmds)
            n += 1
            if n % bar_every == 0:
                bar.update(bar_every * period)
            tr = dev.truth
            if not dev.estopped:
                reason = dev.interlock()
                if reason is not None:
                    dev.estop()
                    ex.abort(f"interlock: {reason}", tr.t)
                    cmds = ex.update(dev.measurements())
                    if rec is not None:
                        rec.estop(int(round(tr.t * NS)), True)
            if n % fast_every == 0:
                dev.read_fast()
            if n % ir_every == 0:
                dev.read_temperatures()
            if rec is not None:
                if block_open:
                    rec.end_block(int(round(tr.t * NS)))
                    block_open = False
                rec.period(int(round(tr.t * NS)), tr, readings, [v.pressure for _, v in valves],
                           n % fast_every == 0, n % p_every == 0, n % tt_every == 0, n % ir_every == 0)
                for k, el in stacked:
                    stamp_k = int(round(tr.t * NS))
                    _, pos, vel, eff = el.plate_joints()
                    rec.plates(stamp_k, k, pos, vel, eff)
                    if n % field_every == 0:
                        rec.temperature_field(stamp_k, k, el.temperature_field())
            eff = tr.effort
            fp = plant.friction_power
            temp = tr.temperature
            for k, col, eff_k in pack_cols:
                eff_k.append(eff[col])
                if fp[k] > powers[k]:
                    powers[k] = fp[k]
                if k in temp and temp[k] > max_temp[k]:
                    max_temp[k] = temp[k]
        if writer is not None:
            rec.flush()
            writer.close()
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    finally:
        bar.close()
    t0 = dev.t - n * period
    st = ex.status
    for k in packs:
        s = summary[k]
        e = np.abs(np.array(efforts[k], dtype=np.float64))
        if e.size:
            i_peak = int(np.argmax(e))            # the first maximum, as max(range, key) finds
            s.peak_torque, s.peak_time = float(e[i_peak]), t0 + (i_peak + 1) * period
        s.peak_friction_power = powers[k]
        s.max_temperature = max_temp.get(k, -math.inf)
        s.friction_work = dev.plant.pack_work(k)
        th = dev.plant.thermal.get(k) or getattr(dev.plant.elements[k], "field", None)
        if th is not None:
            s.heat_to_oil, s.heat_stored = th.heat_to_oil, th.heat_stored
        if s.peak_torque > 0.0:
            thr = 0.01 * s.peak_torque
            s.torque_rise_time = t0 + (int(np.argmax(e > thr)) + 1) * period
            locks = [t for t in dev.plant.stuck_times(k) if t >= s.torque_rise_time]
            if locks:
                s.lock_up_time = locks[0]
                s.slip_time = s.lock_up_time - s.torque_rise_time
    warnings = []
    if dev.brake.overpower_time > 0.0:
        warnings.append(f"powder brake above its slip-power rating ({cfg.brake.max_slip_power / 1e3:.0f} kW) "
                        f"for {dev.brake.overpower_time:.3f} s, peak {dev.brake.max_slip_power_seen / 1e3:.1f} kW")
    for name, count in dev.saturation_counts().items():
        if count:
            warnings.append(f"sensor {name} out of range in {count} readings (flagged, values clipped)")
    if n >= max_steps and not ex.finished:
        warnings.append(f"stopped at the maximum duration of {max_duration:g} s before the program ended")
    return RunResult(Path(out) if out is not None else None, dev.t, st.state, st.reason, summary,
                     rec.count if rec is not None else 0, warnings)


#: periods per call of the compiled loop (its output rows)
CHUNK = 2000


def _fast_loop(dev: BenchDevices, drive: DriveTraces | None, every: dict[str, int], ctl_every: int,
               study: bool) -> Any:
    """The compiled period loop for ``dev`` (:mod:`.compiled`), or None where it does not apply."""
    from ..physics import jit
    if not jit.loop_enabled(study):
        return None
    from .compiled import BenchKernel, why_not
    if why_not(dev, drive, study) is not None:
        return None
    return BenchKernel(dev, every, ctl_every)


def _stamps(t: Any) -> Any:
    """``int(round(t * NS))`` of every time in array ``t`` [s] (what the Python loop stamps:
    ``numpy.rint`` rounds half to even as ``round`` does), as int64."""
    return np.rint(t * NS).astype(np.int64)


def _record_chunk(fast: Any, rec: BenchRecording | None, n0: int, done: int, t_start: float,
                  cmds: Commands, ex: ProgramExecutor, last_sent: dict[str, float],
                  every: dict[str, int], pack_cols: list, powers: dict[str, float],
                  max_temp: dict[str, float], block_open: bool) -> None:
    """What the Python loop records and sums up in periods ``n0 .. n0 + done - 1``, from the
    compiled loop's output rows (the commands and the status are constant in them).

    The window check of these blocks (:meth:`BenchRecording.end_block`) is left to whatever
    records the next period, once the events before it (its controller tick) are recorded."""
    L = fast.L
    OT = fast.OT[:done]
    OJ = fast.OJ[:done]
    nj = L.joints
    for k, col, eff_k in pack_cols:
        eff_k.extend(OJ[:, 2 * nj + col].tolist())
    elements = L.elements
    for k in powers:
        if k in elements:
            p = float(fast.OFP[:done, elements.index(k)].max())
            if p > powers[k]:
                powers[k] = p
    for j, k in enumerate(L.thermal):
        if k in max_temp:
            x = float(fast.OTT[:done, j].max())
            if x > max_temp[k]:
                max_temp[k] = x
    if rec is None:
        return
    s = _stamps(OT)
    stamps = s.tolist()
    ticks = [int(round(t_start * NS))] + stamps[:-1]            # each period's controller tick
    hb, st_every = every["heartbeat"], every["status"]
    st = ex.status
    end = n0 + done
    due = sorted(set(range(-(-n0 // hb) * hb, end, hb)) | set(range(-(-n0 // st_every) * st_every, end, st_every)))
    for n in due:                   # the periods with a heartbeat or a status, in order
        if n % hb == 0:
            _record_commands(rec, ticks[n - n0], cmds, last_sent, True)
        if n % st_every == 0:
            rec.status(ticks[n - n0], st.program, st.state, st.step_index, st.step_name, st.reason)
    if block_open:
        rec.end_block(stamps[0])
    m = np.arange(n0 + 1, n0 + done + 1)
    OR = fast.OR[:done]
    nv = L.nv
    rec.block("truth/joint_states", s, OJ)
    zeros = np.zeros(done)
    for j, k in enumerate(L.packs):
        rec.block(f"truth/pressure/{k}", s, np.column_stack((fast.OP[:done, j], zeros)))
    fast_rows = m % every["fast"] == 0
    for j, side in enumerate(("input", "output")):
        rec.block(f"sensors/torque_speed/{side}", s[fast_rows],
                  np.column_stack((OR[fast_rows, j], OR[fast_rows, 2 + j])))
    for due, kind, col in (("pressure", "sensors/pressure", 4), ("truth_temp", "truth/temperature", -1),
                           ("ir", "sensors/temperature", 4 + nv)):
        rows = m % every[due] == 0
        if not rows.any():
            continue
        for j, k in enumerate(L.packs):
            v = fast.OTT[:done][rows, L.thermal.index(k)] if col < 0 else OR[rows, col + j]
            rec.block(f"{kind}/{k}", s[rows], np.column_stack((v, np.zeros(len(v)))))


def _record_commands(rec: BenchRecording, stamp: int, cmds: Commands, last: dict[str, float],
                     heartbeat: bool) -> None:
    """Write command topics on change, and all of them at the heartbeat rate."""
    values = {f"valve/{k}/command": v for k, v in cmds.valve.items() if k not in cmds.actuator}
    values.update({f"actuator/{k}/command": v for k, v in cmds.actuator.items()})
    values["motor/speed_command"] = cmds.motor_speed
    values["brake/current_command"] = cmds.brake_current
    if cmds.motor_torque_limit is not None:
        values["motor/torque_limit"] = cmds.motor_torque_limit
    for rel, v in values.items():
        if heartbeat or last.get(rel) != v:
            rec.command(rel, stamp, v)
            last[rel] = v
