# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""
Stage 3: flatten one curved layer (a disk with holes) to the plane and score it with Eq. 2.

Methods (``flatten(..., method=...)``):

- ``isomap``: all-pairs heat-method geodesics, then classical MDS (the paper's method). The
  n x n matrix costs n^2 x 8 bytes, so above ``isomap_max_vertices`` it switches to
  ``landmark_isomap`` (and logs that).
- ``landmark_isomap``: heat geodesics from farthest-point-sampled landmarks, then landmark MDS
  (de Silva & Tenenbaum): classical MDS of the landmarks, the rest placed by distance-based
  triangulation.
- ``smacof``: metric stress majorisation started from the Isomap result (the paper's
  refinement). Up to ``isomap_max_vertices`` it is scikit-learn's ``smacof`` on the full matrix;
  above, a sparse stress over every vertex-landmark pair (heat geodesics) plus every mesh edge
  (its 3D length), so memory stays O(n x landmarks).
- ``arap``: libigl ARAP (per-triangle energy, no dynamics, 100 iterations) from an LSCM start.
- ``lscm``: libigl LSCM with two pinned boundary vertices, scaled to the 3D area.

Every result keeps the input's orientation (flat signed areas positive for a face wound like the
input) and is finite.
"""

import logging
from typing import Callable, Dict, Tuple

import igl
import numpy as np
import potpourri3d as pp3d
import scipy.sparse
import scipy.sparse.csgraph
import scipy.sparse.linalg
from shapely.geometry import Polygon

from curved_deposition.errors import PlanError
from curved_deposition.geometry.meshtools import triangle_areas

LOG = logging.getLogger(__name__)

ARAP_ITERATIONS = 100     # Eq. 2 on 20k caps/wavy patches moved < 1e-5 from 25 to 400; margin
SMACOF_ITERATIONS = 300   # cap on Guttman transforms (scikit-learn's default)
SMACOF_EPS = 1e-6         # relative stress change at which SMACOF stops
PAIR_CHUNK = 1 << 18      # stress pairs processed at once (bounds temporaries to ~20 MB)
DEGENERATE_AREA = 1e-12   # faces with area below this fraction of the mean area are degenerate


def flatten(vertices: np.ndarray, faces: np.ndarray, method: str = 'arap',
            landmarks: int = 200, isomap_max_vertices: int = 3000) -> np.ndarray:
    """
    Flatten a curved layer to the plane.

    vertices : (n, 3) float, mm; faces : (m, 3) int, consistently wound, one connected disk
    (possibly with holes), every vertex used. Returns uv : (n, 2) float, mm, not mirrored.
    Raises PlanError for an unknown method or a mesh that is not a disk with holes.
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if method not in METHODS:
        raise PlanError(f'unknown flattening method {method!r}; choose one of {sorted(METHODS)}')
    check_disk(vertices, faces)
    uv = METHODS[method](vertices, faces, landmarks, isomap_max_vertices)
    if not np.isfinite(uv).all():
        raise PlanError(f'flattening by {method} gave non-finite coordinates')
    uv = orient(uv, faces)
    if not is_injective(uv, faces):
        LOG.info('flattening by %s overlaps itself (%d of %d faces flipped or the boundary '
                 'crosses itself): mapping back is ambiguous there', method,
                 int((signed_areas(uv, faces) <= 0).sum()), len(faces))
    return uv


def perimeter_distortion(vertices: np.ndarray, faces: np.ndarray,
                         uv: np.ndarray) -> Tuple[float, np.ndarray]:
    """
    Eq. 2: total and per-face ``|1 - P_flat / P_3d|`` (P = triangle perimeter).

    vertices : (n, 3) float, mm; faces : (m, 3) int; uv : (n, 2) float, mm.
    Returns (total: float = sum over faces, per_face: (m,) float), dimensionless.
    """
    per_face = np.abs(1.0 - perimeters(uv, faces) / perimeters(vertices, faces))
    return float(per_face.sum()), per_face


def perimeters(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle perimeters: points (n, d) float, mm; faces (m, 3) int -> (m,) float, mm."""
    corners = np.asarray(points, dtype=float)[np.asarray(faces)]
    return np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).sum(axis=1)


def signed_areas(uv: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Signed flat triangle areas: uv (n, 2) mm, faces (m, 3) -> (m,) mm^2, > 0 anticlockwise."""
    ab = uv[faces[:, 1]] - uv[faces[:, 0]]
    ac = uv[faces[:, 2]] - uv[faces[:, 0]]
    return 0.5 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])


