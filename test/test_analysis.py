"""Bag analysis: synthetic bags with known answers, written by rosbags, read back and analysed."""

import json
import math
from pathlib import Path

from ehservo_ros.analysis import (AnalysisError, analyze_bag, analyze_bags, format_bandwidth,
                                  format_comparison, format_table4, format_table5, read_bag,
                                  write_report)
from ehservo_ros.analysis.analyze import bode_estimate
from ehservo_ros.analysis.detect import classify_reference
from ehservo_ros.analysis.synth import synthetic_run, write_bag
from ehservo_ros.analysis.tables import double_ten_bandwidths
from ehservo_ros.bag import BagError
from ehservo_ros.cli import main
from ehservo_ros.core.friction import RAD_TO_DEG
import numpy as np
import pytest

DEG = math.pi / 180.0
PNG = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Write the synthetic bags once for the module; return name -> path."""
    root = tmp_path_factory.mktemp('bags')
    out = {}

    def make(name, profile, params, controller='pid', write_kw=None, **run_kw):
        run = synthetic_run(profile, params, **run_kw)
        out[name] = write_bag(root / name, run, controller=controller, **(write_kw or {}))
        return run

    make('sine_smc', 'sine', {'amplitude': DEG, 'frequency': 13.0}, controller='smc_plus',
         duration=1.0, gain=0.95, lag_deg=3.0)
    make('sine_fail', 'sine', {'amplitude': DEG, 'frequency': 16.0}, duration=1.0,
         gain=0.85, lag_deg=12.0, write_kw={'reference': 'multiarray'})
    # a "real rig" bag: bare .mcap, wall-clock stamps, position-only reference, no stored
    # configuration, no diagnostics: everything detected from the topics and the name
    make('rig_pid.mcap', 'sine', {'amplitude': 0.5 * DEG, 'frequency': 14.0}, duration=1.0,
         gain=1.04, lag_deg=7.5, start=1.7e9,
         write_kw={'config': False, 'reference': 'float64', 'diagnostics': False,
                   'bare_mcap': True})
    make('ramp_pid', 'ramp', {'rate': 0.001 * DEG}, duration=1.0, ramp_error=2e-6)
    make('ramp_topics', 'ramp', {'rate': 0.001 * DEG}, duration=1.0, ramp_error=-3e-6,
         controller='smc_paper', write_kw={'config': False, 'friction_topic': True})
    run = synthetic_run('ramp', {'rate': 0.001 * DEG}, duration=1.0)
    run.velocity[300:400] = 0.0
    out['ramp_creep'] = write_bag(root / 'ramp_creep', run, controller='pid')
    make('step_pid', 'step', {'amplitude': DEG, 'time': 0.1}, duration=1.0, zeta=0.5, wn=60.0)
    make('chirp_pid', 'chirp', {'amplitude': DEG, 'f0': 2.0, 'f1': 20.0, 'duration': 4.0},
         duration=4.0, gain=0.95, lag_deg=4.0, write_kw={'config': False})
    make('plant_cfg', 'sine', {'amplitude': DEG, 'frequency': 13.0}, duration=1.0,
         write_kw={'extra_config': {'plant_node': {'ros__parameters': {
             'hydraulics': {'displacement': 1.0e-4}, 'node_only_topic': '/x'}}}})
    make('plant_bad', 'sine', {'amplitude': DEG, 'frequency': 13.0}, duration=1.0,
         write_kw={'extra_config': {'plant_node': {'ros__parameters': {
             'hydraulics': {'displacement': -1.0}}}}})
    return out


def test_reader_reads_what_rosbags_wrote(bags):
    data = read_bag(bags['sine_smc'])
    assert data.topics['/joint_states'] == ('sensor_msgs/msg/JointState', 1000)
    # the stack's reference convention: JointTrajectory, points[0] = r, r', r''
    assert data.topics['/reference'][0] == 'trajectory_msgs/msg/JointTrajectory'
    js, ref = data.series['joint_states'], data.series['reference']
    assert len(js) == len(ref) == len(data.series['valve_command']) == 1000
    assert set(ref.fields) >= {'r', 'rd', 'rdd'}
    np.testing.assert_array_equal(np.diff(js.t_ns), 1_000_000)
    np.testing.assert_array_equal(ref.t_ns, js.t_ns)
    run = synthetic_run('sine', {'amplitude': DEG, 'frequency': 13.0}, duration=1.0,
                        gain=0.95, lag_deg=3.0)
    np.testing.assert_array_equal(js.fields['position'], run.position)
    np.testing.assert_array_equal(js.fields['effort'], run.effort)
    np.testing.assert_array_equal(ref.fields['r'], run.r)
    np.testing.assert_array_equal(ref.fields['rdd'], run.rdd)
    assert not data.truncated and data.undecoded == 0
    # a labelled Float64MultiArray reference: every label becomes a field
    ref = read_bag(bags['sine_fail']).series['reference']
    assert ref.msgtype == 'std_msgs/msg/Float64MultiArray'
    run = synthetic_run('sine', {'amplitude': DEG, 'frequency': 16.0}, duration=1.0)
    np.testing.assert_array_equal(ref.fields['rddd'], run.rddd)


def test_sine_known_errors_from_stored_configuration(bags):
    a = analyze_bag(bags['sine_smc'])
    assert (a.profile, a.controller) == ('sine', 'smc_plus')
    assert a.sources['profile'].startswith('configuration')
    assert a.sources['controller'].startswith('configuration')
    m = a.metrics
    assert m['frequency_hz'] == 13.0
    assert m['amplitude_error_pct'] == pytest.approx(-5.0, abs=1e-9)
    assert m['phase_error_deg'] == pytest.approx(-3.0, abs=1e-9)
    assert m['double_ten'] is True
    assert m['amplitude_deg'] == pytest.approx(1.0, abs=1e-12)
    # the reference plant carries a 1 deg sine up to about 22 Hz (reference-plant.md sec. 3)
    assert m['envelope_hz'] == pytest.approx(22.0, abs=0.5)


def test_sine_failing_double_ten(bags):
    m = analyze_bag(bags['sine_fail']).metrics
    assert m['amplitude_error_pct'] == pytest.approx(-15.0, abs=1e-9)
    assert m['phase_error_deg'] == pytest.approx(-12.0, abs=1e-9)
    assert m['double_ten'] is False


def test_rig_bag_detected_from_topics(bags):
    a = analyze_bag(bags['rig_pid.mcap'])
    assert a.profile == 'sine' and a.sources['profile'].startswith('topics')
    assert (a.controller, a.sources['controller']) == ('pid', 'bag name')
    assert a.params['frequency'] == pytest.approx(14.0, rel=1e-6)
    assert a.params['amplitude'] == pytest.approx(0.5 * DEG, rel=1e-6)
    assert a.metrics['amplitude_error_pct'] == pytest.approx(4.0, abs=1e-4)
    # a lag of 7.5 deg with the frequency estimated from 1 s of data
    assert a.metrics['phase_error_deg'] == pytest.approx(-7.5, abs=1e-3)
    assert a.series['t'][0] == 0.0 and a.metrics['duration_s'] == pytest.approx(0.999)


def test_controller_from_the_run_folder_name(tmp_path):
    run = synthetic_run('sine', {'amplitude': DEG, 'frequency': 13.0}, duration=1.0)
    folder = tmp_path / '20261213T0800-sine_13hz_smc_paper'
    folder.mkdir()
    bag = write_bag(folder / 'bag', run, config=False, diagnostics=False)
    a = analyze_bag(bag)
    assert (a.controller, a.sources['controller']) == ('smc_paper', "name of the bag's folder")
    assert a.name == '20261213T0800-sine_13hz_smc_paper'


def test_ramp_known_error_in_rad_and_deg(bags):
    a = analyze_bag(bags['ramp_pid'])
    m = a.metrics
    assert (a.profile, m['unit']) == ('ramp', 'rad')
    assert m['mae'] == pytest.approx(2e-6, rel=1e-9)
    assert m['rmse'] == pytest.approx(2e-6, rel=1e-9)
    assert m['mse'] == pytest.approx(4e-12, rel=1e-9)
    assert m['deg']['unit'] == 'deg'
    assert m['deg']['mae'] == pytest.approx(2e-6 * RAD_TO_DEG, rel=1e-9)
    assert m['deg']['mse'] == pytest.approx((2e-6 * RAD_TO_DEG) ** 2, rel=1e-9)
    assert m['rate_deg_s'] == pytest.approx(0.001)
    assert m['creep'] is False
    # steady speed: the torque balance gives back the model friction the effort was built with
    assert m['friction_vs_model_rmse_nm'] < 1e-9


def test_ramp_from_topics_and_true_friction_topic(bags):
    a = analyze_bag(bags['ramp_topics'])
    assert a.profile == 'ramp' and a.sources['profile'].startswith('topics')
    assert a.controller == 'smc_paper' and 'diagnostics' in a.sources['controller']
    assert a.params['rate'] == pytest.approx(0.001 * DEG, rel=1e-9)
    assert a.metrics['mae'] == pytest.approx(3e-6, rel=1e-9)
    assert 'true friction' in a.sources['friction']
    assert a.metrics['friction_vs_model_rmse_nm'] < 1e-9


def test_ramp_creep_detected(bags):
    m = analyze_bag(bags['ramp_creep']).metrics
    assert m['creep'] is True and m['creep_stalls'] == 1 and m['creep_reversals'] == 0


def test_step_known_overshoot(bags):
    a = analyze_bag(bags['step_pid'])
    assert a.profile == 'step'
    expected = 100.0 * math.exp(-0.5 * math.pi / math.sqrt(0.75))
    # sampled at 1 kHz: the peak sample is within (wn dt)^2 of the true peak
    assert a.metrics['overshoot_pct'] == pytest.approx(expected, abs=0.05)
    assert a.metrics['step_time_s'] == pytest.approx(0.1)
    assert a.metrics['settling_time_s'] > a.metrics['rise_time_s'] > 0.0


def test_chirp_bode_and_detection(bags):
    a = analyze_bag(bags['chirp_pid'])
    assert a.profile == 'chirp' and a.sources['profile'].startswith('topics')
    assert a.params['f0'] == pytest.approx(2.0, abs=0.05)
    assert a.params['f1'] == pytest.approx(20.0, abs=0.1)
    b = a.metrics['bode']
    f = np.asarray(b['frequency_hz'])
    inner = (f > 3.0) & (f < 19.0)
    assert np.count_nonzero(inner) > 20
    np.testing.assert_allclose(np.asarray(b['magnitude'])[inner], 0.95, atol=2e-3)
    np.testing.assert_allclose(np.asarray(b['phase_deg'])[inner], -4.0, atol=0.1)
    assert a.metrics['bandwidth_3db_hz'] is None
    assert a.metrics['double_ten_edge_hz'] >= 19.0


def test_bode_of_a_known_first_order_lag():
    fs, n = 1000.0, 8000
    t = np.arange(n) / fs
    rng = np.random.default_rng(1)
    r = rng.standard_normal(n)
    # discrete first-order lag y[k] = a y[k-1] + (1 - a) r[k]
    a = math.exp(-2.0 * math.pi * 10.0 / fs)
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = a * y[k - 1] + (1.0 - a) * r[k]
    b = bode_estimate(t, r, y, f_min=1.0, f_max=40.0)
    f = np.asarray(b['frequency_hz'])
    z = np.exp(-2j * math.pi * f / fs)
    h = (1.0 - a) / (1.0 - a * z)
    np.testing.assert_allclose(b['magnitude'], np.abs(h), rtol=0.05)
    np.testing.assert_allclose(b['phase_deg'], np.degrees(np.angle(h)), atol=3.0)


def test_classify_reference_shapes():
    t = np.arange(2000) / 1000.0
    assert classify_reference(t, np.full(t.shape, 0.3))[0] == 'constant'
    prof, p, _ = classify_reference(t, np.where(t >= 0.5, 0.02, 0.0))
    assert prof == 'step' and p['time'] == pytest.approx(0.5) and p['amplitude'] == 0.02
    prof, p, _ = classify_reference(t, 0.1 + 0.3 * t)
    assert prof == 'ramp' and p['rate'] == pytest.approx(0.3)
    prof, p, _ = classify_reference(t, 0.01 * np.sin(2 * math.pi * 7.3 * t + 0.4))
    assert prof == 'sine' and p['frequency'] == pytest.approx(7.3, rel=1e-6)
    noise = np.random.default_rng(0).standard_normal(t.size)
    assert classify_reference(t, noise)[0] == 'unknown'


@pytest.mark.parametrize('profile, params', [
    ('chirp', {'amplitude': 0.01, 'f0': 1.0, 'f1': 20.0, 'duration': 6.0, 'method': 'log'}),
    ('chirp', {'amplitude': 0.01, 'f0': 1.0, 'f1': 20.0, 'duration': 6.0, 'method': 'linear',
               'phase': 0.4, 'offset': 0.002}),
    ('multisine', {'amplitudes': (0.01, 0.005), 'frequencies': (3.0, 7.5),
                   'phases': (0.0, 1.0)}),
    ('speed_stairs', {'speeds': (0.01, 0.02, -0.01), 'dwell': 1.0, 'transition': 0.2}),
])
def test_classify_reference_every_command_node_profile(profile, params):
    """The other profiles the command node makes, recognised and their values recovered."""
    from ehservo_ros.core.signals import make_signal
    t = np.arange(6001) / 1000.0
    r = make_signal(profile, params).evaluate(t).r
    prof, got, _ = classify_reference(t, r)
    assert prof == profile
    for key, value in params.items():
        if isinstance(value, str):
            assert got[key] == value
        else:
            np.testing.assert_allclose(got[key], value, rtol=1e-6, atol=1e-9)
    again = make_signal(profile, got).evaluate(t).r
    assert np.abs(again - r).max() < 1e-9


@pytest.mark.parametrize('frequency, fade_in', [(15.0, 3.0), (13.0, 3.0), (5.0, 1.5)])
def test_classify_reference_faded_in_sine(frequency, fade_in):
    """The command node's sine with ``fade_in`` (as every shipped sine experiment)."""
    from ehservo_ros.core.signals import Sine
    t = np.arange(1501) / 1000.0
    sig = Sine(amplitude=math.radians(1.0), frequency=frequency, fade_in=fade_in)
    prof, p, how = classify_reference(t, sig.evaluate(t).r)
    assert prof == 'sine' and 'faded-in' in how
    assert p['frequency'] == pytest.approx(frequency, rel=1e-9)
    assert p['fade_in'] == pytest.approx(fade_in, rel=1e-6)
    assert p['amplitude'] == pytest.approx(sig.amplitude, rel=1e-9)


