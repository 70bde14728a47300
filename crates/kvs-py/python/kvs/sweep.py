"""Sweeps of the robustness suite: cases × laws × seeds × settings, on local threads or on a
Ray cluster, into a pandas DataFrame.

>>> import kvs
>>> df = kvs.sweep(cases=["nominal", "camera_15hz"], laws=["tailored", "optimal"], seeds=range(1, 7))
>>> kvs.sweep_summary(df)                                   # doctest: +SKIP

A law is a built-in law's name (``"tailored"``, ``"optimal"``, ``"jacobian"``: run in Rust with
the GIL released) or your own controller: ``laws={"mine": make_policy}`` (or a list mixing names
and ``(name, make_policy)`` pairs), where ``make_policy(env)`` returns a callable
``action = policy(obs)`` for a :class:`kvs.sim.Env`; the policy's ``action`` and ``hold``
attributes, when it has them, choose the environment's action kind (``"torque"`` default) and
hold (1). Every run, yours and kvs's, is judged by the same criteria (``kvs-sim sweep``'s).

``backend="threads"`` (default) runs on a thread pool of ``workers`` threads (the cores);
``backend="ray"`` submits one Ray task per run, to the cluster at ``ray_address`` (``"auto"``:
the cluster this machine belongs to; ``None``: an existing ``ray.init`` or a local one).
Your ``make_policy`` is sent to the workers by value with its module (cloudpickle), so it needs
no installation there; what it imports (numpy, kvs) must be installed on the cluster.
"""

from __future__ import annotations

import itertools
import json
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Union

from . import _kvs

__all__ = ["sweep", "sweep_summary", "cases", "laws", "run_job"]

LawSpec = Union[str, Tuple[str, Callable[[Any], Callable]]]

_CASES = list(_kvs.suite_case_names())
_LAWS = ["tailored", "optimal", "jacobian"]


def cases() -> List[str]:
    """The robustness suite's case names."""
    return list(_CASES)


def laws() -> List[str]:
    """The built-in laws' names."""
    return list(_LAWS)


def _laws(spec: Union[Sequence[LawSpec], Dict[str, Callable], str]) -> List[Tuple[str, Optional[Callable]]]:
    if isinstance(spec, str):
        spec = [spec]
    if isinstance(spec, dict):
        spec = list(spec.items())
    out: List[Tuple[str, Optional[Callable]]] = []
    for item in spec:
        if isinstance(item, str):
            if item not in _LAWS:
                raise ValueError(f"laws: unknown law {item!r}; built-in laws: {_LAWS}, or give (name, make_policy)")
            out.append((item, None))
        elif isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str) and callable(item[1]):
            if item[0] in _LAWS:
                raise ValueError(f"laws: {item[0]!r} is a built-in law's name; name your controller otherwise")
            out.append((item[0], item[1]))
        else:
            raise ValueError(f"laws: expected a law name or a (name, make_policy) pair, got {item!r}")
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise ValueError(f"laws: names repeat: {names}")
    return out


def _toml(v: Any) -> str:
    """A Python value in TOML syntax (the settings' values): numbers, bools, strings, lists and
    dicts (inline tables)."""
    if hasattr(v, "tolist"):
        v = v.tolist()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if v != v or v in (float("inf"), float("-inf")):
            raise ValueError(f"settings: {v} is not a finite number")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + "}"
    raise ValueError(f"settings: cannot write a {type(v).__name__} as a setting")


def _settings(settings: Union[Dict[str, Any], Sequence[str], None]) -> List[str]:
    if settings is None:
        return []
    if isinstance(settings, dict):
        return [f"{k}={_toml(v)}" for k, v in settings.items()]
    if isinstance(settings, str):
        raise ValueError("settings: expected a dict {key: value} or a list of 'key=value' strings")
    return [str(s) for s in settings]


def run_job(job: Dict[str, Any]) -> Dict[str, Any]:
    """One run of a sweep (what a thread or a Ray task executes): a built-in law in Rust, or
    the user's policy in a :class:`kvs.sim.Env`. Returns the suite's record, plus the job's
    ``settings`` as a string."""
    case, law, seed, make = job["case"], job["law"], job["seed"], job.get("make_policy")
    if make is None:
        rec = json.loads(_kvs.suite_run(case, law, seed, job["settings"], job.get("duration")))
    else:
        from .env import Env

        probe = make  # the factory decides the action kind through the policy's attributes
        env = Env(case=case, duration=job.get("duration"))
        policy = probe(env)
        kind = getattr(policy, "action", "torque")
        hold = int(getattr(policy, "hold", 1))
        if kind != "torque" or hold != 1:
            env = Env(case=case, action=kind, hold=hold, duration=job.get("duration"))
            policy = probe(env)
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(policy(obs))
            done = terminated or truncated
        rec = env.suite_record(law)
    rec["settings"] = ",".join(job["settings"])
    return rec


def _records_frame(records: List[Dict[str, Any]]):
    import pandas as pd

    df = pd.DataFrame.from_records(records)
    if "failed" in df:
        df["failed"] = df["failed"].map(lambda f: ",".join(f) if isinstance(f, list) else f)
    return df


