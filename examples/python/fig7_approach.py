"""Fig. 7 from Python: the approach direction shaped by per-axis gains in the workpiece frame
(equal gains against a reduced gain along the approach axis); relative paths in the grasp frame.

    python examples/python/fig7_approach.py [--out out]
"""

import numpy as np

import kvs
from common import args, plt, relative_path, save


def lateral_at(p, axial=0.10):
    inside = np.abs(p[:, 2]) < axial
    if not inside.any():
        return float("nan")
    i = int(np.argmax(inside))
    return float(np.hypot(p[i, 0], p[i, 1]))


def main():
    a = args(__doc__.splitlines()[0])
    start = (0.30, [0.06, -0.03, 0.0], 10.0)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
    for name, cfg in [("equal gains", kvs.ControllerConfig.fig7_equal()),
                      ("reduced approach gain", kvs.ControllerConfig.fig7_reduced())]:
        r = kvs.sim.run("m16ib_swinging", cfg, start=start, duration=a.duration)
        p = relative_path(r)
        print(f"{name:>22}: K = {cfg.gains.position} 1/s; lateral offset at 10 cm: "
              f"{lateral_at(p) * 1e3:.1f} mm; converged at {r.metrics['converge_time']} s")
        ax[0].plot(np.hypot(p[:, 0], p[:, 1]) * 1e3, -p[:, 2] * 1e3, label=name)
        ax[1].plot(r.t, r.log["position_error_norm"] * 1e3, label=name)
    ax[0].set_xlabel("lateral distance from the approach axis (mm)")
    ax[0].set_ylabel("distance along the approach axis (mm)")
    ax[0].legend()
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("|e_p| (mm)")
    ax[1].set_yscale("log")
    save(fig, a.out, "py_fig7.png")


if __name__ == "__main__":
    main()
