# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 7d: the timed trajectory checked for collisions: robot, tool, table, printed part.

Bodies (Pinocchio ``GeometryModel`` from the URDF collision elements, coal shapes):

- the robot's links, each as the convex hull of its collision mesh or primitive (coal's GJK
  on hulls is about 200 times faster than mesh against mesh and never smaller than the link);
  where two hulls touch, the meshes themselves decide;
- the ``nozzle``, a cone of ``nozzle_cone_deg`` from its tip up to ``nozzle_length_mm``, and
  the ``holder``, a cylinder of ``holder_radius_mm`` from there up to the tool parent frame, on
  the nozzle frame (for coal: circumscribed TOOL_SIDES-gon frusta). The cone up to
  ``collision_tip_mm`` above the beads at its tip is left out: it lays its bead (planner.yaml
  says why that length);
- the ``table``, the half-space under the part's base as the robot config's default placement
  stands it (raised by ``collision.table_raise_m``): a part placed lower sinks into it;
- the ``printed part``: the path points deposited so far, each a ball of half the bead
  (max of spacing and layer height) plus half the longest depositing step, so the balls cover
  the bead along every move.

Groups: ``self`` (link pairs, adjacent links and pairs touching at the home posture excluded,
as MoveIt's setup assistant does), ``table`` (every moving body), ``part`` (links against the
printed part), ``nozzle`` and ``holder`` (against the printed part). Before any of it the part
itself must stand clear of the table and of the links fixed to the base.

Every sample of the trajectory is covered without measuring each. A link pair, or a link and
the table or part, measured at a clearance d at sample i cannot touch before the bound on its
bodies' relative motion (joint steps times the lever arms of the chain, :func:`lever_arms`;
joints above both bodies do not count) sums to d, so the next sample measured is the first
where it could (conservative advancement). Against the printed part a measurement counts the
material laid some samples on (LOOKAHEAD, doubled while the jumps use it up), a superset of
what is there until then; where that superset touches, the sample is measured with its own
material and the next one follows. The tool bodies meet the table at every sample, exactly,
and the printed part at every STRIDE-th sample, against the material of the stride's last
sample: the stride is clear if that clearance exceeds the nozzle frame's move over it (its
origin's path plus its turn times the body's reach), else each of its samples is measured.
"""

from dataclasses import dataclass
import logging
import time
from typing import Callable, Iterator, List, Optional, Sequence, Tuple, Union

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial import cKDTree, ConvexHull
import trimesh

from curved_deposition.config import PlannerConfig
from curved_deposition.errors import CollisionError, PlanError
from curved_deposition.geometry.frames import (check_placement, m_to_mm, mm_to_m,
                                               part_points_in_base)
from curved_deposition.geometry.meshtools import segment_distances
from curved_deposition.geometry.path import Toolpath
from curved_deposition.robot.joints import JointPlan, plan_joints
from curved_deposition.robot.model import example_robot_data_dir, Robot
from curved_deposition.robot.registry import load_robot

LOG = logging.getLogger(__name__)
TOOL_SIDES = 16          # the tool's cone and cylinder as circumscribed 16-gon frusta for coal
LOOKAHEAD = 50           # samples whose later material a part measurement already counts
FREE_M = {'nozzle': 0.0005, 'holder': 0.002, 'link': 0.1}  # against the printed part,
#                          clearances are measured up to this (m); beyond it they count as it
BALL_ITERATIONS = 100    # steps towards a body's smallest enclosing ball
STRIDE = {'nozzle': 4, 'holder': 8}  # tool bodies: samples measured against the part at once
WINDOW = 256             # samples searched for printed beads together ...
BLOCK = 256              # ... in blocks of this many beads in path order
TOUCH_M = 1e-5           # the part may touch the table by this much (its base on the table)
GROUPS = ('self', 'table', 'part', 'nozzle', 'holder')
TABLE, PART = 'table', 'printed part'
ADVICE = {'self': 'Move the part (part_pose, --part-pose): the arm would fold into itself.',
          'table': 'Move the part (part_pose, --part-pose) or the table (collision.table_raise_m '
                   'of the robot config).',
          'part': 'Move the part (part_pose, --part-pose): the arm would reach over it.',
          'nozzle': 'Material printed earlier stands in the way: print it in another order, '
                    'or with a slimmer nozzle (nozzle_cone_deg).',
          'holder': 'Material printed earlier stands in the way: print it in another order, '
                    'or with a slimmer or longer nozzle (holder_radius_mm, nozzle_length_mm).'}


@dataclass(frozen=True)
class Samples:
    """A trajectory to check: any joint samples in time order, with what is laid by each.

    times : (k,) s; q : (k, j) actuated joint values in the robot's joint order
    laid : (k,) int, path points deposited by each sample (0 before the path, n after it)
    """

    times: np.ndarray
    q: np.ndarray
    laid: np.ndarray

    @classmethod
    def of_plan(cls, joints: JointPlan) -> 'Samples':
        """Return the samples of a joint plan: a path point is laid once its time has come.

        Samples before the path's first point (an approach) lay nothing, after its last (a
        retreat) everything.
        """
        laid = np.searchsorted(joints.path_times, joints.times, side='right')
        return cls(joints.times, joints.positions, laid)


@dataclass
class Body:
    """One rigid collision body: its shape in its joint's frame and its bounds.

    joint : full-model joint moving it (0: fixed to the base); placement : body in that joint
    frame; points : (p, 3) its hull's corners and planes : (f, 4) the outward unit normals and
    offsets of its faces (n x + d <= 0 inside), body frame; centre, radius : a ball around
    it, body frame, m; profile : (a, rho) corners of the tool bodies' half-section, a = height
    above the nozzle tip (None for links);
    exact : the link's own coal shape, measured where its hull touches another body
    """

    name: str
    kind: str
    joint: int
    placement: pin.SE3
    shape: coal.Convex
    points: np.ndarray
    planes: np.ndarray
    centre: np.ndarray
    radius: float
    profile: Optional[np.ndarray] = None
    exact: Optional[object] = None      # the URDF shape (a mesh's BVH), when the hull is bigger


@dataclass
class Pair:
    """Two bodies (or a body and the table or printed part) checked against each other."""

    group: str
    first: int
    second: Union[int, str]
    index: int = -1                     # the GeometryModel's collision pair (not the part's)
    minimum: float = np.inf
    checks: int = 0
    hit: Optional[int] = None           # first colliding sample
    depth: float = 0.0


def convex(points: np.ndarray) -> Tuple[coal.Convex, np.ndarray, np.ndarray]:
    """Return the coal hull of points (p, 3), its corners (c, 3) and face planes (f, 4)."""
    hull = ConvexHull(points)
    corners = np.asarray(points, dtype=float)[hull.vertices]
    vector = coal.StdVec_Vec3s()
    for point in corners:
        vector.append(point)
    return coal.Convex.convexHull(vector, False, ''), corners, hull.equations


def shape_points(geometry) -> np.ndarray:
    """Points (p, 3) whose hull holds a URDF collision shape: mesh vertices or a primitive's."""
    if isinstance(geometry, coal.BVHModelBase):
        return np.asarray(geometry.vertices(), dtype=float)
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float)
        return np.array(np.meshgrid(*([-1.0, 1.0],) * 3)).reshape(3, -1).T * half
    if isinstance(geometry, coal.Cylinder):
        return ring_points(geometry.radius, -geometry.halfLength, geometry.halfLength)
    if isinstance(geometry, coal.Sphere):
        return ring_points(geometry.radius, -geometry.radius, geometry.radius)
    raise PlanError(f'collision geometry {type(geometry).__name__} is not supported: use '
                    'meshes, boxes, cylinders or spheres')


