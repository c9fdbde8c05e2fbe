"""Bad input raises the right exception types, with the CLI's one-line messages."""

import math

import numpy as np
import pytest

import needleplan as npl
from conftest import run_cli

AFFINE = np.diag([2.0, 2.0, 2.0, 1.0])


def one_line(e):
    msg = str(e.value)
    assert msg and "\n" not in msg, msg
    return msg


def cli_error(cli, tmp_path, toml_text):
    """The CLI's message for a scenario file with `toml_text` (without `error: `)."""
    f = tmp_path / "bad.toml"
    f.write_text(toml_text)
    r = run_cli(cli, "scenario", "--check", f, check=False)
    assert r.returncode == 2
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("error: ")
    return line[len("error: "):]


def test_nan_parameter_matches_the_cli(cli, tmp_path):
    with pytest.raises(npl.ScenarioError) as e:
        npl.Scenario.default().replace(**{"needle.kappa_max": math.nan})
    assert isinstance(e.value, ValueError) and isinstance(e.value, npl.Error)
    assert one_line(e) == cli_error(cli, tmp_path, "[needle]\nkappa_max = nan\n")


def test_out_of_range_matches_the_cli(cli, tmp_path):
    with pytest.raises(ValueError) as e:
        npl.Scenario.default().replace({"cost.r_c": 30.0})
    assert one_line(e) == cli_error(cli, tmp_path, "[cost]\nr_c = 30.0\n")


def test_unknown_key(cli, tmp_path):
    with pytest.raises(npl.ScenarioError) as e:
        npl.Scenario.default().replace(**{"needle.kappa": 0.03})
    msg = one_line(e)
    assert msg.startswith("scenario: needle.kappa: unknown field `kappa`")
    # The same words as the CLI's message for a file with that key.
    assert "unknown field `kappa`, expected `kappa_max`" in cli_error(cli, tmp_path, "[needle]\nkappa = 0.03\n")
    assert "unknown field `kappa`, expected `kappa_max`" in msg
    with pytest.raises(npl.ScenarioError) as e:
        npl.Scenario.default().replace(**{"nozzle.kappa_max": 0.03})
    assert "unknown field `nozzle`" in one_line(e)


def test_wrong_value_type():
    with pytest.raises(npl.ScenarioError) as e:
        npl.Scenario.default().replace(**{"planner.iterations": "many"})
    assert "planner.iterations" in one_line(e)
    with pytest.raises(TypeError):
        npl.Scenario.default().replace(**{"needle.kappa_max": object()})


def test_missing_scenario_file(cli, tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(FileNotFoundError) as e:
        npl.Scenario.load(missing)
    assert isinstance(e.value, npl.NotFoundError)
    r = run_cli(cli, "scenario", "--check", missing, check=False)
    assert one_line(e) == r.stderr.strip().splitlines()[-1][len("error: "):]


def test_missing_volume_file(tmp_path):
    scn = npl.Scenario.default().replace(**{"volume.path": str(tmp_path / "none.nii.gz")})
    with pytest.raises(FileNotFoundError) as e:
        npl.sweep(scn, progress=False)
    assert "none.nii.gz" in one_line(e)


def test_wrong_dtype_and_shape():
    labels = np.zeros((8, 8, 8), dtype=np.float32)
    with pytest.raises(npl.InputError) as e:
        npl.Scenario.from_arrays(labels, AFFINE)
    assert isinstance(e.value, ValueError)
    assert "dtype float32" in one_line(e)
    with pytest.raises(ValueError) as e:
        npl.Scenario.from_arrays(np.zeros((8, 8), dtype=np.uint8), AFFINE)
    assert "3-D" in one_line(e)
    with pytest.raises(ValueError) as e:
        npl.Scenario.from_arrays(np.zeros((8, 8, 8), dtype=np.uint8), np.eye(3))
    assert "4x4" in one_line(e)
    with pytest.raises(ValueError) as e:
        npl.Scenario.from_arrays(-np.ones((4, 4, 4), dtype=np.int16), AFFINE)
    assert "[0, 4294967295]" in one_line(e)


def test_non_invertible_affine():
    singular = AFFINE.copy()
    singular[2, 2] = 0.0
    with pytest.raises(npl.InputError) as e:
        npl.Scenario.from_arrays(np.zeros((8, 8, 8), dtype=np.uint8), singular)
    assert isinstance(e.value, ValueError)
    assert one_line(e)
    nan_affine = AFFINE.copy()
    nan_affine[0, 3] = math.nan
    with pytest.raises(ValueError) as e:
        npl.Scenario.from_arrays(np.zeros((8, 8, 8), dtype=np.uint8), nan_affine)
    assert "non-finite" in one_line(e)


def test_plan_entry_outside_and_nan():
    scn = npl.Scenario.default()
    with pytest.raises(npl.InputError) as e:
        npl.plan(scn, [1e4, 0, 0])
    assert "outside the volume" in one_line(e)
    with pytest.raises(ValueError) as e:
        npl.plan(scn, [math.nan, 0, 0])
    assert "finite" in one_line(e)


def test_bad_backend_and_threads():
    with pytest.raises(ValueError) as e:
        npl.sweep(npl.Scenario.default(), backend="tpu", progress=False)
    assert "tpu" in one_line(e)
    with pytest.raises(ValueError):
        npl.sweep(npl.Scenario.default(), threads=0, progress=False)
    with pytest.raises(TypeError):
        npl.sweep("phantom")
