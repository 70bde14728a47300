"""Gain tuning, notebook style: sweep the linear KVS gain K (1/s), run the Fig. 6 scenario for
each, and plot convergence time against the peak requested torque — the trade-off the paper's
Figs. 6 and 8 sit at the two ends of. The runs go to a thread pool: each releases the GIL.

    python examples/python/gain_tuning.py [--out out] [--gains 2,4,6,8,12,16,25]
"""

from concurrent.futures import ThreadPoolExecutor

import numpy as np

import kvs
from common import args, plt, save, torque_summary


def run(k, duration):
    cfg = kvs.ControllerConfig.fig6()
    cfg.gains = kvs.KvsGains.linear(k).to_dict()
    r = kvs.sim.run("m16ib_swinging", cfg, duration=duration)
    peak = float(torque_summary(r)[0])
    return k, r.metrics["converge_time"], peak, r.metrics["rms_position"]


def main():
    a = args(__doc__.splitlines()[0], gains={"default": "2,4,6,8,12,16,25", "help": "comma-separated K (1/s)"})
    gains = [float(x) for x in a.gains.split(",")]
    with ThreadPoolExecutor(max_workers=2) as pool:
        rows = list(pool.map(lambda k: run(k, a.duration), gains))
    print("   K (1/s)  converge (s)  peak |τ|/τ_max  RMS (mm)")
    for k, tc, peak, rms in rows:
        print(f"{k:10.1f}  {tc if tc is not None else float('nan'):12.3f}  {peak:14.2f}  {rms * 1e3:8.2f}")
    fig, ax = plt.subplots(figsize=(6, 4.5))
    tc = [r[1] if r[1] is not None else np.nan for r in rows]
    ax.plot([r[2] for r in rows], tc, "o-")
    for k, t, p, _ in rows:
        ax.annotate(f"K={k:g}", (p, t if t is not None else np.nan), fontsize=8)
    ax.axvline(1.0, color="k", ls="--", lw=0.6)
    ax.set_xlabel("peak requested |τ| / τ_max")
    ax.set_ylabel("time to 5 mm (s)")
    save(fig, a.out, "py_gain_tuning.png")


if __name__ == "__main__":
    main()
