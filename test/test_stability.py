"""6-DoF stability analysis: eigen-solver against closed forms, wavelet, tilt fit, CLI on a bag."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.analysis import six_dof as S
from clutch_twin.analysis import stability as ST
from clutch_twin.bag import messages as MSG
from clutch_twin.bag.wrench import WRENCH_STAMPED_TYPE, encode_wrench_stamped
from clutch_twin.bag.writer import BagWriter
from clutch_twin.cli import main
from clutch_twin.programs.profiles import exponential_profile

ROOT = Path(__file__).resolve().parents[1]
TILT_CSV = ROOT / "config" / "tilt_stiffness_synthetic.csv"


# ----------------------------------------------------------------------------- eigen-solver

def flutter_2dof(k1: float, k2: float, a: float, b: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undamped 2-DoF with circulatory (non-symmetric) coupling: K = [[k1, a], [b, k2]], M = I."""
    return np.eye(2), np.zeros((2, 2)), np.array([[k1, a], [b, k2]])


def test_2dof_flutter_boundary_is_where_the_closed_form_puts_it() -> None:
    # lambda^2 = -mu, mu eigenvalues of K: mu = (k1+k2)/2 +- sqrt(((k1-k2)/2)^2 + a*b); flutter
    # (complex mu, one Re(lambda) > 0) iff (k1 - k2)^2 + 4ab < 0.  k1 = 100, k2 = 64, b = 10:
    # boundary a* = -(36^2)/(4*10) = -32.4
    k1, k2, b = 100.0, 64.0, 10.0
    a_star = -(k1 - k2) ** 2 / (4.0 * b)
    a = np.array([a_star * f for f in (0.5, 0.99, 1.01, 2.0)])
    K = np.stack([[[k1, x], [b, k2]] for x in a])
    lam, _ = S.eigen(np.eye(2), np.zeros_like(K), K)
    unstable = lam.real.max(axis=1) > 1e-9
    assert unstable.tolist() == [False, False, True, True]
    # at the boundary both modes merge at omega^2 = (k1 + k2)/2
    lam_b, _ = S.eigen(*flutter_2dof(k1, k2, a_star * 1.0001, b))
    assert np.abs(lam_b.imag).max() == pytest.approx(math.sqrt((k1 + k2) / 2.0), rel=1e-3)
    # beyond it the growth rate is Im(sqrt(mu)) with mu = (k1+k2)/2 + i*sqrt(-(...))
    a2 = 2.0 * a_star
    mu = (k1 + k2) / 2 + 1j * math.sqrt(-(((k1 - k2) / 2) ** 2 + a2 * b))
    lam2, _ = S.eigen(*flutter_2dof(k1, k2, a2, b))
    assert lam2.real.max() == pytest.approx(abs(np.sqrt(-mu).real), rel=1e-9)


def test_symmetric_coupling_never_flutters() -> None:
    for a in (-30.0, 30.0, 60.0):
        lam, _ = S.eigen(*flutter_2dof(100.0, 64.0, a, a))
        assert lam.real.max() <= 1e-9


def test_negative_damping_gives_the_closed_form_growth_rate() -> None:
    # m x'' + c x' + k x = 0: Re(lambda) = -c/(2m), |Im| = sqrt(k/m - (c/2m)^2)
    m, c, k = 2.0, -3.0, 800.0
    lam, _ = S.eigen(np.array([[m]]), np.array([[c]]), np.array([[k]]))
    assert lam.real.max() == pytest.approx(-c / (2 * m))
    assert np.abs(lam.imag).max() == pytest.approx(math.sqrt(k / m - (c / (2 * m)) ** 2))


def test_friction_free_modes_are_stable_and_in_the_study_bands() -> None:
    p = S.SixDofParams()
    M, C, K = S.system_matrices(p, [0.0], [0.0], [0.0], [0.0])
    assert np.allclose(K[0], K[0].T)
    lam, vec = S.eigen(M, C, K)
    assert lam.real.max() < 0.0
    lam_t, shapes = S.track_modes(lam, vec)
    f = dict(zip(S.mode_labels(M, shapes[0]), np.abs(lam_t[0].imag) / (2 * math.pi)))
    band = {k.split(" + ")[0]: v for k, v in f.items()}
    assert 100.0 <= band["pressure-plate axial"] <= 200.0
    assert 100.0 <= band["disc axial"] <= 200.0
    assert 400.0 <= band["pressure-plate tilt"] <= 800.0


