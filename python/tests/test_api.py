"""plan, fields, score and study, each against the CLI's files for the same scenario."""

import json

import numpy as np
import pytest

import needleplan as npl
from conftest import read_json, run_cli


def test_scenario_keys_roundtrip():
    scn = npl.Scenario.default()
    s2 = scn.replace(**{"needle.kappa_max": 0.03, "planner.method": "paper"})
    assert s2["needle.kappa_max"] == 0.03 and s2["planner.method"] == "paper"
    assert scn["needle.kappa_max"] == 0.025, "replace returns a new scenario"
    assert s2.replace(**{"needle.kappa_max": None, "planner.method": None}) == scn
    assert npl.Scenario.from_toml(s2.to_toml()) == s2


def test_plan_equals_cli(cli, tmp_path):
    scn = npl.Scenario.default()
    sw_entry = [-40.0, -20.0, 50.0]
    run_cli(cli, "plan", "--entry=" + ",".join(map(str, sw_entry)), "--out", tmp_path)
    doc = read_json(tmp_path / "path.json")
    p = npl.plan(scn, sw_entry)
    assert p.document == doc
    assert p.best == doc["best"]
    if p.best is not None:
        bp = p.best_path
        assert np.array_equal(bp.polyline, np.array(doc["paths"][{"rrt": "rrt_star"}.get(p.best, p.best)]["polyline_mm"]))
        saved = p.save_markups(tmp_path / "py.mrk.json")
        assert read_json(saved) == read_json(tmp_path / "path.mrk.json")
    else:
        assert p.failure is not None


def test_fields_equal_cli(cli, tmp_path):
    nib = pytest.importorskip("nibabel")
    run_cli(cli, "fields", "--out", tmp_path)
    maps = npl.fields(npl.Scenario.default())
    assert set(maps) == {"vessels", "ventricles", "sulcal_depth"}
    for name, (arr, affine) in maps.items():
        f = tmp_path / ("sulcal_depth.nii.gz" if name == "sulcal_depth" else f"dist_{name}.nii.gz")
        img = nib.load(str(f))
        assert arr.dtype == np.float32 and arr.shape == img.shape
        assert np.array_equal(arr, np.asanyarray(img.dataobj))
        assert np.allclose(affine, img.affine, atol=1e-5)


def test_score_equals_cli(cli, phantom, tmp_path):
    # Two of the sweep's best paths as "trajectories planned elsewhere".
    ids = sorted(phantom.py.paths)[:2]
    trajs = {f"t{i}": phantom.py.paths[i].polyline for i in ids}
    rows = ["name,x,y,z"] + [f"t{i},{float(x)!r},{float(y)!r},{float(z)!r}" for i in ids for x, y, z in phantom.py.paths[i].polyline]
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    run_cli(cli, "score", "--paths", tmp_path / "t.csv", "--out", tmp_path / "s")
    got = npl.score(npl.Scenario.default(), trajs)
    want = read_json(tmp_path / "s" / "scores.json")
    markups = got.pop("markups")
    assert got == want
    assert markups == read_json(tmp_path / "s" / "needleplan_paths.mrk.json")


def test_study(tmp_path):
    scn = npl.Scenario.default().replace(**{"entry.stride": 25})
    st = npl.study(scn, vary={"needle.kappa_max": [0.02, 0.04]}, out=tmp_path / "st", progress=False)
    assert (st.folder / "study.csv").exists()
    assert st.table["needle.kappa_max"].tolist() == [0.02, 0.04]
    for v in ("0.02", "0.04"):
        one = npl.sweep(scn.replace(**{"needle.kappa_max": float(v)}), progress=False)
        d = st.folder / f"needle.kappa_max={v}"
        assert (d / "results.csv").read_text() == (one.folder / "results.csv").read_text()
