"""Ctrl-C during a sweep: SIGINT sent from another thread raises KeyboardInterrupt in
the caller within 1 s, leaves no half-written file, and `resume=True` continues to the
same results as an uninterrupted sweep."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

import needleplan as npl


@pytest.fixture
def default_sigint():
    """Python's default SIGINT handler (``signal.default_int_handler``, which raises
    KeyboardInterrupt) for the test's duration, the previous one restored after: a
    process started as a background job of a non-interactive shell inherits SIGINT
    ignored, and then the SIGINT the test sends would do nothing."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        # None: the previous handler was not installed from Python; the default stands.
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)


def interrupt_once_planning(out, sent):
    """Sends SIGINT to this process as soon as the sweep in `out` journaled an entry."""
    journal = out / "journal.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if journal.exists() and journal.stat().st_size > 0:
            sent.append(time.monotonic())
            os.kill(os.getpid(), signal.SIGINT)
            return
        time.sleep(0.005)


def test_sigint_during_sweep(phantom, tmp_path, default_sigint):
    out = tmp_path / "sweep"
    sent = []
    t = threading.Thread(target=interrupt_once_planning, args=(out, sent), daemon=True)
    t.start()
    with pytest.raises(KeyboardInterrupt):
        npl.sweep(phantom.scn, out=out, progress=True)
    raised = time.monotonic()
    t.join()
    assert sent, "the sweep ended before the first journal append"
    assert raised - sent[0] < 1.0, f"KeyboardInterrupt {raised - sent[0]:.2f} s after SIGINT"
    # Nothing half written: no temporary file, no lock, complete JSON and journal lines.
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if "partial" in n or n.endswith(".lock")], names
    assert "results.csv" not in names
    json.loads((out / "manifest.json").read_text())
    text = (out / "journal.jsonl").read_text()
    assert text.endswith("\n")
    lines = [json.loads(l) for l in text.splitlines()]
    assert 0 < len(lines) < len(phantom.py)
    # --resume continues; the result is the uninterrupted sweep's.
    sw = npl.sweep(phantom.scn, out=out, resume=True, progress=False)
    assert sw.report["resumed"] == len(lines)
    for k, col in phantom.py.table.items():
        if k in ("id",) or col.dtype != np.float64:
            assert np.array_equal(sw.table[k], col), k
        else:
            assert np.array_equal(sw.table[k], col, equal_nan=True), k
    assert (out / "results.csv").read_bytes() == (phantom.cli_dir / "results.csv").read_bytes()
