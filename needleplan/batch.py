"""Many plans at once, on any ``concurrent.futures.Executor``, and the batch request format.

:func:`plan_many` plans a list of (start, goal) pairs and returns, in order, each pair's
:class:`~needleplan.planning.PlanResult` or the exception that refused it. The work goes to
an executor: a process pool by default (one worker per core), or any
``concurrent.futures.Executor`` the caller gives, such as a Dask cluster's
``client.get_executor()`` for a campaign beyond one machine (the ``distributed`` extra)::

    from dask.distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1) as cluster, Client(cluster) as client:
        results = npl.plan_many(robot, pairs, executor=client.get_executor())

Results and every needleplan exception pickle, so they cross process and machine
boundaries. With the default process pool (started by ``forkserver``), a script that calls
:func:`plan_many` must do so under ``if __name__ == "__main__":``, as for any
multiprocessing pool.

:func:`parse_request` reads one line of a batch file (``needleplan batch``): a JSON object
``{"from": [x_mm, y_mm, phi_deg], "to": [...], "mode": "+++", "id": ...}`` or with
``from_joints`` (active joint angles, deg) instead of ``from``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from .errors import InputError

if TYPE_CHECKING:
    from .kinematics import JointState, Pose, PoseLike
    from .planning import PlanOptions, PlanResult
    from .robot import Robot

T = TypeVar("T")
R = TypeVar("R")

#: Keys of a batch request line.
REQUEST_KEYS = ("from", "from_joints", "to", "mode", "id")
#: Largest |coordinate| of a request, mm or deg.
MAX_VALUE = 1e6


def default_executor(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool of ``workers`` processes (default: one per core), started by
    ``forkserver`` (no fork of a process with running threads), the planner preloaded."""
    import multiprocessing as mp

    n = workers if workers is not None else (os.cpu_count() or 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"workers must be a whole number >= 1, got {workers!r}")
    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(["needleplan.planning"])
    return ProcessPoolExecutor(max_workers=n, mp_context=ctx)


def map_ordered(fn: Callable[[T], R], items: Sequence[T], executor: Executor | None = None, *,
                on_done: Callable[[int], None] | None = None) -> list[R | Exception]:
    """``fn(item)`` for every item, on ``executor`` (default: :func:`default_executor`, shut
    down at the end); returns the results in the order of ``items``, an item whose call
    raised (or whose worker died) holding the exception. ``on_done(count)`` is called in
    this thread after each completion.

    On KeyboardInterrupt (or any exception here) the pending calls are cancelled and the
    exception propagates, after the pool this function made has shut down.
    """
    own = executor is None
    ex = default_executor(min(len(items), os.cpu_count() or 1) or 1) if own else executor
    assert ex is not None
    futures: list[Future[R]] = []
    try:
        futures = [ex.submit(fn, item) for item in items]
        index = {id(f): k for k, f in enumerate(futures)}
        out: list[R | Exception | None] = [None] * len(items)
        for done, f in enumerate(as_completed(futures), 1):
            try:
                out[index[id(f)]] = f.result()
            except Exception as exc:  # noqa: BLE001 - the item's outcome, returned in its place
                out[index[id(f)]] = exc
            if on_done is not None:
                on_done(done)
        return out  # type: ignore[return-value]
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    finally:
        if own:
            ex.shutdown(wait=True, cancel_futures=True)


@dataclass(frozen=True)
class _PlanCall:
    """One pair's plan() call (picklable: sent to the workers)."""

    robot: Robot
    mode: str | None
    options: PlanOptions | None

    def __call__(self, pair: tuple[Any, Any]) -> PlanResult | Exception:
        from .planning import plan

        try:
            start, goal = pair
            return plan(self.robot, start, goal, self.mode, options=self.options)
        except Exception as exc:  # noqa: BLE001 - returned in the pair's place
            return exc