def orient(uv: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mirror uv (n, 2) if most of its signed area is negative, so faces keep their winding."""
    if signed_areas(uv, faces).sum() < 0.0:
        uv = uv * np.array([-1.0, 1.0])
    return uv


def is_injective(uv: np.ndarray, faces: np.ndarray) -> bool:
    """
    Tell whether the flat map is one-to-one, so every flat point maps back to one 3D point.

    uv : (n, 2) float, mm; faces : (m, 3) int, a disk with holes. True when no face is flipped
    and the boundary loops bound a valid polygon (no loop crosses itself or another): a locally
    injective map with a simple boundary is globally injective.
    """
    if (signed_areas(uv, faces) <= 0.0).any():
        return False
    rings = sorted((uv[loop] for loop in igl.boundary_loop_all(faces)),
                   key=lambda ring: -abs(Polygon(ring).area))
    return Polygon(rings[0], rings[1:]).is_valid


def check_disk(vertices: np.ndarray, faces: np.ndarray) -> None:
    """Raise PlanError unless (vertices (n, 3), faces (m, 3)) is one oriented disk with holes."""
    n = len(vertices)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise PlanError('a layer to flatten needs at least one triangle (faces of shape (m, 3))')
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.isfinite(vertices).all():
        raise PlanError('layer vertices must be finite (n, 3) coordinates')
    if faces.min() < 0 or faces.max() >= n:
        raise PlanError('layer faces index vertices that do not exist')
    unused = n - len(np.unique(faces))
    if unused:
        raise PlanError(f'layer has {unused} vertices used by no face; drop them first')
    areas = triangle_areas(vertices, faces)
    degenerate = int((areas <= DEGENERATE_AREA * areas.mean()).sum())
    if degenerate:
        raise PlanError(f'layer has {degenerate} degenerate (zero-area) faces; drop them first')
    check_topology(n, faces)


def check_topology(n: int, faces: np.ndarray) -> None:
    """Raise PlanError unless faces (m, 3) on n vertices form one oriented disk with holes."""
    halfedges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    edges, counts = np.unique(np.sort(halfedges, axis=1), axis=0, return_counts=True)
    if (counts > 2).any():
        raise PlanError(f'layer is non-manifold: {int((counts > 2).sum())} edges are shared by '
                        'more than two faces')
    if not igl.is_vertex_manifold(faces).all():
        raise PlanError('layer is non-manifold: some vertices join separate fans of faces')
    if len(np.unique(halfedges, axis=0)) != len(halfedges):
        raise PlanError('layer winding is inconsistent (neighbouring faces disagree); '
                        'orient the faces first')
    graph = scipy.sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), (n, n))
    components = scipy.sparse.csgraph.connected_components(graph, directed=False)[0]
    if components != 1:
        raise PlanError(f'layer has {components} connected components; flatten each separately')
    boundary = edges[counts == 1]
    if len(boundary) == 0:
        raise PlanError('layer is a closed surface; only a disk (possibly with holes) flattens')
    loops = scipy.sparse.csgraph.connected_components(scipy.sparse.coo_matrix(
        (np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), (n, n)), directed=False)[1]
    holes = len(np.unique(loops[boundary[:, 0]])) - 1
    genus = (1 - holes - (n - len(edges) + len(faces))) // 2
    if genus:
        raise PlanError(f'layer has {genus} handle(s) (genus {genus}); only a disk with holes '
                        'flattens')


def lscm(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """LSCM with two far-apart pinned boundary vertices, scaled to the 3D area -> (n, 2) mm."""
    loop = igl.boundary_loop(faces)
    far = loop[np.argmax(np.linalg.norm(vertices[loop] - vertices[loop[0]], axis=1))]
    pins = np.array([loop[0], far], dtype=np.int64)
    span = float(np.linalg.norm(vertices[far] - vertices[loop[0]]))
    uv, _ = igl.lscm(vertices, faces, pins, np.array([[0.0, 0.0], [span, 0.0]]))
    scale = np.sqrt(igl.doublearea(vertices, faces).sum()
                    / np.abs(2.0 * signed_areas(uv, faces).sum()))
    return uv * scale


def arap(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """ARAP (libigl) from an LSCM start (per-triangle energy, no dynamics) -> (n, 2) mm.

    Only the per-element energy: the SPOKES energy segfaulted here and SPOKES_AND_RIMS killed
    the process (FINDINGS). libigl needs one pinned vertex; without it the precomputation fails.
    """
    data = igl.ARAPData()
    data.energy = igl.ARAP_ENERGY_TYPE_ELEMENTS
    data.with_dynamics = False
    data.max_iter = ARAP_ITERATIONS
    start = lscm(vertices, faces)
    pin = np.zeros(1, dtype=np.int32)
    igl.arap_precomputation(vertices, faces, 2, pin, data)
    return igl.arap_solve(start[pin], data, start)


def heat_solver(vertices: np.ndarray, faces: np.ndarray) -> pp3d.MeshHeatMethodDistanceSolver:
    """Heat-method geodesic solver on the intrinsic Delaunay triangulation (robust mode)."""
    return pp3d.MeshHeatMethodDistanceSolver(vertices, faces, use_robust=True)


def all_pairs_geodesics(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Symmetrised heat-method geodesic distances between all vertices -> (n, n) float, mm."""
    solver = heat_solver(vertices, faces)
    dist = np.empty((len(vertices), len(vertices)))
    for i in range(len(vertices)):
        dist[i] = solver.compute_distance(i)
    dist += dist.T
    dist *= 0.5
    return dist


def landmark_geodesics(vertices: np.ndarray, faces: np.ndarray,
                       count: int) -> Tuple[np.ndarray, np.ndarray]:
    """
    Farthest-point-sampled landmarks and their heat geodesics.

    Returns (landmarks : (k,) int vertex indices, dist : (k, n) float, mm), k = min(count, n);
    the first landmark is the vertex farthest from vertex 0, each next one the vertex farthest
    from all landmarks chosen so far.
    """
    solver = heat_solver(vertices, faces)
    count = max(3, min(int(count), len(vertices)))
    nearest = solver.compute_distance(0)
    chosen, rows = [], []
    for _ in range(count):
        chosen.append(int(np.argmax(nearest)))
        rows.append(solver.compute_distance(chosen[-1]))
        nearest = np.minimum(nearest, rows[-1]) if len(rows) > 1 else rows[-1]
    return np.array(chosen), np.stack(rows)


def classical_mds(dist: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Classical (Torgerson) MDS in 2D.

    dist : (k, k) float, mm, symmetric. Returns (x : (k, 2) float, mm, eigvecs : (k, 2) float,
    eigvals : (2,) float, mm^2) of the double-centred squared distances, largest first. The two
    eigenpairs come from Lanczos iteration (a full eigendecomposition is O(k^3)).
    """
    gram = dist ** 2
    row_mean = gram.mean(axis=1)
    gram -= row_mean[:, None]
    gram -= row_mean[None, :]
    gram += row_mean.mean()
    gram *= -0.5
    start = np.random.default_rng(0).standard_normal(len(dist))
    values, vectors = scipy.sparse.linalg.eigsh(gram, k=2, which='LA', v0=start)
    order = np.argsort(values)[::-1]
    values, vectors = values[order], vectors[:, order]
    if values[1] <= 0.0:
        raise PlanError('geodesic distances have no 2D structure (layer degenerates to a line)')
    return vectors * np.sqrt(values), vectors, values


def landmark_mds(landmarks: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """
    Landmark MDS (de Silva & Tenenbaum 2004): place all n points from k landmark distances.

    landmarks : (k,) int; dist : (k, n) float, mm, geodesics from each landmark.
    Returns (n, 2) float, mm.
    """
    between = dist[:, landmarks]
    between = 0.5 * (between + between.T)
    _, vectors, values = classical_mds(between)
    pseudo = vectors.T / np.sqrt(values)[:, None]
    mean_sq = (between ** 2).mean(axis=1)
    return (-0.5 * pseudo @ (dist ** 2 - mean_sq[:, None])).T


def isomap(vertices: np.ndarray, faces: np.ndarray, landmarks: int,
           max_vertices: int) -> np.ndarray:
    """Full Isomap (all-pairs geodesics + classical MDS) up to max_vertices, else landmarks."""
    if len(vertices) > max_vertices:
        LOG.info('isomap: %d vertices > isomap_max_vertices=%d, using landmark_isomap with %d '
                 'landmarks', len(vertices), max_vertices, landmarks)
        return landmark_isomap(vertices, faces, landmarks, max_vertices)
    return classical_mds(all_pairs_geodesics(vertices, faces))[0]


def landmark_isomap(vertices: np.ndarray, faces: np.ndarray, landmarks: int,
                    max_vertices: int) -> np.ndarray:
    """Heat geodesics from farthest-point landmarks + landmark MDS -> (n, 2) mm."""
    del max_vertices  # same signature as the other methods
    return landmark_mds(*landmark_geodesics(vertices, faces, landmarks))


def smacof(vertices: np.ndarray, faces: np.ndarray, landmarks: int,
           max_vertices: int) -> np.ndarray:
    """Metric SMACOF from the Isomap start: full matrix up to max_vertices, else sparse stress."""
    if len(vertices) <= max_vertices:
        from sklearn.manifold import smacof as sklearn_smacof   # ~1 s to import: only here
        dist = all_pairs_geodesics(vertices, faces)
        start = classical_mds(dist)[0]
        return sklearn_smacof(dist, metric=True, init=start, n_init=1,
                              max_iter=SMACOF_ITERATIONS, eps=SMACOF_EPS)[0]
    LOG.info('smacof: %d vertices > isomap_max_vertices=%d, sparse stress on %d landmarks and '
             'mesh edges', len(vertices), max_vertices, landmarks)
    chosen, dist = landmark_geodesics(vertices, faces, landmarks)
    return sparse_smacof(landmark_mds(chosen, dist), *stress_pairs(vertices, faces, chosen, dist))


def stress_pairs(vertices: np.ndarray, faces: np.ndarray, chosen: np.ndarray,
                 dist: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Pairs, target distances and weights of the sparse stress: vertex-landmark pairs and edges.

    chosen : (k,) int landmarks; dist : (k, n) float, mm, their geodesics. Vertex-landmark pairs
    (each unordered landmark pair once) get weight 1; mesh edges, with their 3D length as
    target, share the same total weight, so local shape counts as much as global distances.
    Returns (pairs : (p, 2) int, targets : (p,) float, mm, weights : (p,) float).
    """
    n = len(vertices)
    rank = np.full(n, len(chosen))
    rank[chosen] = np.arange(len(chosen))
    keep = rank[None, :] > np.arange(len(chosen))[:, None]
    rows = np.broadcast_to(chosen[:, None], dist.shape)[keep]
    cols = np.broadcast_to(np.arange(n)[None, :], dist.shape)[keep]
    edges = np.unique(np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    lengths = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    pairs = np.concatenate([np.stack([rows, cols], axis=1), edges])
    targets = np.concatenate([dist[keep], lengths])
    weights = np.concatenate([np.ones(len(rows)), np.full(len(edges), len(rows) / len(edges))])
    return pairs, targets, weights


def sparse_smacof(start: np.ndarray, pairs: np.ndarray, targets: np.ndarray,
                  weights: np.ndarray) -> np.ndarray:
    """
    Weighted stress majorisation (Guttman transform) over a sparse set of pairs.

    start : (n, 2) float, mm; pairs : (p, 2) int; targets : (p,) float, mm; weights : (p,).
    Minimises sum_p w_p (|x_i - x_j| - target_p)^2 with vertex 0 held (fixes the translation);
    returns (n, 2) float, mm.
    """
    n = len(start)
    i, j = pairs[:, 0], pairs[:, 1]
    laplacian = pair_laplacian(n, i, j, weights)
    solve = scipy.sparse.linalg.factorized(laplacian[1:, 1:].tocsc())
    column = laplacian[1:, 0].toarray().ravel()
    x = start.copy()
    stress = np.inf
    for _ in range(SMACOF_ITERATIONS):
        new_stress, rhs = guttman_terms(x, pairs, targets, weights)
        if stress - new_stress < SMACOF_EPS * new_stress:
            break
        stress = new_stress
        x = np.vstack([x[:1], np.column_stack(
            [solve(rhs[1:, k] - column * x[0, k]) for k in range(2)])])
    return x


def guttman_terms(x: np.ndarray, pairs: np.ndarray, targets: np.ndarray,
                  weights: np.ndarray) -> Tuple[float, np.ndarray]:
    """
    Stress of x (n, 2) mm over the pairs and the Guttman right-hand side B(x) x (n, 2).

    Works through the pairs in chunks so the temporaries stay small on large layers.
    """
    stress, rhs = 0.0, np.zeros_like(x)
    for lo in range(0, len(pairs), PAIR_CHUNK):
        i, j = pairs[lo:lo + PAIR_CHUNK, 0], pairs[lo:lo + PAIR_CHUNK, 1]
        w, target = weights[lo:lo + PAIR_CHUNK], targets[lo:lo + PAIR_CHUNK]
        delta = x[i] - x[j]
        length = np.maximum(np.linalg.norm(delta, axis=1), 1e-12)
        stress += float((w * (length - target) ** 2).sum())
        pull = delta * (w * target / length)[:, None]
        for k in range(2):
            rhs[:, k] += np.bincount(i, pull[:, k], len(x)) - np.bincount(j, pull[:, k], len(x))
    return stress, rhs


def pair_laplacian(n: int, i: np.ndarray, j: np.ndarray,
                   w: np.ndarray) -> scipy.sparse.csr_matrix:
    """Weighted graph Laplacian (n, n) of pairs (i, j) with weights w."""
    off = scipy.sparse.coo_matrix((np.concatenate([-w, -w]), (np.concatenate([i, j]),
                                                              np.concatenate([j, i]))), (n, n))
    degree = np.bincount(np.concatenate([i, j]), np.concatenate([w, w]), minlength=n)
    return (off + scipy.sparse.diags(degree)).tocsr()


METHODS: Dict[str, Callable[[np.ndarray, np.ndarray, int, int], np.ndarray]] = {
    'arap': lambda vertices, faces, *_: arap(vertices, faces),
    'lscm': lambda vertices, faces, *_: lscm(vertices, faces),
    'isomap': isomap,
    'landmark_isomap': landmark_isomap,
    'smacof': smacof,
}
