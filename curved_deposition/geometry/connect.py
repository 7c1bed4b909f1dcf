# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 4b: join a layer's rings into one path without travel, keeping the bead spacing.

Rings (closed loops at (k + 1/2)·spacing from the rim) are nodes of a graph whose edges join
rings that come within a bridge's reach of each other.  A spanning tree of that graph, rooted at
the ring nearest where the nozzle is, is walked depth first: each ring is walked all the way
round but for one spacing, and every child ring is spliced in where it comes closest: the walk
leaves the parent ring, walks the child (and its own children) round to one spacing beside
where it entered, and steps back onto the parent one spacing further on.  The two bridges of a
splice are parallel, one spacing apart, and replace the spacing of ring they skip, as in
connected Fermat spirals (Zhao et al., SIGGRAPH 2016); the walk ends one spacing beside where it
started.  Rings that no bridge reaches (islands) are joined by moves longer than a bridge; those
are travel.
"""

from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Callable, List, Optional, Tuple

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix, diags
from scipy.sparse.csgraph import breadth_first_order, connected_components
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import cKDTree

from curved_deposition.geometry.meshtools import split_segments

BRIDGE = 1.5        # a depositing connection spans at most this × spacing (one bead over)
SAMPLE = 0.25       # rings are resampled, and splices scored, this × spacing apart
SKIP = 1.5          # a splice skips at most this × spacing of the child ring it enters
MARGIN = 0.5        # splices keep this × spacing clear of one another on a ring
REACH = 0.95        # a shortened walk ends this share of a bridge from the next start
CLOSE = 0.05       # the root ring closes to within this × spacing of where the walk began
GLANCE = 4          # the ring graph first asks every this-th sample whether rings are in reach


@dataclass(frozen=True)
class JoinedPath:
    """A layer's rings joined in the flat domain.

    points : (n, 2) float, mm, flat coordinates
    extrude : (n,) bool, the move into point i deposits (it is no longer than a bridge)
    ring : (n,) int, depth of the ring a point lies on (0 = outermost)
    longest_bridge_mm : the longest depositing connection between rings, measured on the layer
    """

    points: np.ndarray
    extrude: np.ndarray
    ring: np.ndarray
    longest_bridge_mm: float


Lift = Callable[[np.ndarray], np.ndarray]


@dataclass(eq=False)
class _Loop:
    """A closed ring sampled densely: ``rows`` (k + 1, c), layer then flat coordinates, mm.

    The last row repeats the first, closing the ring.  ``arc`` (k + 1,) is the arc length on
    the layer, arc[-1] the ring's length, so spans, skips and bridges are measured where the
    bead is laid, not in the flattening.  Both are views of their ``Rings``' table.
    """

    rows: np.ndarray
    arc: np.ndarray
    depth: int

    @property
    def points(self) -> np.ndarray:
        """Return the samples on the layer, (k, 3) mm."""
        return self.rows[:-1, :3]

    @property
    def flat(self) -> np.ndarray:
        """Return the samples in the flat domain, (k, 2) mm."""
        return self.rows[:-1, 3:]

    @property
    def length(self) -> float:
        """Length of the closed ring on the layer, mm."""
        return float(self.arc[-1])

    def span(self, gap: float) -> float:
        """Length walked: all of the ring but ``gap`` (half of a ring shorter than two gaps)."""
        return max(self.length - gap, 0.5 * self.length)

    @cached_property
    def tree(self) -> cKDTree:
        """k-d tree of the layer samples, built once for the ring graph and the splices."""
        return cKDTree(self.points)

    def at(self, s: np.ndarray, flat: bool = False) -> np.ndarray:
        """Return layer points (k, 3), or flat ones (k, 2), at arc positions s (modulo length)."""
        s = np.mod(np.asarray(s, dtype=float), self.length)
        after = np.searchsorted(self.arc, s, side='right') - 1
        rows = self.rows[:, 3:] if flat else self.rows[:, :3]
        return _lerp(self.arc, rows, s, after, np.minimum(after, len(self.arc) - 2))


def _lerp(arc: np.ndarray, rows: np.ndarray, s: np.ndarray, after: np.ndarray,
          segment: np.ndarray) -> np.ndarray:
    """Interpolate ``rows`` (n, c) at arc positions s (m,): np.interp's arithmetic, all columns.

    ``after`` indexes the last sample at or before s, ``segment`` the one a segment starts
    from (``after`` but short of the closing sample); a position on a sample takes it as it is
    (as only there can a segment have no length).
    """
    begin, base = arc[segment], rows[segment]
    exact = arc[after] == s
    width = np.where(exact, 1.0, arc[segment + 1] - begin)
    out = (rows[segment + 1] - base) / width[:, None] * (s - begin)[:, None] + base
    if exact.any():
        out[exact] = rows[after[exact]]
    return out


def _sample(levels: List[List[np.ndarray]], step: float,
            lift: Lift) -> Tuple[np.ndarray, np.ndarray, List[Tuple[int, int, int]]]:
    """Sample closed flat loops at most ``step`` apart and lift them to the layer, in one pass.

    ``levels``: level k holds loops (m, 2) at depth k; loops of fewer than 3 points are
    dropped.  Returns the loops' arcs (n,) and rows (n, c), layer then flat coordinates,
    each loop closed on its first sample, end to end; and per loop its first row, sample
    count and depth.
    """
    polygons = [(np.asarray(p, dtype=float), depth)
                for depth, level in enumerate(levels) for p in level if len(p) >= 3]
    corners = np.concatenate([p for p, _ in polygons])
    sizes = np.array([len(p) for p, _ in polygons])
    following = np.arange(1, len(corners) + 1)
    following[np.cumsum(sizes) - 1] = np.cumsum(sizes) - sizes   # the last back to the first
    chords = corners[following] - corners
    segment, t = split_segments(np.ceil(np.linalg.norm(chords, axis=1) / step))
    flat = corners[segment] + t[:, None] * chords[segment]
    counts = np.bincount(np.repeat(np.arange(len(sizes)), sizes)[segment], minlength=len(sizes))
    base = np.cumsum(counts + 1) - (counts + 1)
    local = np.arange(base[-1] + counts[-1] + 1) - np.repeat(base, counts + 1)
    local[base + counts] = 0                                     # each closes on its first
    rows = np.column_stack([lift(flat), flat])[local + np.repeat(np.cumsum(counts) - counts,
                                                                 counts + 1)]
    hops = np.linalg.norm(np.diff(rows[:, :3], axis=0), axis=1)
    arcs = np.zeros(len(rows))
    for first, count in zip(base, counts):
        np.cumsum(hops[first:first + count], out=arcs[first + 1:first + count + 1])
    return arcs, rows, [(int(b), int(c), d) for b, c, (_, d) in zip(base, counts, polygons)]


def flat_lift(points: np.ndarray) -> np.ndarray:
    """Lift flat points (k, 2) to z = 0: for layers that are planar."""
    return np.column_stack([points, np.zeros(len(points))])


def _ring_graph(loops: List[_Loop], reach: float) -> np.ndarray:
    """Minimum spanning forest (sparse, symmetric) over rings closer than ``reach``.

    Whether two rings come that close is asked of every GLANCE-th sample first (all of them
    only where those stay out of reach); the weights, the rings' least distances, are
    measured on all samples only where they matter: where the rings in reach close a cycle.
    """
    pairs, weights = [], []
    for i, loop in enumerate(loops):
        for j in range(i + 1, len(loops)):
            if abs(loops[j].depth - loop.depth) > 1:
                continue
            gap = _gap(loop.points[::GLANCE], loops[j], reach)
            if gap > reach:
                gap = _gap(loop.points, loops[j], reach)
            if gap <= reach:
                pairs.append((i, j))
                weights.append(gap)
    rows, cols = (list(column) for column in zip(*pairs)) if pairs else ([], [])
    shape = (len(loops),) * 2
    if len(pairs) > len(loops) - connected_components(coo_matrix(
            (np.ones(len(pairs)), (rows, cols)), shape=shape))[0]:
        weights = [_gap(loops[i].points, loops[j], reach) for i, j in pairs]
    graph = coo_matrix(([w + 1e-9 for w in weights], (rows, cols)), shape=shape).tocsr()
    forest = minimum_spanning_tree(graph)
    return (forest + forest.T).tocsr()


def _gap(points: np.ndarray, loop: _Loop, reach: float) -> float:
    """Least distance from points (k, 3) to a ring's samples, mm (inf beyond ``reach``)."""
    return float(loop.tree.query(points, distance_upper_bound=reach)[0].min())


