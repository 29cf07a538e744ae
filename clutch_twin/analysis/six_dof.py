"""6-DoF friction-induced stability model of a dry clutch (PHYSICS 2.11); arrays in, arrays out.

State ``q = [z_pp, phi_pp, z_cd, phi_cd, x_cd, u_sh]``: pressure-plate axial [m]
and tilt [rad], disc axial [m] and tilt [rad], disc radial [m], shaft bending
[m] (2-D model, no torsion, gyroscopic terms neglected)::

    M q'' + (C + C_f) q' + (K + K_f) q = F(t)

Structural part `[ASSUMED]` (the study's table is lost; values chosen so that
the friction-free modes fall in the study's bands: pressure-plate axial and
disc axial 100-200 Hz, pressure-plate tilt 400-800 Hz):

* axial: diaphragm ``k_dz`` (cover to plate), friction interfaces disc-pressure
  plate ``k_n2`` and flywheel-disc ``k_n1`` (facings + cushion, N/m);
* tilt: cover tilt stiffness ``k_pt`` of the plate; hub tilt stiffness ``k_ct``
  of the disc (the fitted ``k1`` of ``M = k1 phi + k3 phi^3``, see
  :func:`fit_tilt_stiffness`); each interface adds ``k_n * g`` with
  ``g = (ro^2 + ri^2)/4`` (annulus second moment per area);
* radial: disc on the hub splines ``k_h`` to the shaft; shaft bending ``k_sh``;
* damping ``C = alpha*M + beta*K`` (the study: low internal damping).

Friction coupling while slipping, with ``s = sign(slip)``, ``mu`` and ``W``
from the torsional run and ``dmu/dv`` from the friction table:

* a relative tilt of an interface tilts its pressure field (``p ~ r cos th``);
  the friction traction ``mu p`` then has an in-plane resultant along the
  radial DoF ``F_x = s*mu*(r_eff/2)*(k_n2*(phi_cd - phi_pp) - k_n1*phi_cd)``;
  ``K_f[x_cd, :] = -dF_x/dq`` (nothing acts back on the tilts: non-symmetric);
* a radial shift of the disc moves the clamp load's line of action on the
  plate: moment ``-sigma*W*x_cd`` on ``phi_pp`` (``K_f[phi_pp, x_cd] = sigma*W``,
  orientation ``sigma`` = +1);
* the falling mu(v) acts on the radial velocity:
  ``C_f = (dmu/dv)*n*W*e_x e_x^T`` with ``v`` the sliding speed (PHYSICS writes
  ``-(dmu/dv)`` with v the disc's own velocity, the same term) -- negative
  damping when ``dmu/dv < 0``.

Stuck (|slip| below the lock threshold): ``K_f = C_f = 0``.  Eigenproblem in
state form ``A = [[0, I], [-M^-1(K + K_f), -M^-1(C + C_f)]]``, all steps at once.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from clutch_twin.physics.params import ParamError, check_bounds, param

__all__ = ["DOFS", "DOF_LABELS", "SixDofParams", "StabilityError", "system_matrices",
           "state_matrices", "eigen", "expm_batch", "track_modes", "mode_labels", "simulate", "morlet_cwt",
           "TiltFit", "fit_tilt_stiffness", "read_tilt_csv"]

DOFS: tuple[str, ...] = ("z_pp", "phi_pp", "z_cd", "phi_cd", "x_cd", "u_sh")
DOF_LABELS: dict[str, str] = {
    "z_pp": "pressure-plate axial", "phi_pp": "pressure-plate tilt", "z_cd": "disc axial",
    "phi_cd": "disc tilt", "x_cd": "disc radial", "u_sh": "shaft bending"}
Z_PP, PHI_PP, Z_CD, PHI_CD, X_CD, U_SH = range(6)


class StabilityError(ValueError):
    """Bad input to the stability analysis (model parameters, signals, CSV files)."""


@dataclass
class SixDofParams:
    """Parameters of the 6-DoF model (params file / ``--model`` YAML: ``stability``); all [ASSUMED]."""

    m_pp: float = param(4.0, "kg", "pressure plate (with cover share) mass", min=0.0, min_exclusive=True)
    j_pp: float = param(0.018, "kg*m^2", "pressure plate diametral (tilt) inertia", min=0.0,
                        min_exclusive=True)
    m_cd: float = param(0.6, "kg", "clutch disc mass", min=0.0, min_exclusive=True)
    j_cd: float = param(0.0027, "kg*m^2", "clutch disc diametral (tilt) inertia", min=0.0,
                        min_exclusive=True)
    m_sh: float = param(1.5, "kg", "input shaft modal mass at the disc", min=0.0, min_exclusive=True)
    k_dz: float = param(3.2e6, "N/m", "diaphragm axial stiffness on the pressure plate", min=0.0)
    k_pt: float = param(2.5e5, "N*m/rad", "cover/diaphragm tilt stiffness of the pressure plate", min=0.0)
    k_n1: float = param(2.7e5, "N/m", "flywheel-disc interface normal stiffness", min=0.0)
    k_n2: float = param(2.7e5, "N/m", "disc-pressure plate interface normal stiffness", min=0.0)
    k_ct: float = param(500.0, "N*m/rad", "disc hub tilt stiffness (fitted k1)", min=0.0)
    k_h: float = param(8.0e6, "N/m", "disc hub radial (spline) stiffness", min=0.0, min_exclusive=True)
    k_sh: float = param(3.0e6, "N/m", "shaft bending stiffness at the disc", min=0.0, min_exclusive=True)
    alpha: float = param(0.0, "1/s", "mass-proportional damping", min=0.0)
    beta: float = param(1.0e-6, "s", "stiffness-proportional damping (low internal damping)", min=0.0)
    sigma: float = param(1.0, "-", "orientation of the load-offset moment (+1 or -1)", min=-1.0, max=1.0)
    faces: int = param(2, "-", "friction faces n", min=1)
    r_outer: float = param(0.110, "m", "outer facing radius", min=0.0, min_exclusive=True)
    r_inner: float = param(0.075, "m", "inner facing radius", min=0.0, min_exclusive=True)

    def check(self) -> None:
        if not self.r_outer > self.r_inner:
            raise ParamError("r_outer", f"must be larger than r_inner ({self.r_inner:g} m)")
        if abs(self.sigma) != 1.0:
            raise ParamError("sigma", f"must be +1 or -1, got {self.sigma:g}")

    @property
    def r_eff(self) -> float:
        ro, ri = self.r_outer, self.r_inner
        return (2.0 / 3.0) * (ro ** 3 - ri ** 3) / (ro ** 2 - ri ** 2)

    @property
    def g(self) -> float:
        """Second moment of the annulus per area, (ro^2 + ri^2)/4 [m^2]."""
        return (self.r_outer ** 2 + self.r_inner ** 2) / 4.0


def system_matrices(p: SixDofParams, mu: np.ndarray, load: np.ndarray, slip: np.ndarray,
                    dmu_dv: np.ndarray, lock_threshold: float = 1e-3
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M`` (6, 6), ``C + C_f`` (N, 6, 6) and ``K + K_f`` (N, 6, 6) at N analysis steps.

    ``mu`` [-], ``load`` W [N], ``slip`` [rad/s] (sign sets the friction
    direction), ``dmu_dv`` [s/m]; ``|slip| <= lock_threshold`` [rad/s] is stuck.
    """
    check_bounds(p)
    mu, load, slip, dmu_dv = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (mu, load, slip, dmu_dv))
    n = len(mu)
    if not (len(load) == len(slip) == len(dmu_dv) == n):
        raise StabilityError("mu, load, slip and dmu_dv must have the same length")
    M = np.diag([p.m_pp, p.j_pp, p.m_cd, p.j_cd, p.m_cd, p.m_sh])
    K = np.zeros((6, 6))
    g = p.g
    K[np.ix_([Z_PP, Z_CD], [Z_PP, Z_CD])] = [[p.k_dz + p.k_n2, -p.k_n2], [-p.k_n2, p.k_n1 + p.k_n2]]
    K[np.ix_([PHI_PP, PHI_CD], [PHI_PP, PHI_CD])] = [
        [p.k_pt + p.k_n2 * g, -p.k_n2 * g], [-p.k_n2 * g, p.k_ct + (p.k_n1 + p.k_n2) * g]]
    K[np.ix_([X_CD, U_SH], [X_CD, U_SH])] = [[p.k_h, -p.k_h], [-p.k_h, p.k_h + p.k_sh]]
    C = p.alpha * M + p.beta * K
    sliding = np.abs(slip) > lock_threshold
    s = np.where(sliding, np.sign(slip), 0.0)
    w = np.maximum(load, 0.0)
    Kt = np.repeat(K[None], n, axis=0)
    Ct = np.repeat(C[None], n, axis=0)
    half = p.r_eff / 2.0
    # K_f[x, :] = -dF_x/dq with F_x = s*mu*half*(k_n2*(phi_cd - phi_pp) - k_n1*phi_cd)
    Kt[:, X_CD, PHI_PP] += s * mu * half * p.k_n2
    Kt[:, X_CD, PHI_CD] += -s * mu * half * (p.k_n2 - p.k_n1)
    Kt[:, PHI_PP, X_CD] += np.where(sliding, p.sigma * w, 0.0)
    Ct[:, X_CD, X_CD] += np.where(sliding, dmu_dv * p.faces * w, 0.0)
    return M, Ct, Kt


