"""
Synthetic bags with known answers, for tests, benchmarks and documentation examples.

The bags are standard rosbag2 MCAP bags written with ``rosbags.rosbag2.Writer`` and the
``rosbags`` ROS 2 Jazzy typestore: an independent, known-good writer, so a test that reads
them back checks this package's reader against someone else's writer. Nothing here imports
rclpy.

:func:`synthetic_run` makes the signals of a run whose metrics are known in closed form (a
sine output with a given amplitude ratio and phase lag, a ramp followed with a given error, a
second-order step response with a given damping); :func:`write_bag` writes any such arrays.
"""

import json
import math
from pathlib import Path
import shutil
import tempfile

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from ..core.friction import friction_torque
from ..core.plant_params import PlantParams
from ..core.signals import make_signal

__all__ = [
    'REFERENCE_LABELS',
    'CONFIG_KEY',
    'SyntheticRun',
    'synthetic_run',
    'closed_loop_run',
    'write_bag',
    'write_offline_suite',
    'main',
]

# Labels of the reference stream written by default (std_msgs/Float64MultiArray, one
# dimension per derivative).
REFERENCE_LABELS = ('r', 'rd', 'rdd', 'rddd')

# rosbag2 custom_data key under which a synthetic bag stores its experiment description.
CONFIG_KEY = 'ehservo.experiment'


class SyntheticRun:
    """
    The arrays of one synthetic run (SI units) and the answer it was built to have.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s] (``start`` added).
    t_ns : numpy.ndarray
        Sample times as int64 ns, exact (what the bag stores).
    r, rd, rdd, rddd : numpy.ndarray
        Reference and its derivatives.
    position, velocity, effort : numpy.ndarray
        Joint states: angle [rad], speed [rad/s], hydraulic torque D_m p_L [N*m].
    command : numpy.ndarray
        Valve command [V].
    friction : numpy.ndarray
        The true friction torque inside ``effort`` [N*m].
    profile : str
        Profile name; ``params`` its parameters (rad, Hz, s).
    expected : dict
        The metrics the run was built to have.

    """

    def __init__(self, **kw):
        """Store the keyword arguments as attributes."""
        self.__dict__.update(kw)


def _second_order_step(t, t0, step, zeta, wn):
    """Unit-damped-oscillator step response, its speed and acceleration (zeta < 1)."""
    tau = np.clip(t - t0, 0.0, None)
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    phi = math.acos(zeta)
    env = np.exp(-zeta * wn * tau)
    k = 1.0 / math.sqrt(1.0 - zeta * zeta)
    y = 1.0 - k * env * np.sin(wd * tau + phi)
    yd = k * wn * env * np.sin(wd * tau)
    ydd = k * wn * env * (wd * np.cos(wd * tau) - zeta * wn * np.sin(wd * tau))
    on = t >= t0
    return step * y * on, step * yd * on, step * ydd * on


