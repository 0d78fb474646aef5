"""The roughing path: a closed loop on the upper at a margin above the feather edge.

Method (lengths in mm, last frame of :mod:`trajgen.cad.last`):

1. Sole check: the area facing flat down (n_z < −cos 15°) must be ≥ 15 % of the footprint
   (:func:`flat_bottom_area`), else the mesh has no clear bottom (an input error).
2. Feather edge: the iso-line n_z = −cos(``SOLE_ANGLE_DEG``) of the (area-weighted) vertex
   normals, by marching triangles (linear interpolation along the edges; the longest closed
   loop), resampled at 0.5 mm, smoothed (periodic Gaussian, σ = 3 mm) and projected back
   onto the surface.
3. Margin line: each feather point walks ``margin_mm`` along the surface, away from the
   sole, in sub-steps of ≤ 0.5 mm: direction b = ±(n × t) (in the tangent plane,
   perpendicular to the edge, the sign with b_z > 0), then closest-point projection.
4. The line is smoothed again, resampled to ``spacing_mm`` (N = round(perimeter/spacing),
   so the closing gap last → first is one spacing and the loop is not closed by a repeated
   point), projected onto the mesh; resampling and projection are repeated twice.
5. Normals: area-weighted face normals smoothed over ``normal_smoothing_mm``
   (:meth:`Surface.normals`); feed tangents: central differences orthogonal to n.
6. Order: counter-clockwise seen from above (+z), starting at the heel back or the toe tip:
   the point, among those within 8 mm of the rearmost (foremost) x, closest to the middle of
   their y range.
7. Optional refinement (``max_turn_deg``, off by default): where the contact frame turns by more
   than ``max_turn_deg`` between neighbours (:func:`frame_turn_deg`), points are inserted between
   them (:func:`_refine_turns`) until every neighbour pair turns by at most ``max_turn_deg`` or the
   spacing reaches ``TURN_FLOOR_MM``; the even points of steps 4–6 are kept unchanged.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import trimesh
from scipy.interpolate import CubicSpline

from ..errors import InputError
from ..pathfile import PathData
from .grading import grading_basis
from .surface import (
    FLAT_BOTTOM_MIN,
    SOLE_ANGLE_DEG,
    Surface,
    flat_bottom_area,
    orthonormal_tangents,
    resample_closed,
    smooth_closed,
    tangents_closed,
)

FRAME_NOTE = "origin top centre of the last (cone); +x heel->toe; +z up (sole at -z); y = z x x"
TURN_FLOOR_MM = 0.1  # smallest spacing the max_turn_deg refinement makes (mm)
TURN_MAX_ROUNDS = 12  # refinement rounds (each splits every offending pair; turns shrink about as 1/k)


def feather_edge(mesh: trimesh.Trimesh, surface: Surface | None = None, file: str | None = None) -> np.ndarray:
    """The feather edge (sole/upper boundary) as a closed, smoothed polyline on the surface (mm).

    Raises :class:`InputError` when the mesh has no clear bottom (the area facing flat down,
    within 15° of −z, is under 15 % of the footprint x-extent × y-extent, or no loop exists).
    """
    surface = surface or Surface(mesh)
    down, footprint = flat_bottom_area(mesh)
    if down < FLAT_BOTTOM_MIN * footprint:
        raise InputError(
            f"no clear bottom (sole): the flat downward-facing area is {down:.0f} mm², expected at least "
            f"{FLAT_BOTTOM_MIN:.0%} of the footprint ({FLAT_BOTTOM_MIN * footprint:.0f} mm²); check the up axis",
            file,
        )
    loop = _iso_loop(mesh, -math.cos(math.radians(SOLE_ANGLE_DEG)), file)
    loop, ds = resample_closed(loop, 0.5)
    loop = smooth_closed(loop, 3.0 / ds)
    loop, _, _ = surface.project(loop)
    return loop


def _iso_loop(mesh: trimesh.Trimesh, level: float, file: str | None) -> np.ndarray:
    """The longest closed iso-line n_z(vertex) = level (marching triangles on vertex normals).

    Vertex normals are trimesh's area-weighted ones, interpolated linearly along edges, so the
    line runs smoothly through the triangles instead of along the zig-zag of face edges.
    """
    f = mesh.vertex_normals[:, 2] - level
    f = np.where(np.abs(f) < 1e-12, 1e-12, f)
    edges = mesh.edges_unique
    fa, fb = f[edges[:, 0]], f[edges[:, 1]]
    crossing = (fa * fb) < 0
    t = np.where(crossing, fa / np.where(crossing, fa - fb, 1.0), 0.0)
    va, vb = mesh.vertices[edges[:, 0]], mesh.vertices[edges[:, 1]]
    pts = va + t[:, None] * (vb - va)
    fe = mesh.faces_unique_edges  # (faces, 3) unique-edge ids of each face
    cross_f = crossing[fe]
    rows = np.nonzero(cross_f.sum(axis=1) == 2)[0]
    graph = nx.Graph()
    for r in rows:
        a, b = fe[r][cross_f[r]]
        graph.add_edge(int(a), int(b))
    best: list[int] = []
    best_len = 0.0
    for comp in nx.connected_components(graph):
        sub = graph.subgraph(comp)
        if len(comp) < 4 or any(d != 2 for _, d in sub.degree()):
            continue
        order = [n for n, _ in nx.find_cycle(sub)]
        ring = pts[order]
        length = float(np.linalg.norm(np.diff(np.vstack([ring, ring[:1]]), axis=0), axis=1).sum())
        if length > best_len:
            best, best_len = order, length
    if not best:
        raise InputError("no clear bottom (sole): no closed boundary between the sole and the upper", file)
    return pts[best]


def _orient(points: np.ndarray, start: str) -> np.ndarray:
    """Counter-clockwise seen from +z, rolled so that the path starts at the heel or the toe."""
    x, y = points[:, 0], points[:, 1]
    signed = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    if signed < 0:
        points = points[::-1]
    x = points[:, 0]
    end = x <= x.min() + 8.0 if start == "heel" else x >= x.max() - 8.0
    y_mid = 0.5 * (points[end, 1].min() + points[end, 1].max())
    cand = np.nonzero(end)[0]
    i0 = int(cand[np.argmin(np.abs(points[cand, 1] - y_mid))])
    return np.roll(points, -i0, axis=0)


def margin_line(surface: Surface, feather: np.ndarray, margin_mm: float, substep_mm: float = 0.5) -> np.ndarray:
    """Walk each feather-edge point ``margin_mm`` along the surface away from the sole (mm)."""
    p = feather.copy()
    if margin_mm <= 0:
        return p
    nsteps = max(1, int(math.ceil(margin_mm / substep_mm)))
    h = margin_mm / nsteps
    t = np.roll(feather, -1, axis=0) - np.roll(feather, 1, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    for _ in range(nsteps):
        n = surface.normals(p, 0.0)
        b = np.cross(n, t)
        b -= np.einsum("ij,ij->i", b, n)[:, None] * n
        b /= np.linalg.norm(b, axis=1)[:, None]
        b *= np.where(b[:, 2] < 0, -1.0, 1.0)[:, None]
        p, _, _ = surface.project(p + h * b)
    return p


def frame_turn_deg(normals: np.ndarray, tangents: np.ndarray, closed: bool = True) -> np.ndarray:
    """Rotation angle (deg) between consecutive contact frames F_i of a path (DESIGN.md §2).

    F_i = [x, y, z] with z = −n_i, x = t_i made orthogonal to z, y = z × x; the angle of
    F_iᵀ F_{i+1} is arccos((trace − 1)/2). Element i is the pair i → i+1; for a ``closed`` loop
    the last element is the closing pair last → first (m values), otherwise m − 1 values.
    """
    z = -np.asarray(normals, float)
    z = z / np.linalg.norm(z, axis=1)[:, None]
    x = orthonormal_tangents(np.asarray(tangents, float), z)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=2)  # columns x, y, z
    R2 = np.roll(R, -1, axis=0) if closed else R[1:]
    R1 = R if closed else R[:-1]
    trace = np.einsum("nij,nij->n", R1, R2)
    return np.degrees(np.arccos(np.clip(0.5 * (trace - 1.0), -1.0, 1.0)))


def _refine_turns(
    surface: Surface,
    line: np.ndarray,
    normals: np.ndarray,
    tangents: np.ndarray,
    smooth: np.ndarray,
    normal_smoothing_mm: float,
    ds: float,
    max_turn_deg: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Insert surface points where neighbouring frames turn by more than ``max_turn_deg`` (deg).

    The even loop (N points, spacing ``ds`` mm, first point not repeated) is parametrised by
    its index u ∈ [0, N). A pair (u_a, u_b) whose frames turn by θ > ``max_turn_deg`` is split
    into k = ceil(θ / max_turn_deg) equal parameter steps (fewer when a step would fall under
    ``TURN_FLOOR_MM``); the new points are the periodic cubic spline through the even points at
    those u, projected onto the mesh (closest point); their normals are the same smoothed normals
    (:meth:`Surface.normals`, ``normal_smoothing_mm``); their feed tangents are the central
    differences of the smoothed line S (``smooth``) taken as S(u + 1) − S(u − 1) with S linear
    between the even samples — at the even points exactly the unrefined tangents, in between their
    linear blend — made orthogonal to n. Rounds repeat (at most ``TURN_MAX_ROUNDS``) until no pair
    can be split. The even points, their normals and tangents are kept unchanged.

    Returns (points, normals, tangents, u, rounds).
    """
    n_even = len(line)
    closed_line = np.vstack([line, line[:1]])
    spline = CubicSpline(np.arange(n_even + 1, dtype=float), closed_line, bc_type="periodic")
    diff = np.roll(smooth, -1, axis=0) - np.roll(smooth, 1, axis=0)  # raw central differences D_i
    du_floor = TURN_FLOOR_MM / ds

    def raw_tangent(u: np.ndarray) -> np.ndarray:
        i0 = np.floor(u).astype(np.int64)
        a = (u - i0)[:, None]
        return (1.0 - a) * diff[i0 % n_even] + a * diff[(i0 + 1) % n_even]

    u = np.arange(n_even, dtype=float)
    P, Nrm, T = line.copy(), normals.copy(), tangents.copy()
    rounds = 0
    while rounds < TURN_MAX_ROUNDS:
        ang = frame_turn_deg(Nrm, T)
        gap = np.diff(np.append(u, float(n_even)))
        k = np.ceil(ang / max_turn_deg - 1e-9)
        k = np.minimum(k, np.floor(gap / du_floor + 1e-9))
        split = np.nonzero((ang > max_turn_deg) & (k >= 2))[0]
        if len(split) == 0:
            break
        rounds += 1
        new_u = np.concatenate([u[i] + gap[i] * np.arange(1, int(k[i])) / k[i] for i in split])
        new_p, _, _ = surface.project(spline(new_u))
        new_n = surface.normals(new_p, normal_smoothing_mm)
        new_t = orthonormal_tangents(raw_tangent(new_u), new_n)
        u = np.concatenate([u, new_u])
        order = np.argsort(u, kind="stable")
        u = u[order]
        P = np.vstack([P, new_p])[order]
        Nrm = np.vstack([Nrm, new_n])[order]
        T = np.vstack([T, new_t])[order]
    return P, Nrm, T, u, rounds


