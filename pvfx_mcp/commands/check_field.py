"""`pvfx-mcp check-field FILE`: validate and run a field file on synthetic points (a linter)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from pvfx_mcp.errors import InvalidArgument

NAME = "check-field"
HELP = "validate a field-function file and run it on synthetic points; prints OK/REFUSE/ERROR/MEMORY/TIMEOUT/REJECT"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="Python source defining centers/colors/opacities "
                        "(and, with PARTICLES = K, particle_centers/colors/opacities/sizes)")
    parser.add_argument("--n", type=int, default=20_000, help="number of synthetic points (default 20000)")
    parser.add_argument("--t", type=float, action="append", dest="times", metavar="T",
                        help="time sample(s) in seconds (repeatable; default 0, 1.3, 2.9, 4.0 scaled to --duration)")
    parser.add_argument("--duration", type=float, default=4.0, help="clip duration in seconds (default 4)")
    parser.add_argument("--seed", type=int, default=7, help="ctx.seed (default 7)")
    parser.add_argument("--timeout", type=float, default=2.0, help="wall-clock limit per time sample (default 2 s)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def synthetic_points(n: int, seed: int = 0):
    """A unit-ish blob standing on z = 0 (+z up, a floor there: synthetic_supports), random colours and
    opacities."""
    rng = np.random.default_rng(seed)
    xyz = (rng.normal(size=(n, 3)) * [0.3, 0.3, 0.4] + [0.0, 0.0, 0.5]).astype(np.float32)
    return xyz, rng.random((n, 3), dtype=np.float32), rng.random(n, dtype=np.float32)


def synthetic_supports(xyz) -> dict:
    """A floor at z = 0 under the synthetic blob (and well around it), for code that lands on supports."""
    lo, hi = xyz[:, :2].min(axis=0) - 2.0, xyz[:, :2].max(axis=0) + 2.0
    cell = float(max(hi - lo)) / 64.0
    tops = np.zeros((1, 64, 64), np.float32)
    return {"support_tops": tops, "support_grid": np.array([lo[0], lo[1], cell], np.float32)}


def check(raw: bytes, n: int, times, duration: float, seed: int, timeout: float) -> dict:
    """One outcome; ``protections`` lists the sandbox protections missing on this machine (and a note)."""
    from pvfx_mcp.executor import FieldExecutor

    with FieldExecutor(timeout_s=timeout, workers=1) as ex:
        result = _run(ex, raw, n, times, duration, seed)
        missing = ex.missing_protections()
    result["protections"] = {"missing": missing, "note": ex.protections_note() if missing else ""}
    return result


def _run(ex, raw: bytes, n: int, times, duration: float, seed: int) -> dict:
    from pvfx_mcp.executor import FieldFailure, FieldRefused, compile_field

    try:
        program = compile_field(raw)
    except FieldRefused as e:
        return {**e.to_dict(), "summary": str(e)}
    xyz, rgb, alpha = synthetic_points(n)
    try:
        ex.evaluate(program, xyz, rgb, alpha, times, duration, seed, ctx_extra=synthetic_supports(xyz))
    except (FieldRefused, FieldFailure) as e:
        return {**e.to_dict(), "summary": str(e)}
    ran = sorted(program.functions) + sorted(program.particle_functions)
    fns = ", ".join(ran)
    msg = f"{fns} ran at t = {', '.join(f'{t:g}' for t in times)} on {n:,} points ({program.style} style)"
    if program.is_emitter:
        msg += f", emitting {program.particles:,} particles"
    return {"outcome": "OK", "message": msg, "line": None, "functions": ran,
            "style": program.style, "summary": f"OK: {msg}"}


def run(args) -> int:
    path = Path(args.file)
    if not path.is_file():
        raise InvalidArgument(f"{path}: no such file (give the path of a .py field file)")
    if args.n < 1 or args.n > 5_000_000:
        raise InvalidArgument("--n must be between 1 and 5,000,000")
    if not args.duration > 0 or not args.timeout > 0:
        raise InvalidArgument("--duration and --timeout must be > 0")
    times = args.times if args.times else [x * args.duration / 4.0 for x in (0.0, 1.3, 2.9, 4.0)]
    result = check(path.read_bytes(), args.n, times, args.duration, args.seed, args.timeout)
    if args.json:
        print(json.dumps({k: v for k, v in result.items() if k != "summary"}))
    else:
        print(result["summary"], file=sys.stdout)
        if result["protections"]["note"]:
            print(f"NOTE: {result['protections']['note']}", file=sys.stdout)
    return 0 if result["outcome"] == "OK" else 1
