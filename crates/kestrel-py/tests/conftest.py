"""Shared fixtures: the repository root and the built `kestrel` binary."""

import os
import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def root():
    """The repository root (data/ lives there)."""
    return ROOT


@pytest.fixture(scope="session")
def kestrel_bin():
    """The `kestrel` CLI: $KESTREL_BIN, else built with cargo (release)."""
    env = os.environ.get("KESTREL_BIN")
    if env:
        return env
    cargo = shutil.which("cargo")
    if cargo is None:
        pytest.skip("no cargo to build the kestrel CLI (set KESTREL_BIN)")
    subprocess.run([cargo, "build", "--release", "-q", "-p", "kestrel-cli"], cwd=ROOT, check=True)
    target = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
    return str(pathlib.Path(target) / "release" / "kestrel")
