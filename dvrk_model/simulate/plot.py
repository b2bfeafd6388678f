"""The picture of a :class:`~dvrk_model.sim_result.SimulationResult`."""

from __future__ import annotations


import numpy as np

from ..model import ACTUATED, EFFORT_UNITS, N_ACTUATED, UNITS
from ..sim_result import SimulationResult


_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def _label(j: int) -> str:
    return f"q̄{str(j + 1).translate(_SUBSCRIPTS)} {ACTUATED[j]}"


def plot_result(result: SimulationResult, path: str, *, title: str | None = None) -> str:
    """Panels: the joints (one panel per joint unit, with reference and limits), tracking error, joint
    forces, energies, power-balance residual. Written atomically (PNG, or any format matplotlib knows
    by suffix)."""
    from ..draw import new_figure, save_figure

    r, limits = result, result.limits
    groups: dict[str, list[int]] = {}
    for j, u in enumerate(UNITS):
        groups.setdefault(u, []).append(j)
    G = len(groups)
    fig = new_figure(figsize=(12, 10.5))
    grid = fig.add_gridspec(3, 2 * G)
    top = [fig.add_subplot(grid[0, 2 * g:2 * g + 2]) for g in range(G)]
    mid = [fig.add_subplot(grid[1, :G], sharex=top[0]), fig.add_subplot(grid[1, G:], sharex=top[0])]
    low = [fig.add_subplot(grid[2, :G], sharex=top[0]), fig.add_subplot(grid[2, G:], sharex=top[0])]
    color = [f"C{j}" for j in range(N_ACTUATED)]

    for ax, (unit, joints) in zip(top, groups.items()):
        for j in joints:
            ax.plot(r.t, r.qbar[:, j], color=color[j], label=_label(j))
            if r.reference is not None:
                ax.plot(r.t, r.reference[:, j], color=color[j], ls="--", lw=1, label=f"{_label(j)} reference")
            for lim in (limits.lower[j], limits.upper[j]):
                ax.axhline(lim, color=color[j], ls=":", lw=0.8)
        ax.set_ylabel(f"[{unit}]")
        ax.set_title(f"{' and '.join(ACTUATED[j] for j in joints)} (dotted: joint limits)")
        ax.legend(fontsize=8, loc="best")

    ax = mid[0]
    if r.tracking_error is not None:
        err = np.abs(r.tracking_error)
        for j in range(N_ACTUATED):
            ax.semilogy(r.t, np.maximum(err[:, j], 1e-17), color=color[j], label=f"|e{j + 1}| [{UNITS[j]}]")
        ax.set_title("tracking error |q̄_ref − q̄|")
    else:
        dev = np.abs(r.qbar - r.qbar[0])
        for j in range(N_ACTUATED):
            ax.semilogy(r.t, np.maximum(dev[:, j], 1e-17), color=color[j], label=f"|Δq̄{j + 1}| [{UNITS[j]}]")
        ax.set_title("deviation from the initial pose |q̄ − q̄(0)|")
    ax.legend(fontsize=8, loc="best")

    ax = mid[1]
    for j in range(N_ACTUATED):
        ax.plot(r.t, r.tau[:, j], color=color[j], label=f"τ̄{j + 1} [{EFFORT_UNITS[j]}]")
    ax.set_title("joint forces of the controller")
    ax.legend(fontsize=8, loc="best")

    ax = low[0]
    ax.plot(r.t, r.kinetic, label="kinetic T")
    ax.plot(r.t, r.potential - r.potential[0], label="potential U − U(0)")
    ax.plot(r.t, r.work, ls="--", label="controller work W")
    if np.any(r.dissipated) or np.any(r.offset_work):
        ax.plot(r.t, r.dissipated, ls="-.", label="dissipated by friction D")
    ax.plot(r.t, r.energy - r.energy[0], color="k", lw=0.8, label="E − E(0)")
    ax.set_ylabel("energy [J]")
    ax.set_xlabel("t [s]")
    ax.set_title("energy")
    ax.legend(fontsize=8, loc="best")

    ax = low[1]
    ax.plot(r.t, r.energy_residual, color="k")
    ax.set_ylabel("[J]")
    ax.set_xlabel("t [s]")
    ax.set_title(f"power balance E − E(0) − W + D  (max {r.energy_drift:.1e} J, "
                 f"relative {r.relative_energy_drift:.1e})")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))

    for a in fig.axes:
        a.grid(True, alpha=0.3)
    head = title or (f"PSM simulation — controller {r.controller}, backend {r.backend}, "
                     f"{r.method} rtol {r.rtol:g}, g0 = {np.round(r.g0, 3).tolist()} m/s²")
    if r.violations:
        head += f"\n{len(r.violations)} limit violation(s), first: {r.violations[0]}"
    fig.suptitle(head, fontsize=10)
    return save_figure(fig, path)


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
#: Command-line defaults per actuated joint (rad or m; sine amplitudes likewise).
