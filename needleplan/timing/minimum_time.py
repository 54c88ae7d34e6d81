"""Generator: the minimum-time jerk-limited law through nodes on the path, refined from the
fastest certified law so far (:mod:`needleplan.timing.jerk_nlp`).

The nodes are fixed in the incumbent's timing parameter w: every interior knot of the path
(where the path's third derivative, so the joints' jerk, jumps; each side gets its own
third derivative) when there are at most ``PIECES // 2`` of them, the others evenly spaced
in the incumbent's time, which puts them close together where the motion is slow or
changes fast. The NLP keeps the limits at its nodes only (at ``NODE_SHARE`` of them); the
generator adds nodes, then lowers the limits at nodes, where its estimate finds an excess
between them, and the certify step checks the result exactly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .certification import estimated_ratios, slowdown_factor
from .derivatives import KNOT_OFFSET
from .generator import Generator, NoProposal, Proposal
from .jerk_nlp import DT_MIN, MotionAtNodes, NodeDerivatives, minimum_time_nlp
from .law import TimeLaw
from .pieces import chain3
from .reparam import Reparam

if TYPE_CHECKING:
    from .certification import Certified
    from .derivatives import TimingProblem

#: Pieces of the NLP (the path's knots among its nodes).
PIECES = 30
#: Share of each limit the NLP plans for at its nodes.
NODE_SHARE = 0.995
#: Solves that move nodes to where the law exceeds a limit, then solves that tighten the limits
#: at the nodes of the pieces that still do (on the same nodes); and the estimated excess
#: above which a piece counts.
MOVE_SOLVES = 2
TIGHTEN_SOLVES = 2
TIGHTEN_ABOVE = 1.01
#: Points per piece of the excess estimate.
POINTS_PER_PIECE = 9


def initial_nodes(problem: TimingProblem, reparam: Reparam, law: TimeLaw) -> tuple[np.ndarray, np.ndarray]:
    """Nodes in w (K + 1,) and, per node, the knot's u where the node is a knot of the path
    (NaN elsewhere); see the module docstring."""
    spans = problem.path.spans
    knots_u = np.arange(1.0, float(spans))
    if knots_u.size > PIECES // 2:
        knots_u = knots_u[:0]
    w_knots = reparam.w(knots_u)
    w_time = law.evaluate(np.linspace(0.0, law.duration_s, PIECES - knots_u.size + 1))[0]
    w_time[0], w_time[-1] = 0.0, law.w_end
    # a time node next to a knot would leave a piece of no length: move it halfway to the
    # next node on its other side
    for wk in w_knots:
        k = int(np.argmin(np.abs(w_time - wk)))
        if 0 < k < w_time.size - 1 and abs(w_time[k] - wk) < 1e-3 * (w_time[k + 1] - w_time[k - 1]):
            w_time[k] = 0.5 * (w_time[k + 1] + wk) if w_time[k] >= wk else 0.5 * (w_time[k - 1] + wk)
    order = np.argsort(np.concatenate([w_time, w_knots]), kind="stable")
    w = np.concatenate([w_time, w_knots])[order]
    knot_u = np.concatenate([np.full(w_time.size, np.nan), knots_u])[order]
    return w, knot_u


def node_derivatives(problem: TimingProblem, reparam: Reparam, w: np.ndarray, knot_u: np.ndarray) -> NodeDerivatives:
    """Every coordinate's derivatives in w at the nodes ``w``; a knot node (``knot_u`` not
    NaN) gets each side's third derivative."""
    at_knot = np.isfinite(knot_u)
    u = reparam.invert(w)[0]
    u[at_knot] = knot_u[at_knot]            # exactly on the knot
    knots = knot_u[at_knot]
    n, k = u.size, knots.size
    # one pass: the nodes, then each knot's two sides
    uu = np.concatenate([u, knots - KNOT_OFFSET, knots + KNOT_OFFSET])
    e1, e2, e3 = chain3(*problem.derivatives(uu), *reparam.inverse_derivatives(uu))
    e3_before, e3_after = e3[:n].copy(), e3[:n].copy()
    e3_before[at_knot], e3_after[at_knot] = e3[n:n + k], e3[n + k:]
    return NodeDerivatives(w, e1[:n], e2[:n], e3_before, e3_after)


