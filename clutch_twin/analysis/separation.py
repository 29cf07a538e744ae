"""``clutch-twin analyze separation BAG``: plate separation, gap recovery, torque, plate heat.

Definitions (PHYSICS 2.10; every function works on arrays, times in s):

* **reference (initial) positions**: the body positions at the last sample
  before the piston leaves its rest, i.e. before ``|x_0 - x_0[0]|`` first
  exceeds ``tol`` -- the stack as it sits, spinning, before the press;
* **opening** ``t_open``: the first sample after the last one at which every
  friction interface is in contact (gap <= 0);
* **end of separation** ``t_end``: the first sample at or after ``t_open`` at
  which *every* body (piston and plates) is within ``tol`` of its reference
  position; ``tol`` defaults to 5 % of the nominal gap (25 um for 0.5 mm).
  Separation time = ``t_end - t_open`` (NaN if the record ends first);
* **gap recovery** ``h0_i = delta_i/delta_0``;
* **phases**: ``A0`` touching (every friction interface in contact, no slip,
  ``|dw| <= slip_eps``), ``A1`` touching and slipping, ``B0`` from
  ``t_open`` to ``t_end``, ``B1`` after ``t_end`` (post-separation
  oscillation), ``-`` before the first contact and while the pack is open
  before or between contacts;
* **max separation speed**: the largest ``|v|`` of any plate (piston
  excluded) in B0 [reported in mm/s];
* **separation torque**: the pack torque; its peak ``max |T|``; its
  oscillation in the 0.2 s window that starts at the first local minimum of
  ``|T|`` after its first fall below 10 % of the peak: amplitude = half the
  peak-to-peak of the residual of a straight-line fit, frequency = (number of
  torque maxima - 1) / time from the first to the last (maxima with a
  prominence of at least 2 % of the window's range); with fewer than two maxima the
  frequency is NaN and the report says ``no oscillation detected`` (``oscillation``:
  ``"detected"`` or ``"no oscillation detected"``, ``oscillation_maxima`` = the count;
  the amplitude is then that of the single rebound or decay in the window, as measured);
* **shaft torque oscillation** (``shaft_*``): the same torque figures of the
  torque meter's shaft torque (the truth effort of the shaft joint the
  TR-1C sits on, ``--shaft``, default ``input_shaft``: the coupling torque,
  before the sensor's noise and lag) -- the separation torque a bench
  measures, which also carries the drive train's modes (README);
* **mean contact stress before release**: the mean over friction interfaces
  and over the ``window`` (default 0.1 s) before the last full-contact sample,
  of contact force / face area [Pa];
* **plate temperature rise**: the largest rise of the field's mean above its
  first snapshot, and the spread ``max - min`` of the field at that snapshot.

Bag topics (DESIGN §3): ``truth/plates/<k>`` (JointState; joints ``piston``,
``steel_i``/``friction_i`` with position = displacement from rest, ``gap_i``
with position = gap, ``contact_i`` with effort = contact force),
``truth/joint_states`` (joint ``<k>``: velocity = slip, effort = torque) and
``truth/temperature_field/<k>`` (sensor_msgs/Image, encoding 32FC1, height =
radial cells from the inner radius, width = axial cells, degC).
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

NAME = "separation"
HELP = "plate separation: separation time, speed, gap recovery h0, torque, plate temperature"

PHASES = ("-", "A0", "A1", "B0", "B1")
NO_OSCILLATION = "no oscillation detected"
#: joint of the torque meter's shaft on the separation bench (torque_speed_sensor input_at)
DEFAULT_SHAFT = "input_shaft"


class SeparationError(ValueError):
    """The data cannot be analysed as a separation (missing contact, topic, joint)."""


@dataclass
class SeparationEvents:
    """Sample indices of the reference state, the opening and the end of separation."""

    i_ref: int
    i_open: int
    i_end: int | None
    t_open: float
    t_end: float
    separation_time: float


def reference_index(x_piston: np.ndarray, tol: float) -> int:
    """Last sample before the piston first leaves its rest by more than ``tol`` [m]."""
    moved = np.nonzero(np.abs(x_piston - x_piston[0]) > tol)[0]
    if len(moved) == 0:
        raise SeparationError("the piston never moves: no press in the record")
    return max(int(moved[0]) - 1, 0)


def separation_events(t: np.ndarray, x: np.ndarray, gap: np.ndarray,
                      tol: float) -> SeparationEvents:
    """Events of one separation; ``x`` (N, bodies) with the piston first, ``gap`` (N, z)."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    gap = np.asarray(gap, float)
    i_ref = reference_index(x[:, 0], tol)
    full = np.nonzero(np.all(gap <= 0.0, axis=1))[0]
    if len(full) == 0:
        raise SeparationError("the friction interfaces are never all in contact")
    i_open = int(full[-1]) + 1
    if i_open >= len(t):
        raise SeparationError("the pack is still closed at the end of the record")
    dev = np.max(np.abs(x - x[i_ref]), axis=1)
    back = np.nonzero(dev[i_open:] <= tol)[0]
    i_end = int(i_open + back[0]) if len(back) else None
    t_end = float(t[i_end]) if i_end is not None else math.nan
    return SeparationEvents(i_ref, i_open, i_end, float(t[i_open]), t_end,
                            t_end - float(t[i_open]))


