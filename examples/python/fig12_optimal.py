"""Fig. 12 from Python: the constrained-optimal KVS law (a QP per vision period, Clarabel) on
the Fig. 8 scenario, against the Fig. 8 linear law. The optimal law is still being tuned
(issue [5/7 optimal]): this prints what it does today, including where it exceeds the limits.

    python examples/python/fig12_optimal.py [--out out]
"""

import numpy as np

import kvs
from common import args, plt, save, torque_panel


def main():
    a = args(__doc__.splitlines()[0])
    opt = kvs.ControllerConfig.optimal()
    r = kvs.sim.run("m16ib_swinging", opt, duration=a.duration)
    lin = kvs.sim.run("m16ib_swinging", kvs.ControllerConfig.fig8(), duration=a.duration)
    for name, x in [("optimal", r), ("linear (Fig. 8)", lin)]:
        peak = np.max(np.abs(x.log["tau_requested"]) / x.torque_limits)
        print(f"{name:>16}: converged at {x.metrics['converge_time']} s; RMS "
              f"{x.metrics['rms_position'] * 1e3:.2f} mm; peak requested |τ|/τ_max {peak:.2f}; "
              f"velocity-limit violations {sum(x.metrics['velocity_violations'])}")
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    torque_panel(ax[0], r, joints=range(3))
    ax[0].set_title("optimal law: requested J1..J3 torque")
    ax[1].semilogy(r.t, r.log["position_error_norm"] * 1e3, label="optimal")
    ax[1].semilogy(lin.t, lin.log["position_error_norm"] * 1e3, label="linear (Fig. 8)")
    ax[1].set_ylabel("|e_p| (mm)")
    ax[1].set_xlabel("t (s)")
    ax[1].legend()
    save(fig, a.out, "py_fig12.png")


if __name__ == "__main__":
    main()
