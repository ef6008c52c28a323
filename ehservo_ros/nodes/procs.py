"""
Start nodes as separate processes and stop them cleanly (used by ``ehservo run`` and tests).

Every child runs ``sys.executable -m ehservo_ros.nodes.<node> --ros-args ...`` with the
environment of :func:`ehservo_ros.rosenv.child_env` (loopback discovery, the caller's
``ROS_DOMAIN_ID``), in its own process group, and is asked by the kernel to exit with
SIGTERM if the parent dies (``PR_SET_PDEATHSIG``), so that no node outlives its bring-up.
:meth:`NodeProcess.stop` sends SIGINT, then SIGTERM, then SIGKILL, each after a timeout.
"""

import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from ehservo_ros.rosenv import child_env

__all__ = ['NodeProcess', 'node_command', 'stop_all']

_PR_SET_PDEATHSIG = 1


def _die_with_parent():
    """Ask the kernel to SIGTERM this child when its parent exits (Linux only)."""
    try:
        libc = ctypes.CDLL('libc.so.6', use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def _in_netns(name):
    """Return a ``preexec_fn``: die with the parent, then enter network namespace ``name``."""
    from ehservo_ros.netns import enter_netns

    def preexec():
        _die_with_parent()
        enter_netns(name)
    return preexec


def _dump_stacks(procs):
    """Ask hanging nodes for their stacks (SIGUSR1 -> faulthandler, into their logs)."""
    for p in procs:
        try:
            os.kill(p.pid, signal.SIGUSR1)
        except ProcessLookupError:
            pass
    if procs:
        time.sleep(0.3)


def node_command(node, params_files=(), ros_args=()):
    """Return the argv that runs ``ehservo_ros.nodes.<node>`` with parameter files."""
    argv = [sys.executable, '-m', f'ehservo_ros.nodes.{node}', '--ros-args']
    for path in params_files:
        argv += ['--params-file', str(path)]
    argv += list(ros_args)
    return argv


class NodeProcess:
    """
    One node running in its own process.

    Parameters
    ----------
    node : str
        Module name under ``ehservo_ros.nodes`` (e.g. ``'plant_node'``).
    params_files : iterable of path
        ``--params-file`` arguments, later files override earlier ones.
    ros_args : iterable of str
        More ``--ros-args`` arguments (``-p name:=value``).
    log_dir : path, optional
        Folder for ``<node>.log`` (stdout and stderr); default: pipes kept in memory are not
        used, output goes to ``/dev/null``.
    env : dict, optional
        Extra environment variables.
    netns : str, optional
        Network namespace (``/run/netns/<netns>``) to run the node in (another "host",
        :mod:`ehservo_ros.netns`); default: this process's.

    """

    def __init__(self, node, params_files=(), ros_args=(), *, log_dir=None, env=None,
                 netns=None):
        self.node = node
        self.argv = node_command(node, params_files, ros_args)
        self.log_path = None
        if log_dir is not None:
            Path(log_dir).mkdir(parents=True, exist_ok=True)
            self.log_path = Path(log_dir) / f'{node}.log'
            out = open(self.log_path, 'wb')
        else:
            out = subprocess.DEVNULL
        # the package must be importable from the child even when it is not installed
        root = str(Path(__file__).resolve().parents[2])
        extra = {'PYTHONPATH': os.pathsep.join(
            p for p in (root, os.environ.get('PYTHONPATH', '')) if p)}
        extra.update(env or {})
        self.proc = subprocess.Popen(
            self.argv, stdout=out, stderr=subprocess.STDOUT, env=child_env(extra),
            start_new_session=True,
            preexec_fn=_die_with_parent if netns is None else _in_netns(netns))
        if out is not subprocess.DEVNULL:
            out.close()

    @property
    def pid(self):
        """Process id of the node."""
        return self.proc.pid

    def poll(self):
        """Return the exit code, or None while running."""
        return self.proc.poll()

    def wait(self, timeout=None):
        """Wait for the node to exit; return its exit code (None on timeout)."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeouts=(10.0, 5.0, 3.0)):
        """
        Stop the node: SIGINT, then SIGTERM, then SIGKILL; return its exit code.

        A node that ends on SIGINT or SIGTERM through rclpy's handlers exits 0; an exit code
        of ``-9`` means it had to be killed.
        """
        for sig, timeout in zip((signal.SIGINT, signal.SIGTERM, signal.SIGKILL), timeouts):
            if self.proc.poll() is not None:
                break
            if sig == signal.SIGKILL:
                _dump_stacks([self])
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            code = self.wait(timeout)
            if code is not None:
                break
        return self.proc.wait()

    def output(self):
        """Return the node's log text (empty when not logged)."""
        if self.log_path is None or not self.log_path.exists():
            return ''
        return self.log_path.read_text(errors='replace')


def stop_all(procs, timeouts=(10.0, 5.0, 3.0)):
    """
    Stop several nodes, all of them at each escalation step; return ``{node: code}``.

    SIGINT goes to every running node first, so they shut down in parallel.
    """
    procs = list(procs)
    codes = {}
    for sig, timeout in zip((signal.SIGINT, signal.SIGTERM, signal.SIGKILL), timeouts):
        alive = [p for p in procs if p.poll() is None]
        if sig == signal.SIGKILL:
            _dump_stacks(alive)
        for p in alive:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout
        for p in alive:
            p.wait(max(0.0, deadline - time.monotonic()))
    for p in procs:
        codes[p.node] = p.proc.wait()
    return codes
