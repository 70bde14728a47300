"""Shared fixtures: the Rust executables the Python checks run.

Cargo is asked to build each one and to say where it put it (`--message-format=json`), so the
checks find it whatever target directory the machine's cargo configuration or environment
chooses. When the README's test command has built them already, the build is a no-op."""

import functools
import json
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@functools.cache
def cargo_executable(name: str, *, example: bool = False, package: str | None = None) -> pathlib.Path:
    """Build the binary (or example) `name` and return the path cargo reports for it."""
    cmd = ["cargo", "build", "--quiet", "--message-format=json-render-diagnostics"]
    if package:
        cmd += ["-p", package]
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
    return {n: cargo_executable(n, package="kvs-ipc") for n in ("kvs-controller", "kvs-robot-sim")}
