"""kvs.ipc from Python: a vision measurement published from Python reaches a running
kvs-controller (next to the simulated robot's camera stream) and the controller's status is
readable from Python; round trip and bad input on the vision service."""

import json
import os
import pathlib
import subprocess
import time

import numpy as np
import pytest

import kvs
import kvs.ipc

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_vision_round_trip_and_bad_input():
    prefix = f"kvs/pytest-{os.getpid()}-rt"
    reader = kvs.ipc.VisionReader(prefix)
    pub = kvs.ipc.VisionPublisher(prefix, source=7)
    t = kvs.ipc.monotonic_time_ns()
    r = np.eye(3)
    assert pub.publish([0.1, 0.2, 0.9], r, capture_time_ns=t, quality=0.8) == 1
    assert pub.publish([0.1, 0.2, 1.0]) == 2
    m = reader.receive()
    assert m["seq"] == 1 and m["source"] == 7 and m["capture_time_ns"] == t
    np.testing.assert_array_equal(m["position"], [0.1, 0.2, 0.9])
    np.testing.assert_array_equal(m["rotation"], r)
    assert m["send_time_ns"] >= t and m["quality"] == 0.8
    m = reader.receive()
    assert m["seq"] == 2 and m["rotation"] is None
    assert reader.receive() is None and reader.gaps == 0
    with pytest.raises(ValueError):
        pub.publish([np.nan, 0, 1])
    with pytest.raises(ValueError):
        pub.publish([0, 0, 1], np.ones((3, 3)))
    with pytest.raises(ValueError):
        pub.publish([0, 0, 1], capture_time_ns=t + 10**10)  # in the future
    with pytest.raises(ValueError):
        pub.publish([0, 0, 1], quality=2.0)
    with pytest.raises(kvs.IpcError):
        kvs.ipc.VisionPublisher("")
    assert kvs.ipc.StatusReader(prefix).latest() is None


def controller_config(tmp_path, prefix, log, auto_engage=False):
    """The shipped `configs/kvs-controller.toml` on `prefix`, logging to `log`, with the 50 ms
    deadline and joint timeout of a shared test machine (the sample's 5 ms trips on its
    stalls); written to `tmp_path/c.toml`, whose path is returned."""
    text = (ROOT / "configs" / "kvs-controller.toml").read_text()
    assert "auto_engage = false" in text  # as shipped: an operator engages it
    text = text.replace('prefix = "kvs/m16ib"', f'prefix = "{prefix}"')
    text = text.replace('mcap = "out/kvs-controller.mcap"', f'mcap = "{log}"')
    text = text.replace("deadline = 0.005", "deadline = 0.05").replace("joint_timeout = 0.005", "joint_timeout = 0.05")
    if auto_engage:
        text = text.replace("auto_engage = false", "auto_engage = true")
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    return cfg


