"""
:class:`LoopNode`: what plant, controller and command nodes share.

The ``node.*`` parameters (:class:`~ehservo_ros.nodes.common.LoopNodeParams` and the node's
own fields) and every other parameter dataclass of the node (:meth:`LoopNode.bind`: the node
reads plain validated values, ``self.cfg``, ``self.safety``, ..., replaced when a runtime set
is accepted; the bindings stay private), the ``/diagnostics`` publisher and its timer on the
steady clock, the ``~/reset_fault`` service, the input counters, the loop statistics, the
count of messages published per topic, ``done`` / ``exit_code`` for
:func:`~ehservo_ros.nodes.common.run_node` and the final statistics file
(``node.stats_file``, JSON, read by ``ehservo run``). Every attribute is set in ``__init__``;
a subclass adds its own and fills the hooks :meth:`LoopNode.status` (the diagnostics level
and message) and :meth:`LoopNode.reset_fault`.
"""

import json
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from ehservo_ros.core.validation import InputCounters
from ehservo_ros.nodes.common import data_qos, LOOP_READ_ONLY
from ehservo_ros.nodes.loopstats import diagnostics_array, LoopStats
from ehservo_ros.nodes.paramsupport import check_unknown_overrides, ParamBinding
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from std_srvs.srv import Trigger

# topics not listed in the diagnostics' matched_publishers and matched_subscriptions
UNWATCHED_TOPICS = ('/parameter_events', '/rosout', '/diagnostics')

__all__ = ['LoopNode', 'write_stats_file']


def write_stats_file(path, stats):
    """Write ``stats`` (a dict) as JSON to ``path``; '' writes nothing."""
    if not path:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(stats, indent=2, sort_keys=True) + '\n')


class LoopNode(Node):
    """
    Base of the loop nodes (see the module docstring).

    Parameters
    ----------
    name : str
        Node name; the diagnostics status is ``ehservo/<name>``.
    params_cls : type
        The node's ``node.*`` dataclass (a :class:`LoopNodeParams` subclass).
    read_only : tuple of str
        Its fields fixed at run time (besides :data:`LOOP_READ_ONLY`).
    period : callable
        ``period(cfg)``: the nominal loop period for the statistics [s] (0: event-driven).

    Attributes
    ----------
    cfg : LoopNodeParams
        The current ``node.*`` parameters (a frozen dataclass, replaced on an accepted set).
    steady : rclpy.clock.Clock
        The steady clock of every timer that must run when sim time stops.
    stats : LoopStats
    inputs : InputCounters
    published : dict
        Messages published per topic (for the run's completeness check).
    done : rclpy.task.Future
        Set when the run ended by itself; ``exit_code`` is then its exit code.

    """

    def __init__(self, name, params_cls, *, read_only=(), period=lambda cfg: 0.0, **kwargs):
        super().__init__(name, **kwargs)
        # (attribute, key) -> the ParamBinding whose value self.<attribute>[key] holds
        self._bindings = {}
        cfg = self.bind('cfg', params_cls, prefix='node.',
                        read_only=tuple(read_only) + LOOP_READ_ONLY)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.stats = LoopStats(f'ehservo/{name}', period(cfg))
        self.inputs = InputCounters()
        self.published = {}
        self.done = Future()
        self.exit_code = 0
        # the CPU the node takes from here on (every thread: DDS's too), for the statistics
        self._cpu0 = (time.process_time(), time.monotonic())
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                              data_qos(cfg.qos_depth))
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        self.create_timer(cfg.diagnostics_period, self.publish_diagnostics, clock=self.steady)

    def bind(self, attr, cls, *, key=None, on_change=None, **kwargs):
        """
        Declare the parameters of ``cls``; keep their current value in ``self.<attr>``.

        The :class:`~ehservo_ros.nodes.paramsupport.ParamBinding` stays private: the node
        reads a plain validated value, which the post-set callback replaces once a runtime set
        was accepted as a whole, before ``on_change(new, old)`` runs (the on-set ``check`` still
        sees the old value there).

        Parameters
        ----------
        attr : str
            Attribute that holds the value.
        cls : type
            The parameter dataclass.
        key : str, optional
            Hold the value in the dict ``self.<attr>`` under ``key`` instead (made if absent).
        on_change : callable, optional
            ``on_change(new, old)`` after the value was replaced.
        **kwargs
            ``prefix``, ``read_only``, ``check``, ``base`` of ``ParamBinding``.

        Returns
        -------
        object
            The value at start-up.

        """
        def store(value):
            if key is None:
                setattr(self, attr, value)
            else:
                getattr(self, attr)[key] = value

        def changed(new, old):
            store(new)
            if on_change is not None:
                on_change(new, old)

        if key is not None and not hasattr(self, attr):
            setattr(self, attr, {})
        binding = ParamBinding(self, cls, on_change=changed, **kwargs)
        self._bindings[(attr, key)] = binding
        store(binding.value)
        return binding.value

    def check_overrides(self):
        """Refuse a parameter-file value that no :meth:`bind` declared (a typo)."""
        check_unknown_overrides(self, self._bindings.values())

    def count(self, topic, n=1):
        """Count ``n`` messages published on ``topic``."""
        self.published[topic] = self.published.get(topic, 0) + n

    # -- hooks -------------------------------------------------------------------------------
    def status(self, stats):
        """Set ``stats.level``, ``.message`` and ``.extra`` before each diagnostics message."""

    def input_counts(self):
        """Return the input counters as ``input_<reason>`` keys."""
        return {f'input_{key}': value for key, value in self.inputs.counts.items()}

    def reset_fault(self):
        """Clear a latched fault; return what was cleared (for the service's message)."""
        return 'no fault latched'

    # -- shared ------------------------------------------------------------------------------
    def _on_reset_fault(self, request, response):
        """Service ``~/reset_fault``."""
        response.success = True
        response.message = self.reset_fault()
        self.get_logger().warning(f'reset_fault: {response.message}')
        return response

    def final_stats(self):
        """Return the statistics written to ``node.stats_file`` (with ``published``)."""
        self.stats.extra.update(self.input_counts())
        cpu, wall = (time.process_time() - self._cpu0[0], time.monotonic() - self._cpu0[1])
        return {**self.stats.summary(), 'published': dict(self.published), 'cpu_s': cpu,
                'cpu_pct': 100.0 * cpu / wall if wall > 0 else None}

    def write_stats(self):
        """Write :meth:`final_stats` to ``node.stats_file`` (nothing when it is '')."""
        write_stats_file(self.cfg.stats_file, self.final_stats())

    def publish_diagnostics(self):
        """Publish the node's status on ``/diagnostics``."""
        s = self.stats
        s.extra.update(self.input_counts())
        # publishers matched per input topic: an input that stays silent although matched
        # (a middleware fault) reads apart from one nobody publishes
        s.extra['matched_publishers'] = ' '.join(
            f'{sub.topic_name}:{sub.get_publisher_count()}' for sub in self.subscriptions
            if sub.topic_name not in UNWATCHED_TOPICS)
        s.extra['matched_subscriptions'] = ' '.join(
            f'{pub.topic_name}:{pub.get_subscription_count()}' for pub in self.publishers
            if pub.topic_name not in UNWATCHED_TOPICS)
        s.level = DiagnosticStatus.OK
        self.status(s)
        self.diag_pub.publish(diagnostics_array(self.get_clock().now().to_msg(),
                                                [s.status()]))

    def finish(self, code=0):
        """End the run with exit code ``code`` (``run_node`` stops spinning)."""
        self.exit_code = code
        if not self.done.done():
            self.done.set_result(True)
