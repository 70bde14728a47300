"""Fig. 6 from Python: the M-16iB-like arm catches up with and tracks the swinging workpiece
(VSDC → tailored KVS (9) → DSC → RDC on the flexible-joint plant), against the naive baseline.

    python examples/python/fig6_tracking.py [--out out] [--duration 8]
"""

import numpy as np

import kvs
from common import args, plt, save, torque_panel


def main():
    a = args(__doc__.splitlines()[0])
    cfg = kvs.ControllerConfig.fig6()
    r = kvs.sim.run("m16ib_swinging", cfg, duration=a.duration, mcap=f"{a.out}/py_fig6.mcap")
    base = kvs.sim.run("m16ib_swinging", controller="baseline", duration=a.duration)
    m = r.metrics
    print(f"kvs:      converged (5 mm) at {m['converge_time']} s; RMS {m['rms_position'] * 1e3:.2f} mm, "
          f"max {m['max_position'] * 1e3:.2f} mm, orientation {np.degrees(m['rms_orientation']):.3f} deg RMS")
    print(f"baseline: RMS {base.metrics['rms_position'] * 1e3:.1f} mm, "
          f"orientation {np.degrees(base.metrics['rms_orientation']):.2f} deg RMS")
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax[0].semilogy(r.t, r.log["position_error_norm"] * 1e3, label="kvs")
    ax[0].semilogy(base.t, base.log["position_error_norm"] * 1e3, label="baseline", alpha=0.7)
    ax[0].axhline(5.0, color="k", ls="--", lw=0.6)
    ax[0].set_ylabel("|e_p| (mm)")
    ax[0].legend()
    torque_panel(ax[1], r)
    for j in range(6):
        ax[2].plot(r.t, r.log["qd"][:, j] / r.velocity_limits[j], lw=0.8, label=f"J{j + 1}")
    ax[2].set_ylabel("q̇ / q̇_max")
    ax[2].set_xlabel("t (s)")
    save(fig, a.out, "py_fig6.png")


if __name__ == "__main__":
    main()
