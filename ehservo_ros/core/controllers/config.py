"""
Validated parameters of every controller (one ROS parameter group per controller kind).

``ControllerConfig.kind`` selects the controller; each kind reads its own group, and the
two SMC kinds have groups of the same shape with different defaults:

* ``smc_paper``: the seed's eq. 31 as printed (switching state = absolute angle x1, sgn,
  no clamp, the paper's linear model for feed-forward and feedback) plus the friction
  feed-forward of Fig. 5. Every composite+ option is off.
* ``smc_plus`` ("composite+"): a faster sliding surface (c1 = 40000, c2 = 400, k1 = 300),
  switching state = tracking error, boundary layer, reaching-term clamp, friction
  feed-forward, orifice load-pressure compensation and valve-lag lead. The ZOH
  half-period lead is available but off: measured in the sweep it adds nothing on top of
  the valve lead (20 Hz: -0.43 % / +0.30 deg with it, +0.02 % / +0.31 deg without).

The kind only selects the group: every flag of both groups is an ordinary parameter, so a
user can build e.g. ``smc_paper`` with a boundary layer by setting
``smc_paper.switching: saturation``. Nothing is implied behind the user's back.
"""

from dataclasses import dataclass
import math
from typing import Any

from ..paramspec import nested, param, ParameterError, update

__all__ = [
    'CONTROLLERS',
    'PidParams',
    'PidFfParams',
    'PidTunedParams',
    'SmcParams',
    'SmcPlusParams',
    'FrictionFfParams',
    'EstimatorParams',
    'ControllerConfig',
    'REALTIME_BANDWIDTH',
    'SMC_KINDS',
    'bandwidth_factor',
    'limit_bandwidth',
    'scale_bandwidth',
]

CONTROLLERS = ('pid', 'pid_ff', 'pid_tuned', 'smc_paper', 'smc_plus')
# the kinds whose gains are a bandwidth (see :func:`scale_bandwidth`)
SMC_KINDS = ('smc_paper', 'smc_plus')
# controller_node's default node.realtime_bandwidth [rad/s]: the fastest root of the SMC's
# sliding surface in real time (docs/realtime.md, "Slower feedback in real time")
REALTIME_BANDWIDTH = 100.0


@dataclass(frozen=True)
class PidParams:
    """PID on the angle error e = r - theta (seed sec. 5.2 gains, read as V per rad)."""

    kp: float = param(410.0, 'proportional gain P', 'V/rad', low=0.0, high=1e7)
    ki: float = param(30.0, 'integral gain I', 'V/(rad*s)', low=0.0, high=1e7)
    kd: float = param(18.5, 'derivative gain D', 'V*s/rad', low=0.0, high=1e7)
    derivative_source: str = param(
        'difference', "derivative of e: 'difference' (backward difference of e) or 'speed' "
        "(r' - measured speed)", choices=('difference', 'speed'))
    derivative_filter: float = param(
        0.0005, 'time constant of the first-order low-pass on the derivative (0: none)', 's',
        low=0.0, high=10.0)
    integral_limit: float = param(
        10.0, 'anti-windup: bound on the integral term ki*int(e)', 'V', low=0.0, high=1e3)
    friction_feedforward: bool = param(
        False, 'add the friction feed-forward (seed sec. 3.3) to the command')