class Rings:
    """A layer piece's rings ready to join: sampled on the layer, with their bridge graph."""

    def __init__(self, levels: List[List[np.ndarray]], spacing: float,
                 lift: Lift = flat_lift) -> None:
        """Sample ring levels (level k: closed flat loops (m, 2) at depth k) on the layer.

        ``lift`` maps flat points (k, 2) onto the layer (k, 3); lengths are measured there.
        """
        self.spacing = spacing
        self.loops: List[_Loop] = []
        if any(len(p) >= 3 for level in levels for p in level):
            arcs, rows, where = _sample(levels, SAMPLE * spacing, lift)
            self.loops = [_Loop(rows[b:b + c + 1], arcs[b:b + c + 1], depth)
                          for b, c, depth in where]
            self._table = (arcs, rows, np.array([b for b, _, _ in where]))
        self.forest = _ring_graph(self.loops, BRIDGE * spacing) if self.loops else None

    @cached_property
    def length_mm(self) -> float:
        """Total length of the rings on the layer, mm."""
        return float(sum(loop.length for loop in self.loops))

    @cached_property
    def widest_level(self) -> int:
        """Count the most loops on one level (ring depth)."""
        return int(np.bincount([loop.depth for loop in self.loops]).max()) if self.loops else 0

    @cached_property
    def walks(self) -> int:
        """Count the walks the rings need: groups that no bridge joins (each more is travel)."""
        return connected_components(self.forest)[0] if self.loops else 0

    @property
    def points(self) -> np.ndarray:
        """All ring samples on the layer (k, 3), mm, ring by ring: where a walk may start."""
        return (np.concatenate([loop.points for loop in self.loops]) if self.loops
                else np.zeros((0, 3)))

    @property
    def sizes(self) -> np.ndarray:
        """Count (rings,) each ring's samples in ``points``."""
        return np.array([len(loop.points) for loop in self.loops], dtype=np.int64)

    def join(self, start_near: Optional[np.ndarray] = None,
             arriving_from: Optional[np.ndarray] = None,
             leaving_to: Optional[np.ndarray] = None) -> Optional[JoinedPath]:
        """Join the rings into one walk from the ring point nearest ``start_near`` (3,), or None.

        The walk closes on its start, short of it by up to the depositing hop that arrives
        there from ``arriving_from`` (3,), so the hop's bead takes the place of the ring's last
        stretch instead of adding to it; short only so far that the end stays within a bridge
        of ``leaving_to`` (3,), where the nozzle goes next.  Rings that no splice reaches
        follow, nearest first, each after a move that is travel when longer than a bridge.
        """
        if not self.loops:
            return None
        loops, spacing = self.loops, self.spacing
        position = np.asarray(start_near, dtype=float) if start_near is not None else None
        arrive = arriving_from
        done = np.zeros(len(loops), dtype=bool)
        pieces: List[Tuple[np.ndarray, ...]] = []
        while not done.all():
            root, s = _nearest(loops, np.flatnonzero(~done), position)
            order, parents = breadth_first_order(_undone(self.forest, done), root, directed=False)
            children = {int(i): [] for i in order}
            for i in order[1:]:
                children[int(parents[i])].append(int(i))
            gap = _closing_gap(loops[root], s, arrive, leaving_to, spacing)
            stretches: List[tuple] = []
            _walk(loops, children, root, s, 1, loops[root].span(gap), spacing, done, stretches)
            pieces.append(_trace(loops, self._table, stretches))
            position = arrive = pieces[-1][4][-1, 1]
        return _assemble(pieces, spacing)