def test_stored_plant_configuration_sets_displacement(bags):
    a = analyze_bag(bags['plant_cfg'])
    assert a.sources['plant'].startswith('configuration')
    assert a.experiment.plant.hydraulics.displacement == 1.0e-4
    np.testing.assert_allclose(a.series['p_load'], a.series['effort'] / 1.0e-4)


def test_bad_stored_plant_configuration_is_refused_with_reason(bags):
    a = analyze_bag(bags['plant_bad'])
    assert a.sources['plant'].startswith('default')
    assert any('displacement' in n and '-1' in n for n in a.notes)
    assert a.metrics['amplitude_error_pct'] == pytest.approx(0.0, abs=1e-9)


def _rechunk(src, dst, chunk_size, attachments=(), metadata=True):
    """Copy an MCAP file record by record with small chunks, adding attachments."""
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import Writer
    with open(src, 'rb') as fin, open(dst, 'wb') as fout:
        writer = Writer(fout, chunk_size=chunk_size)
        writer.start(profile='ros2', library='test')
        for name, text in attachments:
            writer.add_attachment(create_time=0, log_time=0, name=name,
                                  media_type='application/yaml', data=text.encode())
        for rec in StreamReader(fin).records:
            if isinstance(rec, Schema):
                writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                writer.register_channel(rec.topic, rec.message_encoding, rec.schema_id,
                                        rec.metadata)
            elif isinstance(rec, Message):
                writer.add_message(rec.channel_id, rec.log_time, rec.data, rec.publish_time)
            elif isinstance(rec, Metadata) and metadata:
                writer.add_metadata(rec.name, rec.metadata)
        writer.finish()