def adapt_nodes(w: np.ndarray, knot_u: np.ndarray, law: TimeLaw,
                per_piece: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Nodes moved to where the law exceeds a limit: every piece whose estimated peak ratio
    (``per_piece``, (3, K)) is over ``TIGHTEN_ABOVE`` gets a node in its middle (in time), and
    as many nodes that are not knots leave from where the ratios are lowest, so the number
    of pieces stays. None when nothing can move."""
    peak = np.max(per_piece, axis=0)                                  # (K,)
    split = np.flatnonzero(peak > TIGHTEN_ABOVE)
    # a node can leave when it is not an end, not a knot, and not beside a split piece
    k = np.arange(1, w.size - 1)
    keep_out = np.zeros(w.size, bool)
    keep_out[split] = keep_out[split + 1] = True
    movable = k[~np.isfinite(knot_u[k]) & ~keep_out[k]]
    if split.size == 0 or movable.size == 0:
        return None
    load = np.maximum(peak[movable - 1], peak[movable])              # its two pieces
    leave = movable[np.argsort(load, kind="stable")[: min(split.size, movable.size)]]
    split = split[np.argsort(-peak[split], kind="stable")][: leave.size]
    t_mid = law.t0_s[split] + 0.5 * law.piece_durations[split]
    w_mid = law.evaluate(t_mid)[0]
    w_new = np.concatenate([np.delete(w, leave), w_mid])
    knot_new = np.concatenate([np.delete(knot_u, leave), np.full(w_mid.size, np.nan)])
    order = np.argsort(w_new, kind="stable")
    w_new, knot_new = w_new[order], knot_new[order]
    if not np.all(np.diff(w_new) > 1e-12 * w_new[-1]):
        return None
    return w_new, knot_new


def tighten_limits(limits: np.ndarray, per_piece: np.ndarray) -> bool:
    """Lower the limits (3, K + 1, m) at both nodes of every piece whose estimated peak
    ratio of a derivative (``per_piece``, (3, K)) is over ``TIGHTEN_ABOVE``, by that ratio
    (in place); False when none is."""
    over = per_piece > TIGHTEN_ABOVE
    if not over.any():
        return False
    factor = np.where(over, 1.0 / per_piece, 1.0)                    # (3, K)
    at_node = np.ones(limits.shape[:2])
    at_node[:, :-1] = np.minimum(at_node[:, :-1], factor)
    at_node[:, 1:] = np.minimum(at_node[:, 1:], factor)
    limits *= at_node[:, :, None]
    return True


def motion_at(law: TimeLaw, w_nodes: np.ndarray) -> MotionAtNodes:
    """The motion of ``law`` through the nodes: times by interpolation of w(t) (increasing)."""
    t_dense = np.linspace(0.0, law.duration_s, 2049)
    t = np.interp(w_nodes, law.evaluate(t_dense)[0], t_dense)
    t[0], t[-1] = 0.0, law.duration_s
    _, v, a, _ = law.evaluate(t)
    dt = np.maximum(np.diff(t), DT_MIN * law.duration_s)
    return MotionAtNodes(dt, v, a, np.diff(a) / dt)


def build_nlp(coordinates: int = 3) -> None:
    """Build the minimum-time NLP for ``coordinates`` now (else on first use): a planner in
    service pays this at start-up (:meth:`~needleplan.planning.Planner.warm_up`)."""
    minimum_time_nlp(PIECES, coordinates)


class MinimumTime(Generator):
    """The minimum-time NLP through nodes fixed in the incumbent's timing parameter.

    The NLP keeps the limits at its nodes and the pieces' middles; between them a piece may
    still exceed them. Each solve's excess per piece is estimated
    (:func:`~.certification.estimated_ratios`); after the first solve every piece over
    ``TIGHTEN_ABOVE`` gets a node in its middle and nodes leave where the law is far from
    its limits (:func:`adapt_nodes`); after the later ones the limits at the nodes of such
    pieces are lowered by their excess (:func:`tighten_limits`). The NLP is solved again
    from the last law each time, and the solve estimated fastest once slowed to the limits
    is proposed.
    """

    name = "minimum-time NLP"

    def propose(self, problem: TimingProblem, incumbent: Certified | None) -> Proposal:
        if incumbent is None:
            raise NoProposal("minimum-time NLP: no law to start from")
        traj = incumbent.trajectory
        reparam, start = traj.reparam, traj.law
        w_nodes, knot_u = initial_nodes(problem, reparam, start)
        bound = problem.bound
        m = bound.shape[1]
        nlp = minimum_time_nlp(PIECES, m)
        limits = np.ascontiguousarray(NODE_SHARE * np.broadcast_to(bound[:, None, :], (3, PIECES + 1, m)))
        guess_law = start
        best: tuple[float, TimeLaw] | None = None
        reason = ""
        nodes = node_derivatives(problem, reparam, w_nodes, knot_u)
        moving = True
        for solve in range(MOVE_SOLVES + TIGHTEN_SOLVES):
            try:
                sol = nlp.solve(nodes, limits, motion_at(guess_law, nodes.w))
            except NoProposal as exc:
                reason = str(exc)
                break
            law = TimeLaw.from_pieces(sol.dt_s, nodes.w[:-1], sol.v[:-1], sol.a[:-1], sol.jerk, nodes.w[-1])
            if not law.joins_up():
                reason = "minimum-time NLP: the pieces do not join up"
                break
            if law.min_speed() < -1e-9 * float(np.max(sol.v)):
                reason = "minimum-time NLP: the motion would move backwards"
                break
            per_piece = _piece_ratios(problem, reparam, law)                 # (3, K)
            slowed = law.duration_s * slowdown_factor(np.max(per_piece, axis=1))
            if best is None or slowed < best[0]:
                best = (slowed, law)
            guess_law = law
            if moving and solve < MOVE_SOLVES - 1:
                moved = adapt_nodes(w_nodes, knot_u, law, per_piece)
                if moved is not None:
                    w_nodes, knot_u = moved
                    nodes = node_derivatives(problem, reparam, w_nodes, knot_u)
                    continue
            moving = False
            if not tighten_limits(limits, per_piece):
                break
        if best is None:
            raise NoProposal(reason or "minimum-time NLP: no solve")
        if best[0] >= start.duration_s:
            raise NoProposal("minimum-time NLP: not faster than the law it started from")
        return Proposal(self.name, reparam, best[1])


def _piece_ratios(problem: TimingProblem, reparam: Reparam, law: TimeLaw) -> np.ndarray:
    """Estimated peak velocity, acceleration and jerk ratios of each piece, shape (3, K)."""
    frac = np.linspace(0.0, 1.0, POINTS_PER_PIECE)
    frac[0], frac[-1] = 1e-9, 1.0 - 1e-9
    t = (law.t0_s[:, None] + law.piece_durations[:, None] * frac[None, :]).ravel()
    r = estimated_ratios(problem, reparam, law, t)
    return np.max(r.reshape(3, law.t0_s.size, frac.size), axis=2)
