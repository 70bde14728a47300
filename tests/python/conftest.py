"""Shared fixtures: the Rust executables the Python checks run.

Cargo is asked to build each one and to say where it put it (`--message-format=json`), so the
checks find it whatever target directory the machine's cargo configuration or environment
chooses. The build asks for the feature set of the README's test command (`--workspace
--all-features`): with any other set cargo would unify the dependencies' features differently and
build the workspace a second time; with it, after that command's build, the build is a no-op."""

import functools
import json
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@functools.cache
def cargo_executable(name: str, *, example: bool = False) -> pathlib.Path:
    """Build the binary (or example) `name` and return the path cargo reports for it."""
    cmd = ["cargo", "build", "--quiet", "--message-format=json-render-diagnostics", "--workspace", "--all-features"]
    cmd += ["--example" if example else "--bin", name]
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable") and msg["target"]["name"] == name:
            return pathlib.Path(msg["executable"])
    raise RuntimeError(f"cargo built no executable named {name!r}: {' '.join(cmd)}")


@pytest.fixture(scope="session")
def crosscheck_exe():
    return cargo_executable("crosscheck", example=True)


@pytest.fixture(scope="session")
def main_job_exe():
    return cargo_executable("m16ib_swinging", example=True)


@pytest.fixture(scope="session")
def ipc_bins():
    return {n: cargo_executable(n) for n in ("kvs-controller", "kvs-robot-sim")}