COMMAND_YAML = """
command_node:
  ros__parameters:
    profile: sine
    sine: {amplitude: 0.017453292519943295, frequency: 13.0}
    ramp: {rate: 1.0e-3}
"""
OVERRIDE_YAML = """
command_node:
  ros__parameters:
    profile: ramp
    ramp.rate: 1.7453292519943296e-05
controller_node:
  ros__parameters:
    kind: smc_paper
plant_node:
  ros__parameters:
    hydraulics: {displacement: 6.0e-5}
"""
EXPERIMENT_YAML = """
experiment:
  name: sine_14hz_pid
  controller: pid
  profile: sine
  signal: {amplitude: 0.017453292519943295, frequency: 14.0}
"""


def test_node_parameter_files_override_in_order(bags, tmp_path):
    # a ramp bag whose stored files say sine first, then ramp (the later file wins, as ROS)
    src = next(Path(bags['ramp_topics']).glob('*.mcap'))
    bag = tmp_path / 'stored.mcap'
    _rechunk(src, bag, 1 << 20, attachments=[('/cfg/command.yaml', COMMAND_YAML),
                                             ('/run/params/command_node.yaml',
                                              OVERRIDE_YAML)])
    a = analyze_bag(bag)
    assert a.profile == 'ramp'
    assert a.sources['profile'] == ('configuration (stored attachment /cfg/command.yaml, '
                                    'attachment /run/params/command_node.yaml)')
    assert a.params['rate'] == pytest.approx(0.001 * DEG)
    assert a.params['start'] == 0.0  # filled in from the signal's defaults
    assert (a.controller, a.experiment.plant.hydraulics.displacement) == ('smc_paper', 6e-5)
    assert a.sources['plant'].startswith('configuration')
    assert a.metrics['mae'] == pytest.approx(3e-6, rel=1e-9)


