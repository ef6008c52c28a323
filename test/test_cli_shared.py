"""Helpers the ``ehservo run`` and ``ehservo suite`` commands share."""

import os

from ehservo_ros.cli import run, suite
from ehservo_ros.cli.run import link_latest, load_experiment
from ehservo_ros.core.paramspec import ParameterError, read_yaml
import pytest


def test_run_and_suite_share_one_link_latest(tmp_path):
    assert suite.link_latest is run.link_latest
    first, second = tmp_path / 'a-suite', tmp_path / 'b-suite'
    first.mkdir()
    second.mkdir()
    link_latest(first)
    assert os.readlink(tmp_path / 'latest') == 'a-suite'  # relative: the runs folder may move
    link_latest(second)
    assert (tmp_path / 'latest').resolve() == second.resolve()
    (tmp_path / 'latest').unlink()
    (tmp_path / 'latest').write_text('a file in the way')
    link_latest(first)
    assert os.readlink(tmp_path / 'latest') == 'a-suite'


def test_yaml_errors_name_the_kind_of_file_and_the_path(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1,\n')
    with pytest.raises(ParameterError, match=r"^experiment file '.*bad.yaml' is not valid YAML"):
        load_experiment(bad)
    with pytest.raises(ParameterError, match=r"^cannot read experiment file '.*nope.yaml'"):
        load_experiment(tmp_path / 'nope.yaml')
    with pytest.raises(ParameterError, match=r"^parameter file '.*bad.yaml' is not valid YAML"):
        read_yaml(bad)
    good = tmp_path / 'good.yaml'
    good.write_text('a: [1, 2]\n')
    assert read_yaml(good) == {'a': [1, 2]}
