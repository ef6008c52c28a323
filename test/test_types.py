"""Type hints on every public function of ``core`` and ``bag``, checked by mypy (make test)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ('ehservo_ros/core', 'ehservo_ros/bag')
# the same check by hand: .venv/bin/python -m mypy --ignore-missing-imports <CHECKED>
MYPY_ARGS = ['--ignore-missing-imports', '--no-error-summary', '--cache-dir',
             str(ROOT / '.pytest_cache' / 'mypy')]


def _unannotated_source(text, name):
    """Yield ``name:line function [parameters]`` of each public function or method unhinted."""
    def visit(node, in_class):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef) and not child.name.startswith('_'):
                yield from visit(child, True)
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                func = child.name
                if func.startswith('_') and func not in ('__init__', '__call__'):
                    continue
                args = child.args.posonlyargs + child.args.args + child.args.kwonlyargs
                if in_class and args and args[0].arg in ('self', 'cls'):
                    args = args[1:]
                extra = [a for a in (child.args.vararg, child.args.kwarg) if a]
                bare = [a.arg for a in args + extra if a.annotation is None]
                if child.returns is None and func != '__init__':
                    bare.append('return')
                if bare:
                    yield f'{name}:{child.lineno} {func} {bare}'

    yield from visit(ast.parse(text), False)


def _unannotated(folder):
    """Yield ``path:line name [parameters]`` of each public function of ``folder`` unhinted."""
    for path in sorted((ROOT / folder).rglob('*.py')):
        yield from _unannotated_source(path.read_text(), str(path.relative_to(ROOT)))


SYNTHETIC = """
def hinted(x: int) -> int:
    return x


class Public:
    def __init__(self, a):
        self.a = a

    def method(self, b: int):
        return b

    def good(self, b: int) -> int:
        return b

    @classmethod
    def make(cls, a) -> 'Public':
        return cls(a)

    def _private(self, c):
        return c

    class Inner:
        def deep(self) -> None:
            pass

        def bare(self, d: int):
            pass


class _Hidden:
    def method(self, e):
        return e
"""


def test_unannotated_descends_into_classes():
    rows = list(_unannotated_source(SYNTHETIC, 'synthetic.py'))
    assert rows == ["synthetic.py:7 __init__ ['a']",
                    "synthetic.py:10 method ['return']",
                    "synthetic.py:17 make ['a']",
                    "synthetic.py:27 bare ['return']"]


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
