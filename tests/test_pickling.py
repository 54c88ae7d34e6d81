"""Everything that crosses a process pool pickles: every exception class of needleplan.errors
(found by introspection, so a new one is covered), plan and insertion results, batch requests;
and the refusals carry their figures (SingularityError the type-2 indices, PlanningFailedError
what was tried)."""

from __future__ import annotations

import inspect
import pickle

import numpy as np
import pytest

import needleplan as npl
from needleplan import errors
from needleplan.batch import parse_request
from needleplan.planning.result import Attempt

VIOLATIONS = (npl.Violation("reach", "leg 2 is too far by 3.00 mm", 2, 3.0, "mm"),
              npl.Violation("type2", "index too small", None, float("nan"), ""))
ATTEMPTS = (Attempt("+++", "straight line", False, "Infeasible_Problem_Detected", 12.5, 40, 3.2, "violation 0.1"),)


def _classes() -> list[type[BaseException]]:
    return [c for _, c in inspect.getmembers(errors, inspect.isclass)
            if issubclass(c, BaseException) and c.__module__ == errors.__name__]


def _instance(cls: type[BaseException]) -> BaseException:
    if cls is errors.RobotFileError:
        return cls("geometry.proximal_mm", "must be > 0, got -170")
    if cls is errors.PlanningFailedError:
        return cls("no feasible path found", VIOLATIONS, ATTEMPTS)
    if issubclass(cls, errors.InfeasibleError):
        return cls("refused because", VIOLATIONS)
    return cls("malformed")


def test_every_error_class_is_covered() -> None:
    names = {c.__name__ for c in _classes()}
    assert {"NeedlePlanError", "InputError", "RobotFileError", "InfeasibleError", "UnreachableError", "MarginError",
            "SingularityError", "NoFeasibleModeError", "PlanningFailedError", "VerificationError", "AssemblyError",
            "InsertionError"} <= names


@pytest.mark.parametrize("cls", _classes(), ids=lambda c: c.__name__)
def test_every_error_pickles_to_an_equal_error(cls: type[BaseException]) -> None:
    err = _instance(cls)
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is cls and str(back) == str(err) and back.args == err.args
    for attr in ("key", "violations", "attempts"):
        if hasattr(err, attr):
            assert repr(getattr(back, attr)) == repr(getattr(err, attr)), attr
    with pytest.raises(cls):
        raise back


def test_refusals_from_the_planner_pickle(robot: npl.Robot) -> None:
    with pytest.raises(npl.InfeasibleError) as caught:
        npl.plan(robot, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(400, 0, 0))
    back = pickle.loads(pickle.dumps(caught.value))
    assert type(back) is type(caught.value) and back.violations == caught.value.violations


def test_singularity_error_carries_both_indices() -> None:
    err = errors.SingularityError.opposite_sides("opposite sides", -2.1054, 0.4019)
    assert [v.amount for v in err.violations] == [-2.1054, 0.4019]
    assert {v.constraint for v in err.violations} == {"type2_side"}
    assert pickle.loads(pickle.dumps(err)).violations == err.violations


def test_planning_failed_error_carries_what_was_tried() -> None:
    err = errors.PlanningFailedError("no feasible path", attempts=ATTEMPTS)
    assert err.attempts == ATTEMPTS and err.violations == ()
    assert pickle.loads(pickle.dumps(err)).attempts == ATTEMPTS
    assert errors.PlanningFailedError("no feasible path").attempts == ()


def test_results_pickle(robot: npl.Robot) -> None:
    res = npl.plan(robot, npl.Pose.from_deg(0, 0, 0), npl.Pose.from_deg(30, 20, 10))
    back = pickle.loads(pickle.dumps(res))
    assert back.mode == res.mode and back.duration_s == res.duration_s and back.robot == robot
    assert np.array_equal(back.sample_rate(200.0).theta_rad, res.sample_rate(200.0).theta_rad)
    ins = npl.plan_insertion(robot, target=(10, 40), entry=(0, 0), retract=True)
    back_ins = pickle.loads(pickle.dumps(ins))
    assert np.array_equal(back_ins.samples(100.0).poses, ins.samples(100.0).poses)
    req = parse_request('{"from": [0, 0, 0], "to": [1, 2, 3], "id": "a"}', 1, 1)
    assert pickle.loads(pickle.dumps(req)) == req
