"""Cases of the robustness suite kept as files: its first design (issue 26 replaced the generator)
and cases of the second design that a test was written against.

Each folder of ``tests/data/suite_v1`` holds a cell, its path and its last exactly as the first
generator drew them; each of ``tests/data/suite_v2`` one the second generator drew (the test that
loads it names the seed and the case), the path cut to the stretch the test needs. The tests
written against those cases (a corridor-search premise each) load them from here. The robot files
are named through two placeholders, resolved on the machine that runs the test: ``@ROBOTS@`` (the
bundled ``cells/robots``) and ``@SHARE@`` (the example-robot-data package's ``share`` folder).
"""

from __future__ import annotations

import shutil
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = Path(__file__).resolve().parent / "data" / "suite_v1"


def _share() -> Path | None:
    try:
        d = Path(distribution("example-robot-data").locate_file("cmeel.prefix/share"))
    except PackageNotFoundError:
        return None
    return d if (d / "example-robot-data" / "robots").is_dir() else None


def suite_v1_case(name: str, tmp: Path) -> tuple[Path, Path]:
    """(cell, path) of case ``name`` copied into ``tmp`` with its robot files resolved here."""
    src = CASES / name if (CASES / name).is_dir() else CASES.parent / "suite_v2" / name
    dst = Path(tmp) / name
    shutil.copytree(src, dst)
    text = (src / "cell.yaml").read_text(encoding="utf-8")
    if "@SHARE@" in text:
        share = _share()
        if share is None:
            pytest.skip("needs the example-robot-data package")
        text = text.replace("@SHARE@", str(share))
    text = text.replace("@ROBOTS@", str(ROOT / "cells" / "robots"))
    mesh = "../pa10_brush_raster_spread/last.stl"
    if mesh in text:  # a shared last: copied beside this case
        shutil.copyfile(CASES / "pa10_brush_raster_spread" / "last.stl", dst / "last.stl")
        text = text.replace(mesh, "last.stl")
    (dst / "cell.yaml").write_text(text, encoding="utf-8")
    return dst / "cell.yaml", dst / "path.csv"
