"""Throughput of kvs.sim.Env (gymnasium) with a Python policy stepping every 1 ms tick: the
real-time factor (simulated seconds per wall second) of whole episodes, through ``gym.make``
(with gymnasium's wrappers) as a user would run it. Target: >= 20x real time.

    python benches/python/env_throughput.py [--episodes 6] [--duration 4]

Policies: a trivial one (a constant torque), a Python joint PD with gravity (one kvs call per
tick), and kvs's own cascade through the same API (``kvs.sim.KvsPolicy``). Prints the median
and the worst episode; the machine is shared, so compare the ratios.
"""

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import kvs


def episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    done, n = False, 0
    t0 = time.perf_counter()
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        done = terminated or truncated
        n += 1
    return n * env.unwrapped.dt / (time.perf_counter() - t0)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--duration", type=float, default=4.0)
    a = p.parse_args()
    m = kvs.Model.m16ib()
    zero = np.zeros(6)
    results = {}
    for name in ("trivial", "python PD + gravity", "kvs cascade (KvsPolicy)"):
        env = gym.make("kvs/M16ibSwinging-v0", duration=a.duration)
        if name == "trivial":
            def policy(obs):
                return zero
        elif name.startswith("python"):
            q0 = None

            def policy(obs):
                nonlocal q0
                if q0 is None:
                    q0 = obs["q"].copy()
                return m.gravity(obs["q"]) + 400.0 * (q0 - obs["q"]) - 40.0 * obs["qd"]
        else:
            kp = kvs.sim.KvsPolicy(env, "tailored")
            policy = kp
        rates = []
        for s in range(1, a.episodes + 1):
            if name.startswith("python"):
                q0 = None
            if name.startswith("kvs"):
                kp.reset()
            rates.append(episode(env, policy, s))
        results[name] = rates
        print(f"{name:<26} median {statistics.median(rates):6.1f}x real time   worst {min(rates):6.1f}x "
              f"({a.episodes} episodes of {a.duration} s, every tick)")
    worst = min(min(r) for r in results.values())
    print(f"env-throughput: worst episode {worst:.1f}x real time (target >= 20x)")


if __name__ == "__main__":
    main()
