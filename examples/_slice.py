"""Shared by the numbered examples: the bundled inputs and a short slice of a path file."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent  # the trajgen checkout
CELLS = ROOT / "cells"
SAMPLES = ROOT / "cad_samples" / "reference_last"


def path_slice(src: Path, rows: int, dst: Path) -> Path:
    """The first ``rows`` waypoints of the path file ``src`` (its header kept), written to ``dst``."""
    lines = src.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text("\n".join(head + body[: rows + 1]) + "\n")  # body[0] is the column header
    return dst
