"""Shared fixtures: the bundled cells and paths, and small derived inputs."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CELLS = ROOT / "cells"
SAMPLES = ROOT / "cad_samples"


@functools.cache
def bundled_jobs() -> dict[str, tuple[str, str, str | None]]:
    """The bundled jobs (``scripts/bundled_jobs.py``'s one list): name → (cell under cells/, path
    under cad_samples/, tool or None)."""
    spec = importlib.util.spec_from_file_location("bundled_jobs", ROOT / "scripts" / "bundled_jobs.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.BUNDLED


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture()
def roughing_cell() -> Path:
    return CELLS / "pa10_roughing.yaml"


@pytest.fixture()
def roughing_path() -> Path:
    return SAMPLES / "reference_last" / "roughing.csv"


def write_cell_variant(tmp_path: Path, src: Path, edit) -> Path:
    """A copy of a cell with ``edit(dict)`` applied, written next to the original's references."""
    import yaml

    data = yaml.safe_load(src.read_text())
    edit(data)
    # keep relative references valid: rewrite them as absolute paths
    data["robot"]["urdf"] = str((src.parent / data["robot"]["urdf"]).resolve())
    if data.get("workpiece", {}).get("mesh"):
        data["workpiece"]["mesh"] = str((src.parent / data["workpiece"]["mesh"]).resolve())
    out = tmp_path / src.name
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def head_of_path(tmp_path: Path, src: Path, rows: int) -> Path:
    """The first ``rows`` waypoints of a path file (header kept)."""
    lines = src.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    out = tmp_path / f"head{rows}_{src.name}"
    out.write_text("\n".join(head + body[: rows + 1]) + "\n")
    return out


def rows_of_path(dst: Path, src: Path, rows: slice) -> Path:
    """The waypoints ``rows`` of a path file (its header and column line kept), written to ``dst``."""
    lines = src.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if ln and not ln.startswith("#")]
    dst.write_text("\n".join(head + [body[0]] + body[1:][rows]) + "\n")
    return dst


def long_path(dst: Path, src: Path, laps: int = 3) -> Path:
    """``src``'s waypoints repeated ``laps`` times (a closed loop run round again): a job that takes
    many seconds, for tests that must catch a job while it runs (kills, timeouts)."""
    lines = src.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    dst.write_text("\n".join(head + body[:1] + body[1:] * laps) + "\n")
    return dst