def test_experiment_file_over_the_base_parameter_files(bags, tmp_path):
    # as `ehservo run` stores them: the experiment file, then the nodes' base files (which
    # name other defaults); the runner applies the experiment on top
    src = next(Path(bags['ramp_topics']).glob('*.mcap'))
    bag = tmp_path / 'run.mcap'
    base = COMMAND_YAML + 'controller_node:\n  ros__parameters:\n    kind: smc_plus\n'
    experiment = """
experiment:
  name: ramp_pid
  controller: pid
  profile: ramp
  signal: {rate: 1.7453292519943296e-05}
  overrides:
    plant_node: {hydraulics.displacement: 4.0e-5}
"""
    _rechunk(src, bag, 1 << 20, attachments=[('/x/ramp_pid.yaml', experiment),
                                             ('/x/base.yaml', base)])
    a = analyze_bag(bag)
    assert (a.profile, a.controller) == ('ramp', 'pid')
    assert a.params['rate'] == pytest.approx(0.001 * DEG)
    assert a.sources['controller'] == ('configuration (stored attachment /x/base.yaml, '
                                       'attachment /x/ramp_pid.yaml)')
    assert a.experiment.plant.hydraulics.displacement == 4.0e-5


def test_experiment_file_attachment(bags, tmp_path):
    src = next(Path(bags['rig_pid.mcap']).parent.glob('rig_pid.mcap'))
    bag = tmp_path / 'exp.mcap'
    _rechunk(src, bag, 1 << 20, attachments=[('sine_14hz_pid.yaml', EXPERIMENT_YAML)])
    a = analyze_bag(bag)
    assert a.sources['profile'] == 'configuration (stored attachment sine_14hz_pid.yaml)'
    assert (a.profile, a.params['frequency'], a.controller) == ('sine', 14.0, 'pid')
    assert a.metrics['amplitude_error_pct'] == pytest.approx(4.0, abs=1e-9)
    assert a.metrics['phase_error_deg'] == pytest.approx(-7.5, abs=1e-9)


def test_truncated_bag_is_read_up_to_last_record(bags, tmp_path):
    whole = tmp_path / 'whole.mcap'
    _rechunk(next(Path(bags['sine_smc']).glob('*.mcap')), whole, 16384)
    assert analyze_bag(whole).metrics['truncated'] is False
    src = whole.read_bytes()
    cut = tmp_path / 'cut_smc_plus.mcap'
    cut.write_bytes(src[:int(len(src) * 0.8)])
    a = analyze_bag(cut)
    assert a.metrics['truncated'] is True and any('footer' in n for n in a.notes)
    assert 300 < a.metrics['samples'] < 1000
    # rosbags writes the configuration (rosbag2 metadata record) at close: cut off with the
    # footer, so the experiment and the controller come from the topics
    assert a.sources['profile'].startswith('topics')
    assert a.controller == 'smc_plus' and a.sources['controller'].startswith('topics')
    assert a.metrics['frequency_hz'] == pytest.approx(13.0, rel=1e-7)
    assert a.metrics['amplitude_error_pct'] == pytest.approx(-5.0, abs=1e-6)
    assert a.metrics['phase_error_deg'] == pytest.approx(-3.0, abs=1e-5)


def test_not_a_bag(tmp_path):
    with pytest.raises(AnalysisError, match='no such bag'):
        read_bag(tmp_path / 'missing')
    with pytest.raises(AnalysisError, match='no .mcap file'):
        read_bag(tmp_path)
    other = tmp_path / 'x.db3'
    other.write_bytes(b'')
    with pytest.raises(AnalysisError, match='not an .mcap file'):
        read_bag(other)
    # one name, one class: the analysis error is a ValueError, bag I/O errors are OSErrors
    assert issubclass(AnalysisError, ValueError)
    assert not issubclass(AnalysisError, BagError) and not issubclass(BagError, AnalysisError)


