"""
Scheduling of a node process: SCHED_FIFO priority, or a short time-sharing slice (Linux).

A 1 kHz loop in a Python process shares two cores with the other nodes, the middleware's
threads and everything else on the machine; under the default time-sharing scheduler a
runnable node can wait several milliseconds for a core (benchmarks/realtime.py measures it).
``node.sched_priority`` > 0 puts every thread of the process (the executor's and the
middleware's: they were created with the node, so the priority is applied thread by thread)
under ``SCHED_FIFO`` at that priority; threads created later inherit it. It needs
``CAP_SYS_NICE`` or an ``rtprio`` limit (``/etc/security/limits.conf``); without them the
node says so and runs on at normal priority.

``node.sched_slice_us`` > 0 stays at normal priority (SCHED_OTHER, nice unchanged, no
privilege needed) and asks the kernel's fair scheduler for a shorter slice
(``sched_setattr`` with ``sched_runtime``, EEVDF, Linux 6.12 and later). EEVDF gives a thread
with a shorter slice an earlier virtual deadline, so a node that wakes for its next message
can preempt a busy process on that core instead of waiting for the rest of that process's
slice (:func:`get_slice` reads it: 1400 us by default on the development machine, more than a
loop period). It does not give the node more CPU time than its fair share, and beside a busy
process it measured no help (docs/nodes.md, "Slice"): off by default.
"""

import ctypes
import errno
import os
import platform

__all__ = ['PRIORITY_MAX', 'SLICE_RANGE_US', 'apply_scheduling', 'apply_slice', 'get_slice',
           'process_threads']

# the top of the range is left to the kernel's own real-time threads (watchdog, migration)
PRIORITY_MAX = 98
# the slices the kernel accepts for a fair thread [us] (kernel/sched/syscalls.c)
SLICE_RANGE_US = (100.0, 100000.0)
# sched_setattr / sched_getattr
_SYSCALLS = {'x86_64': (314, 315), 'aarch64': (274, 275)}


class _SchedAttr(ctypes.Structure):
    """``struct sched_attr`` (include/uapi/linux/sched/types.h)."""

    _fields_ = [('size', ctypes.c_uint32), ('sched_policy', ctypes.c_uint32),
                ('sched_flags', ctypes.c_uint64), ('sched_nice', ctypes.c_int32),
                ('sched_priority', ctypes.c_uint32), ('sched_runtime', ctypes.c_uint64),
                ('sched_deadline', ctypes.c_uint64), ('sched_period', ctypes.c_uint64),
                ('sched_util_min', ctypes.c_uint32), ('sched_util_max', ctypes.c_uint32)]


def process_threads():
    """Return the thread ids of this process."""
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:
        return [0]


def apply_scheduling(priority):
    """
    Give every thread of this process SCHED_FIFO ``priority``.

    Parameters
    ----------
    priority : int
        1 .. :data:`PRIORITY_MAX`; 0 leaves the scheduling policy alone.

    Returns
    -------
    list of str
        What could not be done (empty when everything was applied), one line each.

    """
    if not priority:
        return []
    if not hasattr(os, 'sched_setscheduler'):
        return [f'sched_priority {priority}: SCHED_FIFO is not available on this system']
    try:
        for tid in process_threads():
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(priority)))
            except ProcessLookupError:
                pass  # a thread that ended meanwhile
    except PermissionError:
        return [f'sched_priority {priority}: not permitted (needs CAP_SYS_NICE or an '
                'rtprio limit); running at normal priority']
    except (OSError, ValueError) as exc:
        return [f'sched_priority {priority}: {exc}; running at normal priority']
    return []


def _syscall():
    numbers = _SYSCALLS.get(platform.machine())
    if numbers is None or not platform.system() == 'Linux':
        return None, None
    return ctypes.CDLL(None, use_errno=True).syscall, numbers


def get_slice(tid=0):
    """Return the time-sharing slice of thread ``tid`` (0: this one) [us]; None: unknown."""
    call, numbers = _syscall()
    if call is None:
        return None
    attr = _SchedAttr()
    if call(numbers[1], int(tid), ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0:
        return None
    return attr.sched_runtime / 1000.0


def apply_slice(slice_us):
    """
    Ask for a time-sharing slice of ``slice_us`` for every thread of this process.

    Parameters
    ----------
    slice_us : float
        In :data:`SLICE_RANGE_US`; 0 leaves the slice alone. The policy stays SCHED_OTHER
        and the nice value is kept.

    Returns
    -------
    list of str
        What could not be done (empty when everything was applied), one line each.

    """
    if not slice_us:
        return []
    call, numbers = _syscall()
    if call is None:
        return [f'sched_slice_us {slice_us:g}: sched_setattr is not available here']
    attr = _SchedAttr(size=48, sched_policy=os.SCHED_OTHER,
                      sched_nice=os.getpriority(os.PRIO_PROCESS, 0),
                      sched_runtime=int(round(slice_us * 1000.0)))
    # ESRCH: a thread that ended meanwhile
    errors = {ctypes.get_errno() for tid in process_threads()
              if call(numbers[0], tid, ctypes.byref(attr), 0) != 0} - {errno.ESRCH}
    if errors:
        return [f'sched_slice_us {slice_us:g}: {os.strerror(min(errors))} (a kernel before '
                '6.12 has no slice of its own for a fair thread); the default slice stays']
    return []