def test_friction_coupling_is_non_symmetric_and_vanishes_when_stuck() -> None:
    p = S.SixDofParams()
    M, C, K = S.system_matrices(p, [0.4, 0.4], [3000.0, 3000.0], [100.0, 0.0], [-0.002, -0.002])
    Kf = K[0] - K[1]
    assert not np.allclose(Kf, Kf.T)
    assert Kf[S.X_CD, S.PHI_PP] == pytest.approx(0.4 * p.r_eff / 2 * p.k_n2)
    assert Kf[S.PHI_PP, S.X_CD] == pytest.approx(3000.0)
    assert (C[0] - C[1])[S.X_CD, S.X_CD] == pytest.approx(-0.002 * 2 * 3000.0)
    M0, C0, K0 = S.system_matrices(p, [0.0], [0.0], [0.0], [0.0])
    assert np.allclose(K[1], K0[0]) and np.allclose(C[1], C0[0])


def test_mode_tracking_follows_a_mode_through_a_frequency_crossing() -> None:
    # two uncoupled oscillators; one stiffness sweeps through the other's
    k_sweep = np.linspace(50.0, 150.0, 201)
    K = np.zeros((201, 2, 2))
    K[:, 0, 0] = 100.0
    K[:, 1, 1] = k_sweep
    C = np.zeros_like(K)
    C[:, 0, 0] = 0.2                       # mode 0 damped, mode 1 not: tells them apart
    lam, vec = S.eigen(np.eye(2), C, K)
    lam_t, _ = S.track_modes(lam, vec)
    col = int(np.argmin(np.abs(lam_t[0].real + 0.1)))
    assert np.allclose(lam_t[:, col].real, -0.1, atol=1e-6)


def test_expm_batch_matches_scipy() -> None:
    from scipy.linalg import expm
    A = np.random.default_rng(3).standard_normal((20, 6, 6)) * 4.0
    E = S.expm_batch(A)
    for i in range(20):
        assert np.allclose(E[i], expm(A[i]), rtol=1e-10, atol=1e-12)


def test_simulation_decays_at_the_modal_rate() -> None:
    m, c, k = 1.0, 2.0, (2 * math.pi * 50.0) ** 2
    M, C, K = np.array([[m]]), np.array([[[c]]] * 200), np.array([[[k]]] * 200)
    q = S.simulate(M, C, K, 1e-3, 10, np.array([1.0]), force_dof=0)
    t = np.arange(len(q)) * 1e-4
    wd = math.sqrt(k / m - 1.0)
    exact = np.exp(-t) * (np.cos(wd * t) + np.sin(wd * t) / wd)
    assert np.abs(q[:, 0] - exact).max() < 1e-9


def test_morlet_amplitude_reads_the_sinusoid_amplitude() -> None:
    fs = 10000.0
    t = np.arange(0, 1.0, 1 / fs)
    x = 3.0 * np.sin(2 * math.pi * 200.0 * t)
    freqs = np.array([100.0, 200.0, 400.0])
    amp = S.morlet_cwt(x, fs, freqs)
    mid = slice(2000, 8000)
    assert np.median(amp[1, mid]) == pytest.approx(3.0, rel=1e-3)
    # off-centre the Gaussian filter passes A*exp(-(w0*f_sig/f - w0)^2/2): 3*exp(-4.5) at 400 Hz
    assert np.median(amp[2, mid]) == pytest.approx(3.0 * math.exp(-4.5), rel=1e-3)
    assert np.median(amp[0, mid]) == pytest.approx(3.0 * math.exp(-18.0), rel=1e-2)


# ----------------------------------------------------------------------------- tilt stiffness