def start_pair(tmp_path, ipc_bins, prefix, cfg):
    """`kvs-controller` on `cfg` (its summary on a pipe) and a 3 s `kvs-robot-sim` on `prefix`
    writing its summary to `tmp_path/robot.json`; returns both processes and that path."""
    ctl = subprocess.Popen([str(ipc_bins["kvs-controller"]), "--config", str(cfg)],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    summary = tmp_path / "robot.json"
    robot = subprocess.Popen([str(ipc_bins["kvs-robot-sim"]), "--prefix", prefix, "--duration", "3",
                              "--summary", str(summary), "--cpu", "0"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return ctl, robot, summary


def test_python_feeds_a_running_controller(tmp_path, ipc_bins):
    prefix = f"kvs/pytest-{os.getpid()}-live"
    cfg = controller_config(tmp_path, prefix, tmp_path / "c.mcap")  # the operator below engages it
    ctl, robot, summary = start_pair(tmp_path, ipc_bins, prefix, cfg)
    try:
        status = kvs.ipc.StatusReader(prefix)
        pub = kvs.ipc.VisionPublisher(prefix, source=9)
        operator = kvs.ipc.Operator(prefix)
        seen, sent, engaged = None, 0, False
        deadline = time.monotonic() + 60
        while robot.poll() is None and time.monotonic() < deadline:
            s = status.latest()
            if s is not None:
                seen = s
                if not engaged:
                    assert s["mode"] == "idle", s  # a started controller waits for the operator
                    operator.engage()
                    engaged = True
                if sent < 3 and s["ticks"] > 500:
                    # A measurement far from the truth: the estimator may gate it, but the
                    # controller must receive and accept it as a new source's sequence.
                    pub.publish([0.0, 0.0, 0.5], np.eye(3), capture_time_ns=kvs.ipc.monotonic_time_ns())
                    sent += 1
            time.sleep(0.01)
        assert robot.wait(timeout=60) == 0
    finally:
        ctl.send_signal(2)  # SIGINT
        out, _ = ctl.communicate(timeout=30)
    assert ctl.returncode == 0
    assert seen is not None and seen["ticks"] > 1000 and seen["mode"] in ("approach", "track")
    assert sent == 3
    csum = json.loads(out.strip().splitlines()[-1])
    rsum = json.loads(summary.read_text())
    assert csum["vision_accepted"] == rsum["link"]["vision_sent"] + sent, (csum, rsum["link"])


def test_a_second_process_cannot_take_or_lock_out_the_camera(tmp_path, ipc_bins):
    """From another process (this one), over the real transport, against a running controller
    and robot: three frames written on the camera's own source id (2, a spoof pre-empting its
    stream) are refused and reported as a second writer; two stray sources take slots beside
    the camera without locking it out (the summary accepts every camera frame, and at most the
    strays' own), and a fifth publisher on the service is refused by the transport (iceoryx2's
    cap of four: the controller's four source slots cannot all go to strangers while the
    camera publishes)."""
    prefix = f"kvs/pytest-{os.getpid()}-spoof"
    cfg = controller_config(tmp_path, prefix, tmp_path / "c.mcap", auto_engage=True)
    ctl, robot, summary = start_pair(tmp_path, ipc_bins, prefix, cfg)
    try:
        status = kvs.ipc.StatusReader(prefix)
        deadline = time.monotonic() + 60
        s = None
        while time.monotonic() < deadline and robot.poll() is None:
            s = status.latest()
            if s is not None and s["vision_accepted"] > 5:
                break
            time.sleep(0.01)
        assert s is not None and s["vision_accepted"] > 5, "the camera's frames arrive first"
        spoof = kvs.ipc.VisionPublisher(prefix, source=2)  # the robot's camera id
        strays = [kvs.ipc.VisionPublisher(prefix, source=20 + k) for k in range(2)]
        with pytest.raises(kvs.IpcError, match="busy"):
            kvs.ipc.VisionPublisher(prefix, source=30)
        for _ in range(3):
            spoof.publish([0.03, 0.0, 0.5], np.eye(3), capture_time_ns=kvs.ipc.monotonic_time_ns())
            time.sleep(0.02)
        for p in strays:
            p.publish([0.0, 0.0, 0.5], np.eye(3), capture_time_ns=kvs.ipc.monotonic_time_ns())
        assert robot.wait(timeout=60) == 0
    finally:
        ctl.send_signal(2)  # SIGINT
        out, _ = ctl.communicate(timeout=30)
    assert ctl.returncode == 0
    csum = json.loads(out.strip().splitlines()[-1])
    rsum = json.loads(summary.read_text())
    sent = rsum["link"]["vision_sent"]
    assert csum["vision_second_writer"] >= 3, csum
    # Every camera frame, plus the strays' own.
    assert sent <= csum["vision_accepted"] <= sent + 2, (csum, rsum["link"])


def test_operator_rejects_unknown_operations():
    op = kvs.ipc.Operator(f"kvs/pytest-{os.getpid()}-op")
    op.engage()  # nobody listening: sent, no error
    op.disengage()
    op.reset()
    with pytest.raises(ValueError, match="engage"):
        op._inner.send("launch")


def test_a_killed_controllers_log_opens_in_the_mcap_reader(tmp_path, ipc_bins):
    """SIGKILL leaves no footer and no summary; the log's chunks are closed every 0.25 s, so
    the Python `mcap` reader, reading in file order (its default sorts by log time and so
    needs the whole file), gets all of it but the last quarter second."""
    from mcap.reader import NonSeekingReader

    prefix = f"kvs/pytest-{os.getpid()}-kill"
    log = tmp_path / "killed.mcap"
    cfg = controller_config(tmp_path, prefix, log)
    ctl = subprocess.Popen([str(ipc_bins["kvs-controller"]), "--config", str(cfg)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    robot = subprocess.Popen([str(ipc_bins["kvs-robot-sim"]), "--prefix", prefix, "--duration", "4",
                              "--lockstep", "--lost-after", "100000"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        status = kvs.ipc.StatusReader(prefix)
        deadline = time.monotonic() + 60
        ticks = 0
        while time.monotonic() < deadline and ticks < 1500:
            s = status.latest()
            ticks = s["ticks"] if s else 0
            time.sleep(0.01)
        assert ticks >= 1500, "the controller ran"
        ctl.kill()  # SIGKILL: no clean-up, no footer
        ctl.wait(timeout=10)
    finally:
        robot.kill()
        robot.wait(timeout=10)
        if ctl.poll() is None:
            ctl.kill()
    import jsonschema

    counts, first, firsts = {}, None, {}
    with open(log, "rb") as f:
        try:
            for schema, channel, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                if channel.topic == "/kvs/controller" and first is None:
                    first = msg
                if channel.topic in ("/tf", "/scene") and counts[channel.topic] == 1:
                    firsts[channel.topic] = (json.loads(msg.data), json.loads(schema.data))
        except Exception:  # the cut-off tail: what came before it was read
            pass
    assert set(counts) <= {"/kvs/controller", "/tf", "/scene"}, counts
    n = counts.get("/kvs/controller", 0)
    # Log times are wall clock (what Foxglove shows), within the run's minute.
    assert first is not None and abs(first.log_time - time.time_ns()) < 60e9, first
    assert json.loads(first.data)["mode_name"] in ("idle", "approach", "track", "hold", "safe_stop")
    # The arm's 3D view, 50 Hz of the status stamps: its links, the tool centre point, the camera.
    assert counts.get("/tf", 0) >= n / 40, counts
    assert abs(counts.get("/scene", 0) - counts["/tf"]) <= 1, counts
    for topic, (data, schema) in firsts.items():
        jsonschema.validate(data, schema)  # Foxglove's published schema, as the simulator's log
    children = {t["child_frame_id"] for t in firsts["/tf"][0]["transforms"]}
    assert {"tcp", "camera"} <= children and len(children) == 6 + 2, children
    # At least all but the last 0.25 s of the ≥ 1.5 s logged (at 1 kHz).
    assert n >= ticks - 400, (n, ticks)
