"""
Fixed-step simulation of the plant between control instants.

:class:`PlantSimulator` advances one plant step (``integrator.step``, the control period)
with the valve command held constant (zero-order hold), and applies the sensor model of
:mod:`~ehservo_ros.core.sensors` to what it reports. It steps one plant (state shape
``(5,)``, pure-Python floats inside) or a batch of N plants (state shape ``(5, N)``, numpy).

The default ``hybrid`` scheme splits the model of :func:`~ehservo_ros.core.plant_model.
plant_rhs` by what makes it hard:

* the servo valve is linear with a held input, so its state is propagated exactly (the
  closed-form matrix exponential of the second-order system, ZOH discretisation);
* shaft angle, speed and load pressure use classic RK4 with ``integrator.substeps`` steps
  per plant step while the shaft is away from zero speed;
* inside the friction zone (speed within a few widths of the coarsest tanh of seed eq. 8)
  the step shrinks so that the speed changes by at most ``friction_resolution`` of itself
  per step (RK4 still), which resolves the friction flip in time when the speed crosses
  zero;
* inside the stiff band (the k3 tanh unsaturated, slope up to 6.5e5 N*m*s/rad) the
  L-stable, stiffly accurate two-stage SDIRK of Alexander (order 2) with a 2x2 Newton on
  speed and pressure takes over, so that creep at 0.001 deg/s settles at the right speed;
* near the supply pressure and the cross-port relief's cracking pressure (the flow's
  kinks in ``p_L``) the steps approach the kink gradually, and in every zone they are cut
  where the spool crosses 0 or its stops (the orifice's gain jumps there near supply).

``integrator.method = 'rk4'`` keeps the classic fixed-step RK4 on the full model (the
baseline of ``benchmarks/plant_speed.py``).
"""

from dataclasses import dataclass
import math
from typing import Any, List, Optional, Tuple

import numpy as np

from .friction import RAD_TO_DEG
from .paramspec import ParameterError
from .plant_model import DXV, N_STATES, OMEGA, P_L, plant_rhs, THETA, XV
from .sensors import SensorModel

__all__ = ['Measurement', 'PlantSimulator', 'valve_transition']

# SDIRK2 of Alexander (1977): L-stable, stiffly accurate
_GAMMA = 1.0 - math.sqrt(0.5)
# stiff band: |k3 q| below this (tanh(8) = 1 - 2e-7); friction zone: |k q| below this for
# the coarsest rate
_BAND_WIDTHS = 8.0
_ZONE_WIDTHS = 5.0
# relative speed change per implicit step inside the stiff band, in band widths 1/|k3|
_BAND_RESOLUTION = 0.5
# largest load-pressure change per implicit step, as a fraction of the supply pressure
_DP_MAX = 2e-4
# ... or this fraction of the load pressure itself, whichever is larger
_DP_REL = 0.02
# pressure zone: |p_L| within this fraction of P_s of the supply pressure, where the orifice
# flow's sqrt(P_s - sign(xv) p_L) has an unbounded slope and then cuts off
_P_ZONE = 0.05
_P_FLOOR = 1e-6
# while a cross-port relief is open its flow gain K_r makes the pressure stiff
# (eigenvalue -4 beta_e K_r / V_t): RK4 steps stay below this fraction of its time constant
_RELIEF_STEP = 0.2


@dataclass(frozen=True)
class Measurement:
    """
    What the rig's sensors report (reference sec. 4), SI units.

    Attributes
    ----------
    angle : float or numpy.ndarray
        Shaft angle [rad], quantised.
    speed : float or numpy.ndarray
        Shaft speed [rad/s].
    torque : float or numpy.ndarray
        Hydraulic torque ``D_m p_L`` [N*m].

    """

    angle: Any
    speed: Any
    torque: Any


def valve_transition(tau: Any, w: float, z: float) -> Tuple[Any, Any, Any, Any]:
    """
    Return the transition matrix entries of the servo valve over ``tau`` seconds.

    The valve ``ddxv = w^2 (r - xv) - 2 z w dxv`` with a held target ``r`` gives
    ``[xv - r, dxv](t + tau) = Phi(tau) [xv - r, dxv](t)``, ``Phi = expm(A tau)``; with
    ``s = z w`` and ``(A + s I)^2 = (s^2 - w^2) I`` the exponential is
    ``exp(-s tau) (C I + S (A + s I))`` where C and S solve ``y'' = (s^2 - w^2) y``.

    Returns
    -------
    tuple of float
        ``(p11, p12, p21, p22)``.

    """
    s = z * w
    d = s * s - w * w
    dt2 = d * tau * tau
    if abs(dt2) < 1e-4:
        c = 1.0 + dt2 / 2.0 + dt2 * dt2 / 24.0
        sn = tau * (1.0 + dt2 / 6.0 + dt2 * dt2 / 120.0)
    elif d < 0.0:
        wd = math.sqrt(-d)
        c = math.cos(wd * tau)
        sn = math.sin(wd * tau) / wd
    else:
        wd = math.sqrt(d)
        c = math.cosh(wd * tau)
        sn = math.sinh(wd * tau) / wd
    e = math.exp(-s * tau)
    return (e * (c + sn * s), e * sn, -e * sn * w * w, e * (c - sn * s))