def ring_points(radius: float, low: float, high: float, top: Optional[float] = None
                ) -> np.ndarray:
    """Corners (2 TOOL_SIDES, 3) of a frustum along z circumscribing circles radius, top."""
    angles = 2.0 * np.pi * np.arange(TOOL_SIDES) / TOOL_SIDES
    scale = 1.0 / np.cos(np.pi / TOOL_SIDES)
    rings = []
    for z, r in ((low, radius), (high, radius if top is None else top)):
        rings.append(np.column_stack([r * scale * np.cos(angles), r * scale * np.sin(angles),
                                      np.full(TOOL_SIDES, z)]))
    return np.concatenate(rings)


def make_body(name: str, kind: str, joint: int, placement: pin.SE3, points: np.ndarray,
              profile: Optional[np.ndarray] = None, exact: Optional[object] = None) -> Body:
    """Build a body from points (p, 3) in its own frame."""
    shape, corners, planes = convex(points)
    centre, radius = enclosing_ball(corners)
    return Body(name, kind, joint, placement, shape, corners, planes, centre, radius, profile,
                exact)


def enclosing_ball(points: np.ndarray) -> Tuple[np.ndarray, float]:
    """Return a ball (centre (3,), radius) holding points (p, 3), near the smallest one.

    Badoiu and Clarkson's iteration (step towards the farthest point); the radius is the
    farthest point's distance from the centre reached, so the ball always holds them all.
    """
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    for step in range(1, BALL_ITERATIONS + 1):
        far = points[np.argmax(np.linalg.norm(points - centre, axis=1))]
        centre = centre + (far - centre) / (step + 1)
    return centre, float(np.linalg.norm(points - centre, axis=1).max())