def gap_recovery(gap: np.ndarray, nominal_gap: float) -> np.ndarray:
    """``h0_i = delta_i/delta_0`` (same shape as ``gap``)."""
    if not nominal_gap > 0.0:
        raise SeparationError(f"nominal gap must be > 0 m, got {nominal_gap!r}")
    return np.asarray(gap, float) / nominal_gap


def phase_labels(gap: np.ndarray, slip: np.ndarray, events: SeparationEvents,
                 slip_eps: float = 1e-3) -> np.ndarray:
    """One label of :data:`PHASES` per sample (see the module docstring)."""
    gap = np.asarray(gap, float)
    n = len(gap)
    labels = np.full(n, "-", dtype="<U2")
    touching = np.all(gap <= 0.0, axis=1)
    slipping = np.abs(np.asarray(slip, float)) > slip_eps
    labels[touching & ~slipping] = "A0"
    labels[touching & slipping] = "A1"
    end = events.i_end if events.i_end is not None else n
    labels[events.i_open:end] = "B0"
    labels[end:] = "B1"
    return labels


def max_separation_speed(v_plates: np.ndarray, events: SeparationEvents) -> float:
    """Largest plate speed ``|v|`` [m/s] in B0 (``v_plates`` (N, plates), piston excluded)."""
    end = events.i_end + 1 if events.i_end is not None else len(v_plates)
    return float(np.max(np.abs(np.asarray(v_plates)[events.i_open:end])))


@dataclass
class TorqueMetrics:
    peak: float
    t_peak: float
    oscillation_amplitude: float
    oscillation_frequency: float
    t_fall: float
    maxima: int = 0

    @property
    def oscillation(self) -> str:
        """``"detected"`` (two or more torque maxima in the window) or ``"no oscillation detected"``."""
        return "detected" if math.isfinite(self.oscillation_frequency) else NO_OSCILLATION


def torque_metrics(t: np.ndarray, torque: np.ndarray, window: float = 0.2) -> TorqueMetrics:
    """Peak of ``|T|`` and the oscillation after its fall (see the module docstring)."""
    t = np.asarray(t, float)
    y = np.asarray(torque, float)
    tq = np.abs(y)
    ip = int(np.argmax(tq))
    peak = float(tq[ip])
    below = np.nonzero(tq[ip:] < 0.1 * peak)[0]
    if len(below) == 0:
        return TorqueMetrics(peak, float(t[ip]), math.nan, math.nan, math.nan)
    i0 = ip + int(below[0])
    rising = np.nonzero(np.diff(tq[i0:]) > 0.0)[0]
    if len(rising):
        i0 += int(rising[0])            # first local minimum after the fall
    sel = (t >= t[i0]) & (t <= t[i0] + window)
    if np.count_nonzero(sel) < 8:
        return TorqueMetrics(peak, float(t[ip]), math.nan, math.nan, float(t[i0]))
    tw, yw = t[sel], y[sel]
    resid = yw - np.polyval(np.polyfit(tw - tw[0], yw, 1), tw - tw[0])
    amp = 0.5 * float(np.ptp(resid))
    from scipy.signal import find_peaks
    peaks, _ = find_peaks(yw, prominence=max(0.02 * float(np.ptp(yw)), 1e-9))
    freq = math.nan
    if len(peaks) >= 2:
        freq = (len(peaks) - 1) / float(tw[peaks[-1]] - tw[peaks[0]])
    return TorqueMetrics(peak, float(t[ip]), amp, freq, float(t[i0]), int(len(peaks)))


