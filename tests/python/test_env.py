"""kvs.sim.Env (gymnasium) and kvs.sweep: a user's controller in kvs's simulator, the built-in
cascade through the same API, and sweeps on threads and on Ray."""


import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import kvs


def run_episode(env, policy, seed=None):
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        total += r
        done = terminated or truncated
    return total, obs


def test_the_environments_are_registered_and_pass_gymnasiums_checker():
    for name in ("kvs/M16ibSwinging-v0", "kvs/Planar2Hand-v0"):
        env = gym.make(name, duration=0.2)
        check_env(env.unwrapped, skip_render_check=True)
        obs, info = env.reset(seed=2)
        assert env.observation_space.contains(obs)
        assert env.action_space.shape == (env.unwrapped.dof,)


def test_stepping_the_builtin_cascade_tick_by_tick_equals_kvs_sim_run():
    for scenario, cfg in (("m16ib_swinging", "tailored"), ("planar2_hand", "fig10_jacobian")):
        # reset(seed=1) seeds as the suite does (camera 1, plant 101); kvs.sim.run is told the
        # same seeds (an unseeded reset draws a fresh seed).
        seeds = {"camera": {"seed": 1}, "plant": {"seed": 101}}
        ref = kvs.sim.run(scenario, cfg, duration=1.5, options=seeds)
        env = kvs.sim.Env(scenario, duration=1.5)
        policy = kvs.sim.KvsPolicy(env, cfg)
        run_episode(env, policy, seed=1)
        got = env.result()
        assert got.log["q"].shape == ref.log["q"].shape
        for k in ("q", "qd", "tau_cmd", "tau_applied", "q_ref", "position_error", "tau_requested"):
            np.testing.assert_array_equal(got.log[k], ref.log[k], err_msg=f"{scenario}: {k}")
        assert list(got.log["mode"]) == list(ref.log["mode"])
        assert got.metrics["rms_position"] == ref.metrics["rms_position"]


def test_a_seeded_case_judged_in_the_env_equals_the_suites_own_run():
    env = kvs.sim.Env(case="camera_15hz", duration=4.0)
    policy = kvs.sim.KvsPolicy(env, "tailored")
    run_episode(env, policy, seed=5)
    mine = env.suite_record("tailored")
    suite = kvs.sweep(cases=["camera_15hz"], laws=["tailored"], seeds=[5], duration=4.0, progress=False)
    row = suite.iloc[0]
    for k in ("ok", "time_to_5mm_s", "steady_rms_mm", "peak_requested_torque_ratio", "estimator_restarts"):
        a, b = mine[k], row[k]
        assert (a is None and (b is None or b != b)) or a == pytest.approx(b, rel=0, abs=0), k


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    env = kvs.sim.Env(duration=0.5)
    g = kvs.Model.m16ib()

    def seen(seed):
        obs, _ = env.reset(seed=seed)
        out, done = [], False
        while not done:
            obs, _, term, trunc, _ = env.step(g.gravity(obs["q"]))
            if obs["vision_new"]:
                out.append(obs["vision_position"].copy())
            done = term or trunc
        return np.array(out)

    a, b, c = seen(3), seen(3), seen(4)
    assert len(a) > 10
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1e-5  # other camera noise


def test_camera_measurements_arrive_late_at_the_camera_rate():
    env = kvs.sim.Env(duration=1.0, estimate=True)
    policy = kvs.sim.KvsPolicy(env)  # tracking keeps the swinging target in view
    obs, _ = env.reset(seed=1)
    arrivals, done = [], False
    while not done:
        obs, _, term, trunc, _ = env.step(policy(obs))
        if obs["vision_new"]:
            arrivals.append((obs["t"][0], obs["vision_capture_time"][0]))
        done = term or trunc
    assert 25 <= len(arrivals) <= 31  # 30 Hz, the first frame one latency after t = 0
    lat = np.array([t - c for t, c in arrivals])
    assert np.all(lat > 0.02) and np.all(lat < 0.05)  # 33 ms ± jitter
    assert obs["estimate_valid"] == 1 and np.all(np.isfinite(obs["estimate_position"]))


