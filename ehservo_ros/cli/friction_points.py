"""
Friction points from friction-experiment bags (the bag side of ``ehservo identify --bags``).

A bag recorded by ``ehservo run config/experiments/friction_*.yaml`` holds ``/joint_states``
(``sensor_msgs/JointState``: velocity [rad/s], effort = hydraulic torque ``D_m p_L`` [N*m]).
:func:`load_joint_series` reads the time series of one joint from a bag through the project's
reader (:class:`ehservo_ros.bag.BagReader`, ROS-free); :func:`points_from_bags` finds every bag
under a folder and hands each series to
:func:`ehservo_ros.core.friction_experiment.extract_points`. The windows are the stair schedule
when the run's ``summary.json`` (written by ``ehservo run`` beside ``bag/``) says
``profile: speed_stairs`` (:func:`run_schedule`), otherwise plateaus detected in the measured
speed (``windows='detect'`` forces detection).
"""

import json
from pathlib import Path

import numpy as np

from ..core.friction_experiment import (extract_points, ExtractionResult, ExtractionSettings,
                                        stair_windows)
from ..core.paramspec import ParameterError

__all__ = ['find_bags', 'load_joint_series', 'points_from_bags', 'run_schedule',
           'STATE_TOPIC', 'WINDOWS']

STATE_TOPIC = '/joint_states'
WINDOWS = ('auto', 'schedule', 'detect')


def run_schedule(bag):
    """
    Return the stair windows of the run a bag belongs to, or None.

    Read from ``summary.json`` beside the bag folder (``ehservo run`` writes ``profile`` and
    ``signal`` there); None when there is none or its profile is not ``speed_stairs``.
    """
    from ..core.signals import make_signal
    summary = Path(bag).parent / 'summary.json'
    if not summary.is_file():
        return None
    try:
        data = json.loads(summary.read_text())
    except (OSError, ValueError) as exc:
        raise ParameterError(f'{summary}: not readable as JSON: {exc}') from None
    if not isinstance(data, dict) or data.get('profile') != 'speed_stairs':
        return None
    return stair_windows(make_signal('speed_stairs', data.get('signal') or {}))


def find_bags(path):
    """Return the bag folders (or ``.mcap`` files) at or under ``path``, sorted."""
    path = Path(path)
    if path.is_file() and path.suffix == '.mcap':
        return [path]
    if not path.is_dir():
        raise ParameterError(f"parameter 'bags' = {str(path)!r}: no such folder: allowed a "
                             'bag folder or a folder holding bags')
    if (path / 'metadata.yaml').is_file() or any(path.glob('*.mcap')):
        return [path]
    found = sorted({p.parent for p in path.rglob('*.mcap')})
    if not found:
        raise ParameterError(f"parameter 'bags' = {str(path)!r} holds no bag (no .mcap file "
                             'at or under it)')
    return found


def load_joint_series(bag, joint=None, topic=STATE_TOPIC):
    """
    Return ``(t [s], speed [rad/s], torque [N*m])`` of one joint from a bag.

    Time is the message header stamp (the plant's simulated time in lockstep), falling back
    to the log time when the stamp is zero. ``joint`` defaults to the first name.
    """
    try:
        from ..bag import BagReader
    except ImportError as exc:  # the bag package is a separate part of the project
        raise ParameterError(f'reading bags needs ehservo_ros.bag: {exc}') from None
    t, w, tq = [], [], []
    index = None
    with BagReader(bag) as reader:
        for item, msg in reader.decoded_messages([topic]):
            if index is None:
                names = list(msg.name)
                if joint is None:
                    index = 0
                elif joint in names:
                    index = names.index(joint)
                else:
                    raise ParameterError(f"parameter 'joint' = {joint!r} is not in {bag} "
                                         f'{topic}: allowed one of {names}')
            if len(msg.velocity) <= index or len(msg.effort) <= index:
                continue
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            t.append(stamp if stamp > 0.0 else 1e-9 * item.log_time_ns)
            w.append(msg.velocity[index])
            tq.append(msg.effort[index])
    if len(t) < 2:
        raise ParameterError(f'{bag}: {len(t)} {topic} messages with velocity and effort: '
                             'allowed >= 2')
    t = np.asarray(t, dtype=float)
    order = np.argsort(t, kind='stable')
    t, w, tq = t[order], np.asarray(w, dtype=float)[order], np.asarray(tq, dtype=float)[order]
    keep = np.concatenate([[True], np.diff(t) > 0.0])
    return t[keep], w[keep], tq[keep]


def points_from_bags(path, *, settings=ExtractionSettings(), viscous_damping=0.0, joint=None,
                     detect=None, windows='auto'):
    """
    Extract the friction points of every bag at or under ``path``.

    ``windows``: ``'auto'`` (the run's stair schedule if :func:`run_schedule` finds one, else
    detection), ``'schedule'`` (refuse a bag without one) or ``'detect'``.

    Returns
    -------
    tuple
        ``(ExtractionResult, [(bag path, 'schedule' or 'detect')])``.

    """
    if windows not in WINDOWS:
        raise ParameterError(f"parameter 'windows' = {windows!r} is not allowed: one of "
                             + ', '.join(repr(w) for w in WINDOWS))
    bags = find_bags(path)
    result = ExtractionResult((), settings)
    used = []
    for bag in bags:
        sched = None if windows == 'detect' else run_schedule(bag)
        if sched is None and windows == 'schedule':
            raise ParameterError(f'{bag}: no speed_stairs schedule (summary.json beside the '
                                 "bag): allowed windows 'auto' or 'detect' for this bag")
        t, w, tq = load_joint_series(bag, joint)
        result = result + extract_points(t, w, tq, sched, settings=settings,
                                         viscous_damping=viscous_damping, detect=detect)
        used.append((str(bag), 'detect' if sched is None else 'schedule'))
    return result, used
