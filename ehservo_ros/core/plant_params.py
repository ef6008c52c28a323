"""
Parameters of the simulated plant: hydraulics, friction, load, sensors and integration.

Defaults are the reference plant of ``shared/reference-plant.md`` (sec. 1 and 4); the
shipped ``config/plant.yaml`` repeats them in ROS parameter-file form. All values SI.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence, Union

from .friction import FrictionParams
from .paramspec import load_params, nested, param, ParameterError

__all__ = [
    'HydraulicParams',
    'LoadParams',
    'SensorParams',
    'IntegratorParams',
    'PlantParams',
    'load_plant_params',
]


@dataclass(frozen=True)
class HydraulicParams:
    """Servo valve, amplifier and motor of the reference plant (reference sec. 1)."""

    supply_pressure: float = param(21.0e6, 'supply pressure P_s', 'Pa',
                                   low=0.0, high=1e9, low_open=True)
    rated_flow: float = param(40.0 / 60000.0, 'valve rated flow Q_n at dp_n, full opening',
                              'm^3/s', low=0.0, high=1.0, low_open=True)
    rated_pressure_drop: float = param(7.0e6, 'valve rated pressure drop dp_n', 'Pa',
                                       low=0.0, high=1e9, low_open=True)
    rated_current: float = param(0.010, 'valve rated current i_n', 'A',
                                 low=0.0, high=10.0, low_open=True)
    valve_natural_frequency: float = param(1250.0, 'valve natural frequency w_sv', 'rad/s',
                                           low=0.0, high=1e6, low_open=True)
    valve_damping: float = param(0.7, 'valve damping ratio z_sv', '-',
                                 low=0.0, high=100.0, low_open=True)
    amplifier_gain: float = param(1.0e-3, 'servo amplifier gain K_a', 'A/V',
                                  low=0.0, high=10.0, low_open=True)
    command_limit: float = param(10.0, 'valve command limit u_max', 'V',
                                 low=0.0, high=1e3, low_open=True)
    displacement: float = param(5.0e-5, 'motor displacement D_m', 'm^3/rad',
                                low=0.0, high=1.0, low_open=True)
    oil_volume: float = param(4.0e-4, 'total oil volume V_t', 'm^3',
                              low=0.0, high=10.0, low_open=True)
    bulk_modulus: float = param(7.0e8, 'effective bulk modulus beta_e', 'Pa',
                                low=0.0, high=1e11, low_open=True)
    leakage: float = param(4.238e-12, 'total leakage coefficient C_tm', 'm^3/(s*Pa)',
                           low=0.0, high=1e-6)
    # the floor keeps the friction band's eigenvalue (slope / J_t) within reach of the
    # integrator's adaptive sub-steps: below it one plant step can take minutes
    inertia: float = param(2.9955, 'inertia J_t of motor and load', 'kg*m^2',
                           low=1e-2, high=1e6)
    viscous_damping: float = param(1.0, 'viscous damping B_m', 'N*m*s/rad',
                                   low=0.0, high=1e6)
    # cross-port relief valves (not in the reference's sec. 1; docs/plant.md): a real
    # valve-controlled motor has them, so that a shaft pumping against a closing spool
    # cannot raise |p_L| without bound
    relief_ratio: float = param(1.1, 'cross-port relief cracking pressure p_cr as a multiple '
                                'of the supply pressure (0: no relief valves)', '-',
                                low=0.0, high=100.0)
    relief_flow_gain: float = param(4.0e-10, 'cross-port relief flow per Pa of load pressure '
                                    'above p_cr (pressure override gradient K_r)',
                                    'm^3/(s*Pa)', low=0.0, high=1e-6, low_open=True)

    @property
    def relief_pressure(self) -> float:
        """Cracking pressure p_cr [Pa] of the cross-port relief valves (0: none)."""
        return self.relief_ratio * self.supply_pressure

    def check(self, prefix: str = '') -> None:
        """Refuse a relief that would open inside the valve's own working range."""
        if 0.0 < self.relief_ratio < 1.0:
            raise ParameterError(
                f'parameter {prefix + "relief_ratio"!r} = {self.relief_ratio!r} is out of '
                'range: allowed 0 (no relief valves) or 1 <= value <= 100 (a cross-port relief '
                'below the supply pressure would bleed the flow of the valve)')


@dataclass(frozen=True)
class LoadParams:
    """External load torque T_L(t) = constant + amplitude * sin(2 pi f t) (reference sec. 1)."""

    constant: float = param(0.0, 'constant load torque', 'N*m', low=-1e5, high=1e5)
    sine_amplitude: float = param(0.0, 'amplitude T_L0 of the sine load torque', 'N*m',
                                  low=-1e5, high=1e5)
    sine_frequency: float = param(0.0, 'frequency f_L of the sine load torque', 'Hz',
                                  low=0.0, high=1e4)


@dataclass(frozen=True)
class SensorParams:
    """What the rig's sensors give the controller (reference sec. 4)."""

    angle_counts_per_rev: int = param(2 ** 24, 'encoder counts per revolution (0: no '
                                      'quantisation)', '1/rev', low=0, high=2 ** 40)
    angle_noise_std: float = param(0.0, 'white noise on the angle, standard deviation',
                                   'rad', low=0.0, high=1.0)
    speed_noise_std: float = param(0.0, 'white noise on the speed, standard deviation',
                                   'rad/s', low=0.0, high=1e3)
    torque_noise_std: float = param(0.0, 'white noise on the hydraulic torque, standard '
                                    'deviation', 'N*m', low=0.0, high=1e5)
    delay_steps: int = param(0, 'pure transport delay of every channel, in plant steps',
                             'steps', low=0, high=10000)
    seed: int = param(0, 'seed of the sensor noise generator', '-', low=0, high=2 ** 31 - 1)


@dataclass(frozen=True)
class IntegratorParams:
    """How the plant is stepped between control instants."""

    step: float = param(1.0e-3, 'plant step = control period (one command per step)', 's',
                        low=1e-6, high=1.0)
    substeps: int = param(5, 'inner integration steps per plant step away from the '
                          'friction zone', '-', low=1, high=100000)
    method: str = param('hybrid', 'integration scheme: hybrid (exact valve, RK4, implicit '
                        'friction zone) or rk4 (classic RK4 on the full model)', '-',
                        choices=('hybrid', 'rk4'))
    friction_resolution: float = param(0.4, 'largest relative speed change per inner step '
                                       'inside the friction zone (hybrid)', '-',
                                       low=0.0, high=1.0, low_open=True)


@dataclass(frozen=True)
class PlantParams:
    """Everything the plant simulation needs; defaults are the reference plant."""

    hydraulics: HydraulicParams = nested(HydraulicParams, 'valve, amplifier and motor')
    friction: FrictionParams = nested(FrictionParams, 'continuous friction model (seed eq. 8)')
    load: LoadParams = nested(LoadParams, 'external load torque')
    sensors: SensorParams = nested(SensorParams, 'sensor model')
    integrator: IntegratorParams = nested(IntegratorParams, 'fixed-step integration')


def load_plant_params(path: Union[str, Path, None] = None, node_name: str = 'plant_node', *,
                      extra_keys: Sequence[str] = ('node',)) -> 'PlantParams':
    """
    Load :class:`PlantParams` from a ROS parameter file (defaults if ``path`` is None).

    Keys in ``extra_keys`` (node-only parameters such as topic names; plant_node keeps them
    in its ``node`` group) are ignored here.
    """
    if path is None:
        return PlantParams()
    return load_params(PlantParams, path, node_name, extra_keys=extra_keys)