def _undone(forest: csr_matrix, done: np.ndarray) -> csr_matrix:
    """Return the forest without the rings walked already (all of it before any walk)."""
    if not done.any():
        return forest
    keep = diags((~done).astype(float))
    return keep @ forest @ keep


def _closing_gap(loop: _Loop, start: float, arrive: Optional[np.ndarray],
                 leave: Optional[np.ndarray], spacing: float) -> float:
    """How far short of its start a root ring's walk ends (see ``Rings.join``), mm."""
    hop = 0.0 if arrive is None else float(np.linalg.norm(loop.at([start])[0] - arrive))
    if hop > BRIDGE * spacing:
        hop = 0.0
    for gap in np.linspace(hop, 0.0, 5):
        if leave is None or np.linalg.norm(loop.at([start - gap])[0] - leave) <= \
                REACH * BRIDGE * spacing:
            return max(float(gap), CLOSE * spacing)
    return CLOSE * spacing


def walk_end(points: np.ndarray, sizes: np.ndarray, start: Optional[np.ndarray],
             arriving_from: Optional[np.ndarray], leaving_to: Optional[np.ndarray],
             spacing: float) -> Optional[np.ndarray]:
    """Where a layer's walk from ring sample ``start`` ends (3,) if its rings take one walk.

    ``points`` (n, 3) are the layer's ring samples ring by ring (``Rings.points``), ``sizes``
    the count of each ring's.  Such a walk ends on its root ring, short of its start by the
    closing gap (``Rings.join``); this finds it from the samples alone, the same arcs and
    gap, as the rings themselves may be in another process.  None without a ``start``.
    """
    if start is None:
        return None
    sample = int(np.argmin(np.linalg.norm(points - start, axis=1)))
    ends = np.cumsum(sizes)
    ring = int(np.searchsorted(ends, sample, side='right'))
    first = ends[ring] - sizes[ring]
    rows = np.concatenate([points[first:ends[ring]], points[first:first + 1]])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(rows, axis=0), axis=1))])
    loop = _Loop(rows, arc, 0)
    s = float(arc[sample - first])
    return loop.at([s + loop.span(_closing_gap(loop, s, arriving_from, leaving_to, spacing))])[0]