def test_reference_actions_go_through_dsc_and_rdc():
    # RDC's friction compensation f_c·sign(q̇) makes a set point held at rest hunt: off for
    # set-point control (the Env's docstring says so).
    cfg = kvs.ControllerConfig.fig6()
    cfg.rdc.friction = False
    env = kvs.sim.Env(action="position", hold=10, duration=1.0, config=cfg, options={"plant": {"ideal": True}})
    obs, _ = env.reset(seed=1)
    goal = obs["q"] + np.array([0.05, -0.05, 0.05, 0.0, 0.0, 0.0])
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(goal)
        done = term or trunc
    assert np.max(np.abs(obs["q"][:3] - goal[:3])) < 2e-3
    env = kvs.sim.Env(action="velocity", duration=0.5, options={"plant": {"ideal": True}})
    obs, _ = env.reset()
    q0 = obs["q"].copy()
    v = np.array([0.2, 0, 0, 0, 0, 0.0])
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(v)
        done = term or trunc
    assert abs(obs["q"][0] - q0[0] - 0.1) < 0.01


def test_bad_actions_and_arguments_raise_naming_the_argument():
    env = kvs.sim.Env(duration=0.1)
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="action"):
        env.step(np.full(6, np.nan))
    with pytest.raises(ValueError, match="hold"):
        kvs.sim.Env(hold=0)
    with pytest.raises(ValueError, match="action"):
        kvs.sim.Env(action="jerk")
    with pytest.raises(ValueError, match="case"):
        kvs.sim.Env(case="hurricane")
    with pytest.raises(ValueError, match="options"):
        kvs.sim.Env(options={"foo": {}})
    # After the end, step is an error, not a silent no-op.
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(6))
        done = term or trunc
    with pytest.raises(kvs.SimError, match="reset"):
        env.step(np.zeros(6))


