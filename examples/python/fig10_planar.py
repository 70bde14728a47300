"""Fig. 10 from Python: the constrained-optimal KVS law on the 2-DOF planar arm with a point
sensor, following a target moved by hand (flexible plant), against the Jacobian position law at
the same aggressive gain: the QP keeps the requested torque within the limits.

    python examples/python/fig10_planar.py [--out out]
"""

import numpy as np

import kvs
from common import args, error_panel, plt, save, torque_panel, torque_summary


def main():
    a = args(__doc__.splitlines()[0])
    res = {}
    for name, cfg in [("optimal", kvs.ControllerConfig.fig10()),
                      ("jacobian", kvs.ControllerConfig.fig10_jacobian())]:
        x = kvs.sim.run("planar2_hand", cfg, duration=a.duration)
        res[name] = x
        peak, over = torque_summary(x)
        late = x.t >= 1.0
        rms = np.sqrt(np.mean(x.log["position_error_norm"][late] ** 2))
        print(f"{name:>9}: peak requested |τ|/τ_max {peak:.3f}, {over} ticks over; "
              f"RMS error after 1 s {rms * 1e3:.2f} mm")
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    torque_panel(ax[0], res["optimal"], joints=range(2))
    ax[0].set_title("optimal law (QP): requested torque")
    torque_panel(ax[1], res["jacobian"], joints=range(2))
    ax[1].set_title("Jacobian law, K = 8 1/s")
    error_panel(ax[2], res)
    ax[2].set_xlabel("t (s)")
    save(fig, a.out, "py_fig10.png")


if __name__ == "__main__":
    main()