def test_bag_without_joint_states(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / 'b', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/valve_command', 'std_msgs/msg/Float64', typestore=store)
        w.write(c, 1, store.serialize_cdr(store.types['std_msgs/msg/Float64'](data=1.0),
                                          'std_msgs/msg/Float64'))
    with pytest.raises(AnalysisError, match='no joint states.*/valve_command'):
        read_bag(tmp_path / 'b')


def test_tables_beside_the_paper(bags):
    analyses = analyze_bags([bags['sine_smc'], bags['sine_fail'], bags['ramp_pid']])
    t4 = format_table4(analyses)
    # 13 Hz SMC: the paper's 3.5 % / 1.872 deg; 16 Hz PID: 20 % / 5.937 deg
    row13 = next(line for line in t4.splitlines() if line.startswith('| 13.00'))
    assert '| smc_plus |' in row13 and '| 3.5 |' in row13 and '| 1.872 |' in row13
    assert '| -5.00 |' in row13 and '| -3.000 |' in row13
    row16 = next(line for line in t4.splitlines() if line.startswith('| 16.00'))
    assert '| 20.0 |' in row16 and '| 5.937 |' in row16 and '| no |' in row16
    t5 = format_table5(analyses)
    assert '6.8143e-07' in t5 and '2.9915e-07' in t5
    assert '| MAE | rad | 2.0000e-06 |' in t5
    assert format_table5(analyses[:2]) == ''
    bw = format_bandwidth(analyses)
    assert '| smc_plus | 1.000 | 13 | 13 | 15 | 22.2 |' in bw
    assert '| pid | 1.000 | 0 | 16 | 13 | 22.2 |' in bw
    cmp = format_comparison(analyses)
    assert cmp.splitlines()[0] == '| metric | sine_smc | sine_fail | ramp_pid |'


def test_report_files_and_pngs(bags, tmp_path):
    analyses = analyze_bags([bags['sine_smc'], bags['chirp_pid']])
    report = write_report(analyses, tmp_path / 'rep')
    text = report.read_text()
    assert 'Table 4 style' in text and 'Bode' in text
    for name in ('reference', 'error', 'command', 'pressure', 'friction'):
        png = tmp_path / 'rep' / 'sine_smc' / f'{name}.png'
        assert png.read_bytes()[:8] == PNG, name
        assert f'](sine_smc/{name}.png)' in text
    bode = tmp_path / 'rep' / 'chirp_pid' / 'bode.png'
    assert bode.read_bytes()[:8] == PNG
    import matplotlib.image
    img = matplotlib.image.imread(bode)
    assert img.shape[0] > 200 and img.shape[1] > 400
    stored = json.loads((tmp_path / 'rep' / 'metrics.json').read_text())
    assert [s['name'] for s in stored] == ['sine_smc', 'chirp_pid']


def test_cli_json_and_comparison(bags, tmp_path, capsys):
    code = main(['analyze', str(bags['sine_smc']), str(bags['ramp_pid']), '--json',
                 '--out', str(tmp_path / 'out'), '--no-plots'])
    assert code == 0
    objs = json.loads(capsys.readouterr().out)
    assert [o['profile'] for o in objs] == ['sine', 'ramp']
    for key in ('bag', 'controller', 'profile', 'frequency_hz', 'amplitude_error_pct',
                'phase_error_deg', 'double_ten'):
        assert key in objs[0]
    for key in ('mse', 'mae', 'rmse', 'mape', 'unit', 'creep'):
        assert key in objs[1]
    assert objs[0]['amplitude_error_pct'] == pytest.approx(-5.0, abs=1e-9)
    assert (tmp_path / 'out' / 'report.md').is_file()
    code = main(['analyze', str(bags['sine_smc']), str(bags['sine_fail']), '--no-report'])
    out = capsys.readouterr().out
    assert code == 0 and '| metric | sine_smc | sine_fail |' in out and 'Table 4' in out


def test_cli_default_report_beside_the_bag(bags, capsys):
    assert main(['analyze', str(bags['step_pid']), '--no-plots']) == 0
    out = capsys.readouterr().out
    assert (Path(bags['step_pid']).parent / 'step_pid_analysis' / 'report.md').is_file()
    assert 'Step response' in out


def test_cli_bad_input_keeps_going(bags, tmp_path, capsys):
    code = main(['analyze', str(tmp_path / 'nope'), str(bags['sine_smc']), '--json',
                 '--no-report'])
    captured = capsys.readouterr()
    assert code == 1 and 'no such bag' in captured.err
    assert [o['name'] for o in json.loads(captured.out)] == ['sine_smc']
    assert main(['analyze', str(bags['sine_smc']), '--topic', 'nonsense']) == 2
    assert 'ROLE=/topic' in capsys.readouterr().err


def test_joint_states_only_still_reports(tmp_path):
    run = synthetic_run('sine', {'amplitude': DEG, 'frequency': 13.0}, duration=0.5)
    bag = write_bag(tmp_path / 'js_only', run, config=False, reference=None, command=False,
                    diagnostics=False)
    a = analyze_bag(bag)
    assert a.profile == 'unknown' and a.controller == 'unknown'
    assert any('no reference' in n for n in a.notes)
    assert 'amplitude_error_pct' not in a.metrics and a.metrics['samples'] == 500
    written = write_report([a], tmp_path / 'rep')
    assert (tmp_path / 'rep' / 'js_only' / 'pressure.png').is_file()
    assert not (tmp_path / 'rep' / 'js_only' / 'reference.png').exists()
    assert 'no reference' in written.read_text()


def test_too_short_for_a_sine_fit_is_a_note_not_a_crash(tmp_path):
    run = synthetic_run('sine', {'amplitude': DEG, 'frequency': 13.0}, duration=0.05)
    a = analyze_bag(write_bag(tmp_path / 'short', run, controller='pid'))
    assert a.profile == 'sine' and 'amplitude_error_pct' not in a.metrics
    assert any(n.startswith('sine metrics not computed') for n in a.notes)


def test_closed_loop_bag_matches_the_core_on_the_arrays(tmp_path):
    """A run of the offline closed loop, bagged and analysed, gives the core's own numbers."""
    from ehservo_ros.analysis.synth import closed_loop_run
    from ehservo_ros.core.metrics import tracking_error_at
    for ctrl in ('smc_plus', 'pid'):
        run = closed_loop_run(ctrl, 'sine', {'amplitude': DEG, 'frequency': 14.0},
                              duration=1.0)
        direct = tracking_error_at(run.t, run.r, run.position, 14.0, settle_periods=5.0)
        m = analyze_bag(write_bag(tmp_path / f'cl_{ctrl}', run, controller=ctrl)).metrics
        assert m['amplitude_error_pct'] == pytest.approx(direct.amplitude_error_pct,
                                                         abs=1e-9)
        assert m['phase_error_deg'] == pytest.approx(direct.phase_error_deg, abs=1e-9)
        assert m['distortion_pct'] == pytest.approx(
            100.0 * direct.out_fit.residual_rms / direct.ref_fit.amplitude, rel=1e-9)
        if ctrl == 'smc_plus':
            assert m['passes'] is True and m['saturated_pct'] == 0.0
        else:
            # the paper's PID gains on this plant: a limit cycle banging the valve
            assert m['passes'] is False and m['saturated_pct'] > 50.0


def test_project_writer_bag_compressed_and_killed(tmp_path):
    """A bag from the project's BagWriter (zstd chunks), whole and as kill -9 leaves it."""
    run = synthetic_run('sine', {'amplitude': DEG, 'frequency': 15.0}, duration=1.0,
                        gain=1.02, lag_deg=6.0)
    bag = write_bag(tmp_path / 'proj', run, controller='smc_plus', writer='project',
                    compression='zstd', chunk_size=16384,
                    extra_config={'plant_node': {'ros__parameters': {
                        'hydraulics': {'displacement': 5.5e-5}}}})
    a = analyze_bag(bag)
    assert a.sources['profile'].startswith('configuration (stored attachment ')
    assert (a.profile, a.controller, a.metrics['truncated']) == ('sine', 'smc_plus', False)
    assert a.experiment.plant.hydraulics.displacement == 5.5e-5
    assert a.metrics['amplitude_error_pct'] == pytest.approx(2.0, abs=1e-9)
    assert a.metrics['phase_error_deg'] == pytest.approx(-6.0, abs=1e-9)
    # kill -9: no metadata.yaml, the MCAP cut inside a chunk, no summary
    (bag / 'metadata.yaml').unlink()
    mcap = next(bag.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:int(mcap.stat().st_size * 0.7)])
    a = analyze_bag(bag)
    assert a.metrics['truncated'] is True and 300 < a.metrics['samples'] < 1000
    # the recorder stores the configuration first: it survives the cut
    assert a.sources['profile'].startswith('configuration (stored attachment ')
    assert a.metrics['amplitude_error_pct'] == pytest.approx(2.0, abs=1e-9)
    assert a.metrics['phase_error_deg'] == pytest.approx(-6.0, abs=1e-9)


