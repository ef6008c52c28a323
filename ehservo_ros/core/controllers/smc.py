"""
The seed's sliding-mode controller with the improved power reaching law, and composite+.

Law (seed eq. 28, 21, 31), with ``e = r - theta`` and the measured/estimated states
``x1 = theta``, ``x2 = theta'``, ``x3 = theta''``::

    s = c1 e + c2 e' + e''                                             (eq. 28)
    u = (c1 e' + c2 e'' + r''' - f(x2, x3)
         + k1 |s|^alpha sgn(s) + k2 |x|/(|x| + 1) sgn(s)) / b              (eq. 31)

with ``f(x2, x3) = -wh^2 x2 - 2 xi_h wh x3`` and ``b`` from the plant's linearisation (seed
eq. 27, :func:`~ehservo_ros.core.linear.linearize`). ``x3`` is not measured: it is estimated
from the torque balance (:meth:`ModelTerms.acceleration`).

The command is computed as the sum of a feed-forward from the reference and a feedback,
which with every composite+ option off is eq. 31 exactly (``f`` is linear)::

    u_ff = (r''' - f(r', r'')) / b                       = Q_lin(r', r'', r''') / K_q
    u_fb = (c1 e' + c2 e'' + f(r', r'') - f(x2, x3) + reach) / b

plus the friction feed-forward ``u_f = Q_f / K_q`` (seed Fig. 5,
:meth:`ModelTerms.friction_flow`). The composite+ options act on these pieces:

* ``orifice_compensation``: the feed-forward flow ``Q_lin + Q_f`` is divided by the orifice
  factor at the reference's load pressure, the feedback by the factor at the measured one.
* ``valve_compensation`` / ``zoh_lead``: the feed-forward is computed for ``t + tau`` with
  ``tau = 2 z_sv / w_sv`` (the spool's lag: at 20 Hz its phase is within 0.1 deg of this pure
  delay, its gain within 0.01 %) and/or ``dt / 2`` (the average delay of the zero-order hold).
  The reference is extrapolated by a Taylor series in its exact derivatives, the fourth
  derivative taken as the backward difference of r''' (the only differenced quantity).
* ``switching: saturation`` replaces sgn(s) by sat(s / phi); ``reaching_clamp`` bounds |s| in
  the power term (alpha > 1 makes it grow faster than linearly; eq. 26's finite-time bound
  needs alpha < 1, a known slip of the seed); ``switching_state: error`` uses e instead of
  the absolute angle x1 in the variable-speed term.
"""

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from .config import EstimatorParams, FrictionFfParams, SmcParams
from .model import clip, ModelBasedController, sign

__all__ = ['SmcTerms', 'SlidingModeController']


@dataclass(frozen=True)
class SmcTerms:
    """Every intermediate of one SMC update (for tests, logging and plots)."""

    e: Any
    ed: Any
    edd: Any
    x3: Any
    s: Any
    reach: Any
    u_ff: Any
    u_fb: Any
    u_unsat: Any
    u: Any