def join_rings(levels: List[List[np.ndarray]], spacing: float,
               start_near: Optional[np.ndarray] = None,
               lift: Lift = flat_lift) -> Optional[JoinedPath]:
    """Join ring levels into one walk from the point nearest ``start_near`` (see ``Rings``)."""
    return Rings(levels, spacing, lift).join(start_near)


def _nearest(loops: List[_Loop], todo: np.ndarray,
             position: Optional[np.ndarray]) -> Tuple[int, float]:
    """Ring (of ``todo``) and arc position of the sample nearest ``position`` (first if None)."""
    if position is None:
        return int(todo[0]), 0.0
    owner = np.concatenate([np.full(len(loops[i].points), i) for i in todo])
    arc = np.concatenate([loops[i].arc[:-1] for i in todo])
    points = np.concatenate([loops[i].points for i in todo])
    best = int(np.argmin(np.linalg.norm(points - position, axis=1)))
    return int(owner[best]), float(arc[best])


def _walk(loops: List[_Loop], children: dict, index: int, start: float, direction: int,
          span: float, spacing: float, done: np.ndarray, stretches: List[tuple],
          entered: bool = False) -> None:
    """Walk ring ``index`` from arc ``start`` for ``span`` mm, splicing in its subtree.

    Appends the walk's stretches of ring, (ring, start, direction, length, bridged), to
    ``stretches`` for ``_trace``, and marks the rings walked in ``done``; a child that cannot
    be spliced stays unmarked for a later walk.  ``entered``: the walk's first move is the
    bridge from its parent, as is the first move of each stretch that returns from a splice.
    """
    done[index] = True
    loop = loops[index]
    walked = 0.0
    for offset, skip, child, child_start, child_direction, child_span in _splice_sites(
            loops, children[index], loop, start, direction, span, spacing):
        stretches.append((index, start + direction * walked, direction,
                          max(offset - walked, 0.0), walked > 0 or entered))
        _walk(loops, children, child, child_start, child_direction, child_span, spacing, done,
              stretches, True)
        walked = min(offset + skip, span)
    stretches.append((index, start + direction * walked, direction, max(span - walked, 0.0),
                      walked > 0 or entered))


