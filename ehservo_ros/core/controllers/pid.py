"""
PID baselines: the seed's PID (sec. 5.2) and PID with velocity/acceleration feed-forward.

Discrete law at period ``dt`` on the angle error ``e = r - theta``::

    I_k = I_{k-1} + ki e_k dt              (held while saturated in the direction of e,
                                            and bounded by +-integral_limit: anti-windup)
    D_k = lowpass(de_k), de = (e_k - e_{k-1}) / dt  or  r' - speed
    u_k = kp e_k + I_k + kd D_k (+ feed-forward)

The seed gives P = 410, I = 30, D = 18.5 without units; on this plant a valve command in V per
rad of error is the natural reading (reference sec. 5), so kp is V/rad, ki V/(rad s), kd
V s/rad. The low-pass is first order (backward Euler), ``y += dt / (tau + dt) (x - y)``.

``pid_ff`` adds ``s_v wh^2/b r' + s_a 2 xi_h wh/b r'' + s_j r'''/b`` (seed eq. 27 inverted):
the model's own velocity and acceleration gains, no fitting.
"""

from typing import Any, Optional

import numpy as np

from .config import FrictionFfParams, PidFfParams, PidParams
from .model import ModelBasedController

__all__ = ['PidController']


class PidController(ModelBasedController):
    """
    PID (optionally with feed-forward) with anti-windup and a filtered derivative.

    Parameters
    ----------
    params : PidParams or PidFfParams
        Gains; a :class:`PidFfParams` turns the feed-forward on.
    plant_params : PlantParams
        The plant (command limit, linearisation for the feed-forward gains).
    dt : float
        Control period [s].
    batch : int, optional
        Number of plants (arrays of N), ``None`` for scalars.
    friction_ff : FrictionFfParams
        Conversion of the friction model, used when ``params.friction_feedforward``.

    """

    def __init__(self, params: PidParams = PidParams(), plant_params: Any = None, *,
                 dt: float, batch: Optional[int] = None,
                 friction_ff: FrictionFfParams = FrictionFfParams()):
        super().__init__(params, plant_params, dt=dt, batch=batch, friction_ff=friction_ff)
        lin = self.model.lin
        if isinstance(params, PidFfParams):
            self.kv = params.velocity_ff_scale * lin.wh2 / lin.b
            self.ka = params.acceleration_ff_scale * lin.two_xi_wh / lin.b
            self.kj = params.jerk_ff_scale / lin.b
        else:
            self.kv = self.ka = self.kj = 0.0
        self.reset()

    def reset(self) -> None:
        """Zero the integrator, the derivative filter and the previous error."""
        zero = 0.0 if self.batch is None else np.zeros(self.batch)
        self.integral = zero
        self.derivative = zero
        self._prev_e = None

    def feedforward(self, meas: Any, ref: Any) -> Any:
        """Return the feed-forward command [V] (velocity/acceleration/jerk and friction)."""
        u = self.kv * ref.rd + self.ka * ref.rdd + self.kj * ref.rddd
        if self.params.friction_feedforward:
            m, dt = self.model, self.dt
            if self.friction_ff.speed_source == 'reference':
                v0, v1 = ref.rd, ref.rd + dt * ref.rdd + dt * dt / 2.0 * ref.rddd
            else:
                v0 = meas.speed
                v1 = v0 + dt * m.acceleration(meas)
            qf, _ = m.friction_flow(v0, v1, dt, self.friction_ff.rate_term)
            u = u + qf / m.kq
        return u

    def update(self, t: Any, meas: Any, ref: Any) -> Any:
        """Return the valve command [V], saturated at the command limit."""
        p, dt = self.params, self.dt
        e = ref.r - meas.angle
        if p.derivative_source == 'speed':
            de = ref.rd - meas.speed
        else:
            de = 0.0 * e if self._prev_e is None else (e - self._prev_e) / dt
        self._prev_e = e
        a = dt / (p.derivative_filter + dt)
        self.derivative = self.derivative + a * (de - self.derivative)
        rest = p.kp * e + p.kd * self.derivative + self.feedforward(meas, ref)
        candidate = np.clip(self.integral + p.ki * e * dt, -p.integral_limit, p.integral_limit)
        u_max = self.model.u_max
        trial = rest + candidate
        # conditional integration: no integrating further into saturation
        hold = (np.abs(trial) > u_max) & (np.sign(trial) == np.sign(e))
        self.integral = np.where(hold, self.integral, candidate)
        if self.batch is None:
            self.integral = float(self.integral)
        return self.model.saturate(rest + self.integral)
