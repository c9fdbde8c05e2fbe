"""`needleplan.sweep` against the CLI's files, value for value, on the phantom and on
real anatomy (2 mm); `Scenario.from_arrays` on a nibabel volume against the file-based
scenario; `Sweep.write` against what `needleplan sweep` writes."""

import math
import os

import numpy as np
import pytest

import needleplan as npl
from conftest import MNI, SCN_2MM, read_csv, read_json, run_cli


def assert_table_is_csv(table, csv_path):
    """Every column and cell of results.csv, in order, read the plain way."""
    cols = read_csv(csv_path)
    assert list(table) == list(cols), "the columns of results.csv, in order"
    for name, cells in cols.items():
        got = table[name]
        assert got.ndim == 1 and len(got) == len(cells), name
        if got.dtype == np.int64:
            want = np.array([int(c) for c in cells])
            assert np.array_equal(got, want), name
        elif got.dtype == bool:
            assert set(cells) <= {"true", "false"}, name
            assert np.array_equal(got, np.array([c == "true" for c in cells])), name
        elif got.dtype == np.float64:
            want = np.array([float(c) if c else math.nan for c in cells])
            assert np.array_equal(got, want, equal_nan=True), name
        else:
            assert got.dtype.kind == "U", name
            assert got.tolist() == cells, name


def assert_paths_are_json(paths, json_path):
    doc = read_json(json_path)
    assert sorted(paths) == [p["id"] for p in doc]
    for item in doc:
        want, got = item["path"], paths[item["id"]]
        assert got.method == want["method"]
        assert got.cost == want["cost"] and got.length_mm == want["length_mm"]
        assert got.polyline.shape == (len(want["polyline"]), 3)
        assert np.array_equal(got.polyline, np.array(want["polyline"]))
        assert len(got.arcs) == len(want["arcs"])
        for a, w in zip(got.arcs, want["arcs"]):
            assert a.start.tolist() == w["start"] and a.heading.tolist() == w["heading"]
            assert a.curvature == w["curvature"] and a.length == w["length"]


def check_pair(pair):
    assert_table_is_csv(pair.py.table, pair.cli_dir / "results.csv")
    assert_paths_are_json(pair.py.paths, pair.cli_dir / "paths.json")
    assert pair.py.summary == read_json(pair.cli_dir / "summary.json")
    cli_manifest = read_json(pair.cli_dir / "manifest.json")
    assert pair.py.manifest["fingerprint"] == cli_manifest["fingerprint"]
    assert len(pair.py) == pair.py.summary["entries"] > 0
    assert pair.py.summary["feasible_any"] > 0


def test_phantom_sweep_equals_cli(phantom):
    check_pair(phantom)


def test_real_2mm_sweep_equals_cli(real2mm):
    check_pair(real2mm)


def test_plan_from_a_sweep_equals_plan_from_on_the_cli(real2mm, cli, tmp_path):
    # An entry the neighbour exchange improved: `plan(..., sweep=)` reports the sweep's
    # path, as `needleplan plan --from` does, whether given the folder or the Sweep.
    t = real2mm.py.table
    i = int(np.nonzero(t["map_exchange"])[0][0])
    entry = [float(t["x_mm"][i]), float(t["y_mm"][i]), float(t["z_mm"][i])]
    run_cli(
        cli, "plan", "-s", SCN_2MM, "--entry=" + ",".join(map(repr, entry)),
        "--from", real2mm.cli_dir, "--out", tmp_path,
    )
    doc = read_json(tmp_path / "path.json")
    for sweep in (real2mm.cli_dir, real2mm.py):
        p = npl.plan(real2mm.scn, entry, sweep=sweep)
        assert p.document == doc
        assert p.best == "map"
        assert abs(p.document["paths"]["map"]["cost"] - t["cost"][i]) <= 1e-9 * t["cost"][i]
    own = npl.plan(real2mm.scn, entry, heading=[float(t[k][i]) for k in ("heading_x", "heading_y", "heading_z")])
    assert own.paths["map"] is None or own.document["paths"]["map"]["cost"] > t["cost"][i]


def test_write_writes_what_the_cli_writes(real2mm, tmp_path):
    files = real2mm.py.write(tmp_path / "py", figures=False)
    assert all(f.exists() for f in files)
    cli_names = sorted(p.name for p in real2mm.cli_dir.iterdir() if not p.name.startswith("."))
    py_names = sorted(p.name for p in (tmp_path / "py").iterdir() if not p.name.startswith("."))
    assert py_names == cli_names
    # Everything but the provenance (times, command line) and the page that shows it.
    timed = {"manifest.json", "run_info.json", "report.html", "journal.jsonl"}
    for name in cli_names:
        if name not in timed:
            assert (tmp_path / "py" / name).read_bytes() == (real2mm.cli_dir / name).read_bytes(), name
    html = (tmp_path / "py" / "report.html").read_text()
    assert real2mm.scn.name in html


def test_to_pandas_and_markups(real2mm, tmp_path):
    pd = pytest.importorskip("pandas")
    df = real2mm.py.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == list(real2mm.py.table)
    best = df.nsmallest(10, "cost")
    assert len(best) == 10 and best["cost"].is_monotonic_increasing
    doc = real2mm.py.markups(best["id"])
    curves = doc["markups"]
    assert [c["name"] for c in curves] == [f"entry {i}" for i in best["id"]]
    for c, i in zip(curves, best["id"]):
        pts = np.array([p["position"] for p in c["controlPoints"]])
        assert np.allclose(pts, real2mm.py.paths[i].polyline, atol=1e-4)
    saved = real2mm.py.save_markups(tmp_path / "ten.mrk.json", best["id"])
    assert read_json(saved) == doc


def test_from_arrays_with_nibabel_equals_the_file_scenario(real2mm, mni):
    nib = pytest.importorskip("nibabel")
    img = nib.load(str(mni / "dbs_labels_2mm.nii.gz"))
    sulci = nib.load(str(mni / "aux_cortex_gyral_sulcal_2mm.nii.gz"))
    scn = npl.Scenario.from_arrays(
        np.asanyarray(img.dataobj),
        img.affine,
        obstacles={"vessels": [3], "ventricles": [2]},
        target=4,
        side="left",
        name="mni-stn-left-2mm",
        **{"entry.sulcus_mask": {"path": np.asanyarray(sulci.dataobj), "labels": [2]}},
    )
    assert scn["target.label"] == 4 and scn["volume.path"].endswith(".nii")
    sw = npl.sweep(scn, progress=False)
    assert_table_is_csv(sw.table, real2mm.cli_dir / "results.csv")
    assert_paths_are_json(sw.paths, real2mm.cli_dir / "paths.json")


def test_threads_and_backend_give_the_same_results(phantom):
    # The same entries (every 7th candidate) on one thread and the CPU, and with the
    # defaults. (A subset is not compared with the full run: the map search's neighbour
    # exchange, D17, works over the entries of the run.)
    scn = phantom.scn.replace(**{"entry.stride": 7})
    sw = npl.sweep(scn, threads=1, backend="cpu", progress=False)
    other = npl.sweep(scn, progress=False)
    assert len(sw) == len(other) > 100
    for k in range(len(sw)):
        assert sw.table["id"][k] == other.table["id"][k]
        assert sw.table["cost"][k] == other.table["cost"][k] or (
            math.isnan(sw.table["cost"][k]) and math.isnan(other.table["cost"][k])
        )
    assert "1 threads" in sw.manifest["compute_device"]
