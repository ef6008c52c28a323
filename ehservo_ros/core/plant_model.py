"""
The nonlinear plant model of the reference (reference-plant.md sec. 1) as a state function.

State ``x = [theta, omega, p_L, xv, dxv]``: shaft angle [rad], shaft speed [rad/s], load
pressure [Pa], normalised spool position [-] and its rate [1/s]. Input ``u``: valve command
[V]. :func:`plant_rhs` follows python-control's ``f(t, x, u, params)`` convention and works
on a single state (shape ``(5,)``) or a batch (shape ``(5, N)``, one column per plant).

Modelling choices where the reference leaves room:

* The command is clipped to ``+-u_max`` before the amplifier.
* The spool is position-limited at ``|xv| = 1`` by the flow it meters: the orifice uses
  ``clip(xv, -1, 1)``; the valve's own second-order dynamics are linear. With the command
  limit equal to the rated current (the reference plant) ``xv`` overshoots 1 by at most
  the 4.6 % of a zeta = 0.7 step, so the choice only matters in saturation.
* The orifice's square-root argument is floored at 0 (no reverse flow through a metering
  edge when the load pressure exceeds supply).
* Cross-port relief valves (not in the reference; :func:`relief_flow`) limit ``|p_L|``
  near ``hydraulics.relief_pressure`` when the shaft pumps against a closing spool.
"""

import math
from typing import Any

import numpy as np

from .friction import friction_slope, friction_torque

__all__ = [
    'STATE_NAMES',
    'N_STATES',
    'THETA',
    'OMEGA',
    'P_L',
    'XV',
    'DXV',
    'load_torque',
    'valve_flow',
    'relief_flow',
    'plant_rhs',
    'plant_jacobian',
    'REFERENCE_ATOL',
    'stiff_reference',
]

STATE_NAMES = ('theta', 'omega', 'p_L', 'xv', 'dxv')
N_STATES = 5
THETA, OMEGA, P_L, XV, DXV = range(N_STATES)


def load_torque(t: Any, load: Any) -> Any:
    """Return the external load torque T_L(t) [N*m] (reference sec. 1)."""
    sin = np.sin if isinstance(t, np.ndarray) else math.sin
    return load.constant + load.sine_amplitude * sin(2.0 * math.pi * load.sine_frequency * t)


def valve_flow(xv: Any, p_load: Any, hyd: Any) -> Any:
    """
    Return the load flow Q_L [m^3/s] through the orifice (reference sec. 1).

    ``Q_L = Q_n xv sqrt((P_s - sign(xv) p_L) / dp_n)`` with ``xv`` limited to [-1, 1] and
    the square-root argument floored at 0.
    """
    xv = np.clip(xv, -1.0, 1.0)
    arg = np.maximum(hyd.supply_pressure - np.sign(xv) * p_load, 0.0)
    return hyd.rated_flow * xv * np.sqrt(arg / hyd.rated_pressure_drop)


def relief_flow(p_load: Any, hyd: Any) -> Any:
    """
    Return the flow [m^3/s] of the cross-port relief valves from the high to the low line.

    ``Q_r = sign(p_L) K_r max(|p_L| - p_cr, 0)``: closed below the cracking pressure, then the
    linearised pressure-override characteristic of a direct-acting relief valve; 0 when
    ``relief_ratio`` is 0 (no relief valves); ``p_cr = relief_ratio P_s``. See
    docs/plant.md.
    """
    if hyd.relief_pressure <= 0.0:
        return np.zeros_like(p_load) if isinstance(p_load, np.ndarray) else 0.0
    over = np.maximum(np.abs(p_load) - hyd.relief_pressure, 0.0)
    return np.sign(p_load) * hyd.relief_flow_gain * over


def plant_rhs(t: float, x: np.ndarray, u: Any, params: Any) -> np.ndarray:
    """
    Return dx/dt of the full nonlinear plant (reference sec. 1, seed eqs. 1-6, 8).

    Parameters
    ----------
    t : float
        Time [s] (for the load torque).
    x : array_like, shape (5,) or (5, N)
        State ``[theta, omega, p_L, xv, dxv]``.
    u : float or array_like, shape (N,)
        Valve command [V]; clipped to ``+-command_limit``.
    params : PlantParams
        The plant.

    Returns
    -------
    numpy.ndarray
        dx/dt, same shape as ``x``.

    """
    hyd = params.hydraulics
    x = np.asarray(x, dtype=float)
    theta_dot = x[OMEGA]
    omega, p_load, xv, dxv = x[OMEGA], x[P_L], x[XV], x[DXV]
    u = np.clip(u, -hyd.command_limit, hyd.command_limit)
    current_ratio = hyd.amplifier_gain * u / hyd.rated_current
    w = hyd.valve_natural_frequency
    ddxv = w * w * (current_ratio - xv) - 2.0 * hyd.valve_damping * w * dxv
    q_load = valve_flow(xv, p_load, hyd)
    # seed eq. 2: Q_L = D_m omega + C_tm p_L + V_t/(4 beta_e) dp_L/dt, the relief flow
    # leaving the high line like a leakage
    dp = 4.0 * hyd.bulk_modulus / hyd.oil_volume * (
        q_load - hyd.displacement * omega - hyd.leakage * p_load - relief_flow(p_load, hyd))
    # seed eq. 3 with the friction of eq. 8
    domega = (hyd.displacement * p_load - hyd.viscous_damping * omega
              - friction_torque(omega, params.friction) - load_torque(t, params.load)
              ) / hyd.inertia
    return np.stack([theta_dot, domega, dp, dxv, ddxv])


