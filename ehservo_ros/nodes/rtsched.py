"""
Real-time scheduling of a node process: SCHED_FIFO priority (Linux).

A 1 kHz loop in a Python process shares two cores with the other nodes, the middleware's
threads and everything else on the machine; under the default time-sharing scheduler a
runnable node can wait several milliseconds for a core (benchmarks/realtime.py measures it).
``node.sched_priority`` > 0 puts every thread of the process (the executor's and the
middleware's: they were created with the node, so the priority is applied thread by thread)
under ``SCHED_FIFO`` at that priority; threads created later inherit it. It needs
``CAP_SYS_NICE`` or an ``rtprio`` limit (``/etc/security/limits.conf``); without them the
node says so and runs on at normal priority.
"""

import os

__all__ = ['PRIORITY_MAX', 'apply_scheduling', 'process_threads']

# the top of the range is left to the kernel's own real-time threads (watchdog, migration)
PRIORITY_MAX = 98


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
    for tid in process_threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(priority)))
        except PermissionError:
            return [f'sched_priority {priority}: not permitted (needs CAP_SYS_NICE or an '
                    'rtprio limit); running at normal priority']
        except ProcessLookupError:
            pass  # a thread that ended meanwhile
        except (OSError, ValueError) as exc:
            return [f'sched_priority {priority}: {exc}; running at normal priority']
    return []
