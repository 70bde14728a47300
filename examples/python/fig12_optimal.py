"""Fig. 12 from Python: the constrained-optimal KVS law (a QP per vision period, Clarabel,
re-linearised along its own plans) on the flexible M-16iB scenario, against the same law with
M, C, G frozen, the tailored Jacobian law with the same (Fig. 8) settings, and the tailored law
hand-tuned to just avoid saturation: requested torque against the limits and convergence.

    python examples/python/fig12_optimal.py [--out out]
"""

import kvs
from common import args, error_panel, plt, save, torque_panel, torque_summary


def main():
    a = args(__doc__.splitlines()[0])
    # The tailored law with the Fig. 8 gains and Fig. 12's VSDC noise: what the optimal law
    # replaces.
    std = kvs.ControllerConfig.fig12().to_dict()["vsdc"]["meas_pos_std"]
    fig8 = kvs.ControllerConfig.fig8().replace(vsdc={"meas_pos_std": std})
    runs = [
        ("optimal", kvs.ControllerConfig.fig12()),
        ("optimal, frozen", kvs.ControllerConfig.fig12_frozen()),
        ("tailored (Fig. 8)", fig8),
        ("tailored, unsaturated", kvs.ControllerConfig.fig12_baseline()),
    ]
    res = {}
    for name, cfg in runs:
        x = kvs.sim.run("m16ib_swinging", cfg, duration=a.duration,
                        converge_threshold=0.01)
        res[name] = x
        peak, over = torque_summary(x)
        print(f"{name:>18}: peak requested |τ|/τ_max {peak:.3f}, {over} ticks over; converged to 10 mm "
              f"at {x.metrics['converge_time']} s; velocity-limit violations "
              f"{sum(x.metrics['velocity_violations'])}")
    r = res["optimal"]
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    torque_panel(ax[0], r, joints=range(3))
    ax[0].set_title("optimal law: requested J1..J3 torque")
    error_panel(ax[1], res)
    ax[1].set_xlabel("t (s)")
    save(fig, a.out, "py_fig12.png")


if __name__ == "__main__":
    main()