def test_an_episode_is_recorded_as_mcap_in_a_new_folder(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "new" / "folder" / "ep.mcap"
    env = kvs.sim.Env(duration=0.3, record=path)
    run_episode(env, kvs.sim.KvsPolicy(env), seed=1)
    with open(path, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert "/tf" in topics and "/scene" in topics


class GravityPd:
    """A user's controller: joint PD to the start pose plus the model's gravity."""

    def __init__(self, env):
        self.m = kvs.Model.m16ib()
        self.q0 = None

    def __call__(self, obs):
        if self.q0 is None:
            self.q0 = obs["q"].copy()
        return self.m.gravity(obs["q"]) + 400.0 * (self.q0 - obs["q"]) - 40.0 * obs["qd"]


def make_gravity_pd(env):
    return GravityPd(env)


def test_a_users_controller_appears_in_a_sweep_beside_the_builtin_laws():
    df = kvs.sweep(cases=["nominal"], laws=["tailored", ("gravity_pd", make_gravity_pd)], seeds=[1, 2],
                   duration=3.0, progress=False)
    assert sorted(set(df["law"])) == ["gravity_pd", "tailored"]
    assert len(df) == 4
    mine = df[df["law"] == "gravity_pd"]
    kvs_rows = df[df["law"] == "tailored"]
    assert not mine["ok"].any()  # it never moves toward the target
    assert kvs_rows["time_to_5mm_s"].notna().all()
    summary = kvs.sweep_summary(df)
    assert set(summary["law"]) == {"tailored", "gravity_pd"}


def test_sweep_settings_grid_and_errors():
    df = kvs.sweep(cases="nominal", laws="tailored", seeds=[1], duration=2.0, progress=False,
                   settings=[{"rdc.law.kp": 300.0}, {"rdc.law.kp": 500.0}])
    assert list(df["settings"]) == ["rdc.law.kp=300.0", "rdc.law.kp=500.0"]
    # The setting reaches the run: the joint loop's stiffness changes the torques it asks for
    # (the time to 5 mm is the estimator's and the law's, and can be the same to 1 ms).
    assert df["peak_requested_torque_ratio"].iloc[0] != df["peak_requested_torque_ratio"].iloc[1]
    with pytest.raises(ValueError, match="cases"):
        kvs.sweep(cases=["nope"], progress=False)
    with pytest.raises(ValueError, match="laws"):
        kvs.sweep(laws=["nope"], progress=False)
    with pytest.raises(ValueError, match="backend"):
        kvs.sweep(backend="dask", progress=False)
    with pytest.raises(ValueError, match="rdc.law.nope"):
        kvs.sweep(laws="tailored", seeds=[1], settings={"rdc.law.nope": 1}, progress=False)


def test_the_same_sweep_runs_on_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
    try:
        kw = dict(cases=["nominal"], laws=["tailored", ("gravity_pd", make_gravity_pd)], seeds=[1, 2],
                  duration=2.0, progress=False)
        local = kvs.sweep(**kw)
        remote = kvs.sweep(backend="ray", **kw)
    finally:
        ray.shutdown()
    cols = ["case", "law", "seed", "ok", "time_to_5mm_s", "steady_rms_mm"]
    assert local[cols].fillna(-1).equals(remote[cols].fillna(-1))


def test_errors_name_the_key_and_never_show_internal_json(tmp_path):
    cfg = kvs.ControllerConfig.fig6()
    with pytest.raises(kvs.ConfigError, match=r"gains\.position\[1\]: not finite"):
        cfg.gains.position = [0.3, float("nan"), 0.3]
    with pytest.raises(kvs.ConfigError) as e:
        kvs.ControllerConfig.from_dict({"gains": {"position": "fast"}})
    assert "gains.position" in str(e.value) and "line 1" not in str(e.value) and "column" not in str(e.value)
    # numpy scalars are numbers
    cfg.gains.position = [np.float64(0.3), np.int64(1), 0.3]
    with pytest.raises(ValueError, match="unknown option group"):
        kvs.sim.run(options={"foo": {}}, duration=0.1)
    bad_dt = kvs.ControllerConfig.fig6()
    bad_dt.dt = 0.002
    with pytest.raises(ValueError, match="config.dt"):
        kvs.sim.run("m16ib_swinging", bad_dt, duration=0.1)
    with pytest.raises(ValueError, match="config.dt"):
        kvs.sim.Env(config=bad_dt)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(kvs.SimError, match=str(blocker)):
        kvs.sim.run(duration=0.1, mcap=blocker / "run.mcap")
    r = kvs.sim.run(duration=0.1, mcap=tmp_path / "a" / "b" / "run.mcap")
    assert (tmp_path / "a" / "b" / "run.mcap").exists() and r.outcome == "Completed"


def test_argument_errors_name_the_argument():
    with pytest.raises(ValueError, match="seq"):
        kvs.Observation(-1, 0.0, [0.0, 0.0, 0.3])
    with pytest.raises(ValueError, match="source"):
        kvs.Observation(1, 0.0, [0.0, 0.0, 0.3], source=-2)
    with pytest.raises(ValueError, match="duration"):
        kvs.sim.run(duration="x")
    with pytest.raises(ValueError, match="seeds"):
        kvs.sweep(seeds=["a"], progress=False)
    with pytest.raises(ValueError, match="settings"):
        kvs.sweep(seeds=[1], settings={"rdc.law.kp": float("nan")}, progress=False)


def test_unseeded_resets_draw_fresh_seeds_and_seeded_ones_reproduce():
    env = kvs.sim.Env(duration=0.05)
    seeds = set()
    for _ in range(4):
        env.reset()
        seeds.add(env.seed)
    assert len(seeds) == 4 and all(s is not None and s >= 0 for s in seeds)
    # Gymnasium's convention: the draws continue the generator a seeded reset started.
    env.reset(seed=7)
    assert env.seed == 7
    env.reset()
    after = env.seed
    env.reset(seed=7)
    env.reset()
    assert env.seed == after