def _trace(loops: List[_Loop], table: Tuple[np.ndarray, ...],
           stretches: List[tuple]) -> Tuple[np.ndarray, ...]:
    """Lay a walk's stretches of ring end to end: flat points and depths, and per stretch.

    Each stretch is its two ends, interpolated, and the ring samples strictly between them
    in its direction, as they are; all stretches in one pass over ``table`` (``Rings``), not
    one small pass each.  Returns flat points (n, c), depth (n,), and per stretch the index
    of its first point, whether the move into it is a bridge, and its ends on the layer
    (k, 2, 3): the bridges, and so the travel, are measured there (``_assemble``).
    """
    arcs, rows, base = table
    ring, start, direction, length, bridged = (np.array(column) for column in zip(*stretches))
    total = np.array([loops[i].length for i in ring])
    count = np.array([len(loops[i].arc) - 1 for i in ring])
    ends = np.mod(np.column_stack([start, start + direction * length]), total[:, None])
    first = np.array([np.searchsorted(loops[i].arc[:-1], s, side='left' if d > 0 else 'right')
                      for i, s, d in zip(ring, ends[:, 0], direction)])
    after = np.array([np.searchsorted(loops[i].arc, s, side='right') - 1
                      for i, s in zip(ring, ends)])
    between = np.mod(direction * (after[:, 1] - first + 1), count)   # samples passed, mod count
    window = np.where((length >= 0.5 * total) & (2 * between < count), count,
                      np.minimum(between + 3, count))       # all of them, when that wrapped
    owner = np.repeat(np.arange(len(ring)), window)
    step = np.arange(len(owner)) - np.repeat(np.cumsum(window) - window, window)
    sign = direction[owner]
    sample = base[ring][owner] + np.mod(first[owner] + sign * step - (sign < 0), count[owner])
    offset = np.mod(sign * (arcs[sample] - start[owner]), total[owner])
    inside = (offset > 1e-9) & (offset < length[owner] - 1e-9)
    sample, owner = sample[inside], owner[inside]
    tips = _lerp(arcs, rows, ends.ravel(), (after + base[ring][:, None]).ravel(),
                 (np.minimum(after, count[:, None] - 1) + base[ring][:, None]).ravel())
    tips = tips.reshape(len(ring), 2, -1)
    sizes = np.bincount(owner, minlength=len(ring)) + 2
    head = np.cumsum(sizes) - sizes
    flat = np.empty((sizes.sum(), rows.shape[1] - 3))
    flat[head], flat[head + sizes - 1] = tips[:, 0, 3:], tips[:, 1, 3:]
    flat[np.arange(len(sample)) + 2 * owner + 1] = rows[sample, 3:]
    depth = np.repeat([loops[i].depth for i in ring], sizes)
    return flat, depth, head, bridged, tips[:, :, :3]


def _splice_sites(loops: List[_Loop], kids: List[int], loop: _Loop, start: float,
                  direction: int, span: float, spacing: float) -> List[tuple]:
    """Choose where to splice each child ring: (offset, skip, child, start, direction, span).

    Walk offsets every SAMPLE spacings are scored (``_splices``); offsets stay inside the
    walked span, a spacing plus a margin clear of each other, so the bridges of one splice
    never run into another's.  A child that no offset can take is left for a later walk.
    """
    if not kids:
        return []
    step = SAMPLE * spacing
    offsets = step * np.arange(int(np.ceil(loop.length / step)))
    ring = loop.at(start + direction * step * np.arange(len(offsets) + _skips()))
    taken: List[float] = []
    sites = []
    clear = spacing * (1.0 + MARGIN)
    for child in sorted(kids, key=lambda c: -loops[c].length):
        allowed = offsets <= span - spacing
        for t in taken:
            allowed &= np.abs(offsets - t) >= clear
        if not allowed.any():
            allowed = offsets <= span
        cost, skip, enter_at, e, child_span = _splices(ring, loops[child], spacing)
        cost = np.where(allowed, cost, np.inf)
        if not np.isfinite(cost).any():
            continue
        best = int(np.argmin(cost))
        taken.append(float(offsets[best]))
        sites.append((float(offsets[best]), float(skip[best]), child, float(enter_at[best]),
                      int(e[best]), float(child_span[best])))
    return sorted(sites, key=lambda site: site[0])