def synthetic_run(profile, params, *, duration, rate=1000.0, gain=1.0, lag_deg=0.0,
                  ramp_error=0.0, zeta=0.5, wn=60.0, plant=None, start=0.0):
    """
    Build a run with known metrics.

    Parameters
    ----------
    profile : str
        ``'sine'``, ``'ramp'``, ``'step'`` or ``'chirp'`` (as :func:`core.signals.make_signal`).
    params : dict
        The profile's parameters (rad, Hz, s).
    duration : float
        Length of the run [s].
    rate : float
        Sample rate [Hz].
    gain, lag_deg : float
        Sine and chirp: the output is ``gain`` times the reference, ``lag_deg`` later in phase
        at every frequency (a chirp output is built from the reference's phase, so the lag is
        exact at the instantaneous frequency).
    ramp_error : float
        Ramp: the output lags the reference by this constant angle [rad].
    zeta, wn : float
        Step: damping ratio and natural frequency [rad/s] of the output's response.
    plant : PlantParams, optional
        Plant whose inertia, damping, displacement and friction make the effort (default:
        the reference plant).
    start : float
        Time of the first sample [s] (e.g. a wall-clock epoch for a "real rig" bag).

    """
    plant = plant or PlantParams()
    n = int(round(duration * rate))
    t = np.arange(n) / rate
    sig = make_signal(profile, params)
    ref = sig.evaluate(t)
    r, rd, rdd, rddd = (np.broadcast_to(np.asarray(v, dtype=float), t.shape).copy()
                        for v in (ref.r, ref.rd, ref.rdd, ref.rddd))
    expected = {}
    if profile in ('sine', 'chirp'):
        lag = math.radians(lag_deg)
        offset = float(params.get('offset', 0.0))
        if profile == 'sine':
            w = 2.0 * math.pi * float(params['frequency'])
            a = float(params['amplitude'])
            arg = w * t + float(params.get('phase', 0.0)) - lag
            pos = offset + gain * a * np.sin(arg)
            vel = gain * a * w * np.cos(arg)
            acc = -gain * a * w * w * np.sin(arg)
            expected.update(amplitude_error_pct=100.0 * (gain - 1.0),
                            phase_error_deg=-lag_deg, frequency_hz=float(params['frequency']))
        else:
            psi, dpsi, ddpsi, _ = sig._psi(t)
            a = float(params['amplitude'])
            pos = offset + gain * a * np.sin(psi - lag)
            vel = gain * a * np.cos(psi - lag) * dpsi
            acc = gain * a * (-np.sin(psi - lag) * dpsi ** 2 + np.cos(psi - lag) * ddpsi)
            expected.update(gain=gain, phase_deg=-lag_deg)
    elif profile == 'ramp':
        pos, vel, acc = r - ramp_error, rd.copy(), np.zeros_like(t)
        expected.update(mae=abs(ramp_error), rmse=abs(ramp_error), mse=ramp_error ** 2)
    elif profile == 'step':
        t0 = float(params.get('time', 0.0))
        y, yd, ydd = _second_order_step(t, t0, float(params['amplitude']), zeta, wn)
        pos, vel, acc = float(params.get('offset', 0.0)) + y, yd, ydd
        decay = zeta * math.pi / math.sqrt(1.0 - zeta * zeta)
        expected.update(overshoot_pct=100.0 * math.exp(-decay))
    else:
        raise ValueError(f'synthetic_run: profile {profile!r} is not one of sine, ramp, '
                         'step, chirp')
    hyd = plant.hydraulics
    tf = friction_torque(vel, plant.friction)
    effort = hyd.inertia * acc + hyd.viscous_damping * vel + tf
    # a plausible valve command: proportional to the flow the motion needs
    kq = hyd.rated_flow * math.sqrt(hyd.supply_pressure / hyd.rated_pressure_drop) \
        * hyd.amplifier_gain / hyd.rated_current
    command = np.clip(hyd.displacement * vel / kq, -hyd.command_limit, hyd.command_limit)
    t_ns = int(round(start * 1e9)) + np.round(t * 1e9).astype(np.int64)
    return SyntheticRun(t=t + start, t_ns=t_ns, r=r, rd=rd, rdd=rdd, rddd=rddd, position=pos,
                        velocity=vel, effort=effort, command=command, friction=tf,
                        profile=profile, params=dict(params), expected=expected)


def closed_loop_run(controller, profile, params, *, duration, plant=None, signal=None):
    """
    Run the offline closed loop (``core/closed_loop.py``) and return it as a SyntheticRun.

    ``signal`` (an object with ``evaluate``, e.g. ``core.signals.ShapedSetpoints`` for
    ``profile='setpoint'``) replaces ``make_signal(profile, params)``.

    The joint states are what the controller saw (the plant's sensor model), the effort the
    measured hydraulic torque, the friction the model's torque at the true speed;
    ``expected`` is empty (the answer is whatever the controller achieves).
    """
    from ..core.closed_loop import simulate
    plant = plant or PlantParams()
    sig = make_signal(profile, params) if signal is None else signal
    res = simulate(plant, controller, sig, duration)
    t = np.asarray(res.t)
    omega_true = np.asarray(res.x[0, 1])
    return SyntheticRun(t=t, t_ns=np.round(t * 1e9).astype(np.int64), r=res.r[0],
                        rd=res.rd[0], rdd=res.rdd[0], rddd=res.rddd[0],
                        position=res.angle[0], velocity=res.speed[0], effort=res.torque[0],
                        command=res.u[0], friction=friction_torque(omega_true, plant.friction),
                        profile=profile, params=dict(params), expected={})


