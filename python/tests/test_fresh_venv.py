"""The wheel installs and works in a fresh venv that has numpy and nothing else
(no pandas, tqdm or nibabel): the progress falls back to a plain line."""

import os
import pathlib
import subprocess
import sys
import venv

from conftest import need

SCRIPT = r"""
import importlib.util, sys
for m in ("pandas", "tqdm", "nibabel", "pytest"):
    assert importlib.util.find_spec(m) is None, m + " should not be installed"
import numpy as np
import needleplan as npl
scn = npl.Scenario.default().replace(**{"entry.stride": 40})
sw = npl.sweep(scn, progress=True)
assert sw.table["id"].dtype == np.int64 and len(sw) == sw.summary["entries"] > 0
assert set(sw.paths) == set(sw.table["id"][~np.isnan(sw.table["cost"])].tolist())
try:
    sw.to_pandas()
except ImportError as e:
    assert "pandas" in str(e)
else:
    raise AssertionError("to_pandas without pandas")
try:
    npl.Scenario.default().replace(**{"needle.kappa_max": -1})
except ValueError as e:
    print("error ok:", e)
print("fresh venv ok", len(sw))
"""


def test_fresh_venv_with_only_numpy(tmp_path):
    wheel = os.environ.get("NEEDLEPLAN_WHEEL", "")
    need(bool(wheel) and pathlib.Path(wheel).exists(), "NEEDLEPLAN_WHEEL names no built wheel (python/test.sh sets it)")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    pip = [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    subprocess.run(pip + ["numpy", wheel], check=True)
    r = subprocess.run([str(py), "-c", SCRIPT], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "fresh venv ok" in r.stdout
    assert "planning" in r.stderr and "entries" in r.stderr, "the plain progress line"
