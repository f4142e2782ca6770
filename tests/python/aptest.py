"""Shared by the Python module's tests: where the take, the tool and the sources are (ctest sets
AP_SOURCE_DIR and AP_BIN_DIR; PYTHONPATH names the build tree's package), and runs of the tool."""

import os
import pathlib
import subprocess
import tempfile

SOURCE = pathlib.Path(os.environ.get("AP_SOURCE_DIR", pathlib.Path(__file__).parents[2]))
BIN = pathlib.Path(os.environ.get("AP_BIN_DIR", SOURCE / "build" / "bin"))
TOOL = BIN / "avatarposer"
TAKE = "/usr/share/assimp/models/BVH/01_01.bvh"  # CMU 01_01 (Debian's assimp-testmodels)


def tool(*args, cwd=None):
    """Runs `avatarposer ARGS` and returns its stdout; fails with its output on an error."""
    p = subprocess.run([str(TOOL), *map(str, args)], capture_output=True, text=True, cwd=cwd)
    if p.returncode != 0:
        raise AssertionError(f"avatarposer {' '.join(map(str, args))}: {p.stdout}{p.stderr}")
    return p.stdout


def run_take(*flags):
    """`avatarposer run` on TAKE: (its stdout, its --positions rows as (times, (N, 22, 3)))."""
    import numpy as np

    with tempfile.TemporaryDirectory() as d:
        out = tool("run", "--input", TAKE, "--out", f"{d}/x.bvh", "--positions", f"{d}/x.csv", *flags)
        rows = np.loadtxt(f"{d}/x.csv", delimiter=",", skiprows=1)
    return out, rows[:, 0], rows[:, 1:].reshape(-1, 22, 3)