def roughing_path(
    mesh: trimesh.Trimesh,
    margin_mm: float = 3.0,
    spacing_mm: float = 1.5,
    start: str = "heel",
    normal_smoothing_mm: float = 15.0,
    file: str | None = None,
    max_turn_deg: float | None = None,
) -> PathData:
    """Closed roughing loop ``margin_mm`` (geodesic) above the feather edge, on the mesh surface.

    Points are on the surface (closest-point projection), spaced evenly by ``spacing_mm``
    (the exact spacing is perimeter/round(perimeter/spacing)); normals outward, smoothed over
    ``normal_smoothing_mm`` (default 15 mm: about the width of the roughed band, so the disc sees
    the surface's trend, not its facets); tangents along the direction of travel, counter-clockwise seen
    from above, starting at ``start`` (``heel``: rearmost point, ``toe``: foremost point).
    The first point is not repeated at the end: the loop closes by one spacing.
    ``file`` only names the mesh in error messages.

    ``max_turn_deg`` (deg, default None: off): after the even resampling, where the contact frame
    (z = −n, x = t; :func:`frame_turn_deg`) turns by more than this between neighbours, points are
    inserted on the surface between them (:func:`_refine_turns`) until every pair turns by at most
    ``max_turn_deg`` or the spacing reaches ``TURN_FLOOR_MM`` (0.1 mm). The even points stay, the
    start point and the closed loop too; spacing is then at most the even spacing. The header records
    the option, the spacing range (``spacing_min_mm``, ``spacing_max_mm``), the largest turn left
    and, when the floor stopped the refinement, ``max_turn_unmet``. Off, the output is unchanged.
    """
    if start not in ("heel", "toe"):
        raise InputError(f"start must be 'heel' or 'toe', got '{start}'", file, key="start")
    if not spacing_mm > 0 or not margin_mm >= 0 or not normal_smoothing_mm >= 0:
        raise InputError(
            "expected spacing_mm > 0, margin_mm >= 0 and normal_smoothing_mm >= 0, got "
            f"{spacing_mm}, {margin_mm}, {normal_smoothing_mm}",
            file,
            key="spacing_mm",
        )
    if max_turn_deg is not None and not (math.isfinite(max_turn_deg) and max_turn_deg > 0):
        raise InputError(f"expected max_turn_deg > 0, got {max_turn_deg}", file, key="max_turn_deg")
    surface = Surface(mesh)
    feather = feather_edge(mesh, surface, file)
    line = margin_line(surface, feather, margin_mm)
    line, ds = resample_closed(line, 0.5)
    line = smooth_closed(line, 1.5 / ds)
    for _ in range(3):
        line, ds = resample_closed(line, spacing_mm)
        line, _, _ = surface.project(line)
    line = _orient(line, start)
    normals = surface.normals(line, normal_smoothing_mm)
    # feed directions from the smoothed line: the projected points carry the mesh's facets, whose
    # few-degree kinks would become joint-space jitter and slow the retimed feed
    smooth = smooth_closed(line, 3.0 / ds)
    tangents = tangents_closed(smooth, normals)
    perimeter = float(np.linalg.norm(np.diff(np.vstack([line, line[:1]]), axis=0), axis=1).sum())
    refine: dict[str, str] = {}
    if max_turn_deg is not None:
        turn_before = frame_turn_deg(normals, tangents)
        n_even = len(line)
        line, normals, tangents, _, rounds = _refine_turns(
            surface, line, normals, tangents, smooth, normal_smoothing_mm, ds, max_turn_deg
        )
        turn = frame_turn_deg(normals, tangents)
        seg = np.linalg.norm(np.roll(line, -1, axis=0) - line, axis=1)
        refine = {
            "max_turn_deg": f"{max_turn_deg:g}",
            "turn_refinement": f"{len(line) - n_even} points inserted ({rounds} refinement rounds) where the frame "
            f"turned by more than {max_turn_deg:g} deg (up to {turn_before.max():.2f} deg between the {n_even} even "
            f"points); spline through the even points, projected; spacing floor {TURN_FLOOR_MM:g} mm",
            "spacing_min_mm": f"{seg.min():.4f}",
            "spacing_max_mm": f"{seg.max():.4f}",
            "frame_turn_max_deg": f"{turn.max():.3f}",
        }
        unmet = turn > max_turn_deg + 1e-9
        if unmet.any():
            refine["max_turn_unmet"] = (
                f"{int(unmet.sum())} pairs still turn more than {max_turn_deg:g} deg (up to {turn.max():.3f}) "
                f"at the {TURN_FLOOR_MM:g} mm spacing floor or after {TURN_MAX_ROUNDS} rounds"
            )
    header = {
        "operation": "roughing",
        "frame_convention": FRAME_NOTE,
        "margin_mm": f"{margin_mm:g}",
        "spacing_mm": f"{ds:.4f}",
        **refine,
        "normal_smoothing_mm": f"{normal_smoothing_mm:g}",
        "start": start,
        "direction": "counter-clockwise seen from +z (top)",
        "closed": "yes (last point -> first point is one spacing; first point not repeated)"
        if not refine
        else "yes (last point -> first point is at most one spacing; first point not repeated)",
        "perimeter_mm": f"{perimeter:.3f}",
        **grading_basis(mesh).to_header(),
    }
    return PathData(line, normals, tangents, header=header)
