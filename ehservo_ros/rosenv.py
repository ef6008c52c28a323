"""
Process environment rules: DDS discovery stays on loopback unless the user says otherwise.

Imported (and applied) before rclpy by every entry point of the package.
"""

import os

__all__ = ['LOOPBACK_DEFAULTS', 'ensure_loopback', 'child_env']

LOOPBACK_DEFAULTS = {
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
}


def ensure_loopback(environ=None):
    """
    Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in ``environ`` unless already set.

    Parameters
    ----------
    environ : dict, optional
        The environment to update; ``os.environ`` by default.

    Returns
    -------
    dict
        The updated environment.

    """
    environ = os.environ if environ is None else environ
    for key, value in LOOPBACK_DEFAULTS.items():
        if not environ.get(key):
            environ[key] = value
    return environ


def child_env(extra=None):
    """Return a copy of this process's environment for a child, loopback rules applied."""
    env = ensure_loopback(dict(os.environ))
    if extra:
        env.update({k: str(v) for k, v in extra.items()})
    return env
