"""The separation study's corners on the stand-alone plate stack (PHYSICS 2.10, 3.2).

Runs :func:`clutch_twin.physics.separation_run.simulate_separation` (1.0 MPa press for
0.4 s at a held speed difference, then the valve's exponential decline, 50 ms) for the
study's extremes -- viscosity 0.05 vs 0.09 Pa*s, damping ratio 2.297 vs 0.729, speed
difference 180 vs 720 r/min -- and prints the analysis figures as the README table.
Everything else at the StackParams/FieldParams defaults (viscosity 0.07, zeta 1.0,
720 r/min).  Run: .venv/bin/python benchmarks/separation_study.py
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from clutch_twin.analysis.separation import analyse  # noqa: E402
from clutch_twin.physics.plate_stack import StackParams  # noqa: E402
from clutch_twin.physics.separation_run import simulate_separation  # noqa: E402

W = math.pi / 30.0
CASES = [
    ("viscosity 0.05 Pa*s", {"viscosity": 0.05}, 720),
    ("viscosity 0.09 Pa*s", {"viscosity": 0.09}, 720),
    ("zeta 2.297", {"damping_ratio": 2.297}, 720),
    ("zeta 0.729", {"damping_ratio": 0.729}, 720),
    ("speed difference 180 r/min", {}, 180),
    ("speed difference 720 r/min", {}, 720),
]
#: the study's measured mean contact stress [Pa] (PHYSICS 1.1/3.2), by speed difference [r/min]
STUDY_STRESS = {180: 5.6e5, 720: 1.8e6}


def main() -> None:
    print("| case | separation time [s] | max separation speed [mm/s] | torque peak [N·m] | "
          "torque oscillation amplitude [N·m] | oscillation frequency [Hz] | steel-plate rise [K] | "
          "spread [K] | mean contact stress, model [Pa] | study [Pa] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, kw, n in CASES:
        run = simulate_separation(StackParams(**kw), dw=n * W, duration=1.5)
        r, _ = analyse(run.t, run.x, run.v, run.gap, run.contact_force, run.torque,
                       run.nominal_gap, run.face_area, run.field)
        freq = (f"{r.oscillation_frequency:.1f}" if math.isfinite(r.oscillation_frequency)
                else f"{r.oscillation} ({r.oscillation_maxima} max.)")
        study = f"{STUDY_STRESS[n]:.2g}" if n in STUDY_STRESS and not kw else "-"
        print(f"| {name} | {r.separation_time:.3f} | {r.max_separation_speed_mm_s:.0f} | "
              f"{r.torque_peak:.0f} | {r.oscillation_amplitude:.2f} | {freq} | "
              f"{r.temperature_rise:.2f} | {r.temperature_spread:.2f} | "
              f"{r.mean_contact_stress:.3g} | {study} |")


if __name__ == "__main__":
    main()