def plant_jacobian(t: float, x: np.ndarray, u: float, params: Any) -> np.ndarray:
    """
    Return the Jacobian d(dx/dt)/dx of :func:`plant_rhs` for one state (shape (5, 5)).

    For stiff reference solvers (``solve_ivp(..., jac=...)``); the derivative of the spool
    clip and of ``sign(xv)`` is taken as 0 where they jump.
    """
    hyd = params.hydraulics
    omega, p_load, xv = float(x[OMEGA]), float(x[P_L]), float(x[XV])
    c_p = 4.0 * hyd.bulk_modulus / hyd.oil_volume
    jac = np.zeros((N_STATES, N_STATES))
    jac[THETA, OMEGA] = 1.0
    jac[OMEGA, OMEGA] = -(hyd.viscous_damping
                          + friction_slope(omega, params.friction)) / hyd.inertia
    jac[OMEGA, P_L] = hyd.displacement / hyd.inertia
    xc = min(max(xv, -1.0), 1.0)
    sgn = math.copysign(1.0, xc) if xc != 0.0 else 0.0
    arg = hyd.supply_pressure - sgn * p_load
    g = hyd.rated_flow / math.sqrt(hyd.rated_pressure_drop)
    dq_dp = dq_dxv = 0.0
    if arg > 0.0:
        root = math.sqrt(arg)
        dq_dp = -sgn * g * xc / (2.0 * root)
        if abs(xv) < 1.0:
            dq_dxv = g * root
    jac[P_L, OMEGA] = -c_p * hyd.displacement
    dqr_dp = hyd.relief_flow_gain if 0.0 < hyd.relief_pressure < abs(p_load) else 0.0
    jac[P_L, P_L] = c_p * (dq_dp - hyd.leakage - dqr_dp)
    jac[P_L, XV] = c_p * dq_dxv
    jac[XV, DXV] = 1.0
    w = hyd.valve_natural_frequency
    jac[DXV, XV] = -w * w
    jac[DXV, DXV] = -2.0 * hyd.valve_damping * w
    return jac


# absolute tolerances of the stiff reference per state: theta, omega, p_L, xv, dxv
REFERENCE_ATOL = (1e-13, 1e-12, 1e-3, 1e-13, 1e-10)


def stiff_reference(params: Any, commands: Any, *, dt: float, x0: Any = None,
                    rtol: float = 1e-10, atol: Any = REFERENCE_ATOL,
                    max_step: float = 1e-4) -> Any:
    """
    Integrate :func:`plant_rhs` with a tight stiff solver, one held command per period.

    The independent check of the fast integrator (``core/plant.py``): ``solve_ivp``
    (Radau, analytic :func:`plant_jacobian`) restarted at every control instant, so that
    each command's zero-order hold starts a fresh step sequence.

    Parameters
    ----------
    params : PlantParams
        The plant.
    commands : array_like, shape (K,)
        Valve command [V] held over ``[k dt, (k + 1) dt)``.
    dt : float
        Control period [s].
    x0 : array_like, shape (5,), optional
        Initial state (default rest).
    rtol, atol, max_step
        Passed to ``solve_ivp``.

    Returns
    -------
    numpy.ndarray, shape (5, K + 1)
        The state at ``k dt``, ``k = 0..K``.

    """
    # here, not at the top: the plant node imports this module and needs no ODE solver
    from scipy.integrate import solve_ivp
    x = np.zeros(N_STATES) if x0 is None else np.array(x0, dtype=float)
    out = [x]
    for k, u in enumerate(np.asarray(commands, dtype=float)):
        sol = solve_ivp(plant_rhs, (k * dt, (k + 1) * dt), x, method='Radau',
                        args=(float(u), params), rtol=rtol, atol=list(atol),
                        max_step=max_step, jac=plant_jacobian)
        if sol.status != 0:
            raise FloatingPointError(f'stiff reference failed at step {k}: {sol.message}')
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out).T
