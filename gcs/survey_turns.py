"""The survey's turns: the order the line pieces of a pass are flown in, and the turns joining them, each checked as
the companion flies it (``usvcore.fillet``: a circle of the turning radius at every corner).

Works in a pass's (u along the lines, v across) metre frame (``gcs.survey_lines``).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry

from gcs.errors import SurveyError
from usvcore.fillet import Fillet, corner_fillet

_ARC_STEP_RAD = math.radians(10.0)  # arc sampling for containment checks and the preview path
_MAX_SHRINK_STEPS = 16  # how many times a turn is moved back along the lines before it is routed
_CANDIDATES = 8  # unflown pieces tried after a turn that fits nowhere
_MAX_FAILED_TURNS = 120  # turns tried in vain once backtracking, before a plan is refused (bounds the search)
_BULB_STEP_RAD = math.radians(30.0)  # a bulb turn's arcs in corners: phi (30 or 60 degrees) and 90 are multiples
#: the bulb turn of few corners: phi 45 degrees, its arcs in 45-degree pieces (8 corners instead of 10 or 14)
_BULB_COARSE_RAD = math.radians(45.0)


@dataclass
class Piece:
    index: int
    v: float
    lo: float
    hi: float
    done: bool = False
    #: the tip of a line a turn was moved back from (``order_pieces``): flown when a turn into it fits, else left
    tip: bool = False

    def end(self, forward: bool) -> tuple[float, float]:
        return (self.hi if forward else self.lo, self.v)

    def start(self, forward: bool) -> tuple[float, float]:
        return (self.lo if forward else self.hi, self.v)


@dataclass
class Region:
    """The safe water of one pass in the uv frame, with what containment checks and routing need."""

    polygon: BaseGeometry
    radius: float
    lanes: Sequence[float] = ()  # the pass's line offsets: where a turn too tight between two lines goes round
    check: BaseGeometry = field(init=False)
    _nodes: np.ndarray | None = field(default=None, init=False)
    _visible: np.ndarray | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        size = max(1.0, math.dist(self.polygon.bounds[:2], self.polygon.bounds[2:]))
        self.check = self.polygon.buffer(1e-7 * size + 1e-6)  # rounding: a path on the edge is inside
        shapely.prepare(self.check)

    def holds(self, coords: Sequence[tuple[float, float]]) -> bool:
        if len(coords) < 2:
            return len(coords) == 0 or bool(self.check.covers(Point(coords[0])))
        return bool(self.check.covers(LineString(coords)))

    def nodes(self) -> np.ndarray:
        """Routing corners: vertices of the water shrunk by the turning radius (a fillet round them stays in)."""
        if self._nodes is None:
            inner = self.polygon.buffer(-self.radius, quad_segs=2) if self.radius > 0 else self.polygon
            points = shapely.get_coordinates(shapely.boundary(inner)) if not inner.is_empty else np.zeros((0, 2))
            self._nodes = np.unique(np.round(points, 6), axis=0) if len(points) else np.zeros((0, 2))
            count = len(self._nodes)
            segments = [LineString([self._nodes[i], self._nodes[j]]) for i in range(count) for j in range(i + 1, count)]
            visible = np.zeros((count, count), dtype=bool)
            if segments:
                ok = shapely.covers(self.check, np.array(segments, dtype=object))
                iu = np.triu_indices(count, 1)
                visible[iu] = ok
                visible |= visible.T
            self._visible = visible
        return self._nodes

    def route(self, a: tuple[float, float], b: tuple[float, float]) -> list[tuple[float, float]] | None:
        """Shortest path a -> b through the water (its corners, a and b excluded), None if there is none."""
        if self.holds([a, b]):
            return []
        nodes = self.nodes()
        assert self._visible is not None
        count = len(nodes)
        if count == 0:
            return None
        ends = [a, b]
        reach = [shapely.covers(self.check, np.array([LineString([p, q]) for q in nodes], dtype=object)) for p in ends]
        # Dijkstra over: node i (0..count-1), a = count, b = count + 1
        dist = {count: 0.0}
        previous: dict[int, int] = {}
        heap = [(0.0, count)]
        points = np.vstack([nodes, np.array(ends)])
        done: set[int] = set()
        while heap:
            d, i = heapq.heappop(heap)
            if i in done:
                continue
            done.add(i)
            if i == count + 1:
                break
            if i == count:
                neighbours = np.nonzero(reach[0])[0]
            else:
                neighbours = np.nonzero(self._visible[i])[0]
                if reach[1][i]:
                    neighbours = np.append(neighbours, count + 1)
            for neighbour in neighbours.tolist():
                j = int(neighbour)
                nd = d + float(np.hypot(*(points[j] - points[i])))
                if nd < dist.get(j, math.inf):
                    dist[j] = nd
                    previous[j] = i
                    heapq.heappush(heap, (nd, j))
        if count + 1 not in previous:
            return None
        path: list[tuple[float, float]] = []
        i = previous[count + 1]
        while i != count:
            path.append((float(points[i][0]), float(points[i][1])))
            i = previous[i]
        return path[::-1]


@dataclass
class _Step:
    """One piece in the flying order: how it is flown, where its turn in starts in the corners, the turns out of
    it not tried yet (None: not listed yet)."""

    piece: Piece
    forward: bool
    mark: int
    options: list[tuple[bool, Piece]] | None = None
    tips: list[Piece] = field(default_factory=list)  # the tips the turn into this piece left unflown


def order_pieces(
    pieces: list[Piece], region: Region, radius: float, where: Any, min_tip: float = math.inf
) -> list[tuple[float, float]]:
    """The corners (uv) flying every piece: greedy nearest next piece, each turn checked as flown; where no turn
    out of a piece fits (the tip of a narrow arm), the turns before it are undone and the next nearest tried
    (``_MAX_FAILED_TURNS`` turns tried in vain at most, then refused).

    A turn that only fits moved back along its lines (an acute corner) leaves the lines' tips unflown: a tip of at
    least ``min_tip`` becomes a piece of its own (``Piece.tip``), flown later from wherever a turn into it fits,
    and left when none does (the plan never fails for a tip)."""
    pieces = list(pieces)
    first = pieces[0]
    first.done = True
    corners: list[tuple[float, float]] = [first.start(True)]
    steps = [_Step(first, True, len(corners))]
    failed = 0
    stuck: tuple[float, float] | None = None  # where the first dead end was, for the message
    while True:
        step = steps[-1]
        if step.options is None:
            left = [p for p in pieces if not p.done]
            if not left:
                corners.append(step.piece.end(step.forward))
                return corners
            step.options = _next_options(step.piece, step.forward, left, radius)
        while step.options:
            q_forward, nxt = step.options.pop(0)
            turn = fit_turn(corners[-1], step.piece, step.forward, nxt, q_forward, region, radius)
            if turn is not None:
                tips = _tips(step.piece, step.forward, turn, nxt, q_forward, min_tip, len(pieces))
                pieces.extend(tips)
                steps.append(_Step(nxt, q_forward, len(corners), tips=tips))
                corners.extend(turn)
                nxt.done = True
                break
            failed += stuck is not None
        else:
            if all(p.tip for p in pieces if not p.done):  # only tips left, none reachable from here: done
                corners.append(step.piece.end(step.forward))
                return corners
            stuck = stuck or step.piece.end(step.forward)
            if len(steps) == 1 or failed > _MAX_FAILED_TURNS:
                raise SurveyError("turn_radius_m", f"{radius:g} m: no turn of that radius fits inside the area after "
                                  f"the line ending near {where(*stuck)}")  # fmt: skip
            steps.pop()
            step.piece.done = False
            for tip in step.tips:  # the turn into it is undone: so are the tips it left (none flown: later steps)
                pieces.remove(tip)
            del corners[step.mark :]


def _tips(current: Piece, forward: bool, turn: list[tuple[float, float]], nxt: Piece, q_forward: bool,
          min_tip: float, index: int) -> list[Piece]:  # fmt: skip
    """The tips of ``current`` and ``nxt`` a turn moved back from, as pieces of their own (at least ``min_tip``
    long; none of a tip itself, so a line is split once at most per end)."""
    out = []
    if not current.tip:
        left_at = turn[0][0]  # where the turn leaves the line (a bulb starts level with it)
        lo, hi = (left_at, current.hi) if forward else (current.lo, left_at)
        if hi - lo >= min_tip:
            out.append(Piece(index, current.v, lo, hi, tip=True))
    if not nxt.tip:
        joined_at = turn[-1][0]
        lo, hi = (nxt.lo, joined_at) if q_forward else (joined_at, nxt.hi)
        if hi - lo >= min_tip:
            out.append(Piece(index + len(out), nxt.v, lo, hi, tip=True))
    return out


def _next_options(current: Piece, forward: bool, left: list[Piece], radius: float) -> list[tuple[bool, Piece]]:
    """The ``_CANDIDATES`` nearest lines to turn onto from the end of ``current``, each with its direction, and the
    nearest tips (never crowding a line out)."""
    end = current.end(forward)
    options = []
    for p in left:
        for q_forward in (True, False):
            distance = math.dist(end, p.start(q_forward))
            if q_forward != forward and abs(p.v - current.v) < 2.0 * radius - 1e-9:
                distance += 1e6  # a reversal closer than the turning circle (a bulb turn): last resort
            options.append((distance, p.index, p.lo, q_forward, p))
    options.sort(key=lambda o: o[:4])
    lines = [o for o in options if not o[4].tip][:_CANDIDATES]
    tips = [o for o in options if o[4].tip][:_CANDIDATES // 2]
    return [(q_forward, p) for _, _, _, q_forward, p in sorted(lines + tips, key=lambda o: o[:4])]


def fit_turn(
    previous: tuple[float, float], current: Piece, forward: bool, nxt: Piece, q_forward: bool,
    region: Region, radius: float,
) -> list[tuple[float, float]] | None:  # fmt: skip
    """The corners from the end of ``current`` to the start of ``nxt`` (inclusive), checked as the MPC flies them,
    moving the corners back along the lines step by step; None if none fits."""
    step = max(0.5, 0.25 * radius, 0.03 * min(current.hi - current.lo, nxt.hi - nxt.lo))
    s_dir, q_dir = (1.0 if forward else -1.0), (1.0 if q_forward else -1.0)
    end_u, start_u = current.end(forward)[0], nxt.start(q_forward)[0]
    far = nxt.end(q_forward)
    # lines closer than the turning circle: turn onto a third lane 2 R from both, fly it back, turn again
    lanes = [v for v in region.lanes if min(abs(v - current.v), abs(v - nxt.v)) >= 2.0 * radius - 1e-9]
    lanes = sorted(lanes, key=lambda v: abs(v - current.v) + abs(v - nxt.v))[:3]
    for k in range(_MAX_SHRINK_STEPS + 1):
        a = (end_u - s_dir * k * step, current.v)
        b = (start_u + q_dir * k * step, nxt.v)
        if s_dir * (a[0] - previous[0]) <= 1e-6 or q_dir * (far[0] - b[0]) <= 1e-6:
            break  # moved back past the line's other end
        middles: list[list[tuple[float, float]]] = []
        routed = region.route(a, b)
        if routed is not None:
            middles.append(routed)
        if radius > 0.0 and (forward == q_forward or abs(nxt.v - current.v) < 2.0 * radius):
            middles.extend([[(a[0], v), (b[0], v)] for v in lanes])
        for middle in middles:
            candidates = [[a, *middle, b]]
            # a bulb turn: the one of few corners where it fits and the legs between its corners stay in the water
            # (a follower that cuts no corner flies those legs), else the one that hugs its arcs
            coarse = with_bulbs(a, s_dir, middle, b, q_dir, radius, coarse=True)
            if coarse is not None and region.holds(coarse):
                candidates.append(coarse)
            fine = with_bulbs(a, s_dir, middle, b, q_dir, radius)
            if fine is not None:
                candidates.append(fine)
            for turn in candidates:
                flown, ok = flown_path([previous, *turn, far], radius)
                if ok and region.holds(flown):
                    return turn
    return None


# --- bulb turns: a reversal onto a lane closer than two turning radii ------------------------------------------
def with_bulbs(
    a: tuple[float, float], s_dir: float, middle: list[tuple[float, float]], b: tuple[float, float], q_dir: float,
    radius: float, *, coarse: bool = False,
) -> list[tuple[float, float]] | None:  # fmt: skip
    """The turn a, *middle, b with each reversal onto a lane closer than 2 R (where the corners alone would need a
    tighter circle) flown as a bulb turn (``coarse``: ``bulb``'s of few corners); None when there is no such
    reversal (or no coarse bulb for one). The boat heads along u by ``s_dir`` at ``a`` and by ``q_dir`` from ``b``."""
    if radius <= 0.0:
        return None
    if not middle:
        if s_dir * q_dir > 0.0 or abs(b[1] - a[1]) >= 2.0 * radius:
            return None
        turn_u = s_dir * min(s_dir * a[0], s_dir * b[0])  # the ends level, at the nearer one (the other is cut back)
        return bulb(turn_u, a[1], s_dir, b[1], radius, coarse=coarse)
    first, last = middle[0], middle[-1]
    bulb_in = s_dir * (first[0] - a[0]) < 0.0 and abs(first[1] - a[1]) < 2.0 * radius
    bulb_out = q_dir * (last[0] - b[0]) > 0.0 and abs(last[1] - b[1]) < 2.0 * radius
    if not (bulb_in or bulb_out):
        return None
    into = bulb(a[0], a[1], s_dir, first[1], radius, coarse=coarse) if bulb_in else [a]
    out_of = bulb(b[0], last[1], -q_dir, b[1], radius, coarse=coarse) if bulb_out else [b]
    if into is None or out_of is None:
        return None
    return [*into, *middle, *out_of]


def bulb(turn_u: float, v_from: float, heading: float, v_to: float, radius: float, *,
         coarse: bool = False) -> list[tuple[float, float]] | None:  # fmt: skip
    """The corners of a bulb turn (the light-bulb turn of agricultural and survey planners) from lane ``v_from``,
    heading along u by ``heading`` (+1 / -1), back onto lane ``v_to`` (|v_to - v_from| < 2 R), both at ``turn_u``.

    The boat turns away from the new lane by phi, round by 180 + 2 phi (with a straight across at its apex where
    the lanes are further apart than the circles need) and back by phi, every arc of radius R: lanes w apart need
    w >= 4 R cos(phi) - 2 R, so phi = 60 degrees holds any w from 0, 30 degrees from 1.46 R. Each arc is cut in
    ``_BULB_STEP_RAD`` pieces, whose tangents meet at a corner R tan(step / 2) from both ends: flown with fillets
    of R (``usvcore.fillet``) the corners give the arcs exactly. Every piece is of one step: a fillet takes at most
    half of each leg, so two arcs cut in unequal pieces would turn tighter than R where they meet.

    ``coarse``: phi 45 degrees and 45-degree pieces (8 corners instead of 10 or 14; legs 0.08 R off the arcs at
    most, against 0.035 R), for lanes at least 0.83 R apart (None when they are closer)."""
    w = abs(v_to - v_from)
    side = 1.0 if v_to >= v_from else -1.0
    tau = side * heading  # + : the new lane is counter-clockwise (in u, v) of the heading
    if coarse:
        phi = step = _BULB_COARSE_RAD
        if w < (4.0 * math.cos(phi) - 2.0) * radius:
            return None
    else:
        phi = math.radians(30.0) if w >= (4.0 * math.cos(math.radians(30.0)) - 2.0) * radius else math.radians(60.0)
        step = _BULB_STEP_RAD
    straight = w - (4.0 * math.cos(phi) - 2.0) * radius
    sweeps = [-tau * phi, tau * (phi + 0.5 * math.pi), tau * (phi + 0.5 * math.pi), -tau * phi]
    half = radius * math.tan(0.5 * step)
    theta = 0.0 if heading > 0.0 else math.pi
    u, v = turn_u, v_from
    corners: list[tuple[float, float]] = []
    for i, sweep in enumerate(sweeps):
        if i == 2:  # the apex, heading across towards the new lane
            u, v = u + straight * math.cos(theta), v + straight * math.sin(theta)
        for _ in range(round(abs(sweep) / step)):
            u, v = u + half * math.cos(theta), v + half * math.sin(theta)
            corners.append((u, v))
            theta += math.copysign(step, sweep)
            u, v = u + half * math.cos(theta), v + half * math.sin(theta)
    return corners


def corner_arcs(points: Sequence[tuple[float, float]], radius: float) -> list[Fillet | None]:
    """The fillet at every interior corner (None at the ends and where the course does not change)."""
    arcs: list[Fillet | None] = [None] * len(points)
    for i in range(1, len(points) - 1):
        arcs[i] = corner_fillet(points[i - 1], points[i], points[i + 1], radius)
    return arcs


def wheel_over(points: Sequence[tuple[float, float]], radius: float) -> list[float]:
    """How far before (and after) each corner its fillet leaves (joins) the legs: 0 where there is none."""
    return [0.0 if arc is None else arc.radius_m * math.tan(0.5 * arc.sweep_rad) for arc in corner_arcs(points, radius)]


def flown_path(points: Sequence[tuple[float, float]], radius: float) -> tuple[list[tuple[float, float]], bool]:
    """The path a boat flying ``points`` with fillets of ``radius`` follows (sampled), and whether every fillet has
    the full radius (False: a leg is too short for the turn, so the boat would need a tighter circle)."""
    arcs = corner_arcs(points, radius)
    out: list[tuple[float, float]] = [points[0]] if points else []
    ok = True
    for i in range(1, len(points)):
        arc = arcs[i]
        if arc is None:
            out.append(points[i])
            continue
        if arc.radius_m < radius * (1.0 - 1e-6):
            ok = False
        steps = max(2, math.ceil(arc.sweep_rad / _ARC_STEP_RAD))
        cn, ce = arc.center_x, arc.center_y
        x1, y1 = points[i]
        d = arc.radius_m * math.tan(0.5 * arc.sweep_rad)
        x0, y0 = points[i - 1]
        leg = math.hypot(x1 - x0, y1 - y0)
        sx, sy = x1 - (x1 - x0) / leg * d, y1 - (y1 - y0) / leg * d
        beta0 = math.atan2(sy - ce, sx - cn)
        for k in range(steps + 1):
            beta = beta0 + arc.turn * arc.sweep_rad * k / steps
            out.append((cn + arc.radius_m * math.cos(beta), ce + arc.radius_m * math.sin(beta)))
    return out, ok