@dataclass(frozen=True)
class PidFfParams(PidParams):
    """
    PID plus velocity/acceleration feed-forward from the reference.

    The feed-forward gains are scales of the model values of the plant's linearisation
    (seed eq. 27): ``u_ff = s_v wh^2/b r' + s_a 2 xi_h wh/b r'' + s_j r'''/b``: the flow
    that moves the motor at r', the leakage flow of the pressure that accelerates it, and
    the compressibility flow that builds that pressure. Scale 1 is the plant's own inverse
    (no fitting); the jerk term is on because without it the ff excites the lightly
    damped hydraulic mode (xi_h = 0.2 at 12 Hz). With the friction feed-forward on, the
    feedback only corrects what the model misses, so it is kept well inside the
    stability limit: kp = 5 V/rad (the undamped loop's Routh limit is
    2 xi_h wh^3 / b = 13 V/rad), kd = 0.2 V s/rad on the speed error, ki = 5 V/(rad s),
    picked from a small grid (kp 3..100, kd 0..0.2) on the 15 Hz sine.
    """

    kp: float = param(5.0, 'proportional gain P', 'V/rad', low=0.0, high=1e7)
    ki: float = param(5.0, 'integral gain I', 'V/(rad*s)', low=0.0, high=1e7)
    kd: float = param(0.2, 'derivative gain D', 'V*s/rad', low=0.0, high=1e7)
    derivative_source: str = param(
        'speed', "derivative of e: 'difference' (backward difference of e) or 'speed' "
        "(r' - measured speed)", choices=('difference', 'speed'))
    derivative_filter: float = param(
        0.0, 'time constant of the first-order low-pass on the derivative (0: none)', 's',
        low=0.0, high=10.0)
    velocity_ff_scale: float = param(1.0, 'scale on the model velocity gain wh^2/b', '-',
                                     low=0.0, high=10.0)
    acceleration_ff_scale: float = param(1.0, 'scale on the model acceleration gain '
                                         '2 xi_h wh/b', '-', low=0.0, high=10.0)
    friction_feedforward: bool = param(
        True, 'add the friction feed-forward (seed sec. 3.3) to the command')
    jerk_ff_scale: float = param(1.0, 'scale on the model jerk gain 1/b', '-',
                                 low=0.0, high=10.0)


@dataclass(frozen=True)
class PidTunedParams(PidParams):
    """
    A fair PID: feedback gains from the rule of ``ehservo tune-pid`` (``core/tuning.py``).

    Maximum double-ten bandwidth of the sampled, linearised loop (servo valve, ZOH, the
    derivative on the measured speed) with a gain margin >= 6 dB and a phase margin >= 45
    deg. Defaults: the rule run on the reference plant (``config/plant.yaml``); the seed
    plant's gains are in ``config/controller_seed.yaml``. The friction feed-forward is on,
    as in ``smc_paper``, so that the comparison is feedback against feedback.
    """

    kp: float = param(10.0, 'proportional gain P', 'V/rad', low=0.0, high=1e7)
    ki: float = param(30.0, 'integral gain I', 'V/(rad*s)', low=0.0, high=1e7)
    kd: float = param(0.1412537544622754, 'derivative gain D', 'V*s/rad', low=0.0, high=1e7)
    derivative_source: str = param(
        'speed', "derivative of e: 'difference' (backward difference of e) or 'speed' "
        "(r' - measured speed)", choices=('difference', 'speed'))
    derivative_filter: float = param(
        0.0, 'time constant of the first-order low-pass on the derivative (0: none)', 's',
        low=0.0, high=10.0)
    friction_feedforward: bool = param(
        True, 'add the friction feed-forward (seed sec. 3.3) to the command')


