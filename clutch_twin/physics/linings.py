"""Lining library of the centrifugal judder study (PHYSICS 2.12, 3.4; ``config/linings.yaml``).

:func:`load_linings` reads the library file into a :class:`LiningLibrary`; each
:class:`Lining` carries its composition, moulding conditions, E [Pa], waviness
amplitude ``delta`` [m] and wavelength ``lam`` [m] (after the file's
``scales``, see the file's header for why the printed micrometres are read as
nm and mm), and its friction law (:class:`LiningFriction`).  The TEI material
figures of PHYSICS 2.12 are functions of a lining and the drum:

* ``reduced_modulus``  ``1/E_r = (1 - nu1**2)/E1 + (1 - nu2**2)/E2``;
* ``heat_partition``   ``Rw = 1/(1 + e_D/e_M)``, ``e = sqrt(K*rho*Cp)``: the
  fraction of the friction heat entering the lining (PHYSICS 2.12's Rw with
  ``V_D*A_R = V_M*A`` [ASSUMED], i.e. the effusivity split of PHYSICS 2.7);
* ``distortivity``     ``c_d = Rw*c_M + (1 - Rw)*c_D`` with
  ``c = alpha_th*(1 + nu)/K`` per body [STD]: the gap distortion is the sum of
  both surfaces' thermal bulges, each driven by its share of the heat;
* ``critical_velocity`` ``Vc = 4*pi/(c_d*mu*E_r*lam)`` [m/s].

Errors: :class:`LiningError`, whose message names the file and the key path.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from clutch_twin.physics.friction import FrictionLaw

__all__ = ["LiningError", "Lining", "LiningFriction", "LiningLibrary", "Material",
           "load_linings", "default_linings_path", "fit_factor", "LINING_CODES"]

#: Codes of the 18 specimens (L18 array).
LINING_CODES: tuple[int, ...] = tuple(range(1, 19))

_LINING_KEYS = ("cu", "mc", "moulding_pressure", "moulding_temperature", "moulding_time", "E",
                "delta", "lam", "slope")
_FRICTION_KEYS = ("mu_high_speed", "decay_velocity", "fit_velocity", "reference_temperature",
                  "slope_temperature_coefficient")
_MATERIAL_KEYS = ("density", "specific_heat", "conductivity", "diffusivity", "poisson",
                  "expansion")


class LiningError(ValueError):
    """The lining library file is missing, malformed or has a bad value (file, key, reason)."""


def default_linings_path() -> Path:
    """``config/linings.yaml`` of this package's source tree."""
    return Path(__file__).resolve().parents[2] / "config" / "linings.yaml"


def fit_factor(window: float, decay: float) -> float:
    """``k`` with least-squares slope of ``exp(-V/decay)`` over ``0 <= V <= window`` = ``-k/decay``.

    Closed form of ``12/L**3 * int_0^L (V - L/2)*exp(-V/decay) dV`` (uniform in V).
    """
    x = window / decay
    e = math.exp(-x)
    # int_0^x (u - x/2) e^-u du = 1 - e*(1 + x) - x/2*(1 - e)
    integral = 1.0 - e * (1.0 + x) - 0.5 * x * (1.0 - e)
    return -12.0 * integral / x ** 3


@dataclass(frozen=True)
class Material:
    """Thermal and elastic properties of one body (SI; ``E`` in Pa, may be 0 if not needed)."""

    density: float
    specific_heat: float
    conductivity: float
    diffusivity: float
    poisson: float
    expansion: float
    E: float = 0.0

    @property
    def effusivity(self) -> float:
        """``sqrt(K*rho*Cp)`` [W*s^0.5/(m^2*K)]."""
        return math.sqrt(self.conductivity * self.density * self.specific_heat)

    @property
    def distortivity(self) -> float:
        """``alpha_th*(1 + nu)/K`` [m/W]."""
        return self.expansion * (1.0 + self.poisson) / self.conductivity