def test_a_zero_header_stamp_counts_when_the_topic_has_stamps():
    from ehservo_ros.analysis.bagdata import _series_times
    # a lockstep plant stamps its first state t = 0; its log time may be a later sim time
    assert _series_times([0, 1000, 2000], [1000, 1000, 2000]) == [0, 1000, 2000]
    # a publisher that never fills its stamps: log times
    assert _series_times([0, 0, 0], [5, 6, 7]) == [5, 6, 7]
    assert _series_times([None, None], [5, 6]) == [5, 6]


def test_tripped_and_stopped_runs_are_marked_with_empty_metrics(tmp_path):
    # issue 13.3: an output that stopped (plant tripped) must not print a phase
    run = synthetic_run('sine', {'amplitude': DEG, 'frequency': 15.0}, duration=1.0,
                        gain=0.004, lag_deg=-170.0)
    tripped = write_bag(tmp_path / 'sine_15hz_pid_trip', run, controller='pid',
                        diagnostic_values={'fault': 'overpressure', 'fault_time_s': '0.4125'})
    stopped = write_bag(tmp_path / 'sine_15hz_pid_stop', run, controller='pid')
    ok_run = synthetic_run('sine', {'amplitude': DEG, 'frequency': 15.0}, duration=1.0,
                           gain=0.95, lag_deg=3.0)
    ok = write_bag(tmp_path / 'sine_15hz_smc', ok_run, controller='smc_paper',
                   diagnostic_values={'fault': 'none', 'fault_time_s': ''})
    ramp = synthetic_run('ramp', {'rate': 0.001 * DEG}, duration=1.0)
    ramp_bag = write_bag(tmp_path / 'ramp_pid_trip', ramp, controller='pid',
                         diagnostic_values={'fault': 'following_error',
                                            'fault_time_s': '0.25'})
    a_trip, a_stop, a_ok, a_ramp = (analyze_bag(b) for b in (tripped, stopped, ok, ramp_bag))
    assert a_trip.metrics['status'] == 'tripped: overpressure at t = 0.4125 s'
    assert a_stop.metrics['status'].startswith('invalid: output stopped')
    assert a_ok.metrics['status'] == 'ok' and a_ok.metrics['valid'] is True
    assert a_ok.metrics['phase_error_deg'] == pytest.approx(-3.0, abs=1e-9)
    for a in (a_trip, a_stop):
        m = a.metrics
        assert m['valid'] is False and m['passes'] is False and m['double_ten'] is False
        assert m['amplitude_error_pct'] is None and m['phase_error_deg'] is None
        assert a.to_dict()['phase_error_deg'] is None
    assert a_ramp.metrics['status'] == 'tripped: following_error at t = 0.2500 s'
    assert a_ramp.metrics['rmse'] is None and a_ramp.metrics['deg'] is None
    table4 = format_table4([a_trip, a_stop, a_ok])
    rows = {line.split('|')[2].strip() + line.split('|')[-2]: line
            for line in table4.splitlines() if line.startswith('| 15.00')}
    trip_row = next(r for r in rows.values() if 'tripped' in r)
    cells = [c.strip() for c in trip_row.split('|')]
    assert 'tripped: overpressure at t = 0.4125 s' in cells
    # amplitude error, phase error and distortion are empty, never a number
    assert cells[4] == '-' and cells[6] == '-' and cells[10] == '-'
    assert 'no (invalid run)' in cells
    table5 = format_table5([a_ramp])
    run_row = next(line for line in table5.splitlines() if line.startswith('| run'))
    assert 'tripped: following_error at t = 0.2500 s' in run_row
    rmse_row = next(line for line in table5.splitlines() if line.startswith('| RMSE | rad'))
    assert rmse_row.split('|')[3].strip() == '-'
    # a tripped run does not count as passing in the bandwidth
    assert double_ten_bandwidths([a_trip])[('pid', 1.0)][0] == 0.0


