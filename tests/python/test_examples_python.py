"""The Python examples (examples/python) run end to end and print the paper's numbers."""

import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
EX = ROOT / "examples" / "python"

pytest.importorskip("matplotlib")


def run(name, tmp_path, *extra):
    env = dict(os.environ, MPLBACKEND="Agg")
    out = subprocess.run(
        [sys.executable, str(EX / name), "--out", str(tmp_path), *extra],
        capture_output=True, text=True, env=env, cwd=EX, timeout=600,
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_fig6(tmp_path):
    text = run("fig6_tracking.py", tmp_path)
    rms = float(re.search(r"kvs: .*RMS ([0-9.]+) mm", text).group(1))
    assert rms < 2.5
    assert (tmp_path / "py_fig6.png").stat().st_size > 20_000
    assert (tmp_path / "py_fig6.mcap").stat().st_size > 10_000


def test_fig7(tmp_path):
    text = run("fig7_approach.py", tmp_path)
    eq = float(re.search(r"equal gains: .*at 10 cm: ([0-9.]+) mm", text).group(1))
    red = float(re.search(r"reduced approach gain: .*at 10 cm: ([0-9.]+) mm", text).group(1))
    assert red < 0.5 * eq  # the reduced approach gain brings the tool in on-axis
    assert (tmp_path / "py_fig7.png").exists()


def test_fig8(tmp_path):
    text = run("fig8_saturation.py", tmp_path)
    clipped = float(re.search(r"fig8 gains: clipped ([0-9.]+) s", text).group(1))
    tuned = float(re.search(r"fig6 gains: clipped ([0-9.]+) s", text).group(1))
    # As the Rust Fig. 8 test over six seeds: saturated > 0.3 s, > 10x the tuned preset.
    assert clipped > 0.3
    assert clipped > 10 * tuned
    assert (tmp_path / "py_fig8.png").exists()


def test_fig10(tmp_path):
    text = run("fig10_planar.py", tmp_path)
    opt = float(re.search(r"optimal: peak requested \S+ ([0-9.]+)", text).group(1))
    jac = float(re.search(r"jacobian: peak requested \S+ ([0-9.]+)", text).group(1))
    rms = float(re.search(r"optimal: .*after 1 s ([0-9.]+) mm", text).group(1))
    assert opt < 1.05 < 2.0 < jac
    assert rms < 5.0
    assert (tmp_path / "py_fig10.png").exists()


def test_fig12_and_gain_sweep(tmp_path):
    text = run("fig12_optimal.py", tmp_path, "--duration", "4")

    def peak(name):
        return float(re.search(name + r": peak requested \S+ ([0-9.]+)", text).group(1))

    assert peak("optimal") <= 1.01
    assert peak("optimal, frozen") <= 1.05
    assert peak(r"tailored \(Fig. 8\)") > 3.0
    assert peak("tailored, unsaturated") <= 1.0
    assert (tmp_path / "py_fig12.png").exists()
    text = run("gain_tuning.py", tmp_path, "--gains", "4,25", "--duration", "4", "--seeds", "1,2")
    rows = re.findall(r"^\s+(\d+\.\d)\s+(\d)/2\s+([0-9.na]+)\s*/\s*([0-9.na]+)\s+([0-9.]+)\s*/\s*([0-9.]+)", text, re.M)
    assert [r[0] for r in rows] == ["4.0", "25.0"], text
    assert float(rows[1][4]) > float(rows[0][4])  # the higher gain asks more torque
    assert (tmp_path / "py_gain_tuning.png").exists()


def test_the_readmes_python_snippet_runs_verbatim(tmp_path):
    """The README's Python block, run as written (in a fresh folder: `out/` does not exist)."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Python\n"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         timeout=600, env=dict(os.environ, MPLBACKEND="Agg"))
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "out" / "run.mcap").stat().st_size > 10_000
    assert "approach" in out.stdout
    assert re.search(r"nominal\s+tailored\s+2/2", out.stdout), out.stdout


def test_the_python_packages_readme_snippet_runs_verbatim(tmp_path):
    text = (ROOT / "crates" / "kvs-py" / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr


def test_vision_folder(tmp_path):
    pytest.importorskip("cv2")
    text = run("vision_folder.py", tmp_path, "--frames", "12")
    assert "12/12 frames with the marker" in text
    # Reads the folder back with the Rust detector too (the user's-own-frames path).
    text = run("vision_folder.py", tmp_path, "--folder", str(tmp_path / "frames"), "--backend", "rust")
    assert "12/12 frames with the marker" in text
    depth_std = [float(m) for m in re.findall(r"± \[\S+ \S+ ([0-9.]+)\] mm", text)]
    assert len(depth_std) == 12 and max(depth_std) < 5.0
