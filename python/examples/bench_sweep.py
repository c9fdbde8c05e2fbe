"""Python sweep vs CLI sweep on one scenario, interleaved in one run (issue 22: the
Python call may cost at most 1.05x the CLI's). Usage, from the repository root, with
the package installed and target/release/needleplan built:

    python python/examples/bench_sweep.py [SCENARIO.toml] [ROUNDS]

Each round times `needleplan sweep -s S --out A` (the whole command, as a user runs it)
against a fresh interpreter that imports needleplan, sweeps and writes the same files
(`Sweep.write`), and, in this process, `sweep()` + `.write()` against the CLI with
`--no-figures` and `sweep(..., figures=False)`. It checks that both wrote the same
results.csv before it reports the median ratios.
"""

import os
import statistics
import subprocess
import sys
import tempfile
import time

import needleplan as npl

scenario = sys.argv[1] if len(sys.argv) > 1 else "scenarios/mni-stn-left-2mm.toml"
rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
cli = os.environ.get("NEEDLEPLAN_BIN", "target/release/needleplan")
PY_WHOLE = (
    "import sys, needleplan as npl; "
    "npl.sweep(npl.Scenario.load(sys.argv[1])).write(sys.argv[2], figures=sys.argv[3] == '1')"
)


def timed(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def same(a, b):
    with open(os.path.join(a, "results.csv"), "rb") as fa, open(os.path.join(b, "results.csv"), "rb") as fb:
        assert fa.read() == fb.read(), "Python and CLI results differ"


times = {k: [] for k in ("cli", "py_process", "cli_nofig", "py_call_nofig")}
with tempfile.TemporaryDirectory() as tmp:
    scn = npl.Scenario.load(scenario)
    for r in range(rounds):
        d = {k: os.path.join(tmp, f"{k}-{r}") for k in times}
        run = lambda *a: subprocess.run(list(a), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times["cli"].append(timed(lambda: run(cli, "sweep", "-s", scenario, "--out", d["cli"])))
        times["py_process"].append(timed(lambda: run(sys.executable, "-c", PY_WHOLE, scenario, d["py_process"], "1")))
        times["cli_nofig"].append(timed(lambda: run(cli, "sweep", "-s", scenario, "--out", d["cli_nofig"], "--no-figures")))
        times["py_call_nofig"].append(
            timed(lambda: npl.sweep(scn, progress=False).write(d["py_call_nofig"], figures=False))
        )
        same(d["cli"], d["py_process"])
        same(d["cli_nofig"], d["py_call_nofig"])
med = {k: statistics.median(v) for k, v in times.items()}
low = {k: min(v) for k, v in times.items()}
for k, v in times.items():
    print(f"{k:14} " + " ".join(f"{x:.2f}" for x in v) + f"  median {med[k]:.2f} s, min {low[k]:.2f} s")
for what, py, c in (("whole command, figures", "py_process", "cli"), ("no figures, in process", "py_call_nofig", "cli_nofig")):
    print(f"{what}:  python / CLI = {med[py] / med[c]:.3f} (medians), {low[py] / low[c]:.3f} (minima)")
