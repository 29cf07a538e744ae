"""The bench's mechanical plant built from its driveline network (DESIGN §1, PHYSICS 2.5).

:class:`Drivetrain` turns a :class:`~.network.NetworkSpec` into one
:class:`~.driveline.Driveline`: rigidly coupled inertias become one solver node
(their ``J`` summed), every other connection and friction element an element of
the driveline, each device input channel (``motor_torque``, ``brake_torque``,
``load_torque``, ``clamp_force`` of an element) an input slot.  One
:meth:`Drivetrain.step` advances one device period (e.g. 1 ms) in physics substeps
(e.g. 0.1 ms) with the device inputs held, then calls every friction element's
``after_period`` (plate temperatures) with its mean friction power.

Truth (``truth/joint_states``): one joint per named inertia (position, speed and
*effort*: the torque through the rigid coupling or spring named by the inertia's
``torque:`` key, positive from its flange ``a`` to ``b``, or else the sum of the
applied torques on it -- device torques, loads, springs, brakes and clutches), then
one per friction element with a joint (clutches: position/velocity of flange ``a``
minus ``ratio`` times flange ``b`` -- the slip -- and effort the friction torque
transmitted from ``a`` to ``b``), in declaration order.

:class:`LegacyPlantParams` is the legacy two-node form of the params file
(``motor_inertia`` ... ``initial_slip_pack`` and ``<k>.*`` pack sections), which
:func:`legacy_network` translates into the equivalent network.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from .driveline import STUCK, Driveline, DrivelineError
from .elements.brake import BrakeParams, PlainBrake
from .elements.wet_pack import PackParams, WetPack
from .network import (NONNEGATIVE_CHANNELS, ConnectionSpec, FrictionSpec, InertiaSpec, NetworkError,
                      NetworkSpec, rigid_clusters)
from .params import ParamError, param
from .thermal import ThermalParams


@dataclass
class PlantParams:
    """Plant parameters (params file: ``clutch_plant: ...``, beside the network's elements)."""

    physics_step: float = param(1e-4, "s", "driveline integration step (<= 0.1 ms)",
                                min=1e-6, max=1e-4)
    hold: list[str] = param([""], "-", "inertias whose speed is held at its initial value (the bench's "
                            "load side speed-controlled) until hold_release first carries a clamp "
                            "force ([''] = none)")
    hold_release: str = param("", "-", "friction element whose first clamp force > 0 ends the hold")
    interlock_temperature: float = param(350.0, "degC", "plate over-temperature interlock: above it "
                                         "the bench goes to its safe state (IR sensor top: 380 degC)")
    interlock_speed: float = param(550.0, "rad/s", "over-speed interlock on every inertia (5250 r/min)",
                                   min=0.0, min_exclusive=True)

    def substeps(self, device_period: float) -> int:
        """Physics steps per device period; ParamError unless a whole number."""
        n = device_period / self.physics_step
        if n < 1.0 - 1e-9 or abs(n - round(n)) > 1e-9:
            raise ParamError("physics_step", f"device period {device_period:g} s must be a whole "
                                             f"number of physics steps ({self.physics_step:g} s)")
        return int(round(n))


@dataclass
class LegacyPlantParams:
    """The legacy two-node form of ``clutch_plant`` (no ``type:`` elements; ``<k>.*`` packs)."""

    motor_inertia: float = param(0.3, "kg*m^2", "drive motor / engine rotor inertia", min=0.0)
    input_inertia: float = param(0.2, "kg*m^2", "input shaft and pack drums", min=0.0)
    output_inertia: float = param(1.2, "kg*m^2", "output shaft, pack hubs reflected", min=0.0)
    brake_inertia: float = param(0.3, "kg*m^2", "powder-brake rotor", min=0.0)
    initial_input_speed: float = param(0.0, "rad/s", "input shaft speed at t = 0")
    initial_slip: float = param(0.0, "rad/s", "slip of initial_slip_pack at t = 0 (input "
                                "minus ratio times output speed); sets the initial output speed")
    initial_slip_pack: str = param("", "-", "pack whose initial slip is initial_slip ('' = "
                                   "output starts at input speed / ratio of the first pack)")

    def check(self) -> None:
        if self.motor_inertia + self.input_inertia <= 0.0:
            raise ParamError("input_inertia", "motor_inertia + input_inertia must be > 0")
        if self.output_inertia + self.brake_inertia <= 0.0:
            raise ParamError("output_inertia", "output_inertia + brake_inertia must be > 0")


#: the legacy plant's joints (and the wet bench's inertia names in the network form)
JOINTS_FIXED = ("motor", "input_shaft", "output_shaft", "brake")

def legacy_network(plant: LegacyPlantParams, packs: Mapping[str, PackParams],
                   thermal: Mapping[str, ThermalParams]) -> NetworkSpec:
    """The network equivalent to the legacy two-node plant: motor + input shaft rigid,
    each pack from the input shaft to the output shaft (geared), output shaft + brake
    rotor rigid, the powder brake a ``brake`` element ``load`` on the rotor."""
    if not packs:
        raise NetworkError("packs", "the legacy plant needs at least one pack")
    names = list(packs)
    ref = plant.initial_slip_pack or names[0]
    if ref not in packs:
        raise NetworkError("initial_slip_pack", f"unknown pack {ref!r} (packs: {', '.join(names)})")
    inertias = [InertiaSpec("motor", plant.motor_inertia, plant.initial_input_speed),
                InertiaSpec("input_shaft", plant.input_inertia, None, torque="motor_coupling"),
                InertiaSpec("output_shaft", plant.output_inertia, None, torque="brake_coupling"),
                InertiaSpec("brake", plant.brake_inertia, None)]
    conns = [ConnectionSpec("motor_coupling", "rigid", {"a": "motor", "b": "input_shaft"}),
             ConnectionSpec("brake_coupling", "rigid", {"a": "output_shaft", "b": "brake"}),
             ConnectionSpec("drive", "torque", {"at": "motor", "input": "motor_torque"})]
    fr = [FrictionSpec(k, WetPack, p, "input_shaft", "output_shaft", {"thermal": thermal[k]},
                       "clamp_force", (plant.initial_slip if plant.initial_slip_pack else 0.0)
                       if k == ref else None) for k, p in packs.items()]
    fr.append(FrictionSpec("load", PlainBrake, BrakeParams(), None, "brake", {}, "brake_torque"))
    order = [i.name for i in inertias] + [c.name for c in conns] + [f.name for f in fr]
    return NetworkSpec(inertias, conns, fr, order)


@dataclass
class Truth:
    """Ground truth at one instant (DESIGN §3 ``truth/*``)."""
    t: float
    names: list[str]                  # inertias, then friction elements (declared order)
    position: list[float]             # rad (friction elements: relative angle)
    velocity: list[float]             # rad/s (friction elements: slip w_a - ratio * w_b)
    effort: list[float]               # N·m (friction elements: friction torque a -> b)
    temperature: dict[str, float]     # steel-plate temperature per wet pack, degC
    inertias: int = 0                 # the first ``inertias`` joints are inertias


#: compiled truth functions by source (the runs of one network share them)
_TRUTH_CODE: dict[str, Any] = {}


class Drivetrain:
    """The bench's mechanical plant: the network's driveline and its friction elements."""

    def __init__(self, plant: PlantParams, network: NetworkSpec, device_period: float = 1e-3) -> None:
        self.params = plant
        self.network = network
        root, members = rigid_clusters(network)
        self._root = root
        spec = _driveline_spec(network, root, members)
        self.elements = {f.name: f.create(root[f.a] if f.a else None, root[f.b])
                         for f in network.frictions}
        spec["frictions"] = self.elements
        try:
            self.driveline = dl = Driveline(spec, dt=plant.physics_step)
        except DrivelineError as exc:
            raise NetworkError("network", str(exc)) from None
        self.device_period = device_period
        self.substeps = plant.substeps(device_period)
        node = dl._node_index
        self._node_of = {i.name: node[root[i.name]] for i in network.inertias}
        bindings = network.bindings()
        self._slots = {ch: [dl.input_slot(n) for n in names]
                       for ch, names in bindings.items() if ch != "clamp_force"}
        self._motor_slots = tuple(self._slots.get("motor_torque", ()))
        self._brake_slots = tuple(self._slots.get("brake_torque", ()))
        self.names = list(bindings.get("clamp_force", []))      # clamp-force elements
        self._clamp = [(k, dl.input_slot(k)) for k in self.names]
        self._k = {f.name: dl.friction_index(f.name) for f in network.frictions}
        self.thermal = {k: el.thermal for k, el in self.elements.items() if isinstance(el, WetPack)}
        self.packs = {k: el.pack for k, el in self.elements.items() if isinstance(el, WetPack)}
        self._joint_names = network.joint_names()
        self._truth_frictions = [(f.name, self._k[f.name], self.elements[f.name])
                                 for f in network.frictions if f.cls.truth_joint]
        self._temps = [(k, el) for k, el in self.elements.items() if hasattr(el, "temperature")]
        from .elements.base import FrictionElement
        self._period_loop = [(k, self._k[k], el.after_period if type(el).after_period
                              is not FrictionElement.after_period else None)
                             for k, el in self.elements.items()]
        self._effort = [self._effort_plan(i) for i in network.inertias]
        self._J = {i.name: i.J for i in network.inertias}
        self._truth_fn = self._compile_truth()
        self._speed_nodes = tuple(self.channel_node(ch) if ch in bindings else -1
                                  for ch in ("motor_torque", "brake_torque"))
        self.motor_torque = 0.0
        self.brake_torque = 0.0
        self.inputs: dict[str, float] = {ch: 0.0 for ch in self._slots}
        self.normal_force = {k: 0.0 for k in self.names}
        held = [h for h in plant.hold if h]
        for h in held:
            if h not in self._node_of:
                raise NetworkError("hold", f"unknown inertia {h!r} (inertias: {', '.join(self._node_of)})")
        if held and plant.hold_release not in self.names:
            raise NetworkError("hold_release", f"{plant.hold_release!r} is not a clamp-force element "
                               f"(elements: {', '.join(self.names)})")
        self._held = {self._node_of[h]: dl.w[self._node_of[h]] for h in held}
        self._work_prev = {k: 0.0 for k in self.elements}
        self.friction_power = {k: 0.0 for k in self.elements}   # mean over the last period, W

    @property
    def t(self) -> float:
        return self.driveline.t

    # ------------------------------------------------------------ build helpers
    def _effort_plan(self, inertia: InertiaSpec) -> tuple[str, Any]:
        """How the joint effort of ``inertia`` is computed: ("applied", name),
        ("coupling", (sign, side members)) or ("spring", spring index)."""
        if not inertia.torque:
            return ("applied", inertia.name)
        c = next(c for c in self.network.connections if c.name == inertia.torque)
        if c.type == "spring":
            idx = [s.name for s in self.driveline.springs].index(c.name)
            return ("spring", idx)
        side_a, side_b = _split_cluster(self.network, self._root, c)
        terms = self._term_counts()
        na, nb = sum(terms[m] for m in side_a), sum(terms[m] for m in side_b)
        return ("coupling", (1.0, side_a) if na <= nb else (-1.0, side_b))

    def _term_counts(self) -> dict[str, int]:
        count = {i.name: 0 for i in self.network.inertias}
        for c in self.network.connections:
            p = c.params
            for key in ("at", "a", "b", "sun", "ring", "carrier"):
                if c.type != "rigid" and key in p and p[key] in count:
                    count[p[key]] += 1
        for f in self.network.frictions:
            for x in (f.a, f.b):
                if x in count:
                    count[x] += 2
        return count

    # ------------------------------------------------------------ stepping
    def step(self, motor_torque: float, brake_torque: float, normal_force: Mapping[str, float],
             inputs: Mapping[str, float] | None = None) -> None:
        """Advance one device period with the motor torque [N·m], the brake torque
        magnitude [N·m], the clamp force [N] of every clamp-force element, and any
        other channel in ``inputs`` (e.g. ``{"load_torque": 12.0}``)."""
        dl = self.driveline
        self.motor_torque = motor_torque
        self.brake_torque = tb = brake_torque if brake_torque > 0.0 else 0.0
        u = dl.inputs_for_step()
        for s in self._motor_slots:
            u[s] = motor_torque
        for s in self._brake_slots:
            u[s] = tb
        if inputs:
            slots = self._slots
            for ch, v in inputs.items():
                if ch not in slots:
                    raise NetworkError(f"inputs.{ch}", f"no element is bound to channel {ch!r} "
                                       f"(bound: {', '.join(sorted(slots))})")
                v = v if (v > 0.0 or ch not in NONNEGATIVE_CHANNELS) else 0.0
                self.inputs[ch] = v
                for s in slots[ch]:
                    u[s] = v
        nf = self.normal_force
        for k, slot in self._clamp:
            fn = normal_force.get(k, 0.0)
            fn = fn if fn > 0.0 else 0.0
            nf[k] = fn
            u[slot] = fn
        dl.commit_inputs()
        if self._held and nf[self.params.hold_release] > 0.0:
            self._held = {}
        dl.step(self.substeps)
        if self._held:
            for n, w in self._held.items():
                dl.w[n] = w
        period = self.device_period
        work = dl.work
        prev = self._work_prev
        power = self.friction_power
        for k, idx, hook in self._period_loop:
            w = work[idx]
            p = (w - prev[k]) / period
            prev[k] = w
            power[k] = p
            if hook is not None:
                hook(period, p)

    def estop_state(self) -> None:
        """Remove motor torque at once (the valves drain in the hydraulics)."""
        self.motor_torque = 0.0
        u = self.driveline.inputs_for_step()
        for s in self._slots.get("motor_torque", ()):
            u[s] = 0.0

    def speed(self, inertia: str) -> float:
        """Speed [rad/s] of a named inertia."""
        return self.driveline.w[self._node_of[inertia]]

    def channel_node(self, channel: str) -> int:
        """Solver node of the inertia the (first) element bound to ``channel`` acts on."""
        name = self.network.bindings()[channel][0]
        c = next((c for c in self.network.connections if c.name == name), None)
        at = c.params["at"] if c is not None else self.network.friction(name).b
        return self._node_of[at]

    def channel_speed(self, channel: str) -> float:
        """Speed [rad/s] of the inertia the (first) element bound to ``channel`` acts on."""
        return self.driveline.w[self.channel_node(channel)]

    def speeds(self) -> tuple[float, float]:
        """(motor-side, brake-side) speeds [rad/s]: where motor_torque and brake_torque act
        (0 for a channel no element takes)."""
        w = self.driveline.w
        nm, nb = self._speed_nodes
        return (w[nm] if nm >= 0 else 0.0), (w[nb] if nb >= 0 else 0.0)

    # ------------------------------------------------------------ outputs
    def applied_torques(self, taus: Sequence[float]) -> dict[str, float]:
        """Sum of the applied (non-constraint) torques on every named inertia [N·m]."""
        dl = self.driveline
        t = dl.t
        w, phi = dl.w, dl.phi
        out = {i.name: 0.0 for i in self.network.inertias}
        for c in self.network.connections:
            p = c.params
            if c.type == "torque":
                out[p["at"]] += dl._input_value(dl.input_slot(c.name), t)
            elif c.type == "quadratic_load":
                n = self._node_of[p["at"]]
                out[p["at"]] += p["tau_nominal"] * (w[n] / p["w_nominal"]) ** 2
            elif c.type == "spring":
                na, nb = self._node_of[p["a"]], self._node_of[p["b"]]
                s = p.get("c", 0.0) * (phi[nb] - phi[na] - p.get("phi_rel0", 0.0)) \
                    + p.get("d", 0.0) * (w[nb] - w[na])
                out[p["b"]] -= s
                out[p["a"]] += s
        for f in self.network.frictions:
            el = self.elements[f.name]
            tau = taus[self._k[f.name]]
            if el.mode != STUCK:
                tau = tau + el.drag(dl._w_rel(el, w))
            out[f.b] -= el.rb * tau
            if f.a is not None:
                out[f.a] += tau
        return out

    def truth(self) -> Truth:
        """Ground truth of every rotating part now."""
        dl = self.driveline
        acc, taus = dl.sample()
        pos, vel, eff = self._truth_fn(dl.phi, dl.w, acc, taus, dl._inputs)
        temps = {k: el.temperature for k, el in self._temps}
        return Truth(dl.t, self._joint_names, pos, vel, eff, temps, len(self.network.inertias))

    def _compile_truth(self) -> Any:
        """Straight-line code for the truth joints (the same sums as :meth:`applied_torques`)."""
        from .expr import BUILTINS, inline
        dl = self.driveline
        node_of = self._node_of
        ns: dict[str, Any] = dict(BUILTINS)
        terms: dict[str, list[str]] = {i.name: [] for i in self.network.inertias}
        lines = ["def truth(phi, w, acc, taus, u):"]
        for j, c in enumerate(self.network.connections):
            p = c.params
            if c.type == "torque":
                terms[p["at"]].append(f"+ u[{dl.input_slot(c.name)}]")
            elif c.type == "quadratic_load":
                n = node_of[p["at"]]
                terms[p["at"]].append(f"+ {p['tau_nominal']!r} * (w[{n}] / {p['w_nominal']!r}) ** 2")
            elif c.type == "spring":
                na, nb = node_of[p["a"]], node_of[p["b"]]
                lines.append(f"    S{j} = {p.get('c', 0.0)!r} * (phi[{nb}] - phi[{na}] - {p.get('phi_rel0', 0.0)!r})"
                             f" + {p.get('d', 0.0)!r} * (w[{nb}] - w[{na}])")
                terms[p["b"]].append(f"- S{j}")
                terms[p["a"]].append(f"+ S{j}")
        for f in self.network.frictions:
            el = self.elements[f.name]
            k = self._k[f.name]
            drag = el.expression("DRAG")
            if drag:
                ns[f"el{k}"] = el
                wb = f"{el.rb!r} * w[{el.b}]"
                wr = f"({wb} - w[{el.a}])" if el.a >= 0 else f"({wb})"
                d = inline(drag, {"wr": wr}, el.consts, f"e{k}_", ns)
                lines.append(f"    t{k} = taus[{k}] if el{k}.mode == 0 else taus[{k}] + {d}")
            else:
                lines.append(f"    t{k} = taus[{k}]")
            terms[f.b].append(f"- {el.rb!r} * t{k}")
            if f.a is not None:
                terms[f.a].append(f"+ t{k}")
        names = [i.name for i in self.network.inertias]
        for idx, name in enumerate(names):
            lines.append(f"    A{idx} = 0.0 " + (" ".join(terms[name]) or "+ 0.0"))
        pos, vel, eff = [], [], []
        for idx, (inertia, (how, what)) in enumerate(zip(self.network.inertias, self._effort)):
            n = node_of[inertia.name]
            pos.append(f"phi[{n}]")
            vel.append(f"w[{n}]")
            if how == "applied":
                eff.append(f"A{idx}")
            elif how == "coupling":
                sign, side = what
                lines.append(f"    C{idx} = 0.0")
                for m in side:
                    lines.append(f"    C{idx} += A{names.index(m)} - {self._J[m]!r} * acc[{node_of[m]}]")
                eff.append(f"C{idx}" if sign > 0 else f"-C{idx}")
            else:
                sp = dl.springs[what]
                eff.append(f"-({sp.c!r} * (phi[{sp.b}] - phi[{sp.a}] - {sp.phi_rel0!r}) "
                           f"+ {sp.d!r} * (w[{sp.b}] - w[{sp.a}]))")
        for k, idx, el in self._truth_frictions:
            pa = f"phi[{el.a}]" if el.a >= 0 else "0.0"
            wa = f"w[{el.a}]" if el.a >= 0 else "0.0"
            pos.append(f"{pa} - {el.rb!r} * phi[{el.b}]")
            vel.append(f"{wa} - {el.rb!r} * w[{el.b}]")
            eff.append(f"-taus[{idx}]")
        lines.append(f"    return [{', '.join(pos)}], [{', '.join(vel)}], [{', '.join(eff)}]")
        src = "\n".join(lines)
        code = _TRUTH_CODE.get(src)
        if code is None:
            if len(_TRUTH_CODE) > 256:
                _TRUTH_CODE.clear()
            code = _TRUTH_CODE[src] = compile(src, "<drivetrain truth>", "exec")
        exec(code, ns)  # noqa: S102 - from the checked network
        self._truth_source = src
        return ns["truth"]

    def pack_mode(self, k: str) -> int:
        return self.driveline.frictions[self._k[k]].mode

    def pack_work(self, k: str) -> float:
        """Cumulative friction work of friction element ``k`` [J]."""
        return self.driveline.work[self._k[k]]

    def stuck_times(self, k: str) -> Sequence[float]:
        """Times [s] at which friction element ``k`` locked up."""
        return [t for t, name, old, new in self.driveline.events if name == k and new == STUCK]


def _split_cluster(net: NetworkSpec, root: Mapping[str, str], cut: ConnectionSpec) -> tuple[list[str], list[str]]:
    """Members of the rigid cluster on the ``a`` and ``b`` side of rigid coupling ``cut``."""
    adj: dict[str, list[str]] = {}
    for c in net.connections:
        if c.type == "rigid" and c is not cut:
            adj.setdefault(c.params["a"], []).append(c.params["b"])
            adj.setdefault(c.params["b"], []).append(c.params["a"])

    def reach(start: str) -> list[str]:
        seen, todo = {start}, [start]
        while todo:
            x = todo.pop()
            for y in adj.get(x, []):
                if y not in seen:
                    seen.add(y)
                    todo.append(y)
        return [i.name for i in net.inertias if i.name in seen]
    return reach(cut.params["a"]), reach(cut.params["b"])


def _driveline_spec(net: NetworkSpec, root: Mapping[str, str], members: Mapping[str, list[str]]) -> dict:
    """Driveline spec of ``net`` with rigid clusters merged; initial speeds resolved."""
    by_name = {i.name: i for i in net.inertias}
    w0: dict[str, float] = {}
    src: dict[str, str] = {}
    for r, ms in members.items():
        for m in ms:
            v = by_name[m].w0
            if v is None:
                continue
            if r in w0 and w0[r] != v:
                raise NetworkError(f"{m}.w0", f"inconsistent initial state: {v:g} rad/s, but "
                                   f"{src[r]} (rigidly joined) has w0 = {w0[r]:g} rad/s")
            w0[r], src[r] = v, m
    pending = [f for f in net.frictions if f.initial_slip is not None]
    while pending:
        progress = False
        for f in list(pending):
            ra, rb = (root[f.a] if f.a else None), root[f.b]
            if rb in w0:
                raise NetworkError(f"{f.name}.initial_slip", f"inertia {f.b} already has its initial "
                                   f"speed (from {src[rb]}); give w0 or initial_slip, not both")
            if ra is not None and ra not in w0:
                continue
            wa = w0[ra] if ra is not None else 0.0
            w0[rb], src[rb] = (wa - f.initial_slip) / _ratio(f), f"{f.name}.initial_slip"
            pending.remove(f)
            progress = True
        if not progress:
            f = pending[0]
            raise NetworkError(f"{f.name}.initial_slip", f"flange a ({f.a}) has no initial speed")
    spec: dict[str, Any] = {"inertias": {}, "gears": {}, "planetaries": {}, "springs": {},
                            "torques": {}, "quadratic_loads": {}}
    for r, ms in members.items():
        J = 0.0
        for m in ms:
            J += by_name[m].J
        spec["inertias"][r] = {"J": J, "w0": w0.get(r, 0.0), "phi0": by_name[r].phi0}
    for c in net.connections:
        p = dict(c.params)
        for key in ("a", "b", "at", "sun", "ring", "carrier"):
            if key in p:
                p[key] = root[p[key]]
        if c.type == "rigid":
            continue
        if c.type in ("spring", "gear") and p["a"] == p["b"]:
            raise NetworkError(c.name, f"connects {c.params['a']} and {c.params['b']}, which are "
                               "rigidly joined (a rigid loop)")
        if c.type == "torque":
            spec["torques"][c.name] = {"at": p["at"], "torque": 0.0}
        elif c.type == "spring":
            spec["springs"][c.name] = {k: p[k] for k in ("a", "b", "c", "d", "phi_rel0") if k in p}
        elif c.type == "gear":
            spec["gears"][c.name] = p
        elif c.type == "planetary":
            spec["planetaries"][c.name] = p
        elif c.type == "quadratic_load":
            spec["quadratic_loads"][c.name] = p
    return spec


def _ratio(f: FrictionSpec) -> float:
    return float(getattr(f.params, "ratio", 1.0))