@dataclass(frozen=True)
class SmcParams:
    """Sliding-mode controller of seed eq. 21, 28, 31; defaults are the paper's."""

    c1: float = param(80.0, 'sliding surface gain c1 (seed eq. 28)', '1/s^2',
                      low=0.0, high=1e9, low_open=True)
    c2: float = param(60.0, 'sliding surface gain c2 (seed eq. 28)', '1/s',
                      low=0.0, high=1e9, low_open=True)
    k1: float = param(30.0, 'power reaching gain k1 (seed eq. 21)', '-',
                      low=0.0, high=1e9)
    k2: float = param(10.0, 'variable-speed reaching gain k2 (seed eq. 21)', 'rad/s^3',
                      low=0.0, high=1e9)
    alpha: float = param(1.1, 'reaching exponent alpha (seed eq. 21 asks > 1, eq. 26 needs '
                         '< 1)', '-', low=0.0, high=5.0, low_open=True)
    switching_state: str = param(
        'angle', "state x in the variable-speed term: 'angle' (x1, as printed in eq. 31) or "
        "'error' (e, the state of the error dynamics)", choices=('angle', 'error'))
    switching: str = param(
        'sign', "switching function: 'sign' (sgn(s)) or 'saturation' (sat(s/phi))",
        choices=('sign', 'saturation'))
    boundary_layer: float = param(1.0, 'boundary-layer width phi of sat(s/phi)', 'rad/s^2',
                                  low=0.0, high=1e9, low_open=True)
    reaching_clamp: float = param(
        0.0, 'clamp |s| in the power term k1 |s|^alpha at this value (0: no clamp)',
        'rad/s^2', low=0.0, high=1e12)
    friction_feedforward: bool = param(True, 'add the friction feed-forward (seed Fig. 5)')
    orifice_compensation: bool = param(
        False, 'divide flow demands by sqrt((P_s - sign(Q) p_L)/P_s) (composite+)')
    valve_compensation: bool = param(
        False, 'lead the feed-forward by the valve lag 2 z_sv / w_sv (composite+)')
    zoh_lead: bool = param(
        False, 'lead the feed-forward by half a control period for the ZOH (composite+)')


@dataclass(frozen=True)
class SmcPlusParams(SmcParams):
    """
    The composite+ option set: a faster sliding surface and every compensation on.

    Gains: ``s = 0`` is ``(p + 200)^2 e = 0`` (c1 = 200^2, c2 = 2 * 200) and k1 = 300, against
    the paper's c1 = 80, c2 = 60 (roots -1.4 and -58.6 1/s) and k1 = 30: with the paper's
    gains the feedback is too weak to correct a 20 % friction-model error at 2 Hz (-38 %
    amplitude error, measured), with these it stays within 1 % (see docs/control.md).
    """

    c1: float = param(40000.0, 'sliding surface gain c1 (seed eq. 28)', '1/s^2',
                      low=0.0, high=1e9, low_open=True)
    c2: float = param(400.0, 'sliding surface gain c2 (seed eq. 28)', '1/s',
                      low=0.0, high=1e9, low_open=True)
    k1: float = param(300.0, 'power reaching gain k1 (seed eq. 21)', '-',
                      low=0.0, high=1e9)
    switching_state: str = param(
        'error', "state x in the variable-speed term: 'angle' (x1, as printed in eq. 31) or "
        "'error' (e, the state of the error dynamics)", choices=('angle', 'error'))
    switching: str = param(
        'saturation', "switching function: 'sign' (sgn(s)) or 'saturation' (sat(s/phi))",
        choices=('sign', 'saturation'))
    reaching_clamp: float = param(
        100.0, 'clamp |s| in the power term k1 |s|^alpha at this value (0: no clamp)',
        'rad/s^2', low=0.0, high=1e12)
    orifice_compensation: bool = param(
        True, 'divide flow demands by sqrt((P_s - sign(Q) p_L)/P_s) (composite+)')
    valve_compensation: bool = param(
        True, 'lead the feed-forward by the valve lag 2 z_sv / w_sv (composite+)')
    zoh_lead: bool = param(
        False, 'lead the feed-forward by half a control period for the ZOH (measured: no '
        'gain on top of valve_compensation, so off)')


@dataclass(frozen=True)
class FrictionFfParams:
    """How the friction model becomes a valve command (seed sec. 3.3)."""

    speed_source: str = param(
        'reference', "speed the friction model is evaluated at: 'reference' (r') or "
        "'measured'", choices=('reference', 'measured'))
    rate_term: bool = param(
        True, 'include the flow that builds the friction pressure as T_f changes')


@dataclass(frozen=True)
class EstimatorParams:
    """Shaft-acceleration estimate x3 from the torque balance (seed eq. 3)."""

    friction_model: bool = param(
        True, 'subtract the friction model T_f(speed) in x3 = (D_m p_L - B w - T_f) / J')


