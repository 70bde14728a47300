"""The simulator's MCAP log and plots, read back by independent tools: the `mcap` Python reader
(Foxglove's own), `jsonschema` for every message against the schema stored in the file, and the
Foxglove channels against Foxglove's published schemas (vendored from foxglove/foxglove-sdk);
one tf tree, and every scene entity in a frame of it."""

import json
import pathlib
import re
import subprocess

import numpy as np
import pytest

mcap_reader = pytest.importorskip("mcap.reader")
jsonschema = pytest.importorskip("jsonschema")

ROOT = pathlib.Path(__file__).resolve().parents[2]
OFFICIAL = ROOT / "crates" / "kvs-sim" / "schemas" / "foxglove"
DURATION = 1.0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, main_job_exe):
    out = tmp_path_factory.mktemp("m16ib")
    exe = main_job_exe
    res = subprocess.run(
        [str(exe), "--duration", str(DURATION), "--out", str(out)],
        cwd=ROOT, check=True, capture_output=True, text=True,
    )
    assert "Completed" in res.stdout, res.stdout
    return out, res.stdout


def read_all(path):
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        msgs = [(s, c, m) for s, c, m in reader.iter_messages()]
    return summary, msgs


def test_mcap_channels_schemas_and_messages(run_dir):
    out, stdout = run_dir
    summary, msgs = read_all(out / "m16ib_swinging.mcap")
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == {"/tf", "/scene", "/kvs/errors", "/kvs/joints", "/kvs/target", "/kvs/vision"}
    names = {t: summary.schemas[c.schema_id].name for t, c in topics.items()}
    assert names["/tf"] == "foxglove.FrameTransforms"
    assert names["/scene"] == "foxglove.SceneUpdate"
    for c in topics.values():
        assert c.message_encoding == "json"
        assert summary.schemas[c.schema_id].encoding == "jsonschema"
    ticks = int(round(DURATION / 1e-3)) + 1
    counts = {}
    last_time = {}
    validators = {}
    official = {
        "/tf": jsonschema.Draft7Validator(json.loads((OFFICIAL / "FrameTransforms.json").read_text())),
        "/scene": jsonschema.Draft7Validator(json.loads((OFFICIAL / "SceneUpdate.json").read_text())),
    }
    parents = {}
    scene_frames = set()
    for schema, channel, message in msgs:
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        assert message.log_time >= last_time.get(channel.topic, 0), "log times must not go back"
        last_time[channel.topic] = message.log_time
        body = json.loads(message.data)
        v = validators.setdefault(
            schema.id, jsonschema.Draft7Validator(json.loads(schema.data))
        )
        errors = list(v.iter_errors(body))
        assert not errors, (channel.topic, errors[0].message)
        if channel.topic in official:
            errors = list(official[channel.topic].iter_errors(body))
            assert not errors, (channel.topic, "official schema", errors[0].message)
        if channel.topic == "/scene":
            scene_frames |= {e["frame_id"] for e in body["entities"]}
            ids = {e["id"] for e in body["entities"]}
            assert {"workpiece", "tool", "arm/link_1", "arm/link_6"} <= ids
        if channel.topic == "/tf":
            frames = {t["child_frame_id"] for t in body["transforms"]}
            assert {"link_1", "link_6", "tcp", "target"} <= frames
            for t in body["transforms"]:
                assert parents.setdefault(t["child_frame_id"], t["parent_frame_id"]) == t["parent_frame_id"]
            for t in body["transforms"]:
                q = t["rotation"]
                assert abs(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2 - 1) < 1e-9
        if channel.topic == "/kvs/vision":
            assert 0.033 - 1e-9 <= body["latency"] <= 0.034 + 1e-9
    # One tree: every frame reaches the single root, and the scene's frames are in it.
    roots = set()
    for f in parents:
        seen = set()
        while f in parents:
            assert f not in seen, "tf has a cycle"
            seen.add(f)
            f = parents[f]
        roots.add(f)
    assert roots == {"base_link"}
    assert scene_frames <= set(parents) | roots, scene_frames - set(parents) - roots
    assert counts["/kvs/errors"] == ticks
    assert counts["/kvs/joints"] == ticks
    assert counts["/tf"] == counts["/scene"] == (ticks - 1) // 10 + 1
    # One vision event per delivered measurement, as the run reports ("..., N delivered").
    delivered = int(re.search(r"(\d+) delivered", stdout).group(1))
    assert delivered >= 1
    assert counts["/kvs/vision"] == delivered


