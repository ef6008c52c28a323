"""
A fair PID: gains from a reproducible rule on the sampled, linearised loop.

The rule (``ehservo tune-pid``, docs/control.md): maximise the double-ten bandwidth at small
amplitude of the sampled loop, subject to a gain margin of at least ``min_gm_db`` (6 dB) and
a phase margin of at least ``min_pm_deg`` (45 deg), closed loop stable. The loop is what the
``pid`` controller with ``derivative_source: speed`` does on the plant's linearisation:

* plant: seed eq. 27 from :func:`~ehservo_ros.core.linear.linearize` (ideal-valve gain
  ``b``), behind the plant's second-order servo valve (``w_sv``, ``z_sv``), with the
  viscous slope of the friction model (``k6``, seed eq. 8) added to ``B_m``;
* zero-order hold at the control period, angle and speed sampled (exact ZOH discretisation
  of the continuous state space);
* ``u_k = kp e_k + I_k + kd (r'_k - omega_k)``, ``I_k = I_{k-1} + ki e_k dt``.

The search is a deterministic grid over ``kp`` and ``kd`` (log-spaced) and ``ki = ratio *
kp`` for each ratio of ``ki_ratios`` (integral time 1 / ratio), so the result is
reproducible. Ties in bandwidth keep the first candidate (smallest gains).
"""

from dataclasses import dataclass
import math
from typing import Any, Dict, Tuple

import numpy as np

from .friction import RAD_TO_DEG
from .linear import linearize

__all__ = ['LoopMargins', 'TunedPid', 'pid_loop', 'loop_margins', 'tune_pid']


def _discrete_plant(plant_params, dt):
    """Return ZOH ``(A, B, C)`` of valve + linearised motor; outputs theta and omega."""
    from scipy.signal import cont2discrete
    hyd, fr = plant_params.hydraulics, plant_params.friction
    b_visc = hyd.viscous_damping + fr.k6 * RAD_TO_DEG
    lin = linearize(hyd)
    c = 4.0 * hyd.bulk_modulus / hyd.oil_volume
    wh2 = c * (hyd.displacement ** 2 + hyd.leakage * b_visc) / hyd.inertia
    two_xi_wh = c * hyd.leakage + b_visc / hyd.inertia
    w, z = hyd.valve_natural_frequency, hyd.valve_damping
    # states: theta, omega, alpha, xv (normalised to the command), dxv
    a = np.zeros((5, 5))
    a[0, 1] = a[1, 2] = 1.0
    a[2, 1], a[2, 2], a[2, 3] = -wh2, -two_xi_wh, lin.b
    a[3, 4] = 1.0
    a[4, 3], a[4, 4] = -w * w, -2.0 * z * w
    b = np.zeros((5, 1))
    b[4, 0] = w * w
    cm = np.zeros((2, 5))
    cm[0, 0] = cm[1, 1] = 1.0
    ad, bd, cd, _, _ = cont2discrete((a, b, cm, np.zeros((2, 1))), dt, method='zoh')
    return ad, bd, cd


def _plant_response(plant_params, dt, frequencies_hz):
    """Return ``(z, G)``: the unit-circle points and ``G (N, 2)`` (theta, omega per V)."""
    ad, bd, cd = _discrete_plant(plant_params, dt)
    f = np.asarray(frequencies_hz, dtype=float)
    zs = np.exp(1j * 2.0 * math.pi * f * dt)
    eye = np.eye(ad.shape[0])
    mats = zs[:, None, None] * eye[None] - ad[None]
    g = np.einsum('ij,njk->nik', cd, np.linalg.solve(mats, np.broadcast_to(
        bd, (zs.size,) + bd.shape)))[:, :, 0]
    return zs, g


def _loop(zs, g, kp, ki, kd, dt):
    return (kp + ki * dt * zs / (zs - 1.0)) * g[:, 0] + kd * g[:, 1]


def pid_loop(plant_params: Any, kp: float, ki: float, kd: float, dt: float,
             frequencies_hz: Any) -> Any:
    """
    Return the open-loop ``L`` and closed-loop ``T`` responses at ``frequencies_hz``.

    ``L(z) = (kp + ki dt z / (z - 1)) G_theta(z) + kd G_omega(z)`` (the loop broken at the
    command), ``T = L / (1 + L)`` (r to theta with the reference's exact derivative).
    """
    zs, g = _plant_response(plant_params, dt, frequencies_hz)
    loop = _loop(zs, g, kp, ki, kd, dt)
    return loop, loop / (1.0 + loop)


@dataclass(frozen=True)
class LoopMargins:
    """Stability margins of a sampled loop."""

    stable: bool
    gain_margin_db: float
    phase_margin_deg: float
    crossover_hz: float


def _closed_loop_stable(plant_params, kp, ki, kd, dt):
    ad, bd, cd = _discrete_plant(plant_params, dt)
    n = ad.shape[0]
    # augmented with the integrator state I_k: u = kp e + I + kd (r' - omega), r = 0
    big = np.zeros((n + 1, n + 1))
    k_fb = kp * cd[0] + kd * cd[1] + ki * dt * cd[0]
    big[:n, :n] = ad - bd @ k_fb[None, :]
    big[:n, n] = bd[:, 0]
    big[n, :n] = -ki * dt * cd[0]
    big[n, n] = 1.0
    return bool(np.max(np.abs(np.linalg.eigvals(big))) < 1.0 - 1e-9)


