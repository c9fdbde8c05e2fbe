"""Shared fixtures: the CLI binary the Python results are compared with, the shared
real-anatomy data, and one CLI sweep and one Python sweep per scenario (module-wide,
since a sweep takes seconds)."""

import csv
import json
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
MNI = REPO.parent / "shared" / "data" / "mni-dbs"
SCN_2MM = REPO / "scenarios" / "mni-stn-left-2mm.toml"


def required(what: str) -> bool:
    """In CI (or with NEEDLEPLAN_REQUIRE_TOOLS=1) a missing tool or data set fails."""
    return os.environ.get("CI") == "true" or os.environ.get("NEEDLEPLAN_REQUIRE_TOOLS") == "1"


def need(cond: bool, why: str) -> None:
    if not cond:
        if required(why):
            pytest.fail(f"{why} (required in CI)")
        pytest.skip(why)


@pytest.fixture(scope="session")
def cli() -> pathlib.Path:
    exe = pathlib.Path(os.environ.get("NEEDLEPLAN_BIN", REPO / "target" / "release" / "needleplan"))
    need(exe.exists(), f"{exe} not built (run cargo build --release)")
    return exe


@pytest.fixture(scope="session")
def mni() -> pathlib.Path:
    need((MNI / "dbs_labels_2mm.nii.gz").exists(), f"the real-anatomy data are not in {MNI}")
    return MNI


def run_cli(cli, *args, check=True):
    env = dict(os.environ)
    return subprocess.run([str(cli), *map(str, args)], capture_output=True, text=True, check=check, env=env)


def read_csv(path):
    """results.csv the plain way: a dict of column name -> list of cell strings."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return {h: [r[i] for r in rows[1:]] for i, h in enumerate(rows[0])}


def read_json(path):
    with open(path) as f:
        return json.load(f)


class SweepPair:
    """A CLI sweep folder and the Python Sweep of the same scenario."""

    def __init__(self, scn, cli_dir, py):
        self.scn = scn
        self.cli_dir = cli_dir
        self.py = py


@pytest.fixture(scope="session")
def phantom(cli, tmp_path_factory):
    import needleplan as npl

    out = tmp_path_factory.mktemp("phantom-cli")
    run_cli(cli, "sweep", "--out", out, "--no-figures")
    return SweepPair(npl.Scenario.default(), out, npl.sweep(npl.Scenario.default(), progress=False))


@pytest.fixture(scope="session")
def real2mm(cli, mni, tmp_path_factory):
    import needleplan as npl

    out = tmp_path_factory.mktemp("mni2mm-cli")
    run_cli(cli, "sweep", "-s", SCN_2MM, "--out", out, "--no-figures")
    scn = npl.Scenario.load(SCN_2MM)
    return SweepPair(scn, out, npl.sweep(scn, progress=False))