def sweep(
    cases: Union[Iterable[str], str] = ("nominal",),
    laws: Union[Sequence[LawSpec], Dict[str, Callable], str] = ("tailored",),
    seeds: Iterable[int] = range(1, 13),
    *,
    settings: Union[Dict[str, Any], Sequence[str], Sequence[Dict[str, Any]], None] = None,
    duration: Optional[float] = None,
    backend: str = "threads",
    workers: Optional[int] = None,
    ray_address: Optional[str] = None,
    progress: Optional[bool] = None,
):
    """Runs every ``case × law × seed`` (× each entry of ``settings`` when it is a list of
    dicts: a gain grid) and returns a ``pandas.DataFrame``, one row per run, with the suite's
    record fields (``case``, ``law``, ``seed``, ``ok``, ``failed``, ``time_to_5mm_s``,
    ``steady_rms_mm``, ``steady_rms_deg``, torque peaks and steps, ``time_out_of_view_s``,
    ``estimator_restarts``, ...) and ``settings``.

    - ``cases``: names (:func:`cases`), case files (``"my_case.toml"``: the format is
      ``kvs_sim::suite::spec``'s, see `crates/kvs-sim/cases/`), or ``"all"``.
    - ``settings``: changes to the built-in laws' presets, ``{"rdc.law.kp": 300}`` or
      ``["rdc.law.kp=300"]`` (dotted keys of the TOML form); a list of such dicts sweeps them.
    - ``duration``: seconds per run (default the scenario's 8 s).
    - ``progress``: a tqdm bar (default: when tqdm is installed and stderr is a terminal).
    """
    if isinstance(cases, str):
        cases = _CASES if cases == "all" else [cases]
    cases = list(cases)
    for c in cases:
        if c not in _CASES and not str(c).endswith(".toml"):
            raise ValueError(f"cases: unknown case {c!r}; one of {_CASES}, or a case file (.toml)")
    cases = [str(c) for c in cases]
    law_list = _laws(laws)
    try:
        seeds = [int(s) for s in seeds]
    except (TypeError, ValueError):
        raise ValueError(f"seeds: expected integers, got {seeds!r}") from None
    if any(s < 0 for s in seeds):
        raise ValueError("seeds: must be >= 0")
    if isinstance(settings, (list, tuple)) and settings and all(isinstance(x, dict) for x in settings):
        grid = [_settings(x) for x in settings]
    else:
        grid = [_settings(settings)]  # type: ignore[arg-type]
    if backend not in ("threads", "ray"):
        raise ValueError(f"backend: 'threads' or 'ray', got {backend!r}")
    jobs = [
        {"case": c, "law": name, "seed": s, "make_policy": make, "settings": st, "duration": duration}
        for st, c, (name, make), s in itertools.product(grid, cases, law_list, seeds)
    ]
    bar = _bar(len(jobs), progress)
    if backend == "ray":
        records = _ray(jobs, ray_address, bar)
    else:
        n = workers or os.cpu_count() or 1
        records = []
        with ThreadPoolExecutor(max_workers=n) as pool:
            for r in pool.map(run_job, jobs):
                records.append(r)
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    return _records_frame(records)


def _bar(total: int, progress: Optional[bool]):
    if progress is False:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        if progress:
            raise ImportError("progress=True needs tqdm: pip install tqdm")
        return None
    import sys

    if progress is None and not sys.stderr.isatty():
        return None
    return tqdm(total=total, unit="run")


def _ray(jobs: List[Dict[str, Any]], address: Optional[str], bar) -> List[Dict[str, Any]]:
    try:
        import ray
    except ImportError as e:
        raise ImportError("backend='ray' needs Ray: pip install 'ray[default]'") from e
    if not ray.is_initialized():
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    # The users' policy factories travel by value (their modules need not be importable on
    # the workers: a test file, a notebook, a script).
    import sys

    for j in jobs:
        mod = getattr(j.get("make_policy"), "__module__", None)
        if mod and mod in sys.modules and not mod.startswith("kvs") and mod != "__main__":
            try:
                ray.cloudpickle.register_pickle_by_value(sys.modules[mod])
            except (ValueError, AttributeError):  # a built-in or already registered module
                pass
    task = ray.remote(num_cpus=1)(run_job)
    refs = [task.remote(j) for j in jobs]
    index = {r: i for i, r in enumerate(refs)}
    out: List[Optional[Dict[str, Any]]] = [None] * len(refs)
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for r in done:
            out[index[r]] = ray.get(r)
            if bar is not None:
                bar.update(1)
    return out  # type: ignore[return-value]


def sweep_summary(df):
    """Per case and law (and settings): seeds passed out of those judged (a run too short for
    its steady window is not judged), median and worst time to 5 mm and steady RMS, and the
    failed criteria — the table of ``kvs-sim sweep --md``."""
    import pandas as pd

    keys = ["settings", "case", "law"] if df["settings"].nunique() > 1 else ["case", "law"]
    rows = []
    for k, g in df.groupby(keys, sort=False):
        k = k if isinstance(k, tuple) else (k,)
        t = g["time_to_5mm_s"].astype(float)
        judged = g["judged"].astype(bool)
        row = dict(zip(keys, k))
        row.update(
            ok=f"{int(g['ok'].sum())}/{int(judged.sum())}",
            not_judged=int((~judged).sum()),
            t5_median=t.median(),
            t5_worst=t.max() if t.notna().all() else float("nan"),
            rms_mm_median=g["steady_rms_mm"].astype(float).median(),
            rms_mm_worst=g["steady_rms_mm"].astype(float).max(),
            rms_deg_worst=g["steady_rms_deg"].astype(float).max(),
            failed=",".join(sorted({f for x in g["failed"] for f in str(x).split(",") if f})),
        )
        rows.append(row)
    return pd.DataFrame(rows)