def test_plots_are_pngs(run_dir):
    run_dir, _ = run_dir
    for name in ["tracking", "torques", "velocities", "path"]:
        p = run_dir / f"m16ib_swinging_{name}.png"
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(data) > 20_000, f"{p} looks empty"


def test_the_main_job_and_kvs_sim_run_report_the_same_measures(tmp_path, main_job_exe):
    """The same run, the same window: the main job's "from 2 s after engagement" line and
    `kvs.sim.run(...).engagement`."""
    kvs = pytest.importorskip("kvs")
    exe = main_job_exe
    res = subprocess.run([str(exe), "--duration", "4", "--out", str(tmp_path)], cwd=ROOT, check=True,
                         capture_output=True, text=True)
    m = re.search(r"RMS position ([0-9.]+) mm, max ([0-9.]+) mm", res.stdout)
    t5 = float(re.search(r"below 5 mm ([0-9.]+) s later", res.stdout).group(1))
    e = kvs.sim.run("m16ib_swinging", "fig6", duration=4.0).engagement
    assert float(m.group(1)) == pytest.approx(e["rms_position"] * 1e3, abs=0.006)
    assert float(m.group(2)) == pytest.approx(e["max_position"] * 1e3, abs=0.006)
    assert t5 == pytest.approx(e["time_to_5mm"], abs=6e-4)


def _render_script():
    """scripts/render_mcap_scene.py, whose tf resolver (what a viewer does) the test uses."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("render_mcap_scene", ROOT / "scripts" / "render_mcap_scene.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_scene_composes_through_tf_to_where_the_run_was(run_dir):
    """What Foxglove draws, computed from the log alone: the tool marker (in frame `tcp`) lands
    on the logged tool position, the `target` frame on the logged target, and each link's
    cylinder ends at the next link's origin."""
    out, _ = run_dir
    _, msgs = read_all(out / "m16ib_swinging.mcap")
    render = _render_script()
    _pose, resolve = render.pose, render.resolve
    target = {m.log_time: json.loads(m.data) for _, c, m in msgs if c.topic == "/kvs/target"}
    tf, checked = {}, 0
    for _, channel, message in msgs:
        body = json.loads(message.data)
        if channel.topic == "/tf":
            tf = {t["child_frame_id"]: (t["parent_frame_id"], _pose(t)) for t in body["transforms"]}
        elif channel.topic == "/scene" and message.log_time in target:
            logged = target[message.log_time]
            ents = {e["id"]: e for e in body["entities"]}
            R, p = resolve(tf, ents["tool"]["frame_id"])
            assert np.allclose(p, [logged["tool"][k] for k in "xyz"], atol=1e-9)
            _, pt = resolve(tf, "target")
            assert np.allclose(pt, [logged["position"][k] for k in "xyz"], atol=1e-9)
            for i in range(1, 6):
                e = ents[f"arm/link_{i}"]
                Rl, pl = resolve(tf, e["frame_id"])
                c = e["cylinders"][0]
                Rc, pc = _pose(c["pose"])
                end = Rl @ (pc + Rc @ np.array([0, 0, c["size"]["z"] / 2])) + pl
                _, nxt = resolve(tf, f"link_{i + 1}")
                assert np.allclose(end, nxt, atol=1e-9), i
            checked += 1
    assert checked >= 5


def test_the_main_jobs_flags_are_parsed_strictly(main_job_exe):
    exe = main_job_exe

    def run(*a):
        return subprocess.run([str(exe), *a], cwd=ROOT, capture_output=True, text=True, timeout=120)

    h = run("--help")
    assert h.returncode == 0 and "--seed" in h.stdout and "--config" in h.stdout and "Completed" not in h.stdout
    r = run("--confg", "x.toml")
    assert r.returncode == 2 and "--confg" in r.stderr
    r = run("--config")
    assert r.returncode == 2 and "value" in r.stderr
    r = run("--config", "no/such/file.toml")
    assert r.returncode == 2 and "no/such/file.toml" in r.stderr and "Os {" not in r.stderr
    r = run("--duration", "-1")
    assert r.returncode == 2 and "not a positive number" in r.stderr