# -- the command node's setpoint profile (issue 13 part 4) ------------------------------------

SETPOINT_CASES = [
    # targets, times, duration, limits, initial
    ((0.5, -0.3, 0.0), (0.1, 2.0, 4.0), 5.0, {}, 0.0),
    # the target arrived before the first reference: the move starts at the first sample
    ((0.3,), (0.0,), 1.0, {}, 0.1),
    ((0.02, 0.5), (0.05, 0.5), 1.2, {'max_speed': 2.0, 'max_accel': 50.0, 'max_jerk': 3000.0},
     0.0),
    # a short move that reaches neither the speed nor the acceleration limit
    ((0.01, -0.01, 0.2), (0.2, 0.8, 1.0), 2.0, {'max_speed': 0.5}, -0.2),
]


def _shaped_reference(targets, times, duration, limits, initial):
    from ehservo_ros.core.signals import ShapedSetpoints, ShaperParams
    sig = ShapedSetpoints(targets, times, duration, params=ShaperParams(**limits),
                          initial=initial)
    # relative times as the analysis makes them: integer ns stamps, then seconds
    t = (np.arange(int(round(duration / 1e-3)) + 1) * 1_000_000) * 1e-9
    return sig, t, sig.evaluate(t).r


@pytest.mark.parametrize('targets, times, duration, limits, initial', SETPOINT_CASES)
def test_classify_reference_setpoint_moves(targets, times, duration, limits, initial):
    """Shaped moves of the core's shaper: targets, move times, limits and start recovered."""
    from ehservo_ros.core.signals import ShapedSetpoints, ShaperParams
    _, t, r = _shaped_reference(targets, times, duration, limits, initial)
    prof, p, how = classify_reference(t, r)
    assert prof == 'setpoint' and 'shaped moves' in how
    assert p['targets'] == targets
    np.testing.assert_allclose(p['times'], times, rtol=0, atol=1e-12)
    expected = ShaperParams(**limits)
    for key in ('max_speed', 'max_accel', 'max_jerk', 'dt'):
        assert p[key] == getattr(expected, key), key
    assert p['initial'] == pytest.approx(initial, abs=1e-12)
    assert p['last_target_seen'] is True and p['residual'] == 0.0
    again = ShapedSetpoints(p['targets'], p['times'], duration,
                            params=ShaperParams(**{k: p[k] for k in (
                                'max_speed', 'max_accel', 'max_jerk', 'dt')}),
                            initial=p['initial']).evaluate(t).r
    assert np.array_equal(again, r)


def test_classify_reference_setpoint_move_under_way_at_the_end():
    """A move cut by the end of the record: its target by bisection once braking shows."""
    _, t, r = _shaped_reference((0.5,), (0.1,), 0.62, {}, 0.0)   # braking from ~0.57 s
    prof, p, _ = classify_reference(t, r)
    assert prof == 'setpoint' and p['last_target_seen'] is True
    assert p['targets'][0] == pytest.approx(0.5, abs=1e-9)
    _, t, r = _shaped_reference((0.5,), (0.1,), 0.4, {}, 0.0)    # still cruising
    prof, p, _ = classify_reference(t, r)
    assert prof == 'setpoint' and p['last_target_seen'] is False
    # only a bound: the nearest target consistent with the record
    assert r[-1] < p['targets'][0] < 0.5


def test_classify_reference_not_a_setpoint_stays_unknown():
    """Rests joined by smooth (not jerk-limited) moves, and a retarget under way, are not."""
    t = np.arange(3001) / 1000.0
    r = np.zeros_like(t)
    for t0, dy in ((0.2, 0.3), (1.2, -0.5), (2.2, 0.1)):
        s = np.clip((t - t0) / 0.4, 0.0, 1.0)
        r = r + dy * 0.5 * (1.0 - np.cos(math.pi * s))
    prof, _, how = classify_reference(t, r)
    assert prof == 'unknown', how
    # the shaper's, but not from rest at the start: its second step is not 8 times its first
    _, t, r = _shaped_reference((0.3,), (0.5,), 1.5, {}, 0.0)
    assert classify_reference(t[400:] - t[400], r[400:] + 0.002 * (t[400:] - t[400]))[0] \
        != 'setpoint'


def test_classify_reference_setpoint_target_replaced_under_way():
    """``ehservo setpoint 0.3``, then ``0.1`` while the move brakes: both targets recovered."""
    from ehservo_ros.core.signals import ShapedSetpoints, ShaperParams
    _, t, r = _shaped_reference((0.3, 0.1), (0.1, 0.42), 1.2, {}, 0.0)
    prof, p, _ = classify_reference(t, r)
    assert prof == 'setpoint'
    assert p['overtaken'] == (True, False) and p['targets'][1] == 0.1
    # the first is known as far as the reference shows it (it was braking for it)
    assert p['targets'][0] == pytest.approx(0.3, abs=1e-9)
    # the replacement at the latest step that gives the same reference
    assert 0.42 <= p['times'][1] <= 0.5
    again = ShapedSetpoints(p['targets'], p['times'], 1.2, params=ShaperParams(),
                            initial=0.0).evaluate(t).r
    assert np.abs(again - r).max() <= 1e-12 * np.ptp(r)


