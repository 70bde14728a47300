"""Shared bits of the Python examples: output folder, matplotlib set-up, small plot helpers."""

import argparse
import os
import pathlib

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def args(description, **extra):
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--duration", type=float, default=None, help="simulated time (s)")
    for name, kw in extra.items():
        p.add_argument(f"--{name}", **kw)
    a = p.parse_args()
    pathlib.Path(a.out).mkdir(parents=True, exist_ok=True)
    return a


def relative_path(r):
    """Tool position in the workpiece's grasp frame (m), (n, 3): approach axis z."""
    rt = r.log["target_rotation"]
    d = r.log["tool_position"] - r.log["target_position"]
    return np.einsum("nji,nj->ni", rt, d)


def torque_panel(ax, r, joints=range(6), requested=True):
    t = r.t
    key = "tau_requested" if requested and "tau_requested" in r.log else "tau_cmd"
    for j in joints:
        lim = r.torque_limits[j]
        ax.plot(t, r.log[key][:, j] / lim, lw=0.8, label=f"J{j + 1}")
    ax.axhline(1.0, color="k", ls="--", lw=0.6)
    ax.axhline(-1.0, color="k", ls="--", lw=0.6)
    ax.set_ylabel("τ / τ_max")
    ax.legend(ncol=6, fontsize=7)


def torque_ratio(r):
    """Requested |τ| / τ_max per tick and joint, (n, dof)."""
    return np.abs(r.log["tau_requested"]) / r.torque_limits


def torque_summary(r):
    """The peak requested |τ|/τ_max and the ticks with any joint over its limit."""
    ratio = torque_ratio(r)
    return ratio.max(), int(np.count_nonzero(ratio.max(axis=1) > 1.0))


def error_panel(ax, runs, **plot):
    """|e_p| (mm, log scale) of each run in ``runs`` (label → result)."""
    for name, r in runs.items():
        ax.semilogy(r.t, r.log["position_error_norm"] * 1e3, label=name, **plot)
    ax.set_ylabel("|e_p| (mm)")
    ax.legend()


def save(fig, out, name):
    path = pathlib.Path(out) / name
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")