def _margin_grid(dt, points=3000):
    return np.geomspace(0.01, 0.4995 / dt, points)


def loop_margins(plant_params: Any, kp: float, ki: float, kd: float, dt: float, *,
                 points: int = 3000, _response: Any = None) -> Any:
    """
    Return the :class:`LoopMargins` of the PID loop (0.01 Hz to Nyquist).

    The gain margin is the smallest distance of ``|L|`` from 0 dB at any -180 deg crossing:
    the PI on the integrating motor makes the loop conditionally stable (its phase starts
    near -180 deg), so a gain reduction can destabilise it as well as an increase.
    """
    f = _margin_grid(dt, points)
    zs, g = _response if _response is not None else _plant_response(plant_params, dt, f)
    loop = _loop(zs, g, kp, ki, kd, dt)
    mag, ph = np.abs(loop), np.unwrap(np.angle(loop))
    gm = math.inf
    x = (ph + math.pi) / (2.0 * math.pi)
    for i in np.flatnonzero(np.floor(x[:-1]) != np.floor(x[1:])):
        gm = min(gm, abs(20.0 * math.log10(max(mag[i], 1e-300))))
    pm, fc = math.inf, math.nan
    for i in np.flatnonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0)
                            | (mag[:-1] < 1.0) & (mag[1:] >= 1.0)):
        margin = (math.degrees(ph[i]) + 180.0) % 360.0
        margin = margin - 360.0 if margin > 180.0 else margin
        if margin < pm:
            pm, fc = margin, float(f[i])
    return LoopMargins(stable=_closed_loop_stable(plant_params, kp, ki, kd, dt),
                       gain_margin_db=float(gm), phase_margin_deg=float(pm),
                       crossover_hz=fc)


def _double_ten_hz(t, f):
    amp = 100.0 * (np.abs(t) - 1.0)
    ph = np.degrees(np.angle(t))
    bad = np.flatnonzero(~((np.abs(amp) < 10.0) & (np.abs(ph) < 10.0)))
    if bad.size == 0:
        return float(f[-1])
    return 0.0 if bad[0] == 0 else float(f[bad[0] - 1])


@dataclass(frozen=True)
class TunedPid:
    """The result of :func:`tune_pid`."""

    kp: float
    ki: float
    kd: float
    bandwidth_hz: float
    margins: LoopMargins
    candidates: int
    feasible: int

    def as_dict(self) -> Dict[str, Any]:
        """Return the JSON form."""
        return {'kp': self.kp, 'ki': self.ki, 'kd': self.kd,
                'linear_bandwidth_hz': self.bandwidth_hz,
                'gain_margin_db': self.margins.gain_margin_db,
                'phase_margin_deg': self.margins.phase_margin_deg,
                'crossover_hz': self.margins.crossover_hz,
                'candidates': self.candidates, 'feasible': self.feasible}


def tune_pid(plant_params: Any, *, dt: Any = None, min_gm_db: float = 6.0,
             min_pm_deg: float = 45.0, ki_ratios: Any = (0.3, 1.0, 3.0, 10.0),
             kp_range: Tuple[float, float] = (1e-2, 1e4),
             kd_range: Tuple[float, float] = (1e-4, 1e2), points: int = 41,
             f_max_hz: float = 40.0, f_step_hz: float = 0.1) -> Any:
    """
    Return the gains of the rule of the module text, the linear bandwidth and margins.

    Parameters
    ----------
    plant_params : PlantParams
        The plant (its integrator step is the control period unless ``dt`` is given).
    dt : float, optional
        Control period [s].
    min_gm_db, min_pm_deg : float
        Smallest admissible gain margin [dB] and phase margin [deg].
    ki_ratios : sequence of float
        ``ki = ratio * kp`` [1/s] for each ratio.
    kp_range, kd_range : tuple of float
        Grid bounds [V/rad], [V s/rad].
    points : int
        Log-spaced values of each of kp and kd on the grid (kd = 0 added).
    f_max_hz, f_step_hz : float
        Frequency grid of the double-ten bandwidth [Hz].

    """
    dt = plant_params.integrator.step if dt is None else float(dt)
    f = np.arange(f_step_hz, f_max_hz + 0.5 * f_step_hz, f_step_hz)
    zs, g = _plant_response(plant_params, dt, f)
    response = _plant_response(plant_params, dt, _margin_grid(dt))
    best, feasible, count = None, 0, 0
    grid = [(kp, kd, ratio * kp) for ratio in ki_ratios
            for kp in np.geomspace(*kp_range, points)
            for kd in np.concatenate([[0.0], np.geomspace(*kd_range, points)])]
    for kp, kd, ki in grid:
        count += 1
        m = loop_margins(plant_params, kp, ki, kd, dt, _response=response)
        if not (m.stable and m.gain_margin_db >= min_gm_db
                and m.phase_margin_deg >= min_pm_deg):
            continue
        feasible += 1
        loop = _loop(zs, g, kp, ki, kd, dt)
        bw = _double_ten_hz(loop / (1.0 + loop), f)
        if best is None or bw > best[0]:
            best = (bw, float(kp), float(ki), float(kd), m)
    if best is None:
        raise ValueError('tune_pid: no gains on the grid meet the margins')
    bw, kp, ki, kd, m = best
    return TunedPid(kp=kp, ki=ki, kd=kd, bandwidth_hz=bw,
                    margins=loop_margins(plant_params, kp, ki, kd, dt), candidates=count,
                    feasible=feasible)
