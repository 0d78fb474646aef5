"""Numeric comparison of generated files with committed ones (tolerant of CPU SIMD differences).

numpy's vectorised maths may round the last bit differently on different CPUs (AVX2 against
AVX-512), so a file regenerated on another machine can differ from the committed one in the
last bits. Tests that compare generated floats with committed files use these helpers; byte
identity is only asserted between two runs on the same machine.
"""

from __future__ import annotations

import re

import numpy as np

STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def read_binary_stl(data: bytes) -> tuple[bytes, np.ndarray]:
    """(80-byte header, triangle records) of a binary STL."""
    count = int(np.frombuffer(data[80:84], "<u4")[0])
    assert len(data) == 84 + count * STL_RECORD.itemsize, "not a binary STL of the stated size"
    return data[:80], np.frombuffer(data[84:], STL_RECORD)


def assert_stl_close(generated: bytes, committed: bytes, vertex_tol_mm: float = 1e-6, normal_tol: float = 1e-6) -> None:
    """Same header, same triangles in the same order, vertices within ``vertex_tol_mm`` (plus one
    float32 ulp, the STL's own resolution) and facet normals within ``normal_tol``."""
    head_a, a = read_binary_stl(generated)
    head_b, b = read_binary_stl(committed)
    assert head_a == head_b
    assert len(a) == len(b), f"{len(a)} triangles against {len(b)}"
    va, vb = a["vertices"].astype(float), b["vertices"].astype(float)
    tol = vertex_tol_mm + np.spacing(np.abs(b["vertices"])).astype(float)
    bad = np.abs(va - vb) > tol
    assert not bad.any(), f"{int(bad.any(axis=(1, 2)).sum())} triangles moved, up to {np.abs(va - vb).max():.3g} mm"
    dn = np.abs(a["normal"].astype(float) - b["normal"].astype(float)).max()
    assert dn <= normal_tol, f"facet normals differ by {dn:.3g}"
    assert np.array_equal(a["attr"], b["attr"])


def assert_text_numbers_close(generated: str, committed: str, rtol: float = 1e-5, atol: float = 1e-9) -> None:
    """The same text once every number is taken out, and the numbers equal within rtol/atol."""
    split_a, split_b = _NUMBER.split(generated), _NUMBER.split(committed)
    assert split_a == split_b, "the texts differ outside their numbers"
    na = np.array([float(x) for x in _NUMBER.findall(generated)])
    nb = np.array([float(x) for x in _NUMBER.findall(committed)])
    assert na.shape == nb.shape
    np.testing.assert_allclose(na, nb, rtol=rtol, atol=atol)


def assert_path_csv_close(generated: str, committed: str, point_tol_mm: float, unit_tol: float) -> None:
    """Path CSV texts (DESIGN.md §4.1): identical comment and column lines, the same number of
    rows, points within ``point_tol_mm`` and unit vectors (normals, tangents) within ``unit_tol``."""
    lines_a, lines_b = generated.splitlines(), committed.splitlines()
    meta_a = [ln for ln in lines_a if ln.startswith("#") or not _NUMBER.match(ln)]
    meta_b = [ln for ln in lines_b if ln.startswith("#") or not _NUMBER.match(ln)]
    assert meta_a == meta_b, "header or column lines differ"
    cols = next(ln for ln in lines_b if not ln.startswith("#")).split(",")
    rows_a = np.array([[float(v) for v in ln.split(",")] for ln in lines_a if ln not in meta_a])
    rows_b = np.array([[float(v) for v in ln.split(",")] for ln in lines_b if ln not in meta_b])
    assert rows_a.shape == rows_b.shape, f"{rows_a.shape} rows against {rows_b.shape}"
    for j, name in enumerate(cols):
        tol = point_tol_mm if name in ("x", "y", "z") else unit_tol if name[0] in "nt" and len(name) == 2 else 1e-9
        diff = np.abs(rows_a[:, j] - rows_b[:, j])
        assert diff.max() <= tol, f"column {name}: up to {diff.max():.3g} apart (tolerance {tol:g})"