def tool_bodies(robot: Robot, config: PlannerConfig, bead: float) -> List[Body]:
    """Return the nozzle cone and the holder, on the nozzle frame.

    The cone starts collision_tip_mm above the top of the beads at its tip (``bead`` m above
    it): below, it lays its bead.
    """
    full = robot.full_model
    parent = full.frames[full.getFrameId(robot.config.tool_parent_frame)]
    placement = parent.placement * robot.tool_placement
    tangent = np.tan(np.radians(config.nozzle_cone_deg))
    tip, cone = mm_to_m(config.collision_tip_mm) + bead, mm_to_m(config.nozzle_length_mm)
    top = float(np.linalg.norm(robot.tool_placement.translation))   # tip to the parent frame
    if not 0.0 <= tip < cone < top:
        raise PlanError(f'{robot.name}: collision_tip_mm ({config.collision_tip_mm}) plus the '
                        f'bead ({m_to_mm(bead):.2f} mm) must be below nozzle_length_mm '
                        f'({config.nozzle_length_mm}), and that below the tool offset '
                        f'({m_to_mm(top):.1f} mm)')
    radius = mm_to_m(config.holder_radius_mm)
    nozzle = np.array([[tip, 0.0], [tip, tip * tangent], [cone, cone * tangent], [cone, 0.0]])
    holder = np.array([[cone, 0.0], [cone, radius], [top, radius], [top, 0.0]])
    return [make_body('nozzle', 'nozzle', parent.parentJoint, placement,
                      ring_points(cone * tangent, -cone, -tip, tip * tangent), nozzle),
            make_body('holder', 'holder', parent.parentJoint, placement,
                      ring_points(radius, -top, -cone), holder)]


def link_bodies(robot: Robot) -> List[Body]:
    """Return the robot's links from the URDF collision elements (convex hulls)."""
    model = robot.full_model
    geometry = pin.buildGeomFromUrdf(model, str(robot.urdf_path), pin.COLLISION,
                                     package_dirs=[str(example_robot_data_dir().parent)])
    bodies = []
    for item in geometry.geometryObjects:
        bodies.append(make_body(model.frames[item.parentFrame].name, 'link', item.parentJoint,
                                item.placement, shape_points(item.geometry),
                                exact=item.geometry))
    if not bodies:
        raise PlanError(f'{robot.name}: its URDF has no collision geometry')
    return bodies


def lever_arms(model: pin.Model, bodies: Sequence[Body]) -> np.ndarray:
    """Bounds (nv, b) on how far each body moves per unit step of each joint, m per rad or m.

    A revolute joint turns a body point at most its distance from the joint origin per
    radian: bounded by the joint offsets down the chain, the prismatic strokes on it and the
    body's reach from its own joint. A prismatic joint moves it by its step.
    """
    arms = np.zeros((model.nv, len(bodies)))
    for b, body in enumerate(bodies):
        reach = body.radius + float(np.linalg.norm(body.placement.act(body.centre)))
        chain = list(model.supports[body.joint])[1:]
        for k, j in enumerate(chain):
            joint = model.joints[j]
            if joint.nq != 1 or joint.nv != 1:
                raise PlanError(f'joint {model.names[j]} is not a 1-DOF joint: the collision '
                                'check needs revolute or prismatic joints')
            after = chain[k + 1:]
            lever = reach + sum(np.linalg.norm(model.jointPlacements[i].translation)
                                + stroke(model, i) for i in after)
            arms[joint.idx_v, b] = 1.0 if stroke(model, j) > 0.0 else lever
    return arms


def stroke(model: pin.Model, j: int) -> float:
    """Return the largest |value| of a prismatic joint (0 for a revolute one)."""
    name = model.joints[j].shortname()
    if 'Prismatic' not in name and not name.startswith('JointModelP'):
        return 0.0
    idx = model.joints[j].idx_q
    return float(max(abs(model.lowerPositionLimit[idx]), abs(model.upperPositionLimit[idx])))


