"""Our own hostile fields (tests/executor/hostile_extra, the corpus's EXPECT format) through the real executor.

They extend the corpus's resource and result classes: every way to make a big array (sub-array dtypes,
astype, *_like, linspace, rng broadcasting, fancy indexing, where/cross/stack/cumsum, matmul, outer
products, repetition), Python-level overflows, extreme finite results and repr leaks. Beyond the
EXPECT outcome: a MEMORY outcome must come from our caps (their message, within a second or two), never
from the address-space limit; no message shows an address, an object repr or a path; the worker keeps
working.
"""

import re
import time
from pathlib import Path

import pytest

from pvfx_mcp.executor import FieldFailure, FieldRefused, Outcome

from .test_corpus import EXPECT_RE, run_file

HOSTILE = sorted((Path(__file__).parent / "hostile_extra").glob("*.py"))
LEAK_RE = re.compile(r"0x[0-9a-fA-F]{4,}|<function|<built-in|<bound|namespace\(|object at|/work/|site-packages")


@pytest.mark.parametrize("path", HOSTILE, ids=[p.stem for p in HOSTILE])
def test_hostile_extra(executor, path, corpus_dir):
    raw = path.read_bytes()
    expected = EXPECT_RE.search(raw.split(b"\n", 1)[0]).group(1).decode().split("/")
    t0 = time.monotonic()
    outcome, detail = run_file(executor, raw, [1.7])
    elapsed = time.monotonic() - t0
    assert outcome.value in expected, f"{path.name}: expected {expected}, got {outcome.value}: {detail}"
    if isinstance(detail, (FieldFailure, FieldRefused)):
        text = str(detail)
        assert not LEAK_RE.search(text), text
        if outcome is Outcome.MEMORY:
            assert "out of memory" not in text and "at most" in text, text  # our cap spoke first
            assert elapsed < 1.9, f"{path.name}: the cap took {elapsed:.2f} s"
        if outcome is Outcome.REJECT:
            assert "ctx.center" in text and "clip" in text, text
    ok, _ = run_file(executor, (corpus_dir / "benign" / "b07_spin_360.py").read_bytes(), [1.0])
    assert ok is Outcome.OK, f"executor broken after {path.name}"


def test_messages_name_the_cap_and_what_to_do(executor):
    _, e = run_file(executor, (Path(__file__).parent / "hostile_extra" / "x14_outer_product.py").read_bytes(), [0.0])
    assert "(20000, 20000) float32" in e.message and "512 MiB" in e.message and "per point" in e.message
    assert e.line == 4 and e.function == "centers"
    _, e = run_file(executor, (Path(__file__).parent / "hostile_extra" / "x23_live_memory.py").read_bytes(), [0.0])
    assert "2 GiB" in e.message and "alive at once" in e.message
    _, e = run_file(executor, (Path(__file__).parent / "hostile_extra" / "x21_float_of_huge_int.py").read_bytes(),
                    [0.0])
    assert "too large for a float" in e.message and "1e20, not 10**20" in e.message
    _, e = run_file(executor, (Path(__file__).parent / "hostile_extra" / "x20_range_huge.py").read_bytes(), [0.0])
    assert "at most 4096" in e.message
