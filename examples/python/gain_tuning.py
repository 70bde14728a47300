"""Gain tuning with kvs.sweep: the linear KVS gain K (1/s) on the Fig. 6 scenario over several
noise seeds, convergence time against the peak requested torque — the trade-off the paper's
Figs. 6 and 8 sit at the two ends of. Every (K, seed) run is judged by the robustness suite's
criteria; the runs go to threads (each releases the GIL) or, with --backend ray, to a Ray
cluster (`ray start --head` there, then --ray-address auto).

    python examples/python/gain_tuning.py [--out out] [--gains 2,4,6,8,12,16,25] [--seeds 1..6] [--backend threads|ray]
"""

import numpy as np

import kvs
from common import args, plt, save


def seeds_of(text):
    if ".." in text:
        a, b = text.split("..")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def main():
    a = args(
        __doc__.splitlines()[0],
        gains={"default": "2,4,6,8,12,16,25", "help": "comma-separated K (1/s)"},
        seeds={"default": "1..6", "help": "noise seeds: 1..6 or 1,3,5"},
        backend={"default": "threads", "choices": ["threads", "ray"], "help": "where the runs go"},
        ray_address={"default": None, "help": "Ray cluster address (auto: the one this node is in)"},
    )
    gains = [float(x) for x in a.gains.split(",")]
    grid = [{"gains": kvs.KvsGains.linear(k).to_dict()} for k in gains]
    df = kvs.sweep(cases=["nominal"], laws=["tailored"], seeds=seeds_of(a.seeds), settings=grid,
                   duration=a.duration, backend=a.backend, ray_address=a.ray_address)
    # The settings column names each run's grid entry, in the grid's order.
    df["K"] = df["settings"].map(dict(zip(dict.fromkeys(df["settings"]), gains)))
    print(f"   K (1/s)  ok   t→5 mm median / worst (s)  peak |τ_req|/τ̄ median / worst  RMS median (mm)   ({df['seed'].nunique()} seeds)")
    rows = []
    for k in gains:
        g = df[df["K"] == k]
        t = g["time_to_5mm_s"].astype(float)
        pk = g["peak_requested_torque_ratio"].astype(float)
        worst_t = t.max() if t.notna().all() else float("nan")
        rows.append((k, t.median(), worst_t, pk.median(), pk.max()))
        print(f"{k:10.1f}  {int(g['ok'].sum())}/{len(g)}  {t.median():10.3f} / {worst_t:6.3f}        "
              f"{pk.median():10.2f} / {pk.max():5.2f}            {g['steady_rms_mm'].astype(float).median():8.2f}")
    fig, ax = plt.subplots(figsize=(6, 4.5))
    med = np.array([r[1] for r in rows])
    worst = np.array([r[2] for r in rows])
    ax.errorbar([r[3] for r in rows], med, yerr=[np.zeros_like(med), np.nan_to_num(worst - med)], fmt="o-", capsize=3,
                label="median, bar to the worst seed")
    for k, t, _, p, _ in rows:
        ax.annotate(f"K={k:g}", (p, t), fontsize=8)
    ax.axvline(1.0, color="k", ls="--", lw=0.6)
    ax.set_xlabel("peak requested |τ| / τ_max (median over seeds)")
    ax.set_ylabel("time to 5 mm after engagement (s)")
    ax.legend(fontsize=8)
    save(fig, a.out, "py_gain_tuning.png")


if __name__ == "__main__":
    main()
