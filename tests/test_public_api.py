"""The public API: every exported name resolves and reaches a type checker as a real type;
``import needleplan`` stays light; examples and a typed client use public names only."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys
import textwrap

import pytest

import needleplan as npl

REPO = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = REPO / "needleplan"


def _type_checking_names() -> set[str]:
    """The names imported in the TYPE_CHECKING block of needleplan/__init__.py."""
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    return {a.asname or a.name for node in block.body if isinstance(node, ast.ImportFrom) for a in node.names}


def test_every_exported_name_resolves_and_reaches_type_checkers() -> None:
    assert set(npl.__all__) == _type_checking_names()
    for name in npl.__all__:
        obj = getattr(npl, name)
        module = getattr(obj, "__module__", None)
        assert module is None or module.startswith("needleplan") or name == "PoseLike", name
    with pytest.raises(AttributeError):
        npl.no_such_name  # noqa: B018


def test_internal_constants_are_not_exported() -> None:
    constants = [n for n in npl.__all__ if n.isupper()]
    assert constants == ["MODES"]


def test_types_in_public_signatures_are_exported() -> None:
    import inspect
    import typing

    names = set(npl.__all__)
    for fn in (npl.plan, npl.plan_insertion, npl.verify, npl.time_parameterize, npl.ik, npl.fk, npl.workspace):
        hints = typing.get_type_hints(fn)
        for hint in hints.values():
            for t in _leaf_types(hint):
                if t.__module__.startswith("needleplan"):
                    assert t.__name__ in names, (fn.__name__, t)
        assert inspect.signature(fn)


def _leaf_types(hint: object) -> list[type]:
    import typing

    args = typing.get_args(hint)
    if args:
        return [t for a in args for t in _leaf_types(a)]
    return [hint] if isinstance(hint, type) else []


def test_importing_the_package_does_not_load_numpy() -> None:
    code = "import sys, needleplan; print(sorted(m for m in ('numpy', 'casadi', 'matplotlib') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    code = "import sys; from needleplan.cli import build_parser; build_parser(); print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _mypy(source: str, tmp_path: pathlib.Path) -> tuple[int, str]:
    from mypy import api

    f = tmp_path / "client.py"
    f.write_text(textwrap.dedent(source))
    out, err, code = api.run(["--strict", "--follow-imports=silent", "--no-incremental",
                              "--cache-dir", str(tmp_path / "cache"), str(f)])
    return code, out + err


def test_a_type_checker_refuses_wrong_calls_of_the_api(tmp_path: pathlib.Path) -> None:
    code, out = _mypy("""
        import needleplan as npl
        robot = npl.Robot.default()
        goal = npl.Pose.from_deg(60, 60, 30)
        npl.plan(robot, "0,0,0", goal, mode=3)
        r: npl.PlanResult = npl.plan(robot, npl.Pose.from_deg(0, 0, 0), goal)
        d: str = r.duration_s
    """, tmp_path)
    assert code == 1, out
    assert 'Argument 2 to "plan" has incompatible type "str"' in out, out
    assert 'Argument "mode" to "plan" has incompatible type "int"' in out, out
    assert 'Incompatible types in assignment (expression has type "float", variable has type "str")' in out, out


def test_the_typed_client_type_checks_and_runs(tmp_path: pathlib.Path) -> None:
    code, out = _mypy((REPO / "tests" / "typed_client.py").read_text(), tmp_path)
    assert code == 0, out
    run = subprocess.run([sys.executable, str(REPO / "tests" / "typed_client.py")], capture_output=True, text=True,
                         check=True)
    lines = run.stdout.splitlines()
    assert lines[0].startswith("+++ ") and "valid True" in lines[0]
    assert lines[2].startswith("reach leg 2 by")


def test_examples_use_only_public_names() -> None:
    for f in sorted((REPO / "examples").glob("*.py")):
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("needleplan"):
                assert not any(part.startswith("_") for part in node.module.split(".")), (f.name, node.module)
                assert not any(a.name.startswith("_") for a in node.names), (f.name, ast.dump(node))
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "npl":
                assert not node.attr.startswith("_"), (f.name, node.attr)
