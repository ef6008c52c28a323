"""
Digest of the lockstep joint states of shipped experiments, to prove a refactor bit-identical.

Each experiment of :data:`EXPERIMENTS` runs through ``ehservo run``'s machinery in lockstep
(plant, controller, command and recorder nodes as processes); the ``/joint_states`` of its
bag are hashed (SHA-256 over the header stamps [ns] as int64 and position, velocity, effort
as float64, little-endian, in that order). ``test/test_lockstep_digest.py`` compares them
with :data:`RECORDED` (in ``test/lockstep_digest.json``).

Regenerate after an intended change of the plant or a controller, and say so in the commit
(the nodes keep DDS on loopback unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise)::

    PYTHONPATH=$PWD .venv/bin/python test/lockstep_digest.py --write

``sine_13hz_pid`` and ``sine_15hz_pid`` are saturated runs. The step control that locates
the spool's zero crossing near supply pressure (issue 13 part 2) changed their digests, and
those of ``smoke`` and ``sine_15hz_smc_plus`` (by at most one encoder count, 3.75e-7 rad, per
``benchmarks/plant_accuracy.py``'s author); ``ramp_smc_paper`` stayed bit-identical.
"""

import argparse
import hashlib
import json
from pathlib import Path
import sys
import tempfile

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RECORDED = Path(__file__).with_name('lockstep_digest.json')

__all__ = ['EXPERIMENTS', 'RECORDED', 'digest_experiment', 'digest_states', 'main']

#: shipped experiments covered: unsaturated SMC sine, saturated and tripping PID sines, the
#: creep ramp (friction flips) and the smoke run
EXPERIMENTS = ('smoke', 'sine_13hz_pid', 'sine_15hz_pid', 'sine_15hz_smc_plus',
               'ramp_smc_paper')


def digest_states(stamps_ns, position, velocity, effort):
    """Return the SHA-256 hex digest of one run's joint states (see the module docstring)."""
    h = hashlib.sha256()
    h.update(np.asarray(stamps_ns, dtype='<i8').tobytes())
    for values in (position, velocity, effort):
        h.update(np.asarray(values, dtype='<f8').tobytes())
    return h.hexdigest()


def _read_states(bag):
    from ehservo_ros.bag.reader import BagReader
    stamps, pos, vel, eff = [], [], [], []
    with BagReader(bag) as reader:
        for _, msg in reader.decoded_messages(['/joint_states']):
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            pos.append(msg.position[0])
            vel.append(msg.velocity[0])
            eff.append(msg.effort[0])
    return stamps, pos, vel, eff


def digest_experiment(name, out):
    """
    Run the shipped experiment ``name`` in lockstep into ``out``; return its digest row.

    The row holds ``states`` (the number of joint states in the bag, one per step and the
    initial one) and ``sha256``. Raises ``RuntimeError`` when the run failed.
    """
    from ehservo_ros.cli.run import load_experiment, run_experiment
    exp = load_experiment(ROOT / 'config' / 'experiments' / f'{name}.yaml')
    code, summary = run_experiment(exp, Path(out) / name, mode='lockstep',
                                   log=lambda *a: None)
    if code != 0:
        raise RuntimeError(f'{name}: run failed: {summary.get("failure")}')
    states = _read_states(summary['bag'])
    return {'states': len(states[0]), 'sha256': digest_states(*states)}


def main(argv=None):
    """Print (or ``--write``) the digests of :data:`EXPERIMENTS`; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--write', action='store_true', help=f'write {RECORDED.name}')
    parser.add_argument('names', nargs='*', default=list(EXPERIMENTS))
    args = parser.parse_args(argv)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.names:
            rows[name] = digest_experiment(name, tmp)
            print(name, rows[name], flush=True)
    if args.write:
        RECORDED.write_text(json.dumps(rows, indent=2, sort_keys=True) + '\n')
    return 0


if __name__ == '__main__':
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
