"""Sweeps: Table-4 rows in one batch, double ten at 15 Hz for composite+, ramp creep, CLI."""

import contextlib
import io
import json

from ehservo_ros.cli import main
from ehservo_ros.core.paramspec import ParameterError, update
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.sweep import config_for, ramp_study, sine_sweep
import pytest


def test_smc_plus_meets_double_ten_at_15_hz_in_one_batch_with_others():
    out = sine_sweep(['smc_plus', 'smc_paper'], [13.0, 15.0])
    plus = out['smc_plus']
    assert [r.frequency_hz for r in plus] == [13.0, 15.0]
    for row in plus:
        assert abs(row.amplitude_error_pct) < 10.0 and abs(row.phase_error_deg) < 10.0
        assert row.passes and row.distortion_pct < 10.0 and row.saturated_pct == 0.0
    # columns are independent: the same controller alone gives the same row
    alone = sine_sweep('smc_paper', [13.0, 15.0])['smc_paper']
    for a, b in zip(alone, out['smc_paper']):
        assert a.amplitude_error_pct == pytest.approx(b.amplitude_error_pct, rel=1e-6)
        assert a.phase_error_deg == pytest.approx(b.phase_error_deg, rel=1e-6)


def test_composite_plus_beats_paper_smc_at_20_hz():
    out = sine_sweep(['smc_plus', 'smc_paper'], [20.0])
    assert abs(out['smc_plus'][0].amplitude_error_pct) < \
        abs(out['smc_paper'][0].amplitude_error_pct)


def test_a_limit_cycle_does_not_pass_double_ten():
    # the paper's PID gains, read as V/rad, limit-cycle on the reference plant
    row = sine_sweep('pid', [5.0])['pid'][0]
    assert row.distortion_pct > 10.0 and not row.passes


def test_bad_sweep_input_is_refused():
    with pytest.raises(ParameterError, match='frequencies'):
        sine_sweep('smc_plus', [0.0])
    with pytest.raises(ParameterError, match='controller'):
        sine_sweep('lqr', [1.0])
    with pytest.raises(ParameterError, match='amplitude_deg'):
        sine_sweep('smc_plus', [1.0], amplitude_deg=-1.0)


def test_ramp_without_creep_with_friction_feedforward_and_stall_without():
    rows = ramp_study(['smc_paper', 'smc_plus'], duration=1.0, skip_time=0.4)
    paper_on, paper_off, plus_on, plus_off = rows
    assert [(r.controller, r.friction_feedforward) for r in rows] == [
        ('smc_paper', True), ('smc_paper', False), ('smc_plus', True), ('smc_plus', False)]
    for on in (paper_on, plus_on):
        assert not on.creep and on.reversals == 0 and on.stalls == 0
        assert 0.9 < on.min_speed_ratio and on.max_speed_ratio < 1.1
        assert on.unit == 'deg'
    # without it the paper gains never break the friction loose: a stall
    assert paper_off.creep and paper_off.stalls > 0
    assert paper_off.rmse > 10 * paper_on.rmse and plus_off.rmse > 10 * plus_on.rmse


def test_cli_json_has_the_documented_keys():
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(['sweep', '--controller', 'smc_plus', '--f-min', '14', '--f-max', '15',
                     '--json'])
    assert code == 0
    data = json.loads(buf.getvalue())
    assert {'controller', 'amplitude_deg', 'bandwidth_hz', 'f_limit_hz', 'rows'} <= set(data)
    assert 21.0 < data['f_limit_hz'] < 23.0  # reference-plant.md sec. 3: about 22 Hz
    assert data['controller'] == 'smc_plus' and data['amplitude_deg'] == 1.0
    assert data['bandwidth_hz'] == 15.0
    assert [r['frequency_hz'] for r in data['rows']] == [14.0, 15.0]
    for row in data['rows']:
        assert {'frequency_hz', 'amplitude_error_pct', 'phase_error_deg'} <= set(row)


def test_cli_bad_amplitude_exits_with_error():
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(['sweep', '--amplitude-deg', '-2', '--f-min', '5', '--f-max', '5'])
    assert code == 2 and 'amplitude_deg' in buf.getvalue()


def test_each_composite_plus_compensation_is_a_measured_gain_at_20_hz():
    cfgs = [config_for('smc_plus'),
            config_for('smc_plus', **{'smc_plus.orifice_compensation': False}),
            config_for('smc_plus', **{'smc_plus.valve_compensation': False})]
    rows = [r[0] for r in sine_sweep(cfgs, [20.0]).values()]

    def size(row):
        return abs(row.amplitude_error_pct) + abs(row.phase_error_deg)

    full, no_orifice, no_valve = rows
    assert size(full) < 0.5 * size(no_orifice)
    assert size(full) < 0.8 * size(no_valve)


def test_cli_set_and_plant_set_overrides():
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(['sweep', '--controller', 'smc_plus', '--f-min', '20', '--f-max', '20',
                     '--set', 'smc_plus.orifice_compensation=false',
                     '--plant-set', 'hydraulics.bulk_modulus=5.6e8', '--json'])
    assert code == 0
    row = json.loads(buf.getvalue())['rows'][0]
    alone = sine_sweep(config_for('smc_plus', **{'smc_plus.orifice_compensation': False}),
                       [20.0], plant_params=update(PlantParams(),
                                                   {'hydraulics.bulk_modulus': 5.6e8}),
                       model_params=PlantParams())['smc_plus'][0]
    assert row['amplitude_error_pct'] == pytest.approx(alone.amplitude_error_pct, rel=1e-9)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(['sweep', '--set', 'smc_plus.c9=1', '--f-min', '5', '--f-max', '5'])
    assert code == 2 and 'smc_plus.c9' in buf.getvalue()