def _time(store, ns):
    return store.types['builtin_interfaces/msg/Time'](sec=int(ns // 1_000_000_000),
                                                      nanosec=int(ns % 1_000_000_000))


def _trajectory(types, header, run, k, h):
    """Return the stack's reference message for sample ``k`` (preview ``h`` ahead)."""
    point = types['trajectory_msgs/msg/JointTrajectoryPoint']
    dur = types['builtin_interfaces/msg/Duration']
    r, rd, rdd, rddd = run.r[k], run.rd[k], run.rdd[k], run.rddd[k]
    preview = (r + h * (rd + h * (rdd / 2.0 + h * rddd / 6.0)), rd + h * (rdd + h * rddd / 2.0),
               rdd + h * rddd)
    empty = np.zeros(0)
    p0 = point(positions=np.array([r]), velocities=np.array([rd]),
               accelerations=np.array([rdd]), effort=empty,
               time_from_start=dur(sec=0, nanosec=0))
    p1 = point(positions=np.array([preview[0]]), velocities=np.array([preview[1]]),
               accelerations=np.array([preview[2]]), effort=empty,
               time_from_start=dur(sec=0, nanosec=int(round(h * 1e9))))
    traj = types['trajectory_msgs/msg/JointTrajectory']
    return traj(header=header, joint_names=['axis'], points=[p0, p1])


class _RosbagsSink:
    """The independent writer: ``rosbags.rosbag2.Writer``; configuration in custom_data."""

    def __init__(self, folder, store):
        self.store = store
        self.writer = Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()

    def add(self, topic, msgtype):
        return self.writer.add_connection(topic, msgtype, typestore=self.store)

    def config(self, doc):
        self.writer.set_custom_data(CONFIG_KEY, json.dumps(doc))

    def write(self, handle, ns, data):
        self.writer.write(handle, ns, data)

    def close(self):
        self.writer.close()


class _ProjectSink:
    """
    The project's ``ehservo_ros.bag.BagWriter``; configuration as the recorder stores it.

    The experiment goes in as an ``ehservo run`` experiment file attachment (YAML) and an
    ``ehservo.run`` metadata record naming it.
    """

    def __init__(self, folder, chunk_size, compression):
        from ..bag import BagWriter
        kw = {} if chunk_size is None else {'chunk_size': chunk_size}
        self.writer = BagWriter(folder, compression=compression, **kw)

    def add(self, topic, msgtype):
        self.writer.add_topic(topic, msgtype)
        return topic

    def config(self, doc):
        import yaml
        exp = {'name': 'synthetic', 'profile': doc['profile'], 'signal': doc['params'],
               'controller': doc['controller']}
        name = '/synthetic/config/experiments/synthetic.yaml'
        extra = {k: v for k, v in doc.items() if k not in ('profile', 'params', 'controller')}
        self.writer.add_attachment(name, yaml.safe_dump({'experiment': exp}),
                                   'application/yaml')
        files = [name]
        if extra:
            files.append('/synthetic/params/extra.yaml')
            self.writer.add_attachment(files[-1], yaml.safe_dump(extra), 'application/yaml')
        self.writer.add_metadata('ehservo.run', {'command_line': 'synthetic',
                                                 'config_files': json.dumps(files)})

    def write(self, handle, ns, data):
        self.writer.write(handle, data, ns)

    def close(self):
        self.writer.finish()


def write_bag(path, run, *, controller=None, config=True, reference='trajectory',
              command=True, diagnostics=True, friction_topic=False, bare_mcap=False,
              extra_config=None, writer='rosbags', chunk_size=None, compression=None,
              diagnostic_values=None):
    """
    Write ``run`` as a rosbag2 MCAP bag at ``path``; return the path written.

    Parameters
    ----------
    path : str or pathlib.Path
        The bag folder to create (or, with ``bare_mcap``, the ``.mcap`` file).
    run : SyntheticRun
        The arrays to write.
    controller : str, optional
        Controller kind stored in the configuration and in the diagnostics.
    config : bool
        Store the experiment description (profile, parameters, controller) in the bag.
    reference : {'trajectory', 'multiarray', 'float64', None}
        Reference stream on ``/reference``: the stack's ``JointTrajectory`` convention
        (``points[0]`` = r, r', r'' at the stamp; ``points[1]`` the Taylor preview one step
        ahead), a labelled ``Float64MultiArray`` of r and its derivatives, position-only
        ``Float64``, or none.
    command, diagnostics, friction_topic : bool
        Write ``/valve_command``, ``/diagnostics`` (1 Hz) and ``/plant/friction_torque``.
    bare_mcap : bool
        Write a single ``.mcap`` file (the folder is written, then its file moved out).
    extra_config : dict, optional
        Extra entries for the stored configuration (e.g. a ``plant_node`` parameter set).
    writer : {'rosbags', 'project'}
        ``rosbags.rosbag2.Writer`` (configuration in rosbag2 ``custom_data``), or the
        project's ``ehservo_ros.bag.BagWriter`` (configuration as attachments and an
        ``ehservo.run`` metadata record, as the recorder stores it).
    chunk_size, compression : optional
        Project writer only: chunk size [bytes] and ``'zstd'``/``'lz4'``.
    diagnostic_values : dict, optional
        Further key/values of every diagnostic status (e.g. a trip: ``fault``,
        ``fault_time_s``, as the plant node publishes them).

    """
    path = Path(path)
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    js_t, f64_t = 'sensor_msgs/msg/JointState', 'std_msgs/msg/Float64'
    arr_t, diag_t = 'std_msgs/msg/Float64MultiArray', 'diagnostic_msgs/msg/DiagnosticArray'
    folder = Path(tempfile.mkdtemp(dir=path.parent)) / 'bag' if bare_mcap else path
    ns = np.asarray(run.t_ns, dtype=np.int64)
    if writer == 'rosbags':
        sink = _RosbagsSink(folder, store)
    elif writer == 'project':
        sink = _ProjectSink(folder, chunk_size, compression)
    else:
        raise ValueError(f"write_bag: writer {writer!r} is not one of 'rosbags', 'project'")
    if config:
        doc = {'profile': run.profile, 'params': run.params, 'controller': controller}
        doc.update(extra_config or {})
        sink.config(doc)
    c_js = sink.add('/joint_states', js_t)
    c_cmd = sink.add('/valve_command', f64_t) if command else None
    traj_t = 'trajectory_msgs/msg/JointTrajectory'
    ref_t = {'multiarray': arr_t, 'float64': f64_t, 'trajectory': traj_t}.get(reference)
    c_ref = sink.add('/reference', ref_t) if ref_t else None
    c_fr = sink.add('/plant/friction_torque', f64_t) if friction_topic else None
    c_diag = sink.add('/diagnostics', diag_t) if diagnostics else None
    header, js, f64 = types['std_msgs/msg/Header'], types[js_t], types[f64_t]
    layout = types['std_msgs/msg/MultiArrayLayout'](
        dim=[types['std_msgs/msg/MultiArrayDimension'](label=lab, size=1, stride=1)
             for lab in REFERENCE_LABELS], data_offset=0)
    last_diag = None
    h = float(np.median(np.diff(run.t))) if len(run.t) > 1 else 1e-3
    for k in range(ns.size):
        stamp = _time(store, ns[k])
        t_k = int(ns[k])
        if c_ref is not None:
            if ref_t == arr_t:
                msg = types[arr_t](layout=layout, data=np.array(
                    [run.r[k], run.rd[k], run.rdd[k], run.rddd[k]]))
            elif ref_t == traj_t:
                msg = _trajectory(types, header(stamp=stamp, frame_id=''), run, k, h)
            else:
                msg = f64(data=float(run.r[k]))
            sink.write(c_ref, t_k, store.serialize_cdr(msg, ref_t))
        msg = js(header=header(stamp=stamp, frame_id=''), name=['shaft'],
                 position=np.array([run.position[k]]),
                 velocity=np.array([run.velocity[k]]), effort=np.array([run.effort[k]]))
        sink.write(c_js, t_k, store.serialize_cdr(msg, js_t))
        if c_cmd is not None:
            sink.write(c_cmd, t_k, store.serialize_cdr(f64(data=float(run.command[k])), f64_t))
        if c_fr is not None:
            sink.write(c_fr, t_k, store.serialize_cdr(f64(data=float(run.friction[k])), f64_t))
        if c_diag is not None and (last_diag is None or t_k - last_diag >= 10 ** 9):
            last_diag = t_k
            kv = types['diagnostic_msgs/msg/KeyValue']
            status = types['diagnostic_msgs/msg/DiagnosticStatus'](
                level=0, name='controller_node: loop', message='ok',
                hardware_id='sim', values=[kv(key='controller', value=str(controller)),
                                           kv(key='missed_deadlines', value='0')]
                + [kv(key=str(key), value=str(value))
                   for key, value in (diagnostic_values or {}).items()])
            msg = types[diag_t](header=header(stamp=stamp, frame_id=''), status=[status])
            sink.write(c_diag, t_k, store.serialize_cdr(msg, diag_t))
    sink.close()
    if bare_mcap:
        mcap = next(folder.glob('*.mcap'))
        shutil.move(str(mcap), str(path))
        shutil.rmtree(folder.parent)
    return path


SUITE_FREQUENCIES = (13.0, 14.0, 15.0, 16.0)


def write_offline_suite(out_dir, controllers=('pid', 'smc_paper', 'smc_plus'), *,
                        sine_duration=1.0, ramp_duration=2.0):
    """
    Write the seed's suite, run by the offline closed loop, as one bag per run.

    1 deg sines at 13-16 Hz and the 0.001 deg/s ramp for each controller, named like the
    experiment configurations (``sine_13hz_pid``, ``ramp_pid``, ...), with the experiment
    stored in each bag. The plant starts at rest. Returns the bag paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    deg = math.pi / 180.0
    paths = []
    for ctrl in controllers:
        for f in SUITE_FREQUENCIES:
            run = closed_loop_run(ctrl, 'sine', {'amplitude': deg, 'frequency': f},
                                  duration=sine_duration)
            paths.append(write_bag(out / f'sine_{f:g}hz_{ctrl}', run, controller=ctrl))
        run = closed_loop_run(ctrl, 'ramp', {'rate': 0.001 * deg}, duration=ramp_duration)
        paths.append(write_bag(out / f'ramp_{ctrl}', run, controller=ctrl))
    return paths


def main(argv=None):
    """``python -m ehservo_ros.analysis.synth OUT``: write the offline suite's bags into OUT."""
    import argparse
    parser = argparse.ArgumentParser(
        prog='python -m ehservo_ros.analysis.synth',
        description='Write the seed suite (1 deg sines at 13-16 Hz, 0.001 deg/s ramp) run by '
                    'the offline closed loop as rosbag2 MCAP bags, one per run, for '
                    '`ehservo analyze OUT/*`.')
    parser.add_argument('out', help='folder to create the bags in (must not hold them yet)')
    parser.add_argument('--controllers', nargs='+', default=['pid', 'smc_paper', 'smc_plus'])
    args = parser.parse_args(argv)
    for path in write_offline_suite(args.out, args.controllers):
        print(path)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