def test_tilt_fit_recovers_k1_and_k3_of_exact_points() -> None:
    phi = np.linspace(0.002, 0.06, 32)
    fit = S.fit_tilt_stiffness(phi, 500.0 * phi - 2.0e4 * phi ** 3)
    assert (fit.k1, fit.k3) == pytest.approx((500.0, -2.0e4), rel=1e-9)
    assert fit.rms < 1e-9 and fit.r2 == pytest.approx(1.0)


def test_shipped_synthetic_tilt_csv_follows_the_study_procedure_and_fits() -> None:
    text = TILT_CSV.read_text()
    assert "SYNTHETIC" in text.splitlines()[0]
    phi, moment = S.read_tilt_csv(TILT_CSV)
    assert len(phi) == 32
    steps = np.round(np.diff(moment) / 0.10, 6)           # load steps [N], lever 0.10 m
    n98 = int(np.argmax(steps < 9.0))
    assert set(steps[:n98]) == {9.8} and set(steps[n98:]) == {4.9}
    assert phi[n98] <= 0.0405                              # 9.8 N steps up to ~0.04 rad
    fit = S.fit_tilt_stiffness(phi, moment)
    # generated with k1 = 500, k3 = -2e4 and 0.1 deg rounding
    assert fit.k1 == pytest.approx(500.0, rel=0.03)
    assert fit.k3 == pytest.approx(-2.0e4, rel=0.15)


@pytest.mark.parametrize("content, match", [
    ("load_N,angle_deg\n1,2\n", "needs columns load_N, lever_m, angle_deg"),
    ("load_N,lever_m,angle_deg\n9.8,0.1,abc\n1,1,1\n", "data row 1: not a number"),
    ("load_N,lever_m,angle_deg\n9.8,0.1,1\n", "1 data rows, need >= 2"),
])
def test_bad_tilt_csv_names_file_and_reason(tmp_path: Path, content: str, match: str) -> None:
    f = tmp_path / "tilt.csv"
    f.write_text(content)
    with pytest.raises(S.StabilityError, match=match):
        S.read_tilt_csv(f)


# ----------------------------------------------------------------------------- analysis on arrays

def engagement(dt: float = 1e-3, t_kiss: float = 0.1, t_lock: float = 1.2, w_max: float = 4200.0
               ) -> ST.Signals:
    t = np.arange(0.0, 1.6, dt)
    w = np.array([exponential_profile(x - t_kiss, 70.0, w_max, 1.2, 0.4) if x >= t_kiss else 0.0
                  for x in t])
    slip = np.clip(209.4 * (1 - (t - t_kiss) / (t_lock - t_kiss)), 0.0, 209.4)
    torque = np.where(slip > 0, 2 * 0.45 * w * 0.0936036, 2 * 0.45 * w * 0.0936036 * 0.5)
    return ST.Signals(t, w, slip, torque)


def test_analysis_finds_the_window_mu_and_the_radial_instability() -> None:
    res = ST.analyse(engagement(), simulate=False)
    assert res.t_kiss == pytest.approx(0.1, abs=1e-9)
    assert res.t_lock == pytest.approx(1.2, abs=2e-3)
    assert len(res.t) >= 1000 * (res.t[-1] - res.t[0])
    sliding = res.slip > 0
    assert res.mu[sliding][10:] == pytest.approx(0.45, rel=1e-6)
    # negative damping (dmu/dv < 0) makes a radial mode unstable while slipping ...
    assert res.unstable.any() and "radial" in res.unstable_mode
    assert 0.0 < res.unstable_fraction <= 1.0
    # ... and the locked clutch (no friction coupling) is stable again from lock-up
    assert res.t_stable_again == pytest.approx(res.t_lock, abs=1e-3)
    assert not res.unstable[res.t >= res.t_lock].any()


def test_without_a_falling_mu_v_and_no_load_the_engagement_is_stable() -> None:
    from clutch_twin.physics.dry_friction import DryDiscParams, surrogate_table
    flat = DryDiscParams(mu_table=surrogate_table(0.42, 0.0, 1e-5))
    sig = engagement(w_max=200.0)
    res = ST.analyse(sig, disc=flat, simulate=False)
    assert not res.unstable.any() and res.unstable_fraction == 0.0
    assert res.t_stable_again is None and res.unstable_mode is None