class _Core:
    """Constants of one plant and its scalar (pure float) hybrid integrator."""

    def __init__(self, params):
        hyd, fr, ld, it = params.hydraulics, params.friction, params.load, params.integrator
        self.ps = hyd.supply_pressure
        self.g = hyd.rated_flow / math.sqrt(hyd.rated_pressure_drop)
        self.cp = 4.0 * hyd.bulk_modulus / hyd.oil_volume
        self.dm = hyd.displacement
        self.ctm = hyd.leakage
        self.bm = hyd.viscous_damping
        self.inv_j = 1.0 / hyd.inertia
        self.umax = hyd.command_limit
        self.ipv = hyd.amplifier_gain / hyd.rated_current
        self.w = hyd.valve_natural_frequency
        self.z = hyd.valve_damping
        # friction in deg/s folded into rad/s (seed eq. 8)
        r = RAD_TO_DEG
        self.k1, self.k4 = fr.k1, fr.k4
        self.k2, self.k3, self.k5 = fr.k2 * r, fr.k3 * r, fr.k5 * r
        self.k6 = fr.k6 * r
        rates = [abs(k) for k in (self.k2, self.k3, self.k5) if k != 0.0]
        if rates:
            self.s_min = 1.0 / max(rates)
            self.band = _BAND_WIDTHS / abs(self.k3) if self.k3 != 0.0 else 0.0
            self.zone = _ZONE_WIDTHS / min(rates)
        else:
            self.s_min, self.band, self.zone = 1.0, 0.0, 0.0
        # a grid step may end this far inside the zone (tanh(0.8 * 5) = 1 - 7e-4)
        self.zone_in = 0.8 * self.zone
        self.lc, self.la = ld.constant, ld.sine_amplitude
        self.lw = 2.0 * math.pi * ld.sine_frequency
        self.dt = it.step
        self.n = it.substeps
        self.h = it.step / it.substeps
        self.res = it.friction_resolution
        self.dp_max = _DP_MAX * hyd.supply_pressure
        self.dp_rel = _DP_REL
        self.p_zone = _P_ZONE * hyd.supply_pressure
        self.p_zone_in = 0.8 * self.p_zone
        self.p_floor = _P_FLOOR * hyd.supply_pressure
        # cross-port relief (plant_model.relief_flow); inf: none. The fixed grid stays a
        # zone's width below the cracking pressure (its kink), the zone rules do the rest
        self.pr = hyd.relief_pressure if hyd.relief_pressure > 0.0 else math.inf
        self.kr = hyd.relief_flow_gain if hyd.relief_pressure > 0.0 else 0.0
        self.p_fast = self.pr - self.p_zone
        self.p_fast_in = self.pr - self.p_zone_in
        self.h_relief = _RELIEF_STEP / (self.cp * self.kr) if self.kr > 0.0 else math.inf
        self.phi_half = valve_transition(self.h / 2.0, self.w, self.z)
        self.phi_gamma = valve_transition(_GAMMA * self.h, self.w, self.z)
        self.phi_full = valve_transition(self.h, self.w, self.z)

    def load(self, t, extra):
        """Return T_L(t) [N*m] (reference sec. 1) plus the externally set torque."""
        if self.la != 0.0:
            return self.lc + extra + self.la * math.sin(self.lw * t)
        return self.lc + extra

    def relief(self, p):
        """Return the cross-port relief flow [m^3/s] (plant_model.relief_flow)."""
        if p > self.pr:
            return self.kr * (p - self.pr)
        if p < -self.pr:
            return self.kr * (p + self.pr)
        return 0.0

    def flow(self, xv, p):
        """Return the orifice flow Q_L [m^3/s] (reference sec. 1)."""
        if xv > 0.0:
            xc = xv if xv < 1.0 else 1.0
            arg = self.ps - p
        elif xv < 0.0:
            xc = xv if xv > -1.0 else -1.0
            arg = self.ps + p
        else:
            return 0.0
        return self.g * xc * math.sqrt(arg) if arg > 0.0 else 0.0

    def f(self, w, p, xv, tl):
        """Return (domega, dp_L) of the mechanical and pressure equations."""
        # seed eq. 8 (speed argument folded to rad/s)
        tf = (self.k1 * (math.tanh(self.k2 * w) - math.tanh(self.k3 * w))
              + self.k4 * math.tanh(self.k5 * w) + self.k6 * w)
        # seed eq. 3 and eq. 2
        dw = (self.dm * p - self.bm * w - tf - tl) * self.inv_j
        dp = self.cp * (self.flow(xv, p) - self.dm * w - self.ctm * p)
        if not -self.pr <= p <= self.pr:
            dp -= self.cp * self.relief(p)
        return dw, dp

    def rk4(self, th, w, p, t, h, xv0, xvm, xv1, extra):
        """
        Take one classic RK4 step of size ``h`` on (theta, omega, p_L).

        :meth:`f` inlined with local constants: this is the scalar hot path.
        """
        k1, k2, k3, k4, k5, k6 = self.k1, self.k2, self.k3, self.k4, self.k5, self.k6
        dm, bm, inv_j, cp, ctm = self.dm, self.bm, self.inv_j, self.cp, self.ctm
        tanh, sqrt = math.tanh, math.sqrt
        if self.la != 0.0:
            tl0 = self.lc + extra + self.la * math.sin(self.lw * t)
            tlm = self.lc + extra + self.la * math.sin(self.lw * (t + 0.5 * h))
            tl1 = self.lc + extra + self.la * math.sin(self.lw * (t + h))
        else:
            tl0 = tlm = tl1 = self.lc + extra
        # the orifice term g xc sqrt(P_s - sign(xv) p) (reference sec. 1), per stage
        ps, g = self.ps, self.g
        gx0 = g * (xv0 if -1.0 <= xv0 <= 1.0 else (1.0 if xv0 > 0.0 else -1.0))
        gxm = g * (xvm if -1.0 <= xvm <= 1.0 else (1.0 if xvm > 0.0 else -1.0))
        gx1 = g * (xv1 if -1.0 <= xv1 <= 1.0 else (1.0 if xv1 > 0.0 else -1.0))
        s0 = 1.0 if xv0 > 0.0 else (-1.0 if xv0 < 0.0 else 0.0)
        sm = 1.0 if xvm > 0.0 else (-1.0 if xvm < 0.0 else 0.0)
        s1 = 1.0 if xv1 > 0.0 else (-1.0 if xv1 < 0.0 else 0.0)
        # cross-port relief (plant_model.relief_flow): only where |p| > p_cr (pr = inf: none)
        pr, ckr = self.pr, self.cp * self.kr
        # seed eq. 8, eq. 3 and eq. 2 at the four RK4 stages
        tf = k1 * (tanh(k2 * w) - tanh(k3 * w)) + k4 * tanh(k5 * w) + k6 * w
        a1 = (dm * p - bm * w - tf - tl0) * inv_j
        arg = ps - s0 * p
        b1 = cp * ((gx0 * sqrt(arg) if arg > 0.0 and s0 != 0.0 else 0.0)
                   - dm * w - ctm * p)
        if not -pr <= p <= pr:
            b1 -= ckr * (p - pr if p > 0.0 else p + pr)
        w2 = w + 0.5 * h * a1
        p2 = p + 0.5 * h * b1
        tf = k1 * (tanh(k2 * w2) - tanh(k3 * w2)) + k4 * tanh(k5 * w2) + k6 * w2
        a2 = (dm * p2 - bm * w2 - tf - tlm) * inv_j
        arg = ps - sm * p2
        b2 = cp * ((gxm * sqrt(arg) if arg > 0.0 and sm != 0.0 else 0.0)
                   - dm * w2 - ctm * p2)
        if not -pr <= p2 <= pr:
            b2 -= ckr * (p2 - pr if p2 > 0.0 else p2 + pr)
        w3 = w + 0.5 * h * a2
        p3 = p + 0.5 * h * b2
        tf = k1 * (tanh(k2 * w3) - tanh(k3 * w3)) + k4 * tanh(k5 * w3) + k6 * w3
        a3 = (dm * p3 - bm * w3 - tf - tlm) * inv_j
        arg = ps - sm * p3
        b3 = cp * ((gxm * sqrt(arg) if arg > 0.0 and sm != 0.0 else 0.0)
                   - dm * w3 - ctm * p3)
        if not -pr <= p3 <= pr:
            b3 -= ckr * (p3 - pr if p3 > 0.0 else p3 + pr)
        w4 = w + h * a3
        p4 = p + h * b3
        tf = k1 * (tanh(k2 * w4) - tanh(k3 * w4)) + k4 * tanh(k5 * w4) + k6 * w4
        a4 = (dm * p4 - bm * w4 - tf - tl1) * inv_j
        arg = ps - s1 * p4
        b4 = cp * ((gx1 * sqrt(arg) if arg > 0.0 and s1 != 0.0 else 0.0)
                   - dm * w4 - ctm * p4)
        if not -pr <= p4 <= pr:
            b4 -= ckr * (p4 - pr if p4 > 0.0 else p4 + pr)
        h6 = h / 6.0
        return (th + h6 * (w + 2.0 * w2 + 2.0 * w3 + w4),
                w + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
                p + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4))

    def newton(self, bw, bp, hg, xv, tl, w, p):
        """
        Solve one SDIRK stage ``Y = B + hg f(Y)`` for (omega, p_L) by Newton's method.

        Returns ``(omega, p_L)`` or ``None`` when Newton does not converge.
        """
        k1, k2, k3, k4, k5, k6 = self.k1, self.k2, self.k3, self.k4, self.k5, self.k6
        dm, cp, ctm, bm, inv_j = self.dm, self.cp, self.ctm, self.bm, self.inv_j
        if xv > 0.0:
            xc, sgn = min(xv, 1.0), 1.0
        elif xv < 0.0:
            xc, sgn = max(xv, -1.0), -1.0
        else:
            xc, sgn = 0.0, 0.0
        gx = self.g * xc
        pr, kr = self.pr, self.kr
        for _ in range(40):
            t2 = math.tanh(k2 * w)
            t3 = math.tanh(k3 * w)
            t5 = math.tanh(k5 * w)
            # seed eq. 8 and its slope
            tf = k1 * (t2 - t3) + k4 * t5 + k6 * w
            dtf = k1 * (k2 * (1.0 - t2 * t2) - k3 * (1.0 - t3 * t3)) \
                + k4 * k5 * (1.0 - t5 * t5) + k6
            arg = self.ps - sgn * p
            if gx != 0.0 and arg > 0.0:
                q = gx * math.sqrt(arg)
                dq = -sgn * q / (2.0 * arg)
            else:
                q = dq = 0.0
            # the relief leaves the high line (plant_model.relief_flow)
            if not -pr <= p <= pr:
                q -= kr * (p - pr if p > 0.0 else p + pr)
                dq -= kr
            f1 = w - bw - hg * (dm * p - bm * w - tf - tl) * inv_j
            f2 = p - bp - hg * cp * (q - dm * w - ctm * p)
            j11 = 1.0 + hg * (bm + dtf) * inv_j
            j12 = -hg * dm * inv_j
            j21 = hg * cp * dm
            j22 = 1.0 - hg * cp * (dq - ctm)
            det = j11 * j22 - j12 * j21
            dw = (f1 * j22 - j12 * f2) / det
            dp = (j11 * f2 - j21 * f1) / det
            lim = 4.0 * (self.s_min + abs(w))
            if dw > lim:
                dw = lim
            elif dw < -lim:
                dw = -lim
            w -= dw
            p -= dp
            # Newton converges quadratically: the next correction would be ~1e-20 relative
            if abs(dw) <= 1e-10 * (abs(w) + self.s_min) and abs(dp) <= 1e-10 * (abs(p) + 1.0):
                return w, p
        return None

    def sdirk(self, th, w, p, t, h, xvg, xv1, extra):
        """Take one L-stable SDIRK2 step of size ``h`` on (theta, omega, p_L), or None."""
        hg = h * _GAMMA
        s1 = self.newton(w, p, hg, xvg, self.load(t + hg, extra), w, p)
        if s1 is None:
            return None
        w1, p1 = s1
        kw, kp = (w1 - w) / hg, (p1 - p) / hg
        hb = h * (1.0 - _GAMMA)
        s2 = self.newton(w + hb * kw, p + hb * kp, hg, xv1, self.load(t + h, extra), w1, p1)
        if s2 is None:
            return None
        w2, p2 = s2
        return th + hb * w1 + hg * w2, w2, p2

    def valve_zero(self, r, e, de, hi):
        """
        Return the time in (0, hi] where the spool passes xv = 0 (``xv`` changes sign).

        The orifice flow has a kink there (``sign(xv)``), which costs RK4 its order; the
        crossing is found on the exact valve solution (Illinois regula falsi). The returned
        time is on the far side of the root, or None when the root is at the very start.
        """
        lo, flo = 0.0, r + e
        ft = valve_transition(hi, self.w, self.z)
        fhi = r + ft[0] * e + ft[1] * de
        side = 0
        for _ in range(100):
            if hi - lo <= 1e-13 * hi:
                break
            # equal ends (a spool resting exactly on the level, e.g. at null with a null
            # command) would divide by zero: bisect then
            den = fhi - flo
            mid = (lo * fhi - hi * flo) / den if den != 0.0 else 0.5 * (lo + hi)
            if not lo < mid < hi:
                mid = 0.5 * (lo + hi)
            ft = valve_transition(mid, self.w, self.z)
            fm = r + ft[0] * e + ft[1] * de
            if fm == 0.0:
                hi = mid
                break
            if fm * flo > 0.0:
                lo, flo = mid, fm
                if side == -1:
                    fhi *= 0.5
                side = -1
            else:
                hi, fhi = mid, fm
                if side == 1:
                    flo *= 0.5
                side = 1
        return hi if hi > 1e-9 * self.h else None

    def valve_kink(self, r, e, de, h, xm, x1):
        """
        Return the first time in (0, h] where the spool crosses 0, +1 or -1, or None.

        The orifice flow has a kink at each: ``sign(xv)`` at 0, the spool stop at +-1.
        """
        x0 = r + e
        first = None
        for level in (0.0, 1.0, -1.0):
            a0 = x0 - level
            if a0 * (xm - level) < 0.0:
                hz = self.valve_zero(r - level, e, de, 0.5 * h)
            elif a0 * (x1 - level) < 0.0:
                hz = self.valve_zero(r - level, e, de, h)
            else:
                continue
            if hz is not None and (first is None or hz < first):
                first = hz
        return first

    def cut_at_kink(self, r, e, de, h):
        """
        Return ``h``, shortened to the spool's first crossing of 0 or +-1 inside it.

        The caller skips spools that cannot reach a kink (see :meth:`advance`).
        """
        x0 = r + e
        a11, a12, a21, a22 = valve_transition(0.5 * h, self.w, self.z)
        em, dem = a11 * e + a12 * de, a21 * e + a22 * de
        xm, x1 = r + em, r + a11 * em + a12 * dem
        if x0 * x1 < 0.0 or x0 * xm < 0.0 or not (
                -1.0 < x0 < 1.0 and -1.0 < xm < 1.0 and -1.0 < x1 < 1.0):
            hz = self.valve_kink(r, e, de, h, xm, x1)
            if hz is not None and hz < h:
                return hz
        return h

    def advance(self, x, u, t0, extra=0.0):
        """Advance state list ``x`` over one plant step with command ``u`` held."""
        if not all(map(math.isfinite, x)):
            # a non-finite state cannot be integrated (the step control below would never
            # end): hand it back unchanged for the caller's trip (core/safety.py)
            return list(x)
        th, w, p, xv, dxv = x
        u = -self.umax if u < -self.umax else (self.umax if u > self.umax else u)
        r = self.ipv * u
        e, de = xv - r, dxv
        dt, hs, n = self.dt, self.h, self.n
        wv, zv = self.w, self.z
        tau = 0.0
        k = 0
        while True:
            rem = dt - tau
            if k >= n and rem <= 1e-12 * dt:
                break
            aw = abs(w)
            cut = self.ps - abs(p)
            if aw >= self.zone and abs(cut) >= self.p_zone and abs(p) <= self.p_fast:
                # away from zero speed, from supply pressure and from the relief's cracking
                # pressure: the fixed grid, identical to the batch fast path
                h = rem if rem <= hs * (1.0 + 1e-9) else hs
                if abs(h - hs) <= 1e-12 * hs:
                    a11, a12, a21, a22 = self.phi_half
                else:
                    a11, a12, a21, a22 = valve_transition(0.5 * h, wv, zv)
                em, dem = a11 * e + a12 * de, a21 * e + a22 * de
                e1, de1 = a11 * em + a12 * dem, a21 * em + a22 * dem
                x0, xm, x1 = r + e, r + em, r + e1
                if x0 * x1 <= 0.0 or x0 * xm <= 0.0 or not (
                        -1.0 < x0 < 1.0 and -1.0 < xm < 1.0 and -1.0 < x1 < 1.0):
                    hz = self.valve_kink(r, e, de, h, xm, x1)
                else:
                    hz = None
                if hz is not None:
                    if hz < h:
                        # split the step where the spool crosses 0 or its stop at +-1
                        h = hz
                        a11, a12, a21, a22 = valve_transition(0.5 * h, wv, zv)
                        em, dem = a11 * e + a12 * de, a21 * e + a22 * de
                        e1, de1 = a11 * em + a12 * dem, a21 * em + a22 * dem
                        k = n
                nth, nw, np_ = self.rk4(th, w, p, t0 + tau, h, r + e, r + em, r + e1, extra)
                ncut = self.ps - abs(np_)
                if nw * w > 0.0 and abs(nw) >= self.zone_in and ncut * cut > 0.0 \
                        and abs(ncut) >= self.p_zone_in and abs(np_) <= self.p_fast_in:
                    th, w, p, e, de = nth, nw, np_, e1, de1
                    tau += h
                    k += 1
                    continue
                # would run deep into the friction or pressure zone or through zero: redo
                # with the zone rules from the start of this step
            h = min(hs, rem)
            dw, dpl = self.f(w, p, r + e, self.load(t0 + tau, extra))
            implicit = aw < self.band
            if implicit:
                scale = _BAND_RESOLUTION * self.s_min + self.res * aw
                # the order-2 scheme also carries the pressure: keep its change per step
                # small while the shaft sticks and the pressure builds
                dp_lim = max(self.dp_max, self.dp_rel * abs(p))
                if abs(dpl) * h > dp_lim:
                    h = dp_lim / abs(dpl)
            else:
                # floor: without a k3 band the relative rule alone would shrink the steps
                # without bound as the speed passes zero
                scale = self.res * max(aw, self.s_min)
            if abs(dw) * h > scale:
                h = scale / abs(dw)
            acut = abs(cut)
            rcut = self.pr - abs(p)
            # also on the way in: a grid step that would run deep into the pressure zone
            # lands here from outside it, and must approach the supply pressure (and the
            # relief's cracking pressure, the flow's other kink) gradually
            near = acut if acut < rcut or acut < -rcut else (rcut if rcut > 0.0 else -rcut)
            pscale = self.res * (near if near > self.p_floor else self.p_floor)
            if abs(dpl) * h > pscale:
                h = pscale / abs(dpl)
            if rcut < 0.0 and h > self.h_relief:
                h = self.h_relief
            h = max(h, 1e-12 * dt)
            # the spool's zero crossing (and its stops) inside the zones too: near supply
            # the orifice's gain jumps there by sqrt((P_s + |p_L|) / (P_s - |p_L|)), 8x at
            # 0.97 P_s, which costs the stage order as much as the friction flip (issue 13)
            # With the target held, the valve's energy w^2 e^2 + de^2 does not grow (its
            # derivative is -4 z w de^2), so |dxv| <= sqrt(w^2 e^2 + de^2) over the step: a
            # spool farther than that times h from every kink cannot reach one
            if e != 0.0 or de != 0.0:
                x0 = r + e
                reach = h * math.sqrt(wv * wv * e * e + de * de)
                if not (abs(x0) > reach and abs(x0 - 1.0) > reach and abs(x0 + 1.0) > reach):
                    h = self.cut_at_kink(r, e, de, h)
            while True:
                if implicit:
                    if h == hs:
                        g11, g12, _, _ = self.phi_gamma
                        a11, a12, a21, a22 = self.phi_full
                    else:
                        g11, g12, _, _ = valve_transition(_GAMMA * h, wv, zv)
                        a11, a12, a21, a22 = valve_transition(h, wv, zv)
                    out = self.sdirk(th, w, p, t0 + tau, h, r + g11 * e + g12 * de,
                                     r + a11 * e + a12 * de, extra)
                    e1, de1 = a11 * e + a12 * de, a21 * e + a22 * de
                    # the rates at the start can miss a valve that is just opening
                    ok = out is not None and abs(out[1] - w) <= 3.0 * scale \
                        and abs(out[2] - p) <= 3.0 * dp_lim
                else:
                    a11, a12, a21, a22 = valve_transition(0.5 * h, wv, zv)
                    em, dem = a11 * e + a12 * de, a21 * e + a22 * de
                    e1, de1 = a11 * em + a12 * dem, a21 * em + a22 * dem
                    out = self.rk4(th, w, p, t0 + tau, h, r + e, r + em, r + e1, extra)
                    # an explicit step must not dive deep into the stiff band
                    ok = out[1] * w > 0.0 and abs(out[1]) >= 0.5 * self.band and (
                        acut <= 2.0 * self.p_floor or (self.ps - abs(out[2])) * cut > 0.0) \
                        and (abs(rcut) <= 2.0 * self.p_floor
                             or (self.pr - abs(out[2])) * rcut > 0.0)
                if ok or h <= 1e-12 * dt:
                    break
                h *= 0.25
            if out is None:
                raise FloatingPointError('plant integrator: Newton failed in the friction band')
            th, w, p = out
            e, de = e1, de1
            tau += h
            k = n
        return [th, w, p, r + e, de]


