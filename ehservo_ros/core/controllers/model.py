"""
The plant knowledge the controllers use: linear model, flow inversion, friction conversion.

Everything here is computed from :class:`~ehservo_ros.core.plant_params.PlantParams` and the
sensor readings a rig has (angle, speed, hydraulic torque ``D_m p_L``); nothing reads the
plant's true state.

Flow form of the model (reference sec. 1). With ``c_p = 4 beta_e / V_t``, the pressure that
carries a shaft motion and the flow that the valve must meter are::

    p(t) = (J theta'' + B theta' + T_f(theta')) / D_m                 (torque balance)
    Q(t) = D_m theta' + C_tm p + p' / c_p                              (continuity)

and the valve meters ``Q = K_q u g(p, Q)`` with the flow gain at rest ``K_q`` (reference
sec. 2) and the orifice factor ``g = sqrt((P_s - sign(Q) p) / P_s)``. Dividing the linear
part of ``Q`` by ``K_q`` gives exactly ``(theta''' - f(theta', theta'')) / b`` of seed eq. 27,
so the seed's linear model and this flow form are one model.
"""

import math
from typing import Any, Optional, Tuple

import numpy as np

from ..friction import friction_torque
from ..linear import linearize

__all__ = ['ModelBasedController', 'ModelTerms', 'clip', 'sign']


def sign(x: Any) -> Any:
    """Return sgn(x) as float (0 at 0, NaN at NaN), for floats and arrays."""
    if isinstance(x, np.ndarray):
        return np.sign(x)
    # plain float arithmetic: a numpy call per scalar costs the 1 kHz loop several us
    x = float(x)
    return x if x == 0.0 or x != x else math.copysign(1.0, x)


def clip(x: Any, low: Any, high: Any) -> Any:
    """Return ``x`` clipped to ``[low, high]``, for floats and arrays (NaN stays NaN)."""
    if isinstance(x, np.ndarray):
        return np.clip(x, low, high)
    x = float(x)
    return x if x != x else min(max(x, low), high)