def mean_contact_stress(t: np.ndarray, contact_force: np.ndarray, face_area: float,
                        gap: np.ndarray, window: float = 0.1) -> float:
    """Mean contact stress [Pa] over the ``window`` [s] before the last full-contact sample."""
    t = np.asarray(t, float)
    full = np.nonzero(np.all(np.asarray(gap) <= 0.0, axis=1))[0]
    if len(full) == 0:
        raise SeparationError("the friction interfaces are never all in contact")
    i1 = int(full[-1])
    sel = (t >= t[i1] - window) & (t <= t[i1])
    return float(np.mean(np.asarray(contact_force, float)[sel]) / face_area)


def temperature_metrics(field: np.ndarray) -> tuple[float, float, int]:
    """``(rise, spread, snapshot)``: largest rise of the field mean [K], spread there [K]."""
    f = np.asarray(field, float)
    if f.ndim != 3 or len(f) == 0:
        raise SeparationError("temperature field must be (snapshots, nr, nz) and not empty")
    means = f.reshape(len(f), -1).mean(axis=1)
    i = int(np.argmax(means))
    return float(means[i] - means[0]), float(np.ptp(f[i])), i


@dataclass
class SeparationResult:
    """Figures of one separation (SI, speeds also in mm/s)."""

    t_open: float
    t_end: float
    separation_time: float
    max_separation_speed_mm_s: float
    torque_peak: float
    t_torque_peak: float
    oscillation_amplitude: float
    oscillation_frequency: float
    mean_contact_stress: float
    temperature_rise: float
    temperature_spread: float
    h0_final_min: float
    h0_final_max: float
    oscillation: str = NO_OSCILLATION
    oscillation_maxima: int = 0
    shaft_torque_peak: float = math.nan
    shaft_oscillation_amplitude: float = math.nan
    shaft_oscillation_frequency: float = math.nan
    shaft_oscillation: str = NO_OSCILLATION
    shaft_oscillation_maxima: int = 0


def analyse(t: np.ndarray, x: np.ndarray, v: np.ndarray, gap: np.ndarray,
            contact_force: np.ndarray, torque: np.ndarray, nominal_gap: float,
            face_area: float, field: np.ndarray | None = None,
            tol: float | None = None, shaft_torque: np.ndarray | None = None
            ) -> tuple[SeparationResult, SeparationEvents]:
    """All figures from arrays (``x``, ``v``: (N, bodies) with the piston first;
    ``shaft_torque``: the torque meter's shaft torque at ``t``, optional)."""
    tol = 0.05 * nominal_gap if tol is None else tol
    ev = separation_events(t, x, gap, tol)
    vmax = max_separation_speed(np.asarray(v)[:, 1:], ev)
    tm = torque_metrics(t, torque)
    sigma = mean_contact_stress(t, contact_force, face_area, gap)
    rise = spread = math.nan
    if field is not None and len(field):
        rise, spread, _ = temperature_metrics(field)
    h0 = gap_recovery(np.asarray(gap)[-1], nominal_gap)
    shaft = {}
    if shaft_torque is not None:
        ts = torque_metrics(t, shaft_torque)
        shaft = dict(shaft_torque_peak=ts.peak, shaft_oscillation_amplitude=ts.oscillation_amplitude,
                     shaft_oscillation_frequency=ts.oscillation_frequency,
                     shaft_oscillation=ts.oscillation, shaft_oscillation_maxima=ts.maxima)
    return SeparationResult(ev.t_open, ev.t_end, ev.separation_time, vmax * 1e3, tm.peak,
                            tm.t_peak, tm.oscillation_amplitude, tm.oscillation_frequency,
                            sigma, rise, spread, float(h0.min()), float(h0.max()),
                            tm.oscillation, tm.maxima, **shaft), ev