def test_rate_below_1000_per_second_is_refused() -> None:
    with pytest.raises(S.StabilityError, match="rate must be >= 1000"):
        ST.analyse(engagement(), rate=500.0)


def test_no_engagement_is_reported() -> None:
    sig = engagement()
    sig.load[:] = 0.0
    with pytest.raises(S.StabilityError, match="never exceeds the kiss load"):
        ST.analyse(sig)


# ----------------------------------------------------------------------------- CLI on a bag

def write_bag(path: Path, sig: ST.Signals, clutch: str = "c1") -> None:
    with BagWriter(path) as bag:
        h_c = bag.add_topic(f"/bench/sensors/clamp_load/{clutch}", WRENCH_STAMPED_TYPE)
        h_j = bag.add_topic("/bench/truth/joint_states", "sensor_msgs/msg/JointState")
        names = ["engine", "disc", clutch]
        for t, w, s, q in zip(sig.t, sig.load, sig.slip, sig.torque):
            ns = int(round(t * 1e9))
            bag.write(h_c, ns, encode_wrench_stamped(ns, (0.0, 0.0, float(w)), frame_id=clutch))
            bag.write(h_j, ns, MSG.encode_joint_state(ns, names, [0.0] * 3, [200.0, 200.0 - s, s],
                                                      [0.0, 0.0, q]))


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("stab") / "engagement"
    write_bag(path, engagement())
    return path


def test_cli_prints_json_and_writes_plots(bag: Path, tmp_path: Path, capsys) -> None:
    plots = tmp_path / "plots"
    assert main(["analyze", "stability", str(bag), "--json", "--plot", str(plots),
                 "--tilt-csv", str(TILT_CSV)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["clutch"] == "c1"
    assert out["t_kiss_s"] == pytest.approx(0.1, abs=1e-6)
    assert out["t_lock_s"] == pytest.approx(1.2, abs=2e-3)
    assert out["steps_per_second"] == pytest.approx(2000.0)
    assert out["unstable"] is True and "radial" in out["unstable_mode"]
    assert out["tilt_k1_n_m_per_rad"] == pytest.approx(500.0, rel=0.03)
    assert len(out["modes"]) == 6
    for name in ("eigen_real.png", "cwt_radial.png", "modes.csv"):
        assert (plots / name).stat().st_size > 1000
    header = (plots / "modes.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["t_s", "mu", "clamp_load_N", "slip_rad_s", "dmu_dv_s_m"]
    assert len(header) == 5 + 2 * 6


def test_cli_text_output(bag: Path, capsys) -> None:
    assert main(["analyze", "stability", str(bag)]) == 0
    text = capsys.readouterr().out
    assert "UNSTABLE" in text and "stable again at" in text and "unstable mode:" in text


@pytest.mark.parametrize("args, match", [
    (["--clutch", "c9"], "sensors/clamp_load/c9"),
    (["--model", "MISSING.yaml"], "MISSING.yaml: <file>: file not found"),
    (["--rate", "100"], "rate must be >= 1000"),
])
def test_cli_errors_exit_2_with_a_reason(bag: Path, capsys, args: list[str], match: str) -> None:
    assert main(["analyze", "stability", str(bag), *args]) == 2
    assert match in capsys.readouterr().err


def test_cli_model_file_keys_are_checked(bag: Path, tmp_path: Path, capsys) -> None:
    model = tmp_path / "model.yaml"
    model.write_text("stability:\n  k_hh: 1.0\n")
    assert main(["analyze", "stability", str(bag), "--model", str(model)]) == 2
    assert "stability.k_hh: unknown parameter" in capsys.readouterr().err
    model.write_text("stability:\n  beta: 1.0e-3\ndisc:\n  r_outer: 0.11\n")
    assert main(["analyze", "stability", str(bag), "--model", str(model), "--json"]) == 0
    # heavy structural damping: the friction cannot destabilise the disc
    assert json.loads(capsys.readouterr().out)["unstable"] is False
