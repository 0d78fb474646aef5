"""Start-up of the command line: `import trajgen.cli` loads no heavy library (issue #15).

A behaviour test, not a timed one: in a fresh interpreter, importing the CLI (everything that
`trajgen --help` needs) must leave toppra, trimesh, matplotlib (and the other heavy libraries the
commands use) out of ``sys.modules``; they are imported inside the commands that use them.
"""

from __future__ import annotations

import json
import subprocess
import sys

from click.testing import CliRunner

HEAVY = ("toppra", "trimesh", "matplotlib", "scipy", "pinocchio", "fcl", "coal", "numpy")


def _loaded_after(code: str) -> list[str]:
    """The heavy modules in sys.modules after running ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_cli_loads_no_heavy_library():
    assert _loaded_after("import trajgen.cli") == []


def test_help_of_every_command_loads_no_heavy_library():
    # the top-level help and each command's own help are drawn without importing what they run
    code = (
        "from click.testing import CliRunner\nfrom trajgen.cli import cli\n"
        "for args in ([], ['run'], ['verify'], ['batch'], ['report'], ['path', 'raster'], ['grade'],"
        " ['cell', 'check']):\n"
        "    r = CliRunner().invoke(cli, [*args, '--help'])\n"
        "    assert r.exit_code == 0, (args, r.output)"
    )
    assert _loaded_after(code) == []


def test_help_lists_every_command():
    from trajgen.cli import cli

    res = CliRunner().invoke(cli, ["--help"])
    assert res.exit_code == 0
    for name in ("run", "verify", "report", "batch", "path", "grade", "cell"):
        assert f"\n  {name} " in res.output


def test_cli_choices_match_the_cad_modules():
    # the CLI writes the choices of --region and --up/--forward itself (no cad import at start-up)
    from trajgen.cad.meshio import AXES
    from trajgen.cad.raster import REGIONS
    from trajgen.cli.path_cmds import AXIS_NAMES
    from trajgen.cli.path_cmds import REGIONS as CLI_REGIONS

    assert CLI_REGIONS == REGIONS
    assert AXIS_NAMES == tuple(sorted(AXES))


def test_verify_report_and_batch_do_not_import_toppra_or_matplotlib_up_front():
    # `trajgen verify` reads the job's request type (trajgen.job); toppra (which imports matplotlib)
    # is imported only where a job retimes, matplotlib only where a figure is drawn
    loaded = _loaded_after("import trajgen.job, trajgen.verify, trajgen.batch, trajgen.report, trajgen.report.index")
    assert "toppra" not in loaded and "matplotlib" not in loaded, loaded


def test_report_package_imports_no_model_or_plotting_library():
    # `trajgen report` reads job folders: pinocchio and trimesh only where the job computes its views
    # and playback, matplotlib only where a figure is drawn
    loaded = _loaded_after("import trajgen.report, trajgen.report.html, trajgen.report.index")
    assert loaded == ["numpy"], loaded