def test_setpoint_bag_from_topics_like_its_configuration(tmp_path):
    """A closed-loop setpoint run bagged with and without its configuration: one table row."""
    from ehservo_ros.analysis import format_setpoints
    from ehservo_ros.analysis.synth import closed_loop_run
    targets, times, limits = (0.2, -0.1), (0.05, 0.8), {'max_speed': 0.6, 'max_jerk': 900.0}
    sig, _, _ = _shaped_reference(targets, times, 1.6, limits, 0.0)
    run = closed_loop_run('smc_plus', 'setpoint', {}, duration=1.6, signal=sig)
    command = {'command_node': {'ros__parameters': {
        'profile': 'setpoint', 'setpoint': {**limits, 'initial': 0.0},
        'node': {'step': 0.001}}}}
    stored = analyze_bag(write_bag(tmp_path / 'cfg_smc_plus', run, controller='smc_plus',
                                   extra_config=command))
    bare = analyze_bag(write_bag(tmp_path / 'bare_smc_plus', run, config=False,
                                 diagnostics=False))
    assert stored.sources['profile'].startswith('configuration')
    assert 'moves from the reference topic' in stored.sources['profile']
    assert bare.sources['profile'].startswith('topics (shaped moves')
    assert stored.profile == bare.profile == 'setpoint'
    for key in ('targets', 'times', 'max_speed', 'max_accel', 'max_jerk', 'dt', 'initial'):
        assert stored.params[key] == bare.params[key], key
    assert bare.params['targets'] == targets
    rows = [format_setpoints([a]).splitlines()[-1].split('|')[2:] for a in (stored, bare)]
    assert rows[0] == rows[1]
    m = bare.metrics
    assert len(m['moves']) == 2 and m['max_settling_time_s'] is not None
    assert [mv['target_rad'] for mv in m['moves']] == list(targets)
    # the smc_plus tracks a shaped move closely: no overshoot to speak of, settled
    assert m['max_overshoot_pct'] < 5.0 and abs(m['final_error_rad']) < 1e-3


def test_step_at_time_zero_from_topics_like_its_configuration(tmp_path):
    """A ``Step`` at its default time 0: the reference is constant, the joint states step."""
    from ehservo_ros.analysis.tables import format_steps
    run = synthetic_run('step', {'amplitude': DEG}, duration=1.0, zeta=0.5, wn=60.0)
    stored = analyze_bag(write_bag(tmp_path / 'cfg_pid', run, controller='pid'))
    bare = analyze_bag(write_bag(tmp_path / 'bare_pid', run, controller='pid', config=False))
    assert stored.profile == bare.profile == 'step'
    assert 'a step at t = 0' in bare.sources['profile']
    assert bare.params['time'] == 0.0 and bare.params['amplitude'] == pytest.approx(DEG)
    for key in ('step_rad', 'rise_time_s', 'overshoot_pct', 'settling_time_s'):
        assert bare.metrics[key] == stored.metrics[key], key
    rows = [format_steps([a]).splitlines()[-1].split('|')[2:] for a in (stored, bare)]
    assert rows[0] == rows[1]
    # the axis already there: a constant reference stays a constant
    run.position[:] = DEG
    held = analyze_bag(write_bag(tmp_path / 'held_pid', run, controller='pid', config=False))
    assert held.profile == 'constant'


def test_realtime_setpoint_bag_on_the_reference_samples(tmp_path):
    """
    A real-time bag: wall-clock stamps that jitter, one reference per shaper step.

    The joint-state time base is not uniform, so the moves are recovered on the reference's
    own samples (the k-th is the shaper's k-th step); the times are their stamps.
    """
    from ehservo_ros.analysis import format_setpoints
    from ehservo_ros.analysis.synth import closed_loop_run
    targets, times, limits = (0.25, 0.05), (0.1, 0.9), {'max_speed': 0.7}
    sig, _, _ = _shaped_reference(targets, times, 1.5, limits, 0.0)
    run = closed_loop_run('smc_plus', 'setpoint', {}, duration=1.5, signal=sig)
    jitter = np.random.default_rng(3).integers(-150_000, 150_000, run.t_ns.size)
    run.t_ns = 1_797_000_000_000_000_000 + np.arange(run.t_ns.size) * 1_000_000 + jitter
    run.t = run.t_ns * 1e-9
    command = {'command_node': {'ros__parameters': {
        'profile': 'setpoint', 'setpoint': {**limits, 'initial': 0.0},
        'node': {'step': 0.001, 'mode': 'realtime'}}}}
    stored = analyze_bag(write_bag(tmp_path / 'rt_smc_plus', run, controller='smc_plus',
                                   extra_config=command))
    bare = analyze_bag(write_bag(tmp_path / 'rt_bare_smc_plus', run, config=False,
                                 reference='float64'))
    rel = (run.t_ns - run.t_ns[0]) * 1e-9
    assert classify_reference(rel, run.r)[0] != 'setpoint'
    assert stored.profile == bare.profile == 'setpoint'
    assert stored.params['targets'] == bare.params['targets'] == targets
    expected = tuple(int(run.t_ns[round(x / 1e-3)] - run.t_ns[0]) / 1e9 for x in times)
    assert stored.params['times'] == bare.params['times'] == expected
    assert bare.params['max_speed'] == 0.7 and bare.params['dt'] == 0.001
    rows = [format_setpoints([a]).splitlines()[-1].split('|')[2:] for a in (stored, bare)]
    assert rows[0] == rows[1]
