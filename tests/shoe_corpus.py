"""Realistic shoe meshes made from the parametric lasts, in the ways real input differs.

Each maker returns a watertight, outward-wound trimesh in mm in the last frame (unless it
says otherwise). All are deterministic (seeded). Lengths in mm.

- :func:`outsole_shoe`: a finished-shoe bottom: the sole pushed down by a 4 mm outsole with
  3 mm tread lugs (a checker of 9 mm squares, up to the sole edge), and a welt: the band just
  above the feather edge pushed out horizontally by 3 mm;
- :func:`noisy`: vertex noise of a scan (σ = 0.2 mm along the vertex normals);
- :func:`coarse` / :func:`remeshed`: the last tessellated coarsely (decimated) / every edge split
  until ≤ 6 mm (re-meshed);
- :func:`hole_filled`: a patch of the side cut out and closed by a flat fan (a scan's filled hole);
- :func:`moved_in_metres`: rotated (y up, about 3° off the axes), moved and scaled to metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

from trajgen.cad.last import LastParams, make_last


def fine_last(style: str = "derby", shaft_mm: float = 0.0, stations: int = 140, ring: int = 112) -> trimesh.Trimesh:
    return make_last(LastParams(style=style, shaft_mm=shaft_mm, stations=stations, ring=ring))


def outsole_shoe(mesh: trimesh.Trimesh, lug_mm: float = 3.0, sole_mm: float = 4.0, welt_mm: float = 3.0,
                 square_mm: float = 9.0) -> trimesh.Trimesh:
    """Outsole with tread lugs and a welt, by moving vertices (the topology stays closed)."""
    V = mesh.vertices.copy()
    n = mesh.vertex_normals
    sole = n[:, 2] < -0.5
    lug = ((np.floor(V[:, 0] / square_mm) + np.floor(V[:, 1] / square_mm)) % 2 == 0) * lug_mm
    V[sole, 2] -= sole_mm + lug[sole]
    # the welt: the band 0–6 mm above the sole edge (by height over the nearest sole vertex)
    z_edge = np.interp(V[:, 0], *_sole_line(mesh.vertices[sole]))
    band = ~sole & (V[:, 2] - z_edge < 6.0) & (n[:, 2] < 0.3)
    h = n[band, :2] / np.maximum(np.linalg.norm(n[band, :2], axis=1)[:, None], 1e-9)
    V[band, :2] += welt_mm * h
    out = trimesh.Trimesh(V, mesh.faces, process=False)
    return out


def _sole_line(sole_vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Highest sole vertex per 4 mm bin of x (the sole edge's height), as (x, z) for np.interp."""
    x, z = sole_vertices[:, 0], sole_vertices[:, 2]
    edges = np.arange(x.min(), x.max() + 4.0, 4.0)
    b = np.digitize(x, edges)
    xs = np.array([x[b == k].mean() for k in np.unique(b)])
    zs = np.array([z[b == k].max() for k in np.unique(b)])
    return xs, zs


def noisy(mesh: trimesh.Trimesh, sigma_mm: float = 0.2, seed: int = 1) -> trimesh.Trimesh:
    rng = np.random.default_rng(seed)
    V = mesh.vertices + rng.normal(0.0, sigma_mm, len(mesh.vertices))[:, None] * mesh.vertex_normals
    return trimesh.Trimesh(V, mesh.faces, process=False)


def coarse(style: str = "derby") -> trimesh.Trimesh:
    return make_last(LastParams(style=style, stations=40, ring=28))


def remeshed(mesh: trimesh.Trimesh, max_edge_mm: float = 6.0) -> trimesh.Trimesh:
    V, F = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge_mm)
    out = trimesh.Trimesh(V, F, process=True)
    return out


def hole_filled(mesh: trimesh.Trimesh, centre=(20.0, 0.0, -60.0), radius_mm: float = 12.0) -> trimesh.Trimesh:
    """A patch of faces on the +y side near ``centre`` (x, -, z) removed and filled flat."""
    c = mesh.triangles_center
    side = c[:, 1] > 0
    d = np.hypot(c[:, 0] - centre[0], c[:, 2] - centre[2])
    keep = ~(side & (d < radius_mm))
    F = mesh.faces[keep]
    # the hole's rim: directed edges of the kept faces whose reverse is missing; closed by a fan
    # to the rim's centroid, wound like the surface (a scanner's flat fill)
    e = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    have = {tuple(x) for x in e}
    rim = np.array([x for x in e if (x[1], x[0]) not in have])
    c = mesh.vertices[np.unique(rim)].mean(axis=0)
    V = np.vstack([mesh.vertices, c])
    fan = np.column_stack([rim[:, 1], rim[:, 0], np.full(len(rim), len(mesh.vertices))])
    out = trimesh.Trimesh(V, np.vstack([F, fan]), process=False)
    out.remove_unreferenced_vertices()
    return out


def moved_in_metres(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, np.ndarray]:
    """(the mesh with y up and x heel → toe, turned 3° about two axes, moved, in m; the 4 × 4
    transform applied, last frame mm → file frame m)."""
    to_y_up = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    tilt = trimesh.transformations.euler_matrix(np.radians(3.0), 0.0, np.radians(2.5))
    move = trimesh.transformations.translation_matrix([130.0, -40.0, 410.0])
    scale = np.diag([1e-3, 1e-3, 1e-3, 1.0])
    T = scale @ move @ tilt @ to_y_up
    out = mesh.copy()
    out.apply_transform(T)
    return out, T


def side_by_side(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    other = mesh.copy()
    other.apply_translation([0.0, 140.0, 0.0])
    return trimesh.util.concatenate([mesh, other])


def triangle_soup(n: int = 400, seed: int = 3) -> trimesh.Trimesh:
    rng = np.random.default_rng(seed)
    V = rng.uniform([-60, -50, -120], [200, 50, 0], (3 * n, 3))
    return trimesh.Trimesh(V, np.arange(3 * n).reshape(n, 3), process=False)
