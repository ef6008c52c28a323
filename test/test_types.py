"""Type hints on every public function of ``core`` and ``bag``, checked by mypy (make test)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ('ehservo_ros/core', 'ehservo_ros/bag')
# the same check by hand: .venv/bin/python -m mypy --ignore-missing-imports <CHECKED>
MYPY_ARGS = ['--ignore-missing-imports', '--no-error-summary', '--cache-dir',
             str(ROOT / '.pytest_cache' / 'mypy')]


def _unannotated(folder):
    """Yield ``path:line name`` of each public function with a parameter or return unhinted."""
    for path in sorted((ROOT / folder).rglob('*.py')):
        tree = ast.parse(path.read_text())

        def visit(node, in_class):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.ClassDef) and not child.name.startswith('_'):
                    visit(child, True)
                elif isinstance(child, ast.FunctionDef):
                    name = child.name
                    if name.startswith('_') and name not in ('__init__', '__call__'):
                        continue
                    args = child.args.posonlyargs + child.args.args + child.args.kwonlyargs
                    if in_class and args and args[0].arg in ('self', 'cls'):
                        args = args[1:]
                    extra = [a for a in (child.args.vararg, child.args.kwarg) if a]
                    bare = [a.arg for a in args + extra if a.annotation is None]
                    if child.returns is None and name != '__init__':
                        bare.append('return')
                    if bare:
                        yield f'{path.relative_to(ROOT)}:{child.lineno} {name} {bare}'

        yield from visit(tree, False)


def test_every_public_function_of_core_and_bag_has_type_hints():
    missing = [row for folder in CHECKED for row in _unannotated(folder)]
    assert missing == []


def test_mypy_finds_no_error_in_core_and_bag():
    try:
        from mypy import api
    except ImportError:
        pytest.fail('mypy is not installed: run `make venv` (requirements.txt pins it)')
    out, err, code = api.run(MYPY_ARGS + [str(ROOT / c) for c in CHECKED])
    assert code == 0, out + err