class ModelTerms:
    """
    Model quantities of one plant, as the controllers need them.

    Parameters
    ----------
    plant_params : PlantParams
        The plant the controller is designed for (its hydraulics and friction model).

    """

    def __init__(self, plant_params: Any):
        hyd = plant_params.hydraulics
        self.hyd = hyd
        self.friction = plant_params.friction
        self.lin = linearize(hyd)
        self.b = self.lin.b
        self.kq = self.lin.kq
        self.c_p = 4.0 * hyd.bulk_modulus / hyd.oil_volume
        self.dm = hyd.displacement
        self.inertia = hyd.inertia
        self.damping = hyd.viscous_damping
        self.leakage = hyd.leakage
        self.p_s = hyd.supply_pressure
        self.u_max = hyd.command_limit
        self.valve_lag = 2.0 * hyd.valve_damping / hyd.valve_natural_frequency

    def friction_torque(self, omega: Any) -> Any:
        """Friction model T_f [N*m] at ``omega`` [rad/s] (seed eq. 8)."""
        return friction_torque(omega, self.friction)

    def acceleration(self, meas: Any, *, friction_model: bool = True) -> Any:
        """
        Estimate the shaft acceleration x3 [rad/s^2] from the torque balance (seed eq. 3).

        ``x3 = (D_m p_L - B_m omega - T_f(omega)) / J_t`` with the measured hydraulic torque
        ``D_m p_L`` and speed: no differentiation, so no noise amplification and no lag.
        The unknown load torque T_L is what the estimate misses; ``friction_model=False``
        also leaves out the friction model.
        """
        torque = meas.torque - self.damping * meas.speed
        if friction_model:
            torque = torque - self.friction_torque(meas.speed)
        return torque / self.inertia

    def linear_flow(self, rd: Any, rdd: Any, rddd: Any) -> Tuple[Any, Any]:
        """
        Return ``(Q, p)``: flow [m^3/s] and pressure [Pa] of a frictionless motion.

        ``Q / K_q`` equals ``(r''' - f(r', r'')) / b`` of seed eq. 27 (see the module text).
        """
        p = (self.inertia * rdd + self.damping * rd) / self.dm
        pd = (self.inertia * rddd + self.damping * rdd) / self.dm
        return self.dm * rd + self.leakage * p + pd / self.c_p, p

    def friction_flow(self, speed: Any, speed_next: Any, dt: float, rate_term: bool = True
                      ) -> Any:
        """
        Convert the friction model into a flow demand (seed sec. 3.3, Fig. 5).

        The seed adds "a friction compensation signal to the control signal" without a
        conversion; the model gives it. Friction T_f is carried by the load pressure
        ``p_f = T_f / D_m`` (torque balance, seed eq. 3). Holding ``p_f`` costs the leakage
        flow ``C_tm p_f``, and changing it costs the compressibility flow
        ``(V_t / (4 beta_e)) dp_f/dt`` (continuity, seed eq. 2)::

            Q_f = C_tm T_f(w) / D_m + (V_t / (4 beta_e D_m)) dT_f/dt

        and the valve command is ``u_f = Q_f / K_q`` (divided by the orifice factor when that
        compensation is on). T_f(w) is so steep near w = 0 (k3 = -468 per deg/s) that
        ``dT_f/dt = T_f'(w) w'`` sampled at 1 kHz would be meaningless; the rate term is the
        change of T_f over the coming control period, ``(T_f(w_next) - T_f(w)) / dt``, which
        is the volume the valve must deliver in the period it holds the command.

        Parameters
        ----------
        speed, speed_next : float or numpy.ndarray
            Speed now and predicted one control period ahead [rad/s].
        dt : float
            Control period [s].
        rate_term : bool
            Include the compressibility flow.

        Returns
        -------
        tuple
            ``(Q_f, p_f)`` [m^3/s], [Pa].

        """
        tf = self.friction_torque(speed)
        p_f = tf / self.dm
        q_f = self.leakage * p_f
        if rate_term:
            q_f = q_f + (self.friction_torque(speed_next) - tf) / (self.dm * self.c_p * dt)
        return q_f, p_f

    def orifice_factor(self, p_load: Any, flow: Any, floor: float = 0.1) -> Any:
        """
        Return ``sqrt((P_s - sign(Q) p_L) / P_s)``, at least ``floor`` (reference sec. 1).

        The flow gain ``K_q`` of the linearisation holds at ``p_L = 0``; at a load pressure
        the orifice meters this fraction of it. Dividing a flow demand by it compensates.
        """
        arg = (self.p_s - sign(flow) * p_load) / self.p_s
        sqrt = np.sqrt if isinstance(arg, np.ndarray) else math.sqrt
        return sqrt(np.maximum(arg, floor * floor)) if isinstance(arg, np.ndarray) \
            else sqrt(max(arg, floor * floor))

    def saturate(self, u: Any) -> Any:
        """Clip a command to ``+-command_limit`` [V]."""
        if isinstance(u, np.ndarray):
            return np.clip(u, -self.u_max, self.u_max)
        return min(max(u, -self.u_max), self.u_max)


class ModelBasedController:
    """
    What every model-based controller of the core keeps: its parameters and the plant's terms.

    Parameters
    ----------
    params : object
        The controller's parameter dataclass.
    plant_params : PlantParams or None
        The plant the model-based terms are computed for; ``None`` for the reference plant.
    dt : float
        Control period [s].
    batch : int or None
        Number of plants (arrays of N), ``None`` for scalars.
    friction_ff : FrictionFfParams
        Conversion of the friction model for the friction feed-forward.

    """

    def __init__(self, params: Any, plant_params: Any, *, dt: float, batch: Optional[int],
                 friction_ff: Any):
        if plant_params is None:
            from ..plant_params import PlantParams
            plant_params = PlantParams()
        self.params = params
        self.model = ModelTerms(plant_params)
        self.dt = float(dt)
        self.batch = batch
        self.friction_ff = friction_ff
