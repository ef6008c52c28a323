"""
Controllers: measurement and reference in, valve command [V] out (:class:`.base.Controller`).

``make_controller(config, plant_params, dt=...)`` builds the controller of
``config.kind`` from its parameter group; :func:`load_controller_config` reads
``config/controller.yaml`` (``controller_node: ros__parameters:``).
"""

from pathlib import Path
from typing import Any, Optional, Sequence, Union

from .base import Controller
from .config import (bandwidth_factor, ControllerConfig, CONTROLLERS, EstimatorParams,
                     FrictionFfParams, limit_bandwidth, PidFfParams, PidParams,
                     PidTunedParams, REALTIME_BANDWIDTH, scale_bandwidth, SMC_KINDS,
                     SmcParams, SmcPlusParams)
from .model import ModelTerms
from .pid import PidController
from .smc import SlidingModeController, SmcTerms
from ..paramspec import from_mapping, load_params, ParameterError

__all__ = [
    'CONTROLLERS',
    'Controller',
    'ControllerConfig',
    'EstimatorParams',
    'FrictionFfParams',
    'ModelTerms',
    'PidController',
    'PidFfParams',
    'PidParams',
    'PidTunedParams',
    'REALTIME_BANDWIDTH',
    'SMC_KINDS',
    'SlidingModeController',
    'SmcParams',
    'SmcPlusParams',
    'SmcTerms',
    'bandwidth_factor',
    'limit_bandwidth',
    'load_controller_config',
    'make_controller',
    'scale_bandwidth',
]


def load_controller_config(path: Union[str, Path, None] = None,
                           node_name: str = 'controller_node', *,
                           extra_keys: Sequence[str] = ()) -> ControllerConfig:
    """
    Load a :class:`ControllerConfig` from a ROS parameter file (defaults if ``path`` is None).

    Keys in ``extra_keys`` (node-only parameters such as topic names) are ignored here.
    """
    if path is None:
        return ControllerConfig()
    return load_params(ControllerConfig, path, node_name, extra_keys=extra_keys)


def make_controller(config: Union[str, ControllerConfig], plant_params: Any, *, dt: float,
                    batch: Optional[int] = None) -> Controller:
    """
    Build the controller ``config.kind`` for ``plant_params`` at control period ``dt`` [s].

    Parameters
    ----------
    config : ControllerConfig or str
        The configuration, or just a kind (then every other parameter is the default).
    plant_params : PlantParams
        The plant the model-based terms are computed for.
    dt : float
        Control period [s].
    batch : int, optional
        Number of plants controlled together; ``None`` for the scalar interface.

    Returns
    -------
    Controller
        A :class:`PidController` or :class:`SlidingModeController`.

    """
    if isinstance(config, str):
        config = from_mapping(ControllerConfig, {'kind': config})
    if not dt > 0.0:
        raise ParameterError(f"parameter 'dt' = {dt!r} is out of range: allowed 0 < value")
    group = config.group()
    if config.kind in ('pid', 'pid_ff', 'pid_tuned'):
        return PidController(group, plant_params, dt=dt, batch=batch,
                             friction_ff=config.friction_ff)
    return SlidingModeController(group, plant_params, dt=dt, batch=batch,
                                 friction_ff=config.friction_ff, estimator=config.estimator)
