"""Hostile scene files: each is answered with a clear error naming the file (or loads, dirty data dropped),
in under 10 s, with the loading process under 1.5 GB.

The files are generated (tests/scene/hostile_files.py: headers that lie, decompression bombs in gzip,
zstd, zip and WebP, paths out of a SOG folder, a 1 GiB .splat, NaN and 3e38 values) and loaded by a
child process, which reports each outcome, its time and the child's peak RSS.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from tests.scene import hostile_files

CHILD = textwrap.dedent("""
    import json, resource, sys, time
    from pvfx_mcp.errors import PvfxError
    from pvfx_mcp.scene import load_scene_file
    for path in json.loads(sys.stdin.read()):
        t0 = time.perf_counter()
        try:
            scene = load_scene_file(path, up="+z")
            out = {"ok": True, "notes": scene.load_notes, "n": scene.cloud.n}
        except PvfxError as exc:
            out = {"ok": False, "error": type(exc).__name__, "message": str(exc)}
        except BaseException as exc:
            out = {"ok": False, "error": "UNEXPECTED " + type(exc).__name__, "message": repr(exc)}
        out.update(path=path, seconds=time.perf_counter() - t0)
        print(json.dumps(out), flush=True)
    try:  # this process's own peak: ru_maxrss would carry over the (larger) parent's from before exec
        peak = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
    except (OSError, StopIteration):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"maxrss_kb": peak}))
""")
MAX_SECONDS = 10.0
MAX_RSS_GB = 1.5


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    expected = {}
    for make in hostile_files.CASES:
        sub = d / make.__name__
        sub.mkdir()
        paths, fragment = make(sub)
        for p in paths if isinstance(paths, list) else [paths]:
            expected[str(p)] = (make.__name__, fragment)
    # A 3 GiB address-space cap guards the machine should a defence fail; the assertion below is tighter.
    proc = subprocess.run([sys.executable, "-c", CHILD], input=json.dumps(list(expected)), capture_output=True,
                          text=True, timeout=600, preexec_fn=_limit_memory)
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert lines and "maxrss_kb" in lines[-1], proc.stderr[-2000:]
    return expected, {o["path"]: o for o in lines[:-1]}, lines[-1]["maxrss_kb"] / 2**20


def _limit_memory():
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


def test_every_hostile_file_gets_a_clear_error_or_loads_clean(outcomes):
    expected, got, _ = outcomes
    problems = []
    for path, (case, fragment) in expected.items():
        o = got.get(path)
        if o is None:
            problems.append(f"{case}: no outcome (the child died?)")
        elif fragment is None:
            if not o["ok"]:
                problems.append(f"{case}: should load (dirty data dropped), got {o['error']}: {o['message']}")
        elif o["ok"]:
            problems.append(f"{case}: loaded {o['n']} Gaussians, expected an error with {fragment!r}")
        elif o["error"] != "SceneFormatError" or path not in o["message"] or fragment not in o["message"]:
            problems.append(f"{case}: {o['error']}: {o['message'][:300]!r} (wanted the path and {fragment!r})")
    assert not problems, "\n".join(problems)


def test_each_answer_is_quick_and_the_process_stays_small(outcomes):
    expected, got, peak_gb = outcomes
    slow = {expected[p][0]: round(o["seconds"], 2) for p, o in got.items() if o["seconds"] >= MAX_SECONDS}
    assert not slow, f"answered in {MAX_SECONDS} s or more: {slow}"
    assert peak_gb < MAX_RSS_GB, f"peak RSS {peak_gb:.2f} GB while loading the hostile files"


def test_dirty_data_is_counted_in_the_notes(outcomes):
    expected, got, _ = outcomes
    by_case = {expected[p][0]: o for p, o in got.items()}
    dirty = by_case["ply_dirty_opacities_and_scales"]
    notes = " ".join(dirty["notes"])
    # 2 NaN opacities, 1 opacity logit of -inf, 1 NaN scale, 1 +inf scale dropped; +inf opacity and -inf scale clamped.
    assert dirty["n"] == 995, notes
    assert "dropped 5 of 1,000 Gaussians" in notes and "2 with a NaN opacity" in notes, notes
    assert "1 opacity logits of +inf" in notes and "1 zero scales" in notes, notes
    coords = by_case["ply_some_coordinates_3e38"]
    assert coords["n"] == 997 and "3 with a coordinate beyond" in " ".join(coords["notes"])