@dataclass(frozen=True)
class ControllerConfig:
    """Everything ``controller_node`` and the offline runner need to build a controller."""

    kind: str = param('smc_plus', 'controller kind', choices=CONTROLLERS)
    pid: PidParams = nested(PidParams, 'paper PID baseline')
    pid_ff: PidFfParams = nested(PidFfParams, 'PID with velocity/acceleration feed-forward')
    pid_tuned: PidTunedParams = nested(PidTunedParams, 'PID tuned by ehservo tune-pid')
    smc_paper: SmcParams = nested(SmcParams, 'paper-faithful SMC (seed eq. 31)')
    smc_plus: SmcPlusParams = nested(SmcPlusParams, 'composite+ SMC')
    friction_ff: FrictionFfParams = nested(FrictionFfParams, 'friction feed-forward')
    estimator: EstimatorParams = nested(EstimatorParams, 'acceleration estimate')

    def group(self) -> Any:
        """Return the parameter group of the selected kind."""
        return getattr(self, self.kind)


def scale_bandwidth(config: ControllerConfig, factor: float) -> ControllerConfig:
    """
    Return ``config`` with the selected SMC's feedback slowed by ``factor`` (1: unchanged).

    The sliding surface ``s = e'' + c2 e' + c1 e`` (seed eq. 28) has its roots at ``factor``
    times their configured values when c1 is scaled by ``factor**2`` and c2 by ``factor``;
    the reaching gain k1 (seed eq. 21), the rate at which ``s`` is driven to 0, by
    ``factor``. Feed-forward, friction compensation, boundary layer and k2 are unchanged.
    A loop whose commands come late needs slower feedback (docs/realtime.md;
    :func:`limit_bandwidth`). The PID kinds have no such single bandwidth and are returned
    unchanged.

    Raises
    ------
    ParameterError
        ``factor`` is not in (0, 1].

    """
    factor = float(factor)
    if not 0.0 < factor <= 1.0:
        raise ParameterError(f'bandwidth factor {factor!r} is out of range: allowed (0, 1]')
    if factor == 1.0 or config.kind not in SMC_KINDS:
        return config
    group, kind = config.group(), config.kind
    return update(config, {f'{kind}.c1': group.c1 * factor ** 2,
                           f'{kind}.c2': group.c2 * factor, f'{kind}.k1': group.k1 * factor})


def bandwidth_factor(config: ControllerConfig, bandwidth: float) -> float:
    """
    Return the factor that puts the selected SMC's fastest surface root at ``bandwidth``.

    The roots of ``p**2 + c2 p + c1`` (seed eq. 28); 1 when they are no faster already, for
    the PID kinds, and for ``bandwidth`` 0 (no limit).
    """
    if config.kind not in SMC_KINDS or bandwidth <= 0.0:
        return 1.0
    g = config.group()
    disc = g.c2 * g.c2 - 4.0 * g.c1
    # real roots: the larger magnitude; a complex pair: |p| = sqrt(c1)
    fastest = (g.c2 + math.sqrt(disc)) / 2.0 if disc >= 0.0 else math.sqrt(g.c1)
    return min(1.0, float(bandwidth) / fastest)


def limit_bandwidth(config: ControllerConfig, bandwidth: float) -> ControllerConfig:
    """
    Return ``config`` with the SMC's feedback slowed to ``bandwidth`` [rad/s] at most.

    :func:`scale_bandwidth` by :func:`bandwidth_factor`: the composite+ surface
    ``(p + 200)**2`` becomes ``(p + 100)**2`` at 100 rad/s (c1 10000, c2 200, k1 150); the
    paper's (roots 1.4 and 58.6 1/s) is left as it is. Real time uses it
    (``controller_node``'s ``node.realtime_bandwidth``; 0: no limit).
    """
    return scale_bandwidth(config, bandwidth_factor(config, bandwidth))
