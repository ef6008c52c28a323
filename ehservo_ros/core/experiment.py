"""
The experiment format (``config/experiments/*.yaml``, ``experiment:``) as a validated spec.

:class:`ExperimentSpec` holds the scalar settings of one experiment, validated by
:mod:`~ehservo_ros.core.paramspec` like every node parameter, against the lists the nodes use:
:data:`MODES` (the nodes' ``node.mode``), :data:`~ehservo_ros.core.controllers.CONTROLLERS`
(the controller node's ``kind``) and :data:`PROFILES` (the command node's ``profile``). The
free-form mappings of an experiment (``signal``, ``params``, ``overrides``, ``security``) are
checked by ``ehservo run`` (:class:`ehservo_ros.cli.run.Experiment`), which builds on this.
"""

from dataclasses import dataclass

from ehservo_ros.core.controllers import CONTROLLERS
from ehservo_ros.core.paramspec import param
from ehservo_ros.core.signals import SIGNALS

__all__ = ['ExperimentSpec', 'MODES', 'PROFILES', 'SETPOINT']

#: the time modes of every loop node (``node.mode``)
MODES = ('lockstep', 'realtime')
#: the command node's reference from ``/setpoint`` targets instead of a core signal
SETPOINT = 'setpoint'
#: every reference the command node can publish (``profile``)
PROFILES = tuple(SIGNALS) + (SETPOINT,)


@dataclass(frozen=True)
class ExperimentSpec:
    """The scalar settings of one experiment (``ehservo run --help`` shows the format)."""

    name: str = param('', 'used in the output folder and the summary ("": the file name)')
    mode: str = param('lockstep', 'time mode of every node', choices=MODES)
    duration: float = param(1.0, 'plant time to run', 's', low=0.0, high=1e6, low_open=True)
    step: float = param(0.001, 'control period = plant step', 's', low=1e-6, high=1.0,
                        low_open=True)
    controller: str = param('', 'controller kind ("": the kind of the controller file)',
                            choices=('',) + CONTROLLERS)
    profile: str = param('', 'reference profile ("": the profile of the command file)',
                         choices=('',) + PROFILES)
    record: bool = param(True, 'start recorder_node (the bag in OUT/bag)')
    timeout: float = param(0.0, 'wall-clock limit (0: 60 + 20 * duration)', 's', low=0.0,
                           high=1e7)
