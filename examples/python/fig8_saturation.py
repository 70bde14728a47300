"""Fig. 8 from Python: a blindly set high KVS gain (25 1/s, no engagement ramp) asks the
4, 4, 2, 2, 1, 1 N·m motors for more than they have; requested against applied torque.

    python examples/python/fig8_saturation.py [--out out]
"""

import numpy as np

import kvs
from common import args, error_panel, plt, save, torque_panel, torque_ratio


def main():
    a = args(__doc__.splitlines()[0])
    r = kvs.sim.run("m16ib_swinging", kvs.ControllerConfig.fig8(), duration=a.duration)
    tuned = kvs.sim.run("m16ib_swinging", kvs.ControllerConfig.fig6(), duration=a.duration)
    clipped = np.count_nonzero(r.log["joints_clipped"]) * r.dt
    peak = np.max(torque_ratio(r), axis=0)
    print(f"fig8 gains: clipped {clipped:.2f} s; requested up to {peak.max():.1f}x the limit "
          f"(per joint {np.round(peak, 1)}); converged at {r.metrics['converge_time']} s")
    print(f"fig6 gains: clipped {np.count_nonzero(tuned.log['joints_clipped']) * tuned.dt:.3f} s; "
          f"converged at {tuned.metrics['converge_time']} s")
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    torque_panel(ax[0], r, requested=True)
    ax[0].set_title("requested (Fig. 8 gains)")
    torque_panel(ax[1], r, requested=False)
    ax[1].set_title("applied")
    error_panel(ax[2], {"Fig. 8 gains": r, "Fig. 6 gains": tuned})
    ax[2].set_xlabel("t (s)")
    save(fig, a.out, "py_fig8.png")


if __name__ == "__main__":
    main()