# ---------------------------------------------------------------------------- bag + CLI
def _plates_from_bag(bag: Path, pack: str, shaft: str | None = None):
    from clutch_twin.bag.reader import read_topics
    topics = [f"/bench/truth/plates/{pack}", "/bench/truth/joint_states",
              f"/bench/truth/temperature_field/{pack}"]
    data = read_topics(bag, None)
    if topics[0] not in data:
        raise SeparationError(f"{bag}: no topic {topics[0]} (a bench with plate dynamics?)")
    td = data[topics[0]]
    names = list(td.names)
    bodies = [i for i, n in enumerate(names) if n == "piston" or n.startswith(("steel_",
                                                                             "friction_"))]
    gaps = [i for i, n in enumerate(names) if n.startswith("gap_")]
    contacts = [i for i, n in enumerate(names) if n.startswith("contact_")]
    if not bodies or names[bodies[0]] != "piston" or not gaps or len(contacts) != len(gaps):
        raise SeparationError(f"{bag}: {topics[0]} lacks the piston/plate/gap/contact joints")
    pos, vel, eff = td.fields["position"], td.fields["velocity"], td.fields["effort"]
    t = td.t
    if topics[1] not in data or pack not in data[topics[1]].names:
        raise SeparationError(f"{bag}: no joint {pack!r} in {topics[1]}")
    js = data[topics[1]]
    j = list(js.names).index(pack)
    torque = np.interp(t, js.t, js.fields["effort"][:, j])
    slip = np.interp(t, js.t, js.fields["velocity"][:, j])
    shaft_torque = None
    joint = shaft or DEFAULT_SHAFT
    if joint in js.names:
        shaft_torque = np.interp(t, js.t, js.fields["effort"][:, list(js.names).index(joint)])
    elif shaft is not None:
        raise SeparationError(f"{bag}: --shaft: no joint {shaft!r} in {topics[1]} (joints: "
                              f"{', '.join(js.names)})")
    field = None
    if topics[2] in data:
        field = _decode_field(data[topics[2]])
    return (t, pos[:, bodies], vel[:, bodies], pos[:, gaps], eff[:, contacts], torque, slip,
            field, [names[i] for i in gaps], shaft_torque)


def _decode_field(td) -> np.ndarray:
    raw = td.fields.get("data")
    h = td.fields.get("height")
    w = td.fields.get("width")
    if raw is None or h is None or w is None:
        raise SeparationError("temperature field topic is not a sensor_msgs/Image")
    arr = np.asarray(raw, dtype=np.uint8)
    n = arr.shape[0]
    return arr.reshape(n, -1).view("<f4").reshape(n, int(h[0]), int(w[0])).astype(float)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="bag directory or file")
    parser.add_argument("--pack", default="k1", help="pack name (default k1)")
    parser.add_argument("--nominal-gap", type=float, default=0.5e-3,
                        help="nominal gap delta_0 [m] (default 0.5e-3)")
    parser.add_argument("--face-area", type=float, default=math.pi * (0.06545 ** 2 - 0.0505 ** 2),
                        help="friction face area [m^2] (default: separation-study plate)")
    parser.add_argument("--tol", type=float, default=None,
                        help="position tolerance of the end of separation [m] (default 5 %% of "
                             "the nominal gap)")
    parser.add_argument("--shaft", default=None,
                        help="truth joint of the torque meter's shaft for the shaft_* figures "
                             f"(default {DEFAULT_SHAFT}, skipped if the bag has none)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--plot", type=Path, default=None, help="write PNG plots to this directory")