def state_matrices(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """State matrices ``A`` (N, 2n, 2n) for ``M`` (n, n) and stacked ``C``, ``K`` (N, n, n)."""
    C = np.asarray(C, dtype=float)
    K = np.asarray(K, dtype=float)
    if C.ndim == 2:
        C = C[None]
    if K.ndim == 2:
        K = K[None]
    n = M.shape[0]
    minv = np.linalg.inv(M)
    N = max(len(C), len(K))
    A = np.zeros((N, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -minv @ K
    A[:, n:, n:] = -minv @ C
    return A


def eigen(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (N, 2n) [1/s] and eigenvectors (N, 2n, 2n) of every step, one LAPACK batch."""
    lam, vec = np.linalg.eig(state_matrices(M, C, K))
    return lam, vec


def _half(lam: np.ndarray, vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The n eigenvalues with the largest imaginary parts (one of each conjugate pair)."""
    n = lam.shape[1] // 2
    order = np.argsort(-(lam.imag + 1e-9 * lam.real), axis=1)[:, :n]
    lam_h = np.take_along_axis(lam, order, axis=1)
    vec_h = np.take_along_axis(vec, order[:, None, :], axis=2)
    return lam_h, vec_h


def track_modes(lam: np.ndarray, vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Modes followed through the steps: ``(lam, shapes)``, (N, n) and (N, n, n).

    Keeps one eigenvalue of each pair and orders every step's modes to match
    the previous step (least total distance of eigenvalues and shapes), so a
    column is one mode through the engagement even where frequencies cross.
    """
    from scipy.optimize import linear_sum_assignment

    lam_h, vec_h = _half(lam, vec)
    n = lam_h.shape[1]
    shapes = np.abs(vec_h[:, :n, :])
    shapes = shapes / np.maximum(np.linalg.norm(shapes, axis=1, keepdims=True), 1e-300)
    out_l = np.empty_like(lam_h)
    out_s = np.empty_like(shapes)
    out_l[0], out_s[0] = lam_h[0], shapes[0]
    scale = np.maximum(np.abs(lam_h[0]), 1.0)
    for i in range(1, len(lam_h)):
        d_l = np.abs(out_l[i - 1][:, None] - lam_h[i][None, :]) / scale[:, None]
        d_s = 1.0 - np.abs(out_s[i - 1].T @ shapes[i])
        _, cols = linear_sum_assignment(d_l + d_s)
        out_l[i] = lam_h[i][cols]
        out_s[i] = shapes[i][:, cols]
    return out_l, out_s


def mode_labels(M: np.ndarray, shapes: np.ndarray) -> list[str]:
    """Name of each mode by the DoF holding most of its kinetic energy ("disc radial", ...),
    and the second DoF too when it holds >= 25 % ("shaft bending + disc radial")."""
    energy = np.diag(M)[:, None] * shapes ** 2
    energy = energy / np.maximum(energy.sum(axis=0, keepdims=True), 1e-300)
    names: list[str] = []
    for j in range(shapes.shape[1]):
        order = np.argsort(-energy[:, j])
        name = DOF_LABELS[DOFS[int(order[0])]]
        if energy[order[1], j] >= 0.25:       # a second DoF with a large share: name both
            name = f"{name} + {DOF_LABELS[DOFS[int(order[1])]]}"
        if name in names:
            name = f"{name} {sum(1 for x in names if x.startswith(name)) + 1}"
        names.append(name)
    return names


def expm_batch(A: np.ndarray, order: int = 18) -> np.ndarray:
    """Matrix exponentials of a stack ``A`` (N, m, m): Taylor series with scaling and squaring.

    Each matrix is scaled by ``2^-s`` so that its 1-norm is <= 0.5, where the
    series of ``order`` terms is exact to rounding, then squared ``s`` times.
    """
    A = np.asarray(A, dtype=float)
    norm = np.abs(A).sum(axis=1).max(axis=1)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.5))).astype(int)
    X = A / (2.0 ** s)[:, None, None]
    eye = np.eye(A.shape[1])
    E = np.broadcast_to(eye, A.shape).copy()
    term = E.copy()
    for k in range(1, order + 1):
        term = term @ X / k
        E += term
    for q in range(int(s.max()) if len(s) else 0):
        sel = s > q
        E[sel] = E[sel] @ E[sel]
    return E


def simulate(M: np.ndarray, C: np.ndarray, K: np.ndarray, dt: float, substeps: int,
             q0: np.ndarray, force_rms: float = 0.0, force_dof: int = X_CD,
             seed: int = 0) -> np.ndarray:
    """Time response of the linear time-varying model; ``(N*substeps + 1, n)`` displacements.

    Matrices are held over each analysis step ``dt`` [s]; inside it the exact
    transition ``expm(A*dt/substeps)`` advances the state.  ``force_rms`` [N]:
    white force (seeded, zero-order hold per substep) on DoF ``force_dof``
    standing for the facing roughness; ``q0`` the initial displacement [m, rad].
    """
    A = state_matrices(M, C, K)
    h = dt / substeps
    n = M.shape[0]
    phi = expm_batch(A * h)
    rng = np.random.default_rng(seed)
    x = np.concatenate([np.asarray(q0, dtype=float), np.zeros(n)])
    out = np.empty((len(A) * substeps + 1, n))
    out[0] = x[:n]
    b = np.zeros(2 * n)
    minv = np.linalg.inv(M)
    kick = minv[:, force_dof] * h if force_rms > 0.0 else None
    forces = rng.standard_normal(len(A) * substeps) * force_rms if kick is not None else None
    k = 1
    for i in range(len(A)):
        P = phi[i]
        for _ in range(substeps):
            x = P @ x
            if kick is not None:
                b[n:] = kick * forces[k - 1]
                x = x + b
            out[k] = x[:n]
            k += 1
    return out


def morlet_cwt(signal: np.ndarray, fs: float, freqs: np.ndarray, w0: float = 6.0) -> np.ndarray:
    """Amplitude scalogram ``|W|`` (len(freqs), len(signal)) with an analytic Morlet wavelet.

    Computed by FFT: at frequency ``f`` the filter is ``2*exp(-(w*w0/(2 pi f) - w0)^2/2)``
    for ``w > 0`` (0 otherwise), so a sinusoid of amplitude ``A`` at ``f`` reads
    ``|W| = A``.  ``w0`` sets the time/frequency trade-off (6: about 1 cycle
    of time resolution per 0.16 f of bandwidth).  ``fs`` [Hz], ``freqs`` [Hz].
    """
    x = np.asarray(signal, dtype=float)
    n = len(x)
    pad = int(2 ** math.ceil(math.log2(max(2 * n, 2))))
    X = np.fft.fft(x - x.mean(), pad)
    w = 2.0 * math.pi * np.fft.fftfreq(pad, 1.0 / fs)
    f = np.asarray(freqs, dtype=float)[:, None]
    H = np.where(w[None, :] > 0.0, 2.0 * np.exp(-0.5 * (w[None, :] * w0 / (2.0 * math.pi * f) - w0) ** 2), 0.0)
    return np.abs(np.fft.ifft(X[None, :] * H, axis=1)[:, :n])


# --------------------------------------------------------------------------- tilt stiffness

@dataclass
class TiltFit:
    """``M(phi) = k1*phi + k3*phi^3`` fitted to measured points.

    ``k1`` [N·m/rad], ``k3`` [N·m/rad^3], ``rms`` residual [N·m], ``r2`` [-],
    ``phi`` [rad] and ``moment`` [N·m] the points used.
    """

    k1: float
    k3: float
    rms: float
    r2: float
    phi: np.ndarray = field(repr=False)
    moment: np.ndarray = field(repr=False)

    def __call__(self, phi: np.ndarray) -> np.ndarray:
        phi = np.asarray(phi, dtype=float)
        return self.k1 * phi + self.k3 * phi ** 3


def fit_tilt_stiffness(phi: np.ndarray, moment: np.ndarray) -> TiltFit:
    """Least-squares ``k1, k3`` (no offset) from tilt angles [rad] and moments [N·m]."""
    phi = np.asarray(phi, dtype=float)
    moment = np.asarray(moment, dtype=float)
    if phi.shape != moment.shape or phi.ndim != 1 or len(phi) < 2:
        raise StabilityError(f"tilt fit needs >= 2 (angle, moment) pairs of equal length, got "
                             f"{phi.shape} and {moment.shape}")
    A = np.column_stack([phi, phi ** 3])
    (k1, k3), *_ = np.linalg.lstsq(A, moment, rcond=None)
    res = moment - A @ np.array([k1, k3])
    ss = float(np.sum((moment - moment.mean()) ** 2))
    return TiltFit(float(k1), float(k3), float(np.sqrt(np.mean(res ** 2))),
                   1.0 - float(np.sum(res ** 2)) / ss if ss > 0 else 1.0, phi, moment)


def read_tilt_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(phi [rad], moment [N·m])`` from a tilt-test CSV.

    Columns ``load_N`` (vertical load), ``lever_m`` (its lever arm) and
    ``angle_deg`` (protractor reading); lines starting with ``#`` are comments.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise StabilityError(f"{path}: cannot read tilt CSV: {exc.strerror or exc}") from None
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.DictReader(rows)
    need = ("load_N", "lever_m", "angle_deg")
    if reader.fieldnames is None or any(c not in reader.fieldnames for c in need):
        raise StabilityError(f"{path}: tilt CSV needs columns {', '.join(need)}, got "
                             f"{', '.join(reader.fieldnames or [])}")
    phi, moment = [], []
    for i, row in enumerate(reader, start=2):
        try:
            load, lever, angle = (float(row[c]) for c in need)
        except (TypeError, ValueError):
            raise StabilityError(f"{path}: data row {i - 1}: not a number in {dict(row)}") from None
        phi.append(math.radians(angle))
        moment.append(load * lever)
    if len(phi) < 2:
        raise StabilityError(f"{path}: tilt CSV has {len(phi)} data rows, need >= 2")
    return np.array(phi), np.array(moment)