def profile_distance(a: np.ndarray, rho: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Signed distances (p,) of points (height a, radius rho) to a solid of revolution.

    corners : (4, 2) (a, rho) of its convex half-section, the first and last on the axis; the
    edge between them is the axis, not a surface.
    """
    points = np.column_stack([a, rho])
    edges = [(corners[i], corners[i + 1]) for i in range(len(corners) - 1)]
    distance = np.min([segment_distances(points, p, q) for p, q in edges], axis=0)
    inside = np.ones(len(a), dtype=bool)
    closed = np.concatenate([corners, corners[:1]])
    for p, q in zip(closed[:-1], closed[1:]):
        edge, offset = q - p, points - p
        inside &= edge[0] * offset[:, 1] - edge[1] * offset[:, 0] <= 0.0
    return np.where(inside, -distance, distance)


class Printed:
    """The beads' centres (n, 3) in path order, in BLOCK-point blocks, each a KD-tree and box.

    What a sample has laid is a prefix of them; blocks laid later than a window of samples, or
    whose box is out of reach, are never searched.
    """

    def __init__(self, points: np.ndarray) -> None:
        """Split the path-ordered bead centres (n, 3) into blocks."""
        self.points = points
        self.starts = np.arange(0, len(points), BLOCK)
        self.trees = [cKDTree(points[i:i + BLOCK]) for i in self.starts]
        self.low = np.array([points[i:i + BLOCK].min(axis=0) for i in self.starts]
                            ).reshape(-1, 3)
        self.high = np.array([points[i:i + BLOCK].max(axis=0) for i in self.starts]
                             ).reshape(-1, 3)

    def box_distance(self, low: np.ndarray, high: np.ndarray, count: int) -> float:
        """Lower bound on the distance from a box (low, high (3,)) to ``count`` bead centres, m.

        The distance to the boxes of the blocks they lie in.
        """
        laid = self.starts < count
        if not laid.any():
            return np.inf
        outside = np.maximum(np.maximum(self.low[laid] - high, low - self.high[laid]), 0.0)
        return float(np.linalg.norm(outside, axis=1).min())

    def near(self, centres: np.ndarray, counts: np.ndarray, reach: float
             ) -> Iterator[Tuple[np.ndarray, np.ndarray]]:
        """Yield (sample, bead) index pairs closer than ``reach``, each bead laid by its sample.

        centres : (k, 3) query points, one per sample; counts : (k,) beads laid by each
        """
        for start in range(0, len(centres), WINDOW):
            rows = slice(start, start + WINDOW)
            low, high = centres[rows].min(axis=0) - reach, centres[rows].max(axis=0) + reach
            blocks = np.flatnonzero((self.starts < counts[rows].max())
                                    & (self.high >= low).all(axis=1)
                                    & (self.low <= high).all(axis=1))
            if not len(blocks):
                continue
            window = cKDTree(centres[rows])
            for b in blocks:
                pairs = window.sparse_distance_matrix(self.trees[b], reach, output_type='ndarray')
                sample = start + pairs['i'].astype(int)
                index = self.starts[b] + pairs['j'].astype(int)
                keep = index < counts[sample]
                if keep.any():
                    yield sample[keep], index[keep]


class Checker:
    """The collision bodies of a robot with its tool, a table and a printed part, placed."""

    def __init__(self, robot: Robot, config: PlannerConfig, toolpath: Toolpath,
                 part: trimesh.Trimesh, part_pose: np.ndarray) -> None:
        """Build the bodies, the table under ``part`` and the beads of ``toolpath``, placed."""
        self.robot, self.model = robot, robot.full_model
        self.data = self.model.createData()
        steps = toolpath.steps[toolpath.extrude[1:]]
        self.bead = mm_to_m(0.5 * max(config.spacing_mm, config.layer_height_mm)
                            + 0.5 * float(steps.max(initial=0.0)))
        self.bodies = link_bodies(robot) + tool_bodies(robot, config, self.bead)
        self.arms = lever_arms(self.model, self.bodies)
        base = robot.world_from_base
        self.table_z = float(part_points_in_base(part.vertices, robot.config.placement)[:, 2].min()
                             + robot.config.collision_table_raise_m)
        self.table = coal.Halfspace(base[:3, 2].copy(),
                                    float(base[:3, 2] @ base[:3, 3] + self.table_z))
        self.geometry = pin.GeometryModel()
        for body in self.bodies:
            self.geometry.addGeometryObject(pin.GeometryObject(body.name, body.joint,
                                                               body.placement, body.shape))
        self.table_id = self.geometry.addGeometryObject(
            pin.GeometryObject(TABLE, 0, pin.SE3.Identity(), self.table))
        depositing = toolpath.extrude.copy()
        depositing[:-1] |= toolpath.extrude[1:]
        self.laid_index = np.flatnonzero(depositing)
        in_base = part_points_in_base(toolpath.points, part_pose)
        points, _ = robot.base_to_world(in_base, in_base)
        self.printed = Printed(points[self.laid_index])
        self.excluded: List[str] = []
        self.pairs = self._pairs()
        self.at = -1                    # the sample the geometry data is placed at

    # --- pairs -------------------------------------------------------------------------------
    def _pairs(self) -> List[Pair]:
        """Every pair checked, by group; records the self pairs left out and why."""
        links = [i for i, b in enumerate(self.bodies) if b.kind == 'link']
        moving = [i for i, b in enumerate(self.bodies) if b.joint != 0]
        candidates = []
        for i in range(len(self.bodies)):
            for j in range(i + 1, len(self.bodies)):
                if self.adjacent(i, j):
                    self.excluded.append(f'{self.pair_name(i, j)}: adjacent')
                else:
                    candidates.append(self.add_pair(Pair('self', i, j)))
        candidates += [self.add_pair(Pair('table', i, TABLE)) for i in moving]
        self.data_geometry = self.geometry.createData()
        self.place(self.robot.full_configurations(self.robot.home_joints)[0])
        pairs = []
        for pair in candidates:
            if pair.group == 'self' and self.pair_distance(pair) <= 0.0:
                self.excluded.append(f'{self.pair_name(pair.first, pair.second)}: touching at '
                                     'home')
            else:
                pairs.append(pair)
        pairs += [Pair('part', i, PART) for i in links if i in moving]
        pairs += [Pair(self.bodies[i].kind, i, PART) for i in moving if i not in links]
        return pairs

    def add_pair(self, pair: Pair) -> Pair:
        """Add a pair of bodies (or a body and the table) to the GeometryModel."""
        second = self.table_id if pair.second == TABLE else pair.second
        self.geometry.addCollisionPair(pin.CollisionPair(pair.first, second))
        pair.index = len(self.geometry.collisionPairs) - 1
        return pair

    def geometry_parent(self, joint: int) -> int:
        """Return the nearest joint above ``joint`` that carries a body (0 for the base)."""
        carriers = {b.joint for b in self.bodies}
        joint = self.model.parents[joint]
        while joint > 0 and joint not in carriers:
            joint = self.model.parents[joint]
        return joint

    def adjacent(self, i: int, j: int) -> bool:
        """Tell whether two bodies move together or on consecutive links."""
        a, b = self.bodies[i].joint, self.bodies[j].joint
        return a == b or (a > 0 and self.geometry_parent(a) == b) or \
            (b > 0 and self.geometry_parent(b) == a)

    def pair_name(self, i: int, j: Union[int, str]) -> str:
        """Name a pair: 'forearm_link - holder', 'nozzle - table'."""
        other = j if isinstance(j, str) else self.bodies[j].name
        return f'{self.bodies[i].name} - {other}'

    # --- distances ---------------------------------------------------------------------------
    def place(self, q_full: np.ndarray) -> None:
        """Place every body at a full configuration (forward kinematics)."""
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.data_geometry,
                                     q_full)

    def pair_distance(self, pair: Pair) -> float:
        """Distance of a body pair, or a body and the table, as placed (< 0: penetration), m.

        Hulls first; where two bodies' hulls touch, their own shapes (link meshes) decide. A
        hull's distance to the table is its lowest corner's, a mesh vertex: exact already.
        """
        gap = pin.computeDistance(self.geometry, self.data_geometry, pair.index).min_distance
        if gap > 0.0 or pair.second == TABLE:
            return gap
        first, second = self.bodies[pair.first], self.bodies[pair.second]
        if first.exact is None and second.exact is None:
            return gap
        at = self.data_geometry.oMg
        return coal.distance(first.exact or first.shape, coal_pose(at[pair.first]),
                             second.exact or second.shape, coal_pose(at[pair.second]),
                             coal.DistanceRequest(), coal.DistanceResult())

    def part_distance(self, i: int, laid: int) -> float:
        """Lower bound on the distance from a body as placed to the first ``laid`` beads, m.

        First from its hull's box and the boxes of the blocks laid (cheap, and enough for a link
        far away), else :meth:`part_gaps`.
        """
        body, pose = self.bodies[i], self.data_geometry.oMg[i]
        count = int(np.searchsorted(self.laid_index, laid))
        corners = np.einsum('ij,pj->pi', pose.rotation, body.points) + pose.translation
        bound = self.printed.box_distance(corners.min(axis=0), corners.max(axis=0),
                                          count) - self.bead
        if bound > 0.0:
            return bound
        return float(self.part_gaps(body, pose.rotation[None], pose.translation[None],
                                    np.array([laid]))[0])

    def part_gaps(self, body: Body, rotations: np.ndarray, origins: np.ndarray,
                  laid: np.ndarray) -> np.ndarray:
        """Lower bounds (k,) on a body's distance to the beads laid by each of k samples, m.

        rotations (k, 3, 3), origins (k, 3): the body's world placements; laid (k,): path
        points laid. Measured up to FREE_M of the body's kind: beyond it, that value. The tool
        bodies' distances are exact (their profiles), the links' the largest hull plane gap.
        """
        free = FREE_M[body.kind]
        gaps = np.full(len(laid), free)
        counts = np.searchsorted(self.laid_index, laid)
        centres = origins + np.einsum('kij,j->ki', rotations, body.centre)
        for sample, index in self.printed.near(centres, counts, body.radius + free + self.bead):
            local = np.einsum('kji,kj->ki', rotations[sample],
                              self.printed.points[index] - origins[sample])
            if body.profile is None:
                gap = (np.einsum('ki,fi->kf', local, body.planes[:, :3])
                       + body.planes[:, 3]).max(axis=1)
            else:
                a, rho = -local[:, 2], np.hypot(local[:, 0], local[:, 1])
                low, high = body.profile.min(axis=0) - free - self.bead, \
                    body.profile.max(axis=0) + free + self.bead
                close = (a > low[0]) & (a < high[0]) & (rho < high[1])   # else beyond free
                sample = sample[close]
                gap = profile_distance(a[close], rho[close], body.profile)
            np.minimum.at(gaps, sample, gap - self.bead)
        return gaps

    def table_gaps(self, body: Body, rotations: np.ndarray, origins: np.ndarray) -> np.ndarray:
        """Distances (k,) of a body's hull to the table top at k placements, m (exact)."""
        normal = np.asarray(self.table.n, dtype=float)
        lowest = np.einsum('pi,ki->kp', body.points,
                           np.einsum('kji,j->ki', rotations, normal)).min(axis=1)
        return np.einsum('ki,i->k', origins, normal) + lowest - float(self.table.d)

    def tool_frames(self, q_full: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """World rotations (k, 3, 3) and origins (k, 3) of the nozzle frame (the tool bodies).

        From the robot's IK model (its nozzle frame is where the tool bodies hang), whose
        variables are columns of the full configurations: fewer joints to move.
        """
        full = self.model
        columns = [full.joints[full.getJointId(n)].idx_q for n in self.robot.config.ik_joints]
        return self.robot.nozzle_frames(q_full[:, columns])

    def distance(self, pair: Pair, q_full: np.ndarray, sample: int, laid: int) -> float:
        """Distance of one pair at one sample (placed there unless already), m."""
        if self.at != sample:
            self.place(q_full)
            self.at = sample
        if pair.second == PART:
            return self.part_distance(pair.first, laid)
        return self.pair_distance(pair)

    # --- the check ---------------------------------------------------------------------------
    def check(self, samples: Samples) -> None:
        """Walk every pair along the samples (conservative advancement), recording clearances.

        Each pair stops at its first collision, and at the earliest collision found so far.
        """
        q_full = self.robot.full_configurations(samples.q)
        steps = np.abs(np.diff(q_full, axis=0))
        k = len(samples.times)
        stop = k
        tools = [p for p in self.pairs if self.bodies[p.first].kind != 'link'
                 and isinstance(p.second, str)]
        if tools:
            frames = self.tool_frames(q_full)
            for pair in tools:
                stop = self.sweep(pair, frames, samples.laid, stop)
        for pair in self.pairs:
            if pair in tools:
                continue
            swept = np.concatenate([[0.0], np.cumsum(np.einsum('kj,j->k', steps,
                                                               self.relative_arms(pair)))])
            stop = self.walk(pair, q_full, samples.laid, swept, stop)

    def sweep(self, pair: Pair, frames: Tuple[np.ndarray, np.ndarray], laid: np.ndarray,
              stop: int) -> int:
        """Measure a tool body against the table or the printed part at every sample."""
        body = self.bodies[pair.first]
        if pair.second == TABLE:
            gaps = self.table_gaps(body, *frames)
            pair.checks += len(gaps)
        else:
            gaps = self.strided_part_gaps(pair, body, frames, laid)
        hits = np.flatnonzero(gaps <= 0.0)
        end = int(hits[0]) if len(hits) else len(gaps)
        if end < len(gaps):
            pair.hit, pair.depth = end, float(-gaps[end])
        pair.minimum = float(gaps[:end].min(initial=np.inf))
        return min(stop, end)

    def strided_part_gaps(self, pair: Pair, body: Body, frames: Tuple[np.ndarray, np.ndarray],
                          laid: np.ndarray) -> np.ndarray:
        """Return a tool body's clearance (k,) from the printed part, proven at every sample.

        Measured at every STRIDE-th sample (the nozzle's: every sample) against the material laid
        by the last sample of its stride; where that clearance exceeds the body's move over the
        stride (its origin's path plus the turn times its reach), every sample of the stride is
        clear and given it; else each is measured with its own material.
        """
        rotations, origins = frames
        k, every = len(laid), STRIDE[body.kind]
        if every == 1:
            pair.checks += k
            return self.part_gaps(body, rotations, origins, laid)
        reach = float(np.linalg.norm(body.points, axis=1).max())
        turn = np.einsum('kij,kij->k', rotations[1:], rotations[:-1])      # trace(R1^T R0)
        angle = np.arccos(np.clip(0.5 * (turn - 1.0), -1.0, 1.0))
        step = np.linalg.norm(np.diff(origins, axis=0), axis=1) + angle * reach
        swept = np.concatenate([[0.0], np.cumsum(step)])
        picks = np.arange(0, k, every)
        ends = np.minimum(picks + every - 1, k - 1)
        coarse = self.part_gaps(body, rotations[picks], origins[picks], laid[ends])
        stride = np.arange(k) // every
        gaps = coarse[stride]
        unproven = np.flatnonzero(coarse <= swept[ends] - swept[picks])
        rows = (picks[unproven, None] + np.arange(every)).ravel()
        rows = rows[rows < k]
        gaps[rows] = self.part_gaps(body, rotations[rows], origins[rows], laid[rows])
        pair.checks += len(picks) + len(rows)
        return gaps

    def relative_arms(self, pair: Pair) -> np.ndarray:
        """Bound (nv,) on how far a pair's bodies move relative to each other per joint step.

        Joints above both bodies move them together, so only those above one of them count
        (against the table or the part, every joint above the body).
        """
        first = self.arms[:, pair.first]
        if not isinstance(pair.second, int):
            return first
        second = self.arms[:, pair.second]
        apart = (first > 0.0) != (second > 0.0)
        return np.where(apart, first + second, 0.0)

    def walk(self, pair: Pair, q_full: np.ndarray, laid: np.ndarray, swept: np.ndarray,
             stop: int) -> int:
        """Check one pair up to sample ``stop``; return the earliest collision (or stop).

        Against the printed part the material counted reaches ``ahead`` samples on, doubled
        from LOOKAHEAD while the jumps it allows are used up, halved back when not.
        """
        part = pair.second == PART
        ahead = LOOKAHEAD if part else len(swept)
        i, last = 0, len(swept) - 1
        while i < stop:
            clear = self.distance(pair, q_full[i], i, laid[min(i + ahead, last)])
            pair.checks += 1
            jump = ahead + 1
            if clear <= 0.0 and part:
                clear = self.distance(pair, q_full[i], i, laid[i])
                pair.checks += 1
                jump = 1
            if clear <= 0.0:
                pair.hit, pair.depth = i, -clear
                return i
            pair.minimum = min(pair.minimum, clear)
            reach = int(np.searchsorted(swept, swept[i] + clear, side='left'))
            if part:
                ahead = (2 * ahead if reach > i + jump
                         else max(LOOKAHEAD, min(ahead, 2 * (reach - i))))
            i = max(i + 1, min(reach, i + jump))
        return stop

    def report(self, samples: Samples, path_times: np.ndarray) -> dict:
        """Return the summary's ``collision`` object (clearances mm, the first collision).

        A group's clearance is the least measured; against the printed part a measurement
        stops at FREE_M (``free_mm``) and a link far away is bounded by boxes, so there it is a
        lower bound.
        """
        groups = {g: [p for p in self.pairs if p.group == g] for g in GROUPS}
        hits = [p for p in self.pairs if p.hit is not None]
        first = min(hits, key=lambda p: p.hit) if hits else None
        return {
            'pairs_checked': {g: len(v) for g, v in groups.items()},
            'distance_checks': int(sum(p.checks for p in self.pairs)),
            'samples': int(len(samples.times)),
            'min_clearance_mm': {g: (float(m_to_mm(min(p.minimum for p in v)))
                                     if v and not any(p.hit is not None for p in v) else None)
                                 for g, v in groups.items()},
            'free_mm': {k: float(m_to_mm(v)) for k, v in FREE_M.items()},
            'table_z_m': self.table_z,
            'excluded_pairs': self.excluded,
            'first_collision': None if first is None else self.collision(first, samples,
                                                                         path_times),
        }

    def collision(self, pair: Pair, samples: Samples, path_times: np.ndarray) -> dict:
        """Describe a pair's first collision: time, path point, bodies, depth."""
        i = int(pair.hit)
        other = pair.second if isinstance(pair.second, str) else self.bodies[pair.second].name
        point = int(np.clip(np.searchsorted(path_times, samples.times[i], side='right') - 1,
                            0, len(path_times) - 1))
        return {'time_s': float(samples.times[i]), 'sample': i, 'path_point': point,
                'bodies': [self.bodies[pair.first].name, other], 'group': pair.group,
                'depth_mm': float(m_to_mm(pair.depth))}

    # --- the part's placement ----------------------------------------------------------------
    def placement_problem(self, part: trimesh.Trimesh, part_pose: np.ndarray) -> Optional[str]:
        """Say why the part cannot stand where it is placed: in the table or a fixed link."""
        in_base = part_points_in_base(part.vertices, part_pose)
        points, _ = self.robot.base_to_world(in_base, in_base)
        height = in_base[:, 2] - self.table_z
        if height.min() < -TOUCH_M:
            return (f'the part sinks {m_to_mm(-height.min()):.2f} mm into the table (its lowest '
                    f'point at z = {height.min() + self.table_z:.4f} m in '
                    f'{self.robot.base_frame}, the table top at {self.table_z:.4f} m): '
                    f'part - {TABLE}')
        mesh = coal.BVHModelOBBRSS()
        mesh.beginModel(len(part.faces), len(points))
        mesh.addVertices(np.ascontiguousarray(points, dtype=float))
        mesh.addTriangles(np.ascontiguousarray(part.faces, dtype=np.int64))
        mesh.endModel()
        self.place(pin.neutral(self.model))
        self.at = -1
        for i, body in enumerate(self.bodies):
            if body.joint == 0:
                gap = coal.distance(body.shape, coal_pose(self.data_geometry.oMg[i]),
                                    mesh, coal.Transform3s(),
                                    coal.DistanceRequest(), coal.DistanceResult())
                if gap <= 0.0:
                    return f'the part overlaps the robot: part - {body.name}'
        return None


def coal_pose(placement: pin.SE3) -> coal.Transform3s:
    """Return a Pinocchio placement as a coal transform."""
    return coal.Transform3s(placement.rotation, placement.translation)


def placed_checker(robot: Robot, config: PlannerConfig, toolpath: Toolpath,
                   part: trimesh.Trimesh, part_pose: np.ndarray) -> Checker:
    """Build the checker; raise CollisionError if the part itself stands in the way."""
    checker = Checker(robot, config, toolpath, part, part_pose)
    problem = checker.placement_problem(part, part_pose)
    if problem:
        raise CollisionError(f'{robot.name}: {problem}. Place the part on the table and clear '
                             'of the robot (part_pose, --part-pose).')
    return checker


def check_trajectory(checker: Checker, samples: Samples, path_times: np.ndarray) -> dict:
    """Check every sample; return the report or raise CollisionError naming the first hit."""
    checker.check(samples)
    report = checker.report(samples, path_times)
    hit = report['first_collision']
    if hit:
        raise CollisionError(
            f'{checker.robot.name}: collision at t = {hit["time_s"]:.3f} s (path point '
            f'#{hit["path_point"]}): {hit["bodies"][0]} - {hit["bodies"][1]}, '
            f'{hit["depth_mm"]:.2f} mm deep. {ADVICE[hit["group"]]}')
    return report


def plan_checked_joints(toolpath: Toolpath, part: trimesh.Trimesh, robot: Union[str, Robot],
                        config: PlannerConfig, progress: Optional[Callable] = None,
                        part_pose: Optional[np.ndarray] = None,
                        start_joints: Optional[np.ndarray] = None,
                        start_name: str = 'start_state') -> JointPlan:
    """Plan the joints (:func:`plan_joints`, from start_joints or home); check for collisions.

    The part's placement is checked first (a part sunk into the table is refused before its
    joints are planned); the report goes to the plan's summary as ``collision``, with the
    seconds of the joints and of the check (``stage_seconds``) and the check's share of both.
    """
    robot = robot if isinstance(robot, Robot) else load_robot(robot)
    notify = progress or (lambda stage, fraction: None)
    start = time.perf_counter()
    checker = None if part_pose is None else placed_checker(
        robot, config, toolpath, part, check_placement(part_pose))
    planning = time.perf_counter()
    joints = plan_joints(toolpath, robot, progress, part_pose, start_joints, start_name)
    planned = time.perf_counter()
    notify('collision', 0.0)
    if checker is None:
        checker = placed_checker(robot, config, toolpath, part, joints.part_pose)
    report = check_trajectory(checker, Samples.of_plan(joints), joints.path_times)
    seconds = {'joints': planned - planning,
               'collision': time.perf_counter() - planned + planning - start}
    report.update(stage_seconds=seconds,
                  share_of_robot_stage=seconds['collision'] / sum(seconds.values()))
    LOG.info('%s: collision check %.2f s (%.0f %% of the robot stage), clearances %s mm',
             robot.name, seconds['collision'], 100 * report['share_of_robot_stage'],
             report['min_clearance_mm'])
    joints.report['collision'] = report
    notify('collision', 1.0)
    return joints