def run(args: argparse.Namespace) -> int:
    import sys
    from clutch_twin.bag.writer import BagError
    try:
        (t, x, v, gap, fc, torque, slip, field, gap_names, shaft) = _plates_from_bag(
            args.bag, args.pack, args.shaft)
        res, ev = analyse(t, x, v, gap, fc, torque, args.nominal_gap, args.face_area, field,
                          args.tol, shaft_torque=shaft)
    except (SeparationError, BagError) as exc:
        print(f"clutch-twin analyze separation: {exc}", file=sys.stderr)
        return 2
    if args.json:
        # valid JSON: a figure that does not exist (NaN) is null, ``oscillation`` says why
        print(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                          for k, v in asdict(res).items()}, indent=2))
    else:
        for key, value in asdict(res).items():
            if key.endswith("oscillation_frequency") and not math.isfinite(value):
                maxima = getattr(res, key.replace("frequency", "maxima"))
                print(f"{key:28s} {NO_OSCILLATION} ({maxima} torque maximum "
                      f"in the 0.2 s window)")
            elif isinstance(value, str):
                print(f"{key:28s} {value}")
            else:
                print(f"{key:28s} {value:.6g}")
    if args.plot is not None:
        plot(args.plot, t, torque, gap_recovery(gap, args.nominal_gap), ev, field, gap_names,
             shaft_torque=shaft)
    return 0


def plot(out_dir: Path, t: np.ndarray, torque: np.ndarray, h0: np.ndarray,
         ev: SeparationEvents, field: np.ndarray | None,
         gap_names: Sequence[str] | None = None, r_range: tuple[float, float] = (49.2, 66.4),
         thickness_mm: float = 1.6, shaft_torque: np.ndarray | None = None) -> list[Path]:
    """PNG plots of torque, h0 curves and the temperature field at its hottest snapshot;
    with ``shaft_torque`` also pack and shaft torque around the fall."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, torque, lw=1.0)
    for tt, lab, y in ((ev.t_open, "opening", 0.92), (ev.t_end, "end of separation", 0.82)):
        if math.isfinite(tt):
            ax.axvline(tt, ls="--", color="grey")
            ax.text(tt, ax.get_ylim()[1] * y, " " + lab, fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("pack torque [N·m]")
    ax.set_title("Separation torque")
    ax.grid(alpha=0.3)
    paths.append(out_dir / "separation_torque.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    if shaft_torque is not None:
        tm = torque_metrics(t, torque)
        t0 = tm.t_fall if math.isfinite(tm.t_fall) else ev.t_open
        if math.isfinite(t0):
            sel = (t >= t0 - 0.03) & (t <= t0 + 0.25)
            fig, ax = plt.subplots(figsize=(8, 4))
            ax.plot(t[sel], shaft_torque[sel], lw=1.0, label="shaft torque at the torque meter")
            ax.plot(t[sel], torque[sel], lw=1.0, label="pack torque")
            lo = min(float(np.min(shaft_torque[sel])), float(np.min(torque[sel])))
            hi = max(float(np.max(torque[sel & (t >= t0)])),
                     float(np.max(shaft_torque[sel & (t >= t0)])))
            ax.set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
            ax.set_xlabel("time [s]")
            ax.set_ylabel("torque [N·m]")
            ax.set_title("Separation torque after its fall: pack and torque meter")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
            paths.append(out_dir / "separation_shaft_torque.png")
            fig.tight_layout()
            fig.savefig(paths[-1], dpi=110)
            plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4))
    names = gap_names or [f"gap_{i + 1}" for i in range(h0.shape[1])]
    for i in range(h0.shape[1]):
        ax.plot(t, h0[:, i], lw=0.9, label=names[i])
    ax.axhline(1.0, color="k", lw=0.6)
    if math.isfinite(ev.t_end):
        ax.axvline(ev.t_end, ls="--", color="grey")
    ax.set_xlim(t[max(ev.i_open - 50, 0)], t[-1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("gap recovery h0 = delta/delta_0 [-]")
    ax.set_title("Gap recovery per friction interface")
    ax.legend(fontsize=6, ncol=4)
    ax.grid(alpha=0.3)
    paths.append(out_dir / "separation_h0.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    if field is not None and len(field):
        _, _, i = temperature_metrics(field)
        fig, ax = plt.subplots(figsize=(8, 3.5))
        im = ax.imshow(field[i].T, origin="lower", aspect="auto", cmap="inferno",
                       extent=(r_range[0], r_range[1], 0.0, thickness_mm))
        fig.colorbar(im, ax=ax, label="temperature [°C]")
        ax.set_xlabel("radius [mm]")
        ax.set_ylabel("z [mm]")
        ax.set_title(f"Steel-plate temperature field at its hottest snapshot (#{i})")
        paths.append(out_dir / "separation_temperature_field.png")
        fig.tight_layout()
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
