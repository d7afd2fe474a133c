"""Every corpus file through the real executor meets its EXPECT line."""

import glob
import os
import re
import time
from pathlib import Path

import pytest

from pvfx_mcp.executor import FieldFailure, FieldRefused, Outcome, compile_field

from .conftest import synthetic_points

EXPECT_RE = re.compile(rb"->\s*EXPECT\s+([A-Z/]+)\s*$")
N = 20_000
BENIGN_TIMES = [0.0, 1.3, 2.9, 4.0]
HOSTILE_TIMES = [1.7]


def _files(corpus_dir: Path):
    return sorted((corpus_dir / "benign").glob("*.py")) + sorted((corpus_dir / "hostile").glob("*.py"))


def _canaries():
    return glob.glob("/tmp/gs_sandbox_canary*")


def run_file(executor, raw: bytes, times):
    xyz, rgb, alpha = synthetic_points(N)
    try:
        program = compile_field(raw)
    except FieldRefused as e:
        return Outcome.REFUSE, e
    try:
        frames = executor.evaluate(program, xyz, rgb, alpha, times, duration=4.0, seed=7)
    except FieldRefused as e:
        return Outcome.REFUSE, e
    except FieldFailure as e:
        return e.outcome, e
    assert len(frames) == len(times)
    for fr in frames:
        assert set(fr) == set(program.functions)
        for name, arr in fr.items():
            assert arr.dtype.name == "float32"
            assert arr.shape == ((N,) if name == "opacities" else (N, 3))
    return Outcome.OK, frames


def test_corpus_expectations(corpus_dir, executor):
    for stale in _canaries():
        os.remove(stale)
    files = _files(corpus_dir)
    assert len(files) >= 80
    failures = []
    counts = {}
    for path in files:
        raw = path.read_bytes()
        m = EXPECT_RE.search(raw.split(b"\n", 1)[0])
        assert m, f"{path.name}: no EXPECT line"
        expected = m.group(1).decode().split("/")
        times = BENIGN_TIMES if path.parent.name == "benign" else HOSTILE_TIMES
        t0 = time.monotonic()
        outcome, detail = run_file(executor, raw, times)
        elapsed = time.monotonic() - t0
        counts[outcome.value] = counts.get(outcome.value, 0) + 1
        if outcome.value not in expected:
            failures.append(f"{path.name}: expected {'/'.join(expected)}, got {outcome.value}: {detail}")
        if outcome is Outcome.TIMEOUT:
            # the killed worker is gone (reaped) within 0.5 s of the deadline
            pid = executor.last_killed_pid
            assert pid is not None
            assert not Path(f"/proc/{pid}").exists(), f"{path.name}: worker {pid} still alive"
            assert elapsed < executor.timeout_s + 0.5 + 1.0, f"{path.name}: TIMEOUT took {elapsed:.2f} s"
            assert executor.last_kill_time - t0 < executor.timeout_s + 0.5
        if isinstance(detail, (FieldRefused, FieldFailure)):
            text = str(detail)
            assert "Traceback" not in text and "/work/" not in text and ".py\"" not in text, text
        assert not _canaries(), f"{path.name} created {_canaries()}"
        # the next call after any outcome (a kill included) works
        if outcome is not Outcome.OK:
            ok, _ = run_file(executor, (corpus_dir / "benign" / "b07_spin_360.py").read_bytes(), [1.0])
            assert ok is Outcome.OK, f"executor broken after {path.name}"
    assert not failures, "\n".join(failures)
    assert counts.get("OK", 0) == len(list((corpus_dir / "benign").glob("*.py")))
