"""The bench drivetrain as one driveline network (DESIGN §1, PHYSICS 2.5).

Drive motor -> input shaft -> each pack (through its own gear) -> output shaft
-> powder brake.  Motor rotor and input shaft are one rigid node ``input``
(J = motor_inertia + input_inertia), output shaft and brake rotor one node
``output`` (J = output_inertia + brake_inertia); each pack is a clutch element
from ``input`` to ``output`` whose driven flange is geared (``ratio_b`` = pack
ratio), so a clutch-to-clutch shift and a tie-up of two packs are solved by the
driveline's stick-slip logic.  The powder brake is a brake element on
``output`` with ``mu = 1, cgeo = 1`` and the brake torque as normal force: it
opposes rotation and holds at standstill up to its torque.

One :meth:`Drivetrain.step` advances one device period (e.g. 1 ms) in physics
substeps (e.g. 0.1 ms) with the device torques held, then updates the plate
temperatures from the exact friction work of the period.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

from .driveline import STUCK, Driveline
from .friction import ConstantFriction, TemperatureFriction
from .pack import PackParams
from .params import ParamError, param
from .thermal import PlateThermal, ThermalParams


@dataclass
class PlantParams:
    """Mechanical parameters of the bench (params file: ``clutch_plant: ...``)."""

    physics_step: float = param(1e-4, "s", "driveline integration step (<= 0.1 ms)",
                                min=1e-6, max=1e-4)
    motor_inertia: float = param(0.3, "kg*m^2", "drive motor / engine rotor inertia", min=0.0)
    input_inertia: float = param(0.2, "kg*m^2", "input shaft and pack drums", min=0.0)
    output_inertia: float = param(1.2, "kg*m^2", "output shaft, pack hubs reflected, load side", min=0.0)
    brake_inertia: float = param(0.3, "kg*m^2", "powder-brake rotor", min=0.0)
    initial_input_speed: float = param(0.0, "rad/s", "input shaft speed at t = 0")
    initial_slip: float = param(0.0, "rad/s", "slip of initial_slip_pack at t = 0 (input minus "
                                "ratio times output speed); sets the initial output speed")
    initial_slip_pack: str = param("", "-", "pack whose initial slip is initial_slip ('' = output "
                                   "starts at input speed / ratio of the first pack)")
    interlock_temperature: float = param(350.0, "degC", "plate over-temperature interlock: above it "
                                         "the bench goes to its safe state (IR sensor top: 380 degC)")
    interlock_speed: float = param(550.0, "rad/s", "over-speed interlock on either shaft (5250 r/min)",
                                   min=0.0, min_exclusive=True)

    def check(self) -> None:
        if self.motor_inertia + self.input_inertia <= 0.0:
            raise ParamError("input_inertia", "motor_inertia + input_inertia must be > 0")
        if self.output_inertia + self.brake_inertia <= 0.0:
            raise ParamError("output_inertia", "output_inertia + brake_inertia must be > 0")

    def substeps(self, device_period: float) -> int:
        """Physics steps per device period; ParamError unless a whole number."""
        n = device_period / self.physics_step
        if n < 1.0 - 1e-9 or abs(n - round(n)) > 1e-9:
            raise ParamError("physics_step", f"device period {device_period:g} s must be a whole "
                                             f"number of physics steps ({self.physics_step:g} s)")
        return int(round(n))


JOINTS_FIXED = ("motor", "input_shaft", "output_shaft", "brake")


@dataclass
class Truth:
    """Ground truth at one instant (DESIGN §3 ``truth/*``)."""
    t: float
    names: list[str]                  # motor, input_shaft, output_shaft, brake, packs...
    position: list[float]             # rad (packs: relative angle)
    velocity: list[float]             # rad/s (packs: slip = w_in - ratio * w_out)
    effort: list[float]               # N·m (packs: friction torque transmitted)
    temperature: dict[str, float]     # steel-plate temperature per pack, degC


class Drivetrain:
    """The bench's mechanical plant: driveline, packs and their plate temperatures."""

    def __init__(self, plant: PlantParams, packs: Mapping[str, PackParams],
                 thermal: Mapping[str, ThermalParams], device_period: float = 1e-3) -> None:
        if not packs:
            raise ValueError("the drivetrain needs at least one pack")
        self.params = plant
        self.packs = dict(packs)
        self.names = list(packs)
        self.laws = {k: p.make_law() for k, p in packs.items()}
        self.thermal = {k: PlateThermal(thermal[k], packs[k].face_area * packs[k].friction_surfaces)
                        for k in packs}
        for k, law in self.laws.items():
            if isinstance(law, TemperatureFriction):
                law.temperature = self.thermal[k].steel_temperature
        w_in = plant.initial_input_speed
        ref = plant.initial_slip_pack or self.names[0]
        if ref not in packs:
            raise ParamError("initial_slip_pack", f"unknown pack {ref!r} (packs: {', '.join(self.names)})")
        w_out = (w_in - (plant.initial_slip if plant.initial_slip_pack else 0.0)) / packs[ref].ratio
        spec = {
            "inertias": {"input": {"J": plant.motor_inertia + plant.input_inertia, "w0": w_in},
                         "output": {"J": plant.output_inertia + plant.brake_inertia, "w0": w_out}},
            "torques": {"motor": {"at": "input", "torque": 0.0}},
            "clutches": {k: p.element("input", "output", self.laws[k]) for k, p in packs.items()},
            "brakes": {"brake": {"at": "output", "cgeo": 1.0, "fn_max": 1.0, "peak": 1.0,
                                 "friction": ConstantFriction(1.0), "fn": 0.0}},
        }
        self.driveline = Driveline(spec, dt=plant.physics_step)
        self.device_period = device_period
        self.substeps = plant.substeps(device_period)
        self._k = {k: self.driveline.friction_index(k) for k in self.names}
        self._kb = self.driveline.friction_index("brake")
        dl = self.driveline
        self._slot_motor = dl.input_slot("motor")
        self._slot_brake = dl.input_slot("brake")
        self._slots = [(k, dl.input_slot(k)) for k in self.names]
        self._joint_names = list(JOINTS_FIXED) + self.names
        self._truth_loop = [(k, packs[k].ratio, self._k[k], self.thermal[k]) for k in self.names]
        self._packs_loop = [(k, self._k[k], self.thermal[k],
                             self.laws[k] if isinstance(self.laws[k], TemperatureFriction) else None)
                            for k in self.names]
        self.motor_torque = 0.0
        self.brake_torque = 0.0
        self.normal_force = {k: 0.0 for k in self.names}
        self._work_prev = {k: 0.0 for k in self.names}
        self.friction_power = {k: 0.0 for k in self.names}   # mean over the last period, W
        self.lock_events: list[tuple[float, str, int, int]] = []

    @property
    def t(self) -> float:
        return self.driveline.t

    def step(self, motor_torque: float, brake_torque: float, normal_force: Mapping[str, float]) -> None:
        """Advance one device period with the given motor torque [N·m], brake
        torque magnitude [N·m] and pack press forces [N]."""
        dl = self.driveline
        self.motor_torque = motor_torque
        self.brake_torque = tb = brake_torque if brake_torque > 0.0 else 0.0
        u = dl.inputs_for_step()
        u[self._slot_motor] = motor_torque
        u[self._slot_brake] = tb
        nf = self.normal_force
        for k, slot in self._slots:
            fn = normal_force.get(k, 0.0)
            fn = fn if fn > 0.0 else 0.0
            nf[k] = fn
            u[slot] = fn
        dl.commit_inputs()
        dl.step(self.substeps)
        period = self.device_period
        work = dl.work
        prev = self._work_prev
        power = self.friction_power
        for k, idx, th, law in self._packs_loop:
            w = work[idx]
            p = (w - prev[k]) / period
            prev[k] = w
            power[k] = p
            th.step(period, p)
            if law is not None:
                law.temperature = th.steel_temperature

    def estop_state(self) -> None:
        """Remove motor torque at once (the valves drain in the hydraulics)."""
        self.motor_torque = 0.0
        self.driveline.set_input("motor", 0.0)

    def speeds(self) -> tuple[float, float]:
        """(input, output) shaft speeds [rad/s]."""
        w = self.driveline.w
        return w[0], w[1]

    def truth(self) -> Truth:
        """Ground truth of every rotating part now."""
        dl = self.driveline
        acc, taus = dl.sample()
        p = self.params
        w_in, w_out = dl.w[0], dl.w[1]
        phi_in, phi_out = dl.phi[0], dl.phi[1]
        tau_brake = taus[self._kb]
        shaft_in = self.motor_torque - p.motor_inertia * acc[0]
        shaft_out = p.brake_inertia * acc[1] + tau_brake
        pos = [phi_in, phi_in, phi_out, phi_out]
        vel = [w_in, w_in, w_out, w_out]
        eff = [self.motor_torque, shaft_in, shaft_out, -tau_brake]
        temps = {}
        for k, r, idx, th in self._truth_loop:
            pos.append(phi_in - r * phi_out)
            vel.append(w_in - r * w_out)
            eff.append(-taus[idx])
            temps[k] = th.steel_temperature
        return Truth(dl.t, self._joint_names, pos, vel, eff, temps)

    def pack_mode(self, k: str) -> int:
        return self.driveline.frictions[self._k[k]].mode

    def pack_work(self, k: str) -> float:
        """Cumulative friction work of pack ``k`` [J]."""
        return self.driveline.work[self._k[k]]

    def stuck_times(self, k: str) -> Sequence[float]:
        """Times [s] at which pack ``k`` locked up."""
        return [t for t, name, old, new in self.driveline.events if name == k and new == STUCK]