class LiningFriction(FrictionLaw):
    """``mu(Vx, T) = mu_inf + A(T)*exp(-Vx/v_s)`` with ``Vx = radius*|w_rel|`` (see linings.yaml).

    ``A(T) = -slope*(1 + k_T*(T - T_ref))*v_s/fit_factor(fit_velocity, v_s)``,
    clipped at 0; ``temperature`` [degC] is set by the owning thermal model.
    :meth:`mu` takes the slip speed [rad/s] as every :class:`FrictionLaw`;
    :meth:`mu_v` the sliding velocity [m/s].
    """

    def __init__(self, slope: float, mu_high_speed: float, decay_velocity: float,
                 fit_velocity: float, reference_temperature: float,
                 slope_temperature_coefficient: float, radius: float = 0.065,
                 temperature: float | None = None) -> None:
        if not (decay_velocity > 0.0 and fit_velocity > 0.0 and radius > 0.0):
            raise ValueError("decay_velocity, fit_velocity and radius must be > 0")
        if slope > 0.0 or mu_high_speed < 0.0:
            raise ValueError("slope must be <= 0 and mu_high_speed >= 0")
        self.slope = float(slope)
        self.mu_inf = float(mu_high_speed)
        self.v_s = float(decay_velocity)
        self.fit_velocity = float(fit_velocity)
        self.t_ref = float(reference_temperature)
        self.k_t = float(slope_temperature_coefficient)
        self.radius = float(radius)
        self._gain = -self.slope * self.v_s / fit_factor(self.fit_velocity, self.v_s)
        self._inv = self.radius / self.v_s
        self.temperature = self.t_ref if temperature is None else float(temperature)

    def amplitude(self, temperature: float | None = None) -> float:
        """``A(T)`` [-]: the low-speed excess of mu over ``mu_inf`` at ``temperature`` [degC]."""
        t = self.temperature if temperature is None else temperature
        a = self._gain * (1.0 + self.k_t * (t - self.t_ref))
        return a if a > 0.0 else 0.0

    def effective_slope(self, temperature: float | None = None) -> float:
        """Straight-line-fit slope dmu/dVx [s/m] over the fit window at ``temperature``."""
        return -self.amplitude(temperature) * fit_factor(self.fit_velocity, self.v_s) / self.v_s

    def mu(self, w_rel: float) -> float:
        return self.mu_inf + self.amplitude() * math.exp(-abs(w_rel) * self._inv)

    def mu_v(self, vx: Any, temperature: float | None = None) -> Any:
        """Coefficient at sliding velocity ``vx`` [m/s] (scalar or array)."""
        return self.mu_inf + self.amplitude(temperature) * np.exp(-np.abs(vx) / self.v_s)


@dataclass(frozen=True)
class Lining:
    """One lining specimen: composition, moulding conditions, surface and friction parameters."""

    code: int
    cu: float                    # Cu fibre [wt %]
    mc: float                    # methyl-cellulose fibre [wt %]
    moulding_pressure: float     # [kgf/cm^2]
    moulding_temperature: float  # [degC]
    moulding_time: float         # [h]
    E: float                     # [Pa]
    delta: float                 # waviness amplitude [m]
    lam: float                   # waviness wavelength [m]
    slope: float                 # dmu/dVx of the low-Vx straight-line fit [s/m]
    material: Material           # lining thermal/elastic properties (E = self.E)
    friction: Mapping[str, float]

    def friction_law(self, radius: float = 0.065,
                     temperature: float | None = None) -> LiningFriction:
        """A fresh :class:`LiningFriction` for a drum of inner ``radius`` [m]."""
        return LiningFriction(self.slope, radius=radius, temperature=temperature,
                              **self.friction)


@dataclass(frozen=True)
class LiningLibrary:
    """The linings of one library file, by code, and the drum material."""

    path: Path
    linings: Mapping[int, Lining]
    drum: Material

    def __getitem__(self, code: int) -> Lining:
        try:
            return self.linings[int(code)]
        except (KeyError, ValueError, TypeError):
            raise LiningError(f"{self.path}: linings.{code}: no such lining; codes are "
                              f"{', '.join(str(c) for c in self.linings)}") from None

    def codes(self) -> list[int]:
        """Codes in the file, ascending."""
        return sorted(self.linings)

    # ----------------------------------------------------------- TEI figures
    def reduced_modulus(self, code: int) -> float:
        """``E_r`` [Pa] of lining ``code`` against the drum."""
        m, d = self[code].material, self.drum
        return 1.0 / ((1.0 - m.poisson ** 2) / m.E + (1.0 - d.poisson ** 2) / d.E)

    def heat_partition(self, code: int) -> float:
        """``Rw`` [-]: fraction of the friction heat that enters the lining."""
        return 1.0 / (1.0 + self.drum.effusivity / self[code].material.effusivity)

    def distortivity(self, code: int) -> float:
        """Effective ``c_d`` [m/W] of the pair (heat-share weighted)."""
        rw = self.heat_partition(code)
        return rw * self[code].material.distortivity + (1.0 - rw) * self.drum.distortivity

    def critical_velocity(self, code: int, mu: Any) -> Any:
        """``Vc = 4*pi/(c_d*mu*E_r*lam)`` [m/s] at coefficient ``mu`` (scalar or array)."""
        return 4.0 * math.pi / (self.distortivity(code) * np.asarray(mu, dtype=float)
                                * self.reduced_modulus(code) * self[code].lam)

    def isothermal_undulation(self, code: int, p: Any) -> Any:
        """``pi*E_r*Delta/(lam*p)`` [-]: pn/p at Vx = 0 for mean pressure ``p`` [Pa]."""
        lin = self[code]
        return math.pi * self.reduced_modulus(code) * lin.delta / (lin.lam * np.asarray(p, float))


