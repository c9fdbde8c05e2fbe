"""The README's "From Python" example runs as written, and it is the shipped
`python/examples/ten_cheapest.py`."""

import os
import pathlib
import re
import subprocess
import sys

import pytest

from conftest import REPO, read_json


def readme_block():
    text = (REPO / "README.md").read_text()
    section = text.split("## From Python", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_example_is_the_example_script():
    script = (REPO / "python" / "examples" / "ten_cheapest.py").read_text()
    body = "".join(l for l in script.splitlines(True) if not l.startswith("# "))
    assert readme_block().strip() == body.strip()


def test_readme_example_runs(mni, tmp_path):
    pytest.importorskip("pandas")
    pytest.importorskip("nibabel")
    # A checkout's layout: the working folder with shared/ beside it.
    root = tmp_path / "checkout"
    root.mkdir()
    (tmp_path / "shared").symlink_to(mni.parents[1])
    (root / "example.py").write_text(readme_block())
    r = subprocess.run([sys.executable, "example.py"], cwd=root, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    curves = read_json(root / "ten_cheapest.mrk.json")["markups"]
    assert len(curves) == 10
    out = root / "output" / "stn-left-python"
    for f in ("results.csv", "paths.json", "report.html", "best_paths.mrk.json", "map_cost.nii.gz"):
        assert (out / f).exists(), f
    if os.environ.get("NEEDLEPLAN_REQUIRE_GPU") == "1":
        assert (out / "fig7.png").exists() and (out / "fig8.png").exists()
    rows = [l for l in r.stdout.splitlines() if l.split() and l.split()[0].isdigit()]
    assert len(rows) == 10, r.stdout  # the ten cheapest entries, by id