def _skips() -> int:
    """Count the parent skips a splice tries: 1, 2, ... SAMPLE spacings, up to SKIP spacings."""
    return int(round(SKIP / SAMPLE))


def _splices(ring: np.ndarray, child: _Loop, spacing: float) -> Tuple[np.ndarray, ...]:
    """Score splices at k walk offsets: cost, parent skip, child start, direction, span (k,).

    ``ring`` (k + skips, 3) is the parent walk's layer points at offsets SAMPLE spacings apart,
    and the skips' worth further.  A splice enters the child opposite the offset and leaves it
    opposite a point a quarter to 1.5 spacings further on (the parent's skip, one of the next
    offsets, so one k-d tree query per offset serves all skips), walking the child the long way
    round between them, so the two bridges run side by side.  The cost is the longer bridge plus
    how far the two skipped stretches are from the bridges' length (what keeps the volume); a
    bridge longer than BRIDGE spacings or a child skip longer than SKIP spacings rules the
    splice out.
    """
    skips = _skips()
    gap, nearest = child.tree.query(ring)
    count = len(ring) - skips
    later = _later(count, skips)
    arc = child.arc[nearest]
    reach, enter_at = gap[:count], arc[:count]
    back = gap[later]
    forward = arc[later] - enter_at           # both in [0, length): np.mod's result, cheaper
    forward = np.where(forward < 0.0, forward + child.length, forward)
    rest = child.length - forward
    longway = forward >= 0.5 * child.length
    span = np.where(longway, forward, rest)
    whole = (forward < 1e-9) | (rest < 1e-9)
    if whole.any():                # the child is walked round to just short of where it began
        span[whole] = child.span(CLOSE * spacing)
        longway |= whole
        back[whole] = np.linalg.norm(child.at((enter_at + span)[whole]) - ring[later[whole]],
                                     axis=1)
    skip = SAMPLE * spacing * np.arange(1, skips + 1)[:, None]
    child_skip = child.length - span
    bridge = np.maximum(reach, back)
    cost = child_skip + skip
    cost -= reach
    cost -= back
    np.abs(cost, out=cost)
    cost *= 2.0
    cost += bridge
    cost[(bridge > BRIDGE * spacing) | (child_skip > SKIP * spacing)] = np.inf
    pick = np.argmin(cost, axis=0) * count + np.arange(count)  # the shortest skip on ties
    return (cost.ravel()[pick], skip.ravel()[pick // count], enter_at,
            np.where(longway.ravel()[pick], 1, -1), span.ravel()[pick])


@lru_cache(maxsize=256)
def _later(count: int, skips: int) -> np.ndarray:
    """Offsets (skips, count) each splice may leave from: 1 to ``skips`` offsets on (shared).

    The cache is bounded: a planner node serves parts for as long as it runs.
    """
    later = np.arange(count)[None] + np.arange(1, skips + 1)[:, None]
    later.setflags(write=False)
    return later


def _assemble(pieces: List[Tuple[np.ndarray, ...]], spacing: float) -> JoinedPath:
    """Concatenate the walks; a connection longer than a bridge on the layer is travel.

    Connections only lead into a stretch of ring (``_trace``), from the stretch before.
    """
    flat, depth = (np.concatenate([piece[i] for piece in pieces]) for i in (0, 1))
    starts = np.cumsum([0] + [len(piece[0]) for piece in pieces[:-1]])
    head = np.concatenate([piece[2] + start for piece, start in zip(pieces, starts)])
    bridged = np.concatenate([piece[3] for piece in pieces])
    bridged[np.cumsum([0] + [len(piece[2]) for piece in pieces[:-1]])] = True
    bridged[0] = False
    tips = np.concatenate([piece[4] for piece in pieces])
    chord = np.concatenate([[0.0], np.linalg.norm(tips[1:, 0] - tips[:-1, 1], axis=1)])
    long = chord > BRIDGE * spacing
    extrude = np.ones(len(flat), dtype=bool)
    extrude[head] = ~(bridged & long)
    deposited = chord[bridged & ~long]
    return JoinedPath(points=flat, extrude=extrude, ring=depth,
                      longest_bridge_mm=float(deposited.max()) if len(deposited) else 0.0)
