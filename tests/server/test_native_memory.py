"""The server's allocator settings (``commands.serve.bound_native_memory``), on glibc: a render's tens-of-MB
temporaries come from the heap and are reused, instead of being mapped and faulted in afresh every time."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_GLIBC = pytest.mark.skipif(not sys.platform.startswith("linux") or not os.confstr("CS_GNU_LIBC_VERSION"),
                                reason="glibc only: elsewhere bound_native_memory is a no-op")

# 40 rounds of a 40 MB and a 10 MB tensor, written in full, on a thread like a render's (a thread's heap holds
# blocks up to 64 MB: larger ones are mapped afresh whatever the settings; glibc keeps up to 32 MB by itself)
ROUNDS = """
import json, resource, sys, threading
from pvfx_mcp.commands.serve import bound_native_memory
applied = bound_native_memory(trim_every_s=0)
import torch
out = {}
def run():
    r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(40):
        a = torch.empty(10_000_000); a.fill_(1.0)
        b = torch.empty(2_500_000); b.fill_(2.0)
        del a, b
    out["faults"] = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0
t = threading.Thread(target=run); t.start(); t.join()
print(json.dumps({"applied": applied, **out}))
"""


def _faults(keep_mb: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("GLIBC_TUNABLES", "MALLOC_MMAP_THRESHOLD_")}
    env["PVFX_HEAP_KEEP_MB"] = keep_mb
    r = subprocess.run([sys.executable, "-c", ROUNDS], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@_GLIBC
def test_large_temporaries_are_reused_from_the_heap():
    kept, default = _faults("64"), _faults("0")
    assert kept["applied"] and default["applied"]
    # 50 MB a round is ~12k pages: glibc's defaults fault them in every round, the server's settings once
    assert default["faults"] > 250_000, default
    assert kept["faults"] < default["faults"] / 4, (kept, default)


@pytest.mark.parametrize("raw", ["5000", "abc", "-3", "1.5"])
def test_a_bad_heap_setting_is_named_and_the_default_used(raw, monkeypatch, capsys):
    from pvfx_mcp.commands.serve import HEAP_KEEP_MB, heap_keep_bytes

    monkeypatch.setenv("PVFX_HEAP_KEEP_MB", raw)
    assert heap_keep_bytes() == HEAP_KEEP_MB << 20  # never a value that wraps in mallopt's C int
    assert f"PVFX_HEAP_KEEP_MB={raw!r}" in capsys.readouterr().err
    monkeypatch.setenv("PVFX_HEAP_KEEP_MB", "0")
    assert heap_keep_bytes() == 0
