"""
Fixed-step simulation of the plant between control instants.

:class:`PlantSimulator` advances one plant step (``integrator.step``, the control period)
with the valve command held constant (zero-order hold), and applies the sensor model to
what it reports. It steps one plant (state shape ``(5,)``) or a batch of N plants (state
shape ``(5, N)``) as one numpy array.

This first version uses classic RK4 on :func:`~ehservo_ros.core.plant_model.plant_rhs`
with ``integrator.substeps`` inner steps; it is correct but needs very fine steps in the
stiff low-speed friction regime.
"""

from dataclasses import dataclass

import numpy as np

from .plant_model import N_STATES, OMEGA, P_L, plant_rhs, THETA

__all__ = ['Measurement', 'PlantSimulator']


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

    angle: object
    speed: object
    torque: object


class PlantSimulator:
    """
    Step the reference plant at the control rate.

    Parameters
    ----------
    params : PlantParams
        The plant (defaults are the reference plant).
    batch : int, optional
        Number of plants stepped together; ``None`` for one plant (scalar interface).

    """

    def __init__(self, params, *, batch=None):
        self.params = params
        self.batch = batch
        self.dt = params.integrator.step
        self.substeps = params.integrator.substeps
        self.reset()

    def reset(self, x0=None, t0=0.0):
        """Set the state (default: rest, all zeros) and the time."""
        shape = (N_STATES,) if self.batch is None else (N_STATES, self.batch)
        self.x = np.zeros(shape) if x0 is None else np.array(x0, dtype=float).reshape(shape)
        self.t = float(t0)
        return self.x

    def step(self, u):
        """Advance one plant step with command ``u`` [V] held; return the new state."""
        h = self.dt / self.substeps
        x, t, p = self.x, self.t, self.params
        for _ in range(self.substeps):
            k1 = plant_rhs(t, x, u, p)
            k2 = plant_rhs(t + h / 2, x + h / 2 * k1, u, p)
            k3 = plant_rhs(t + h / 2, x + h / 2 * k2, u, p)
            k4 = plant_rhs(t + h, x + h * k3, u, p)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
        self.x, self.t = x, self.t + self.dt
        return self.x

    def measure(self):
        """Return the sensor readings of the current state (quantised angle)."""
        counts = self.params.sensors.angle_counts_per_rev
        angle = self.x[THETA]
        if counts:
            q = 2.0 * np.pi / counts
            angle = np.round(angle / q) * q
        torque = self.params.hydraulics.displacement * self.x[P_L]
        return Measurement(angle=angle, speed=self.x[OMEGA], torque=torque)
