"""Parameter files and validation: one source of truth, clear errors."""

from dataclasses import dataclass
from pathlib import Path

from ehservo_ros.core.paramspec import load_params, param, ParameterError, to_flat
from ehservo_ros.core.plant_params import load_plant_params, PlantParams
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_shipped_plant_yaml_is_the_reference_plant():
    loaded, default = to_flat(load_plant_params(CONFIG / 'plant.yaml')), to_flat(PlantParams())
    text = {k for k, v in default.items() if isinstance(v, str)}
    assert {k: loaded[k] for k in text} == {k: default[k] for k in text}
    assert {k: v for k, v in loaded.items() if k not in text} == pytest.approx(
        {k: v for k, v in default.items() if k not in text}, rel=1e-12)


@pytest.mark.parametrize('text, words', [
    ('hydraulics:\n  oil_volume: -4.0e-4', ['hydraulics.oil_volume', '-0.0004', '0 < value']),
    ('hydraulics:\n  displacement: 0.0', ['hydraulics.displacement', '0.0', '0 < value']),
    ('hydraulics:\n  inertia: .nan', ['hydraulics.inertia', 'nan', 'finite']),
    ('hydraulics:\n  inertia: 1.0e-9', ['hydraulics.inertia', '1e-09', '0.01 <= value']),
    ('friction:\n  k7: 1.0', ['friction.k7', 'unknown']),
    ('hydraulics:\n  inertia: fast', ['hydraulics.inertia', 'fast', 'number']),
    ('integrator:\n  substeps: 2.5', ['integrator.substeps', '2.5', 'integer']),
    ('integrator:\n  method: euler', ['integrator.method', 'euler', 'hybrid', 'rk4']),
    ('integrator:\n  friction_resolution: 0.0', ['integrator.friction_resolution', '0 < value']),
])
def test_invalid_plant_file_names_parameter_value_and_range(tmp_path, text, words):
    body = '\n'.join('    ' + line for line in text.splitlines())
    path = tmp_path / 'bad.yaml'
    path.write_text('plant_node:\n  ros__parameters:\n' + body + '\n')
    with pytest.raises(ParameterError) as info:
        load_plant_params(path)
    for word in words:
        assert word in str(info.value)
    assert isinstance(info.value, ValueError)


def test_missing_section_and_missing_file(tmp_path):
    path = tmp_path / 'other.yaml'
    path.write_text('controller_node:\n  ros__parameters: {}\n')
    with pytest.raises(ParameterError, match='plant_node: ros__parameters'):
        load_plant_params(path)
    with pytest.raises(ParameterError, match='cannot read'):
        load_plant_params(tmp_path / 'nope.yaml')


@dataclass
class _Small:
    gain: float = param(1.0, 'a gain', low=0.0)
    mode: str = param('a', 'a mode', choices=('a', 'b'))


def test_load_params_builds_any_dataclass_and_prefixes_errors_with_the_path(tmp_path):
    path = tmp_path / 'small.yaml'
    path.write_text('small_node:\n  ros__parameters:\n    gain: 3\n    topic: /x\n')
    loaded = load_params(_Small, path, 'small_node', extra_keys=('topic',))
    assert loaded == _Small(gain=3.0, mode='a')
    assert isinstance(loaded.gain, float)
    with pytest.raises(ParameterError, match="unknown parameter 'topic'"):
        load_params(_Small, path, 'small_node')
    path.write_text('small_node:\n  ros__parameters:\n    gain: -1.0\n')
    with pytest.raises(ParameterError) as info:
        load_params(_Small, path, 'small_node')
    assert str(info.value).startswith(f'{path}: ')
    assert "'gain'" in str(info.value) and '0 <= value' in str(info.value)
    with pytest.raises(ParameterError, match='ros__parameters'):
        load_params(_Small, path, 'other_node')
