"""Feasibility map of a job: the best margin along the path for each value of the tool's main free parameter.

For the tool's first virtual joint (φ of a torus or cylinder, θ of an axisymmetric tool;
a point tool has none and gets no map) the map answers: *had the optimiser held this joint
at value v at waypoint i, how much margin would the rest of the configuration have had?*

For every sampled waypoint i (at most ~40 on a stride, plus the first, worst and last
waypoint of every failure stretch, and every failing waypoint while they are few) and each of
``values`` equally spaced values v_k over the joint's range:

1. lock the joint at v_k and solve the remaining joints (robot joints and the other virtual
   joints) by the job's own damped weighted closed loop (DESIGN.md §3)::

       Δq = J̄ e + N H⁻¹(−∇p) α,     J̄ = H⁻¹ Jᵀ (J H⁻¹ Jᵀ + λ² I)⁻¹

   The lock is a virtual inertia of 10⁹ on that joint in H: its column of H⁻¹ Jᵀ vanishes
   (relative weight 10⁻⁹/H_v) so the joint stays put, and the null-space term keeps acting on the
   job's objectives, so the solution is pushed towards the best margin reachable locally.
   Warm start: the job's configuration at waypoint i for the value nearest to the job's own,
   then continuation outwards (each value starts from its neighbour's solution). The
   iterations are bounded (``iterations`` closed-loop corrections, then ``polish`` null-space
   steps at the fixed target and a final correction).
2. record the margin m = 1 − max_o c_o over every monitor o of the job (joint limits,
   clearance, singularity; c = criticality: 0 outside the objective's influence zone, 1 at its
   threshold), clipped to [−1, 1]; m ≥ 0 is feasible. Where the task itself cannot be met
   (position error > ``tolerance.position_mm`` or orientation error > ``tolerance.orientation_deg``
   after the budget) m = −1 and ``tracked`` = 0.

This is a *local* estimate (one continuation from the job's own configuration): a value
marked infeasible might be reachable from another posture, a value marked feasible is.

Output ``feasibility.csv`` (comment lines first)::

    # trajgen-feasibility 1
    # joint: phi
    # unit: rad
    index,s_mm,value,margin,tracked,limiting

``value`` is in rad (m for a prismatic joint), ``limiting`` names the most critical monitor and
its culprit (``clearance/link6|wheel_hood_top``, ``joint_limits/W2``) or ``task`` when untracked.
Rows are ordered by waypoint, then value; the same job gives the same bytes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..fileio import atomic_write_text
from ..integrator import IntegrationResult, NullSpaceIntegrator

FEASIBILITY_FILE = "feasibility.csv"
FEASIBILITY_COLUMNS = ("index", "s_mm", "value", "margin", "tracked", "limiting")
#: virtual inertia that locks the mapped joint (relative to the mechanism's, ~1e-3)
_LOCK_INERTIA = 1e9
MAX_WAYPOINTS = 40
#: how the virtual joints are written in the report
SYMBOLS = {"phi": "φ", "theta": "θ", "gamma": "γ"}
#: null-space polish only where the margin 1 − c is near the edge of feasibility (c in this band)
POLISH_BAND = (0.5, 1.5)


def sampled_waypoints(m: int, failures: list[dict], waypoint_stride: int | None = None,
                      max_waypoints: int = MAX_WAYPOINTS) -> list[int]:
    """Waypoint indices of the map: a stride (at most ``max_waypoints``), the last waypoint, and the
    failing ones (first, worst and last of each failure stretch; all failing waypoints while their
    number stays within ``max_waypoints``)."""
    if m <= 0:
        return []
    stride = waypoint_stride or max(1, math.ceil(m / max_waypoints))
    idx = set(range(0, m, stride)) | {m - 1}
    failing: set[int] = set()
    for f in failures:
        a = f.get("waypoint")
        if not isinstance(a, int):
            continue
        b = f.get("last_waypoint", a)
        w = f.get("worst_waypoint", a)
        idx.update(k for k in (a, b, w) if isinstance(k, int) and 0 <= k < m)
        if isinstance(b, int):
            failing.update(range(max(0, a), min(m - 1, b) + 1))
    if len(failing) <= max_waypoints:
        idx |= failing
    else:
        fs = sorted(failing)
        step = math.ceil(len(fs) / max_waypoints)
        idx.update(fs[::step])
    return sorted(idx)


def compute_feasibility(
    setup,
    result: IntegrationResult,
    out_dir: Path,
    waypoint_stride: int | None = None,
    values: int = 13,
    iterations: int = 40,
    polish: int = 6,
) -> Path | None:
    """Write ``out_dir/feasibility.csv`` (atomically) and return its path; None for a tool without
    virtual joints (nothing is written).

    ``setup`` is the job's :class:`trajgen.build.Setup`, ``result`` its integration result;
    see the module docstring for the method, the columns and the units.
    """
    tool = setup.tool
    out = Path(out_dir) / FEASIBILITY_FILE
    if tool.n == 0 or len(result.q) == 0:
        out.unlink(missing_ok=True)  # no map: never leave an earlier run's behind
        return None
    base: NullSpaceIntegrator = setup.integrator
    st = base.settings
    n = base.n
    j = n  # the mapped joint: the first virtual joint
    hv = base.Hv.copy()
    hv[0] = _LOCK_INERTIA
    # the closed loop alone (cheap steps) and with the job's objectives (the polish)
    solve = NullSpaceIntegrator(base.task, [], base.monitors, hv, st)
    locked = NullSpaceIntegrator(base.task, base.objectives, base.monitors, hv, st)
    solve.on_target = locked.on_target = base.on_target
    lo, hi = float(tool.lower[0]), float(tool.upper[0])
    grid = np.linspace(lo, hi, max(2, int(values)))
    prismatic = bool(tool.prismatic[0])
    unit = "m" if prismatic else "rad"
    lines = [
        "# trajgen-feasibility 1",
        f"# joint: {tool.joint_names[0]}",
        f"# unit: {unit}",
        ",".join(FEASIBILITY_COLUMNS),
    ]
    for i in sampled_waypoints(len(result.q), result.failures, waypoint_stride):
        P = setup.poses[i]
        q_job = np.asarray(result.q[i], dtype=float)
        start = int(np.argmin(np.abs(grid - q_job[j])))
        rows: dict[int, tuple[float, int, str]] = {}
        # continuation outwards from the value nearest the job's own: up, then down from there
        sol_start = q_job
        for order in (range(start, len(grid)), range(start - 1, -1, -1)):
            q = sol_start.copy()
            for k in order:
                q[j] = grid[k]
                q, margin, tracked, limiting = _solve_locked(solve, locked, q, P, j, grid[k], iterations, polish)
                rows[k] = (margin, tracked, limiting)
                if k == start and tracked:
                    sol_start = q.copy()
                if not tracked:
                    q = q_job.copy()  # lost the task: restart the continuation from the job's pose
        s = float(setup.s_mm[i])
        for k in range(len(grid)):
            margin, tracked, limiting = rows[k]
            lines.append(f"{i},{s:.3f},{grid[k]:.6f},{margin:.4f},{tracked},{limiting}")
    atomic_write_text(out, "\n".join(lines) + "\n")
    return out


def _solve_locked(
    solve: NullSpaceIntegrator, integ: NullSpaceIntegrator, q: np.ndarray, P, j: int, value: float,
    iterations: int, polish: int,
) -> tuple[np.ndarray, float, int, str]:
    """Closed loop with joint j held at ``value``; returns (q, margin, tracked, limiting).

    ``solve`` carries no objectives (the task alone, cheap steps), ``integ`` the job's objectives.
    """
    st = integ.settings
    q, ev, _, _ = solve.converge(q, P, iterations)
    q[j] = value
    ev = integ.task.evaluate(q, P)
    tracked = ev.position_error <= st.tol_position and ev.orientation_error <= st.tol_orientation
    if not tracked:
        return q, -1.0, 0, "task"
    margins = integ.measure(q, ev)
    worst = max(margins.values(), key=lambda v: v.criticality)
    if polish > 0 and POLISH_BAND[0] < worst.criticality < POLISH_BAND[1]:
        # a few null-space steps at the fixed target (the objectives push the margin up),
        # then the task error is closed again; the better of the two is kept
        q2 = q.copy()
        for _ in range(polish):
            q2, _, _ = integ.step(q2, P)
        q2, ev2, _, _ = solve.converge(q2, P, iterations)
        q2[j] = value
        ev2 = integ.task.evaluate(q2, P)
        if ev2.position_error <= st.tol_position and ev2.orientation_error <= st.tol_orientation:
            m2 = integ.measure(q2, ev2)
            w2 = max(m2.values(), key=lambda v: v.criticality)
            if w2.criticality < worst.criticality:
                q, worst = q2, w2
    margin = min(1.0, max(-1.0, 1.0 - float(worst.criticality)))
    limiting = worst.name + (f"/{worst.where}" if worst.where else "") if worst.criticality > 0 else ""
    return q, margin, 1, limiting.replace(",", ";")


# --------------------------------------------------------------------------- reading and the heat map


class FeasibilityMap:
    """feasibility.csv read back: the grid of margins (waypoints × values).

    ``s`` (mm, per sampled waypoint), ``index`` (waypoint numbers), ``values`` (file unit: rad or m),
    ``margin`` and ``tracked`` (shape (len(s), len(values))), ``limiting`` (same shape, text),
    ``joint`` and ``unit`` from the header comments.
    """

    def __init__(self, file: Path) -> None:
        from ..errors import InputError
        from ..jobreader import read_table

        file = Path(file)
        joint, unit = "", "rad"
        with open(file, encoding="utf-8") as fh:
            for line in fh:
                if not line.startswith("#"):
                    break
                key, _, val = line[1:].partition(":")
                if key.strip() == "joint":
                    joint = val.strip()
                elif key.strip() == "unit":
                    unit = val.strip()
        if unit not in ("rad", "m"):
            raise InputError(f"expected '# unit: rad' or '# unit: m', got {unit!r}", file, key="unit")
        tab = read_table(file)
        for c in FEASIBILITY_COLUMNS:
            tab._col(c)  # raises naming the missing column
        idx = tab.num("index").astype(int)
        val = tab.num("value")
        self.file = file
        self.joint = joint
        self.unit = unit
        self.index = np.array(sorted(set(idx.tolist())), dtype=int)
        self.values = np.array(sorted(set(val.tolist())))
        shape = (len(self.index), len(self.values))
        self.s = np.full(len(self.index), np.nan)
        self.margin = np.full(shape, np.nan)
        self.tracked = np.zeros(shape, dtype=bool)
        self.limiting = np.full(shape, "", dtype=object)
        ri = {k: r for r, k in enumerate(self.index.tolist())}
        ci = {v: c for c, v in enumerate(self.values.tolist())}
        s, mg, tr, lim = tab.num("s_mm"), tab.num("margin"), tab.num("tracked"), tab.text("limiting")
        for k in range(len(tab)):
            r, c = ri[int(idx[k])], ci[float(val[k])]
            self.s[r] = s[k]
            self.margin[r, c] = mg[k]
            self.tracked[r, c] = tr[k] > 0.5
            self.limiting[r, c] = lim[k]

    def margin_at(self, row: int, value: float) -> float:
        """Margin at a sampled waypoint (row) for ``value`` (file unit), linear between the samples."""
        return float(np.interp(value, self.values, self.margin[row]))


def feasibility_figure(fmap: FeasibilityMap, s_path: np.ndarray | None, v_path: np.ndarray | None,
                       failures: list[dict], s_of, scale: float, unit: str) -> str:
    """The heat map as a PNG data URI (see html.py for the page conventions).

    x = s (mm), y = the free parameter (``scale`` × file unit: deg or mm), colour = margin on a
    diverging map centred on 0 (red: infeasible, blue: feasible, grey: task not met), the zero
    contour (the edge of feasibility), the optimiser's path (black) and the failure stretches
    (red bars above the map). ``s_of(waypoint)`` maps a waypoint number to s (mm) or None.
    """
    from matplotlib.colors import TwoSlopeNorm

    from .html import _layout, figure_data_uri, new_figure

    fig = new_figure(9.5, 4.4)
    ax = fig.subplots()
    y = fmap.values * scale
    s = fmap.s

    def edges(c: np.ndarray) -> np.ndarray:
        if len(c) == 1:
            return np.array([c[0] - 0.5, c[0] + 0.5])
        mid = 0.5 * (c[1:] + c[:-1])
        return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])

    z = np.ma.masked_where(~fmap.tracked, fmap.margin)
    import matplotlib

    cmap = matplotlib.colormaps["RdBu"].with_extremes(bad="#8a8a8a")
    mesh = ax.pcolormesh(edges(s), edges(y), z.T, cmap=cmap, norm=TwoSlopeNorm(0.0, -1.0, 1.0),
                         shading="flat", rasterized=True)
    cb = fig.colorbar(mesh, ax=ax, pad=0.01, fraction=0.04)
    cb.set_label("margin 1 − max criticality")
    if len(s) >= 2 and len(y) >= 2 and np.nanmin(fmap.margin) < 0.0 < np.nanmax(fmap.margin):
        ax.contour(s, y, fmap.margin.T, levels=[0.0], colors="k", linewidths=0.8, linestyles="--")
    if s_path is not None and v_path is not None:
        ax.plot(s_path, v_path * scale, "-", color="black", lw=1.6, label="path chosen by the optimiser")
    lo, hi = edges(y)[0], edges(y)[-1]
    spans: list[list[float]] = []  # the union of the failure stretches (s, mm)
    for f in failures:
        a, b = s_of(f.get("waypoint")), s_of(f.get("last_waypoint", f.get("waypoint")))
        if a is not None and b is not None:
            spans.append([a, b])
    merged: list[list[float]] = []
    for a, b in sorted(spans):
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    min_w = 0.004 * max(float(np.ptp(s)), 1.0)
    for k, (a, b) in enumerate(merged):
        w = max(b - a, min_w)
        ax.add_patch(matplotlib.patches.Rectangle((a, hi), w, 0.04 * (hi - lo), color="#e53935",
                                                  clip_on=False, label="failing stretch" if k == 0 else None))
        ax.axvspan(a, a + w, facecolor="none", edgecolor="#e53935", hatch="//", lw=0.8)
    if (~fmap.tracked).any():
        ax.add_patch(matplotlib.patches.Rectangle((0, 0), 0, 0, color="#8a8a8a", label="contact not reachable"))
    ax.set_xlim(edges(s)[0], edges(s)[-1])
    ax.set_ylim(lo, hi + (0.05 * (hi - lo) if merged else 0.0))
    ax.grid(False)
    ax.set_xlabel("s along the path (mm)")
    ax.set_ylabel(f"{SYMBOLS.get(fmap.joint, fmap.joint)} ({unit})")
    ax.legend(loc="lower right", fontsize=8, framealpha=0.85)
    _layout(fig, right=1.1, top=0.3)
    return figure_data_uri(fig)