class PlantSimulator:
    """
    Step the reference plant at the control rate.

    Parameters
    ----------
    params : PlantParams
        The plant (defaults are the reference plant).
    batch : int, optional
        Number of plants stepped together; ``None`` for one plant (scalar interface).

    Attributes
    ----------
    x : numpy.ndarray
        True state, shape ``(5,)`` or ``(5, N)``: theta, omega, p_L, xv, dxv.
    t : float
        Simulated time [s].
    extra_load : float or numpy.ndarray
        Load torque [N*m] added to the parameterised T_L(t); set it between steps for a
        time-varying load.

    """

    def __init__(self, params: Any, *, batch: Optional[int] = None,
                 _params_list: Optional[List[Any]] = None):
        self.params = params
        self.batch = batch
        plist = _params_list if _params_list is not None else [params] * (batch or 1)
        it0 = plist[0].integrator
        for i, p in enumerate(plist):
            if p.integrator != it0:
                raise ParameterError(
                    f'plant {i}: parameter group integrator = {p.integrator!r} differs '
                    f'from plant 0 ({it0!r}); a batch shares one integrator')
        self.params_list = plist
        self.dt = it0.step
        self.substeps = it0.substeps
        self.method = it0.method
        self._cores = [_Core(p) for p in plist]
        if batch is not None:
            self._stack()
        self.sensor = SensorModel([p.sensors for p in plist], batch=batch)
        self.extra_load = 0.0 if batch is None else np.zeros(batch)
        self.reset()

    @classmethod
    def from_params_list(cls, params_list: List[Any]) -> 'PlantSimulator':
        """Return a batch simulator with one plant per :class:`PlantParams` of the list."""
        params_list = list(params_list)
        if not params_list:
            raise ParameterError('from_params_list needs at least one plant')
        return cls(params_list[0], batch=len(params_list), _params_list=params_list)

    def _stack(self):
        names = ('ps', 'g', 'cp', 'dm', 'ctm', 'bm', 'inv_j', 'umax', 'ipv', 'k1', 'k2',
                 'k3', 'k4', 'k5', 'k6', 'lc', 'la', 'lw', 'zone', 'zone_in', 'p_zone',
                 'p_zone_in', 'pr', 'kr', 'p_fast', 'p_fast_in')
        self._v = {n: np.array([getattr(c, n) for c in self._cores]) for n in names}
        self._v['phi_half'] = np.array([c.phi_half for c in self._cores]).T
        self._v['kk'] = np.array([self._v['k2'], self._v['k3'], self._v['k5']])
        self._sine_load = bool(np.any(self._v['la'] != 0.0))
        self._relief = bool(np.any(self._v['kr'] != 0.0))

    def reset(self, x0: Optional[np.ndarray] = None, t0: float = 0.0) -> np.ndarray:
        """Set the state (default: rest, all zeros) and the time; return the state."""
        shape = (N_STATES,) if self.batch is None else (N_STATES, self.batch)
        self.x = np.zeros(shape) if x0 is None else np.array(x0, dtype=float).reshape(shape)
        self.t = float(t0)
        self.sensor.reset(self._channels())
        return self.x

    def _channels(self):
        if self.batch is None:
            return self.x[THETA], self.x[OMEGA], self._cores[0].dm * self.x[P_L]
        return self.x[THETA], self.x[OMEGA], self._v['dm'] * self.x[P_L]

    def step(self, u: Any) -> np.ndarray:
        """Advance one plant step with command ``u`` [V] held; return the new state."""
        if self.method == 'rk4':
            self._step_rk4(u)
        elif self.batch is None:
            self.x = np.array(self._cores[0].advance(self.x.tolist(), float(u), self.t,
                                                     float(self.extra_load)))
        else:
            self._step_batch(np.broadcast_to(np.asarray(u, dtype=float), (self.batch,)))
        self.t += self.dt
        self.sensor.record(*self._channels())
        return self.x

    def _step_rk4(self, u):
        """Classic RK4 on :func:`plant_rhs` with ``substeps`` steps (the baseline)."""
        h = self.dt / self.substeps
        x, t = self.x, self.t
        plist = self.params_list
        if len(set(map(id, plist))) > 1:
            raise ParameterError('integrator.method = rk4 needs one shared PlantParams')
        p = plist[0]
        extra = self.extra_load
        if np.any(extra != 0.0):
            raise ParameterError('integrator.method = rk4 does not support extra_load')
        for _ in range(self.substeps):
            k1 = plant_rhs(t, x, u, p)
            k2 = plant_rhs(t + h / 2, x + h / 2 * k1, u, p)
            k3 = plant_rhs(t + h / 2, x + h / 2 * k2, u, p)
            k4 = plant_rhs(t + h, x + h * k3, u, p)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        self.x = x

    def _f_batch(self, w, p, gx, sgn, tl):
        """Return (domega, dp_L) for the batch; ``gx = g clip(xv)``, ``sgn = sign(xv)``."""
        v = self._v
        # seed eq. 8: the three tanh in one call
        t = np.tanh(v['kk'] * w)
        tf = v['k1'] * (t[0] - t[1]) + v['k4'] * t[2] + v['k6'] * w
        dw = (v['dm'] * p - v['bm'] * w - tf - tl) * v['inv_j']
        q = gx * np.sqrt(np.maximum(v['ps'] - sgn * p, 0.0))
        dp = v['cp'] * (q - v['dm'] * w - v['ctm'] * p)
        if self._relief:
            # cross-port relief (plant_model.relief_flow); pr = inf where a plant has none
            over = np.maximum(np.abs(p) - v['pr'], 0.0)
            dp -= v['cp'] * v['kr'] * np.sign(p) * over
        return dw, dp

    def _load_batch(self, t, extra):
        v = self._v
        if not self._sine_load:
            return v['lc'] + extra
        return v['lc'] + extra + v['la'] * np.sin(v['lw'] * t)

    def _step_batch(self, u):
        """
        Step all plants on the fixed grid with numpy; redo the few near zero speed.

        A plant whose speed stays outside the friction zone takes exactly the scalar path's
        grid steps (same formulas, same order); the others are recomputed by the scalar
        integrator from their start state, so the batch equals N scalar runs.
        """
        v = self._v
        x0 = self.x
        th, w, p, xv, dxv = x0
        u = np.clip(u, -v['umax'], v['umax'])
        r = v['ipv'] * u
        e, de = xv - r, dxv
        extra = np.broadcast_to(np.asarray(self.extra_load, dtype=float), (self.batch,))
        core = self._cores[0]
        hs, dt, n = core.h, core.dt, core.n
        cut = v['ps'] - np.abs(p)
        fast = (np.abs(w) >= v['zone']) & (np.abs(cut) >= v['p_zone']) \
            & (np.abs(p) <= v['p_fast'])
        a11, a12, a21, a22 = v['phi_half']
        tau = 0.0
        for k in range(n):
            rem = dt - tau
            h = rem if rem <= hs * (1.0 + 1e-9) else hs
            if abs(h - hs) <= 1e-12 * hs:
                b11, b12, b21, b22 = a11, a12, a21, a22
            else:
                b11, b12, b21, b22 = np.array(
                    [valve_transition(0.5 * h, c.w, c.z) for c in self._cores]).T
            em, dem = b11 * e + b12 * de, b21 * e + b22 * de
            e1, de1 = b11 * em + b12 * dem, b21 * em + b22 * dem
            t = self.t + tau
            tl0 = self._load_batch(t, extra)
            tlm = self._load_batch(t + 0.5 * h, extra)
            tl1 = self._load_batch(t + h, extra)
            xv0, xvm, xv1 = r + e, r + em, r + e1
            g = v['g']
            gx0, gxm, gx1 = (g * np.clip(xv0, -1.0, 1.0), g * np.clip(xvm, -1.0, 1.0),
                             g * np.clip(xv1, -1.0, 1.0))
            s0, sm, s1 = np.sign(xv0), np.sign(xvm), np.sign(xv1)
            a1, c1 = self._f_batch(w, p, gx0, s0, tl0)
            w2 = w + 0.5 * h * a1
            a2, c2 = self._f_batch(w2, p + 0.5 * h * c1, gxm, sm, tlm)
            w3 = w + 0.5 * h * a2
            a3, c3 = self._f_batch(w3, p + 0.5 * h * c2, gxm, sm, tlm)
            w4 = w + h * a3
            a4, c4 = self._f_batch(w4, p + h * c3, gx1, s1, tl1)
            h6 = h / 6.0
            th = th + h6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
            nw = w + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            p = p + h6 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
            ncut = v['ps'] - np.abs(p)
            fast &= (nw * w > 0.0) & (np.abs(nw) >= v['zone_in']) & (ncut * cut > 0.0) \
                & (np.abs(ncut) >= v['p_zone_in']) & (np.abs(p) <= v['p_fast_in'])
            for level in (0.0, 1.0, -1.0):
                a0 = xv0 - level
                fast &= ~(((a0 * (xv1 - level)) < 0.0) | ((a0 * (xvm - level)) < 0.0))
            if k < n - 1:
                fast &= (np.abs(nw) >= v['zone']) & (np.abs(ncut) >= v['p_zone']) \
                    & (np.abs(p) <= v['p_fast'])
            w, e, de, cut = nw, e1, de1, ncut
            tau += h
        x = np.stack([th, w, p, r + e, de])
        for i in np.flatnonzero(~fast):
            x[:, i] = self._cores[i].advance(x0[:, i].tolist(), float(u[i]), self.t,
                                             float(extra[i]))
        self.x = x

    def friction_torque(self) -> Any:
        """Return the true friction torque T_f(omega) [N*m] now (seed eq. 8)."""
        from .friction import friction_torque
        if self.batch is None:
            return float(friction_torque(float(self.x[OMEGA]), self.params.friction))
        return np.array([friction_torque(float(self.x[OMEGA, i]), p.friction)
                         for i, p in enumerate(self.params_list)])

    @property
    def load_pressure(self) -> Any:
        """Load pressure p_L [Pa] (true state)."""
        return self.x[P_L]

    @property
    def spool(self) -> Tuple[Any, Any]:
        """Normalised spool position xv [-] and its rate [1/s] (true state)."""
        return self.x[XV], self.x[DXV]

    def measure(self) -> 'Measurement':
        """Return the sensor readings (reference sec. 4) as a :class:`Measurement`."""
        angle, speed, torque = self.sensor.read()
        return Measurement(angle=angle, speed=speed, torque=torque)