class SlidingModeController(ModelBasedController):
    """
    SMC of seed eq. 31 with options (see the module text).

    Parameters
    ----------
    params : SmcParams
        Gains and options (``SmcParams()`` is the paper, ``SmcPlusParams()`` composite+).
    plant_params : PlantParams
        The plant the model terms come from.
    dt : float
        Control period [s].
    batch : int, optional
        Number of plants controlled together (arrays of N), ``None`` for scalars.
    friction_ff : FrictionFfParams
        Conversion of the friction model into a command.
    estimator : EstimatorParams
        Acceleration estimate.

    """

    def __init__(self, params: SmcParams = SmcParams(), plant_params: Any = None, *,
                 dt: float, batch: Optional[int] = None,
                 friction_ff: FrictionFfParams = FrictionFfParams(),
                 estimator: EstimatorParams = EstimatorParams()):
        super().__init__(params, plant_params, dt=dt, batch=batch, friction_ff=friction_ff)
        self.estimator = estimator
        self.lead = ((self.dt / 2.0 if params.zoh_lead else 0.0)
                     + (self.model.valve_lag if params.valve_compensation else 0.0))
        self.reset()

    def reset(self) -> None:
        """Forget the previous reference jerk (used for the lead's fourth derivative)."""
        self._prev_rddd = None

    def _lead_reference(self, ref):
        """Return ``(rd, rdd, rddd)`` extrapolated to ``t + lead`` (Taylor series)."""
        rd, rdd, rddd = ref.rd, ref.rdd, ref.rddd
        r4 = 0.0 if self._prev_rddd is None else (rddd - self._prev_rddd) / self.dt
        self._prev_rddd = rddd
        tau = self.lead
        if tau == 0.0:
            return rd, rdd, rddd
        return (rd + tau * rdd + tau ** 2 / 2.0 * rddd + tau ** 3 / 6.0 * r4,
                rdd + tau * rddd + tau ** 2 / 2.0 * r4,
                rddd + tau * r4)

    def terms(self, t: Any, meas: Any, ref: Any) -> 'SmcTerms':
        """Compute one update and return every intermediate as :class:`SmcTerms`."""
        p, m, lin = self.params, self.model, self.model.lin
        x1, x2 = meas.angle, meas.speed
        x3 = m.acceleration(meas, friction_model=self.estimator.friction_model)
        e, ed, edd = ref.r - x1, ref.rd - x2, ref.rdd - x3
        s = p.c1 * e + p.c2 * ed + edd  # seed eq. 28
        if p.switching == 'sign':
            sw = sign(s)
        else:
            sw = clip(s / p.boundary_layer, -1.0, 1.0)
        s_abs = abs(s)
        if p.reaching_clamp > 0.0:
            s_abs = np.minimum(s_abs, p.reaching_clamp) if isinstance(s_abs, np.ndarray) \
                else clip(s_abs, 0.0, p.reaching_clamp)
        x = abs(x1 if p.switching_state == 'angle' else e)
        # seed eq. 21 (the reaching law's s' = -reach), used in eq. 31
        reach = p.k1 * s_abs ** p.alpha * sw + p.k2 * x / (x + 1.0) * sw
        # seed eq. 31 minus its reference part (r''' - f(r', r'')), which is u_ff below
        fb = p.c1 * ed + p.c2 * edd + lin.f(ref.rd, ref.rdd) - lin.f(x2, x3) + reach
        if p.orifice_compensation:
            u_fb = fb / (m.b * m.orifice_factor(meas.torque / m.dm, fb))
        else:
            u_fb = fb / m.b
        rd, rdd, rddd = self._lead_reference(ref)
        q, pl = m.linear_flow(rd, rdd, rddd)  # = (r''' - f(r', r'')) K_q / b, seed eq. 27
        if p.friction_feedforward:
            if self.friction_ff.speed_source == 'reference':
                v0 = rd
                v1 = rd + self.dt * rdd + self.dt ** 2 / 2.0 * rddd
            else:
                v0 = x2
                v1 = x2 + self.dt * x3
            qf, pf = m.friction_flow(v0, v1, self.dt, self.friction_ff.rate_term)
            q, pl = q + qf, pl + pf
        if p.orifice_compensation:
            u_ff = q / (m.kq * m.orifice_factor(pl, q))
        else:
            u_ff = q / m.kq
        u_unsat = u_ff + u_fb
        return SmcTerms(e=e, ed=ed, edd=edd, x3=x3, s=s, reach=reach, u_ff=u_ff, u_fb=u_fb,
                        u_unsat=u_unsat, u=m.saturate(u_unsat))

    def update(self, t: Any, meas: Any, ref: Any) -> Any:
        """Return the valve command [V], saturated at the command limit."""
        return self.terms(t, meas, ref).u