def plan_many(robot: Robot, pairs: Iterable[tuple[PoseLike | JointState, PoseLike]], *, mode: str | None = None,
              options: PlanOptions | None = None,
              executor: Executor | None = None) -> list[PlanResult | Exception]:
    """Plan every (start, goal) pair; the results in order, each a PlanResult or an exception.

    Parameters
    ----------
    robot : Robot
    pairs : iterable of (start, goal)
        Poses (Pose or (x_mm, y_mm, phi_rad)) as for :func:`needleplan.plan`.
    mode : str or None
        Working mode of every plan (None: the robot's own; "auto": each plan chooses).
    options : PlanOptions, optional
    executor : concurrent.futures.Executor, optional
        Where the plans run: any Executor (a thread pool, a process pool, Dask's
        ``client.get_executor()``). Default: a process pool with one worker per core
        (at most one per pair), shut down before returning.

    Returns
    -------
    list
        One entry per pair, in order: the :class:`~needleplan.planning.PlanResult`, or the
        exception that pair raised (an :class:`~needleplan.errors.InfeasibleError` for a
        refusal, an :class:`~needleplan.errors.InputError` for a malformed pair, or the
        executor's error when a worker died).

    Raises
    ------
    InputError
        ``robot``, ``mode``, ``options`` or ``executor`` of the wrong type, or ``pairs`` not
        iterable.
    """
    from .kinematics import parse_mode
    from .planning import PlanOptions
    from .robot import Robot

    if not isinstance(robot, Robot):
        raise InputError(f"robot must be a needleplan.Robot, got {type(robot).__name__}")
    if mode is not None and mode != "auto":
        parse_mode(mode)
    if options is not None and not isinstance(options, PlanOptions):
        raise InputError(f"options must be a PlanOptions, got {type(options).__name__}")
    if executor is not None and not isinstance(executor, Executor):
        raise InputError(f"executor must be a concurrent.futures.Executor, got {type(executor).__name__}")
    try:
        items = list(pairs)
    except TypeError:
        raise InputError(f"pairs must be an iterable of (start, goal), got {type(pairs).__name__}") from None
    if not items:
        return []
    # each entry: a PlanResult, the pair's exception, or the executor's error
    return map_ordered(_PlanCall(robot, mode, options), items, executor)


# ---------------------------------------------------------------------------------------
# batch request lines
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BatchRequest:
    """One request of a batch file.

    Attributes
    ----------
    line : int
        1-based line number in the file.
    index : int
        1-based number of the request (blank lines are not requests).
    id : str or int or None
        The caller's label, echoed in the result.
    start : Pose or None
        From ``from`` (mm, mm, deg in the file; radians here).
    start_joints_deg : tuple of 3 floats or None
        From ``from_joints`` (active joint angles, deg, turns included).
    goal : Pose
    mode : str or None
        A working mode, ``"auto"``, or None (absent: the robot's own working mode).
    """

    line: int
    index: int
    id: str | int | None
    start: Pose | None
    start_joints_deg: tuple[float, float, float] | None
    goal: Pose
    mode: str | None


def _triple(value: Any, key: str, what: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise InputError(f"{key!r} must be a list of 3 numbers {what}, got {json.dumps(value)}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{key!r} must be a list of 3 finite numbers {what}, got {json.dumps(value)}")
        if abs(v) > MAX_VALUE:
            raise InputError(f"{key!r}: {v!r} is out of range (|value| <= {MAX_VALUE:g})")
        out.append(float(v))
    return (out[0], out[1], out[2])


def parse_request(text: str, line: int, index: int) -> BatchRequest:
    """One batch line to a :class:`BatchRequest`.

    Raises
    ------
    InputError
        Not a JSON object, an unknown key (named), a value of the wrong type or shape,
        neither or both of ``from`` and ``from_joints``, no ``to``, a bad mode.
    """
    from .kinematics import Pose, parse_mode

    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise InputError(f"not JSON: {getattr(exc, 'msg', exc)}") from None
    if not isinstance(data, dict):
        raise InputError(f"expected a JSON object with keys {', '.join(REQUEST_KEYS)}, got {type(data).__name__}")
    unknown = [k for k in data if k not in REQUEST_KEYS]
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r} (the keys are {', '.join(REQUEST_KEYS)})")
    rid = data.get("id")
    if rid is not None and (isinstance(rid, bool) or not isinstance(rid, str | int) or len(str(rid)) > 200):
        raise InputError(f"'id' must be a string or a whole number (at most 200 characters), got {json.dumps(rid)}")
    if ("from" in data) == ("from_joints" in data):
        raise InputError("give exactly one of 'from' [x_mm, y_mm, phi_deg] and 'from_joints' [t1, t2, t3] (deg)")
    if "to" not in data:
        raise InputError("missing key 'to' [x_mm, y_mm, phi_deg]")
    goal = Pose.from_deg(*_triple(data["to"], "to", "[x_mm, y_mm, phi_deg]"))
    start = None
    joints = None
    if "from" in data:
        start = Pose.from_deg(*_triple(data["from"], "from", "[x_mm, y_mm, phi_deg]"))
    else:
        joints = _triple(data["from_joints"], "from_joints", "[t1_deg, t2_deg, t3_deg]")
    mode = data.get("mode")
    if mode is not None:
        if not isinstance(mode, str):
            raise InputError(f"'mode' must be a working mode such as \"+-+\" or \"auto\", got {json.dumps(mode)}")
        if mode != "auto":
            parse_mode(mode)
    return BatchRequest(line, index, rid, start, joints, goal, mode)


def joint_start_supported() -> bool:
    """Whether the planner can start from a joint state (``from_joints``): it can
    (:class:`~needleplan.kinematics.JointState`)."""
    return True


__all__ = ["BatchRequest", "REQUEST_KEYS", "default_executor", "joint_start_supported", "map_ordered",
           "parse_request", "plan_many"]