# ------------------------------------------------------------------ loading

def _number(path: Path, key: str, value: Any, *, positive: bool = False,
            nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise LiningError(f"{path}: {key}: must be a finite number, got {value!r}")
    if positive and not value > 0.0:
        raise LiningError(f"{path}: {key}: must be > 0, got {value!r}")
    if nonneg and not value >= 0.0:
        raise LiningError(f"{path}: {key}: must be >= 0, got {value!r}")
    return float(value)


def _mapping(path: Path, key: str, value: Any) -> Mapping[Any, Any]:
    if not isinstance(value, Mapping):
        raise LiningError(f"{path}: {key}: must be a mapping, got {type(value).__name__}")
    return value


def _keys(path: Path, key: str, section: Mapping[Any, Any], required: tuple[str, ...],
          optional: tuple[str, ...] = ()) -> None:
    for k in required:
        if k not in section:
            raise LiningError(f"{path}: {key}.{k}: missing")
    for k in section:
        if k not in required and k not in optional:
            raise LiningError(f"{path}: {key}.{k}: unknown key (known: "
                              f"{', '.join(required + optional)})")


def _material(path: Path, key: str, section: Any, need_e: bool) -> Material:
    sec = _mapping(path, key, section)
    _keys(path, key, sec, _MATERIAL_KEYS + (("E",) if need_e else ()))
    vals = {k: _number(path, f"{key}.{k}", sec[k], positive=k != "poisson") for k in sec}
    if not 0.0 <= vals["poisson"] < 0.5:
        raise LiningError(f"{path}: {key}.poisson: must be in [0, 0.5), got {vals['poisson']!r}")
    if need_e:
        vals["E"] *= 1e9
    return Material(**vals)


def load_linings(path: Path | str | None = None) -> LiningLibrary:
    """Read a lining library file (default :func:`default_linings_path`)."""
    p = Path(path) if path is not None else default_linings_path()
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise LiningError(f"{p}: cannot read lining library: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise LiningError(f"{p}: not valid YAML: {exc}") from None
    doc = _mapping(p, "(top level)", doc)
    _keys(p, "(top level)", doc, ("scales", "friction", "materials", "linings"))
    scales = _mapping(p, "scales", doc["scales"])
    _keys(p, "scales", scales, ("delta_scale", "lam_scale"))
    d_scale = _number(p, "scales.delta_scale", scales["delta_scale"], positive=True)
    l_scale = _number(p, "scales.lam_scale", scales["lam_scale"], positive=True)
    fric = _mapping(p, "friction", doc["friction"])
    _keys(p, "friction", fric, _FRICTION_KEYS)
    friction = {k: _number(p, f"friction.{k}", fric[k],
                           positive=k in ("decay_velocity", "fit_velocity"),
                           nonneg=k == "mu_high_speed") for k in _FRICTION_KEYS}
    mats = _mapping(p, "materials", doc["materials"])
    _keys(p, "materials", mats, ("lining", "drum"))
    drum = _material(p, "materials.drum", mats["drum"], need_e=True)
    lining_mat = _material(p, "materials.lining", mats["lining"], need_e=False)
    rows = _mapping(p, "linings", doc["linings"])
    if not rows:
        raise LiningError(f"{p}: linings: no linings")
    linings: dict[int, Lining] = {}
    for code, row in rows.items():
        key = f"linings.{code}"
        if isinstance(code, bool) or not isinstance(code, int) or code < 1:
            raise LiningError(f"{p}: {key}: a lining code must be an integer >= 1")
        row = _mapping(p, key, row)
        _keys(p, key, row, _LINING_KEYS)
        v = {k: _number(p, f"{key}.{k}", row[k], nonneg=True)
             for k in _LINING_KEYS if k != "slope"}
        for k in ("E", "delta", "lam"):
            if not v[k] > 0.0:
                raise LiningError(f"{p}: {key}.{k}: must be > 0, got {row[k]!r}")
        slope = _number(p, f"{key}.slope", row["slope"])
        if slope > 0.0:
            raise LiningError(f"{p}: {key}.slope: must be <= 0 (mu falls with Vx at low Vx), "
                              f"got {slope!r}")
        e_pa = v["E"] * 1e9
        mat = Material(**{**lining_mat.__dict__, "E": e_pa})
        linings[code] = Lining(code=code, cu=v["cu"], mc=v["mc"],
                               moulding_pressure=v["moulding_pressure"],
                               moulding_temperature=v["moulding_temperature"],
                               moulding_time=v["moulding_time"], E=e_pa,
                               delta=v["delta"] * d_scale, lam=v["lam"] * l_scale, slope=slope,
                               material=mat, friction=dict(friction))
    return LiningLibrary(path=p, linings=dict(sorted(linings.items())), drum=drum)
