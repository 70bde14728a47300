"""Smoke test of an installed kvs wheel (scripts/check_wheel_pythons.sh runs it on other Pythons)."""
import sys, numpy as np, kvs, gymnasium as gym
m = kvs.Model.m16ib()
q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6])
tau = m.rnea(q, q, q); M = m.mass_matrix(q)
assert np.allclose(m.forward_dynamics(q, q, tau), q, atol=1e-9)   # ABA inverts RNEA
assert np.allclose(M, M.T)
r = kvs.sim.run("m16ib_swinging", "fig6", duration=2.0, mcap="/tmp/smoke/run.mcap")
env = gym.make("kvs/M16ibSwinging-v0", duration=0.5)
obs, _ = env.reset(seed=1)
pol = kvs.sim.KvsPolicy(env, "tailored")
done = False
while not done:
    obs, rew, term, trunc, info = env.step(pol(obs)); done = term or trunc
try:
    m.rnea(q[:5], q, q)
except ValueError as e:
    err = str(e)
print(f"python {sys.version.split()[0]} kvs {kvs.__version__}: rnea ok, sim.run rms {r.metrics['rms_position']*1e3:.2f} mm, "
      f"gymnasium episode ok, bad shape -> {err}")
