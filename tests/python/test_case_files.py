"""Suite cases as files from Python: ``kvs.sweep`` and ``kvs.sim.Env`` take a case file as
they take a built-in case's name, judged the same; the built-in cases Python lists are the
files under crates/kvs-sim/cases (one list, Rust's); a bad file is a ValueError naming what is
wrong."""

import importlib
import pathlib

import pytest

import kvs


def run_episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        done = terminated or truncated

ROOT = pathlib.Path(__file__).resolve().parents[2]
CASES = ROOT / "crates" / "kvs-sim" / "cases"


def test_python_lists_the_built_in_case_files():
    listed = importlib.import_module("kvs.sweep").cases()  # kvs.sweep is the function
    assert sorted(listed) == sorted(p.stem for p in CASES.glob("*.toml"))


def test_a_case_file_runs_in_sweep_and_env_and_is_judged_the_same(tmp_path):
    f = tmp_path / "slow.toml"
    f.write_text('name = "slow"\n[camera]\nrate_hz = 20.0\nlatency = 0.05\n[criteria]\nconverge_deadline = 3.0\n')
    df = kvs.sweep(cases=[str(f)], laws=["tailored"], seeds=[2], duration=5.0, progress=False)
    row = df.iloc[0]
    assert row["case"] == "slow" and bool(row["ok"])
    env = kvs.sim.Env(case=str(f), duration=5.0)
    run_episode(env, kvs.sim.KvsPolicy(env, "tailored"), seed=2)
    mine = env.suite_record("tailored")
    for k in ("ok", "time_to_5mm_s", "steady_rms_mm"):
        assert mine[k] == pytest.approx(row[k], rel=0, abs=0), k


def test_a_case_file_for_another_arm_runs_in_sweep(tmp_path):
    f = tmp_path / "ur.toml"
    f.write_text('name = "ur_nominal"\nrobot = "ur10"\nduration = 5.0\n')
    row = kvs.sweep(cases=[str(f)], laws=["jacobian"], seeds=[1], progress=False).iloc[0]
    assert bool(row["ok"]) and row["robot"] == "ur10"
    with pytest.raises(ValueError, match="another arm"):
        kvs.sim.Env(case=str(f))


def test_a_bad_case_file_is_a_value_error_naming_the_key(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('name = "bad"\n[camera]\nlatncy = 0.1\n')
    with pytest.raises(ValueError, match="latncy"):
        kvs.sweep(cases=[str(f)], laws=["tailored"], seeds=[1], progress=False)
    with pytest.raises(ValueError, match="latncy"):
        kvs.sim.Env(case=str(f))
