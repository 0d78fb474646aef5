"""``trajgen verify JOBDIR``: check a written job folder independently (trajgen/verify.py).

Exit 0 when every check passes, 3 when any fails (each violation is named by its file and
row, waypoint or knot), 2 when the folder is not the folder of an ``ok`` job.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

if TYPE_CHECKING:
    from ..verify import VerifyResult


def format_table(rows: list[list[str]]) -> str:
    """Left-aligned text columns (the first row is the header)."""
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def render(result: VerifyResult) -> str:
    """The text the command prints: summary table, then one line per violation."""
    out = [
        f"verify {result.job_dir}: {'ok' if result.ok else f'{len(result.violations)} violations'} "
        f"({result.seconds:.2f} s)",
        "",
        format_table(result.table()),
    ]
    if result.violations:
        out.append("")
        out += [f"  {v}" for v in result.violations]
    return "\n".join(out)


@click.command()
@click.argument("job_dir", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of the table.")
@click.option(
    "--clearance-budget",
    default=2.5,
    show_default=True,
    type=float,
    help="Time budget of the clearance check (s): every k-th process sample within it.",
)
def verify(job_dir: Path, as_json: bool, clearance_budget: float) -> None:
    """Check a job folder written by 'trajgen run': input hashes, sample times, joint limits,
    contact at every waypoint, clearance, and every controller file against program.csv.

    Exit 0 clean, 3 violations (each named), 2 not a job folder.
    """
    from ..verify import verify_job  # heavy (pinocchio, scipy, fcl): start-up time of the other commands

    res = verify_job(job_dir, clearance_budget_s=clearance_budget)
    if as_json:
        click.echo(json.dumps(res.as_dict(), indent=2))
    else:
        click.echo(render(res))
    sys.exit(0 if res.ok else 3)
