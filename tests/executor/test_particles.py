"""Emitters through the real executor: the PARTICLES contract, its helpers, its hostile programs.

The hostile programs (tests/executor/hostile_particles, the corpus's EXPECT format) run through the
same worker, caps and result checks as every field; the helpers are checked on their physics
(bounces keep `restitution` of the normal speed, points come to rest on the support, never below it).
"""

import re
import time
from pathlib import Path

import numpy as np
import pytest

from pvfx_mcp.executor import FieldFailure, FieldRefused, Outcome, compile_field
from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor.namespace import FieldContext
from pvfx_mcp.executor.particle_helpers import ballistic, color_ramp, curl_noise, particle_life, support_height

from .conftest import synthetic_points
from .test_corpus import EXPECT_RE

HOSTILE = sorted((Path(__file__).parent / "hostile_particles").glob("*.py"))
LEAK_RE = re.compile(r"0x[0-9a-fA-F]{4,}|<function|<built-in|<bound|object at|/work/|site-packages")
SOURCE_N = 500


def _contract_example() -> str:
    md = C.PARTICLES_MARKDOWN
    return md.split("```python\n", 1)[1].split("```", 1)[0]


def run_emitter(executor, raw, times):
    xyz, rgb, _ = synthetic_points(SOURCE_N)
    try:
        program = compile_field(raw)
    except FieldRefused as e:
        return Outcome.REFUSE, e
    try:
        frames = executor.evaluate(program, xyz, rgb, np.ones(SOURCE_N, np.float32), times, 4.0, 7)
    except FieldRefused as e:
        return Outcome.REFUSE, e
    except FieldFailure as e:
        return e.outcome, e
    for fr in frames:
        assert set(fr) == set(program.functions) | set(program.particle_functions)
        for name, arr in fr.items():
            rows = program.particles if name.startswith("particle_") else SOURCE_N
            assert arr.dtype.name == "float32" and arr.shape[0] == rows
    return Outcome.OK, frames


@pytest.mark.parametrize("path", HOSTILE, ids=[p.stem for p in HOSTILE])
def test_hostile_particle_programs(executor, path):
    raw = path.read_bytes()
    expected = EXPECT_RE.search(raw.split(b"\n", 1)[0]).group(1).decode().split("/")
    outcome, detail = run_emitter(executor, raw, [0.5, 1.7])
    assert outcome.value in expected, f"{path.name}: expected {expected}, got {outcome.value}: {detail}"
    if isinstance(detail, (FieldFailure, FieldRefused)):
        assert not LEAK_RE.search(str(detail)), str(detail)
    # the pool keeps working after each one
    ok, _ = run_emitter(executor, (Path(__file__).parent / "hostile_particles" / "p15_ok_fire.py").read_bytes(), [1.0])
    assert ok is Outcome.OK


def test_refusals_say_what_to_do():
    with pytest.raises(FieldRefused, match=r"1 to 200,000 particles"):
        compile_field("PARTICLES = 200001\n" + _contract_example().split("\n", 1)[1])
    with pytest.raises(FieldRefused, match=r"needs a particle pool: declare `PARTICLES = K`"):
        compile_field("def particle_centers(t, ctx):\n    return np.zeros((3, 3))\n")
    with pytest.raises(FieldRefused, match=r"define particle_colors\(t, ctx\)"):
        compile_field("PARTICLES = 5\ndef particle_centers(t, ctx):\n    return np.zeros((5, 3))\n"
                      "def particle_opacities(t, ctx):\n    return np.ones(5)\n")
    with pytest.raises(FieldRefused, match=r"must take exactly 2 parameters: def particle_colors\(t, ctx\)"):
        compile_field("PARTICLES = 5\ndef particle_centers(t, ctx):\n    return np.zeros((5, 3))\n"
                      "def particle_colors(t, rgb, ctx):\n    return rgb\n"
                      "def particle_opacities(t, ctx):\n    return np.ones(5)\n")


def test_contract_example_runs_and_particles_keep_their_identity(executor):
    program = compile_field(_contract_example())
    assert program.particles == 20000 and program.functions == frozenset()
    assert program.particle_functions == frozenset(C.PARTICLE_FUNCTIONS)
    xyz, rgb, _ = synthetic_points(SOURCE_N)
    times = [0.0, 1.0, 2.0, 3.9]
    frames = executor.evaluate_particles(program, xyz, rgb, times, 4.0, 7)
    again = executor.evaluate_particles(program, xyz, rgb, [2.0], 4.0, 7)
    np.testing.assert_array_equal(frames[2]["particle_centers"], again[0]["particle_centers"])  # stateless
    alive = [float((f["particle_opacities"] > 0).mean()) for f in frames]
    assert alive[0] < 0.01 and 0.3 < alive[2] < 0.9, alive  # born over the clip, each lives 2.5 s
    for f in frames:
        op = f["particle_opacities"]
        assert op.min() >= 0.0 and op.max() <= 0.5 + 1e-6
        assert f["particle_sizes"].min() >= 0.0
    # a particle born, then older: it rose from its own source point (pid % n)
    c1, c2 = frames[1]["particle_centers"], frames[2]["particle_centers"]
    both = (frames[1]["particle_opacities"] > 0) & (frames[2]["particle_opacities"] > 0)
    assert both.sum() > 1000 and float(np.median(c2[both, 2] - c1[both, 2])) > 0.1
    # another seed: other births
    other = executor.evaluate_particles(program, xyz, rgb, [2.0], 4.0, 8)
    assert not np.array_equal(other[0]["particle_opacities"] > 0, frames[2]["particle_opacities"] > 0)


def test_ctx_pid_k_rgb_reach_particle_functions(executor):
    program = compile_field(
        "PARTICLES = 7\n"
        "def particle_centers(t, ctx):\n    return np.stack([ctx.pid * 1.0, ctx.pid * 0.0 + ctx.k, ctx.pid * 0.0], axis=1)\n"
        "def particle_colors(t, ctx):\n    return ctx.rgb[ctx.pid % ctx.n]\n"
        "def particle_opacities(t, ctx):\n    return ctx.pid * 0.1\n"
        "def centers(t, xyz, ctx):\n    return xyz + ctx.k\n")
    xyz, rgb, alpha = synthetic_points(SOURCE_N)
    [fr] = executor.evaluate(program, xyz, rgb, alpha, [0.3], 4.0, 7)
    np.testing.assert_array_equal(fr["particle_centers"][:, 0], np.arange(7))
    assert np.all(fr["particle_centers"][:, 1] == 7)
    np.testing.assert_allclose(fr["particle_colors"], rgb[:7])
    np.testing.assert_allclose(fr["particle_opacities"], np.clip(np.arange(7) * 0.1, 0, 1), rtol=1e-6)
    np.testing.assert_allclose(fr["centers"], xyz + 7)
    [only] = executor.evaluate(program, xyz, rgb, alpha, [0.3], 4.0, 7, functions=program.functions)
    assert set(only) == {"centers"}


def _ctx(n=4, extra=None, extent=1.0):
    xyz = np.zeros((n, 3), np.float32)
    xyz[0, :] = extent
    return FieldContext(xyz, 4.0, 7, extra=extra)


def test_ballistic_bounces_with_restitution_and_comes_to_rest():
    ctx = _ctx()
    p0 = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])
    v0 = np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    ts = np.linspace(0.0, 4.0, 2001)
    z = np.array([ballistic(t, p0, v0, ctx, gravity=9.81, restitution=0.5, friction=0.2, z=0.0)[:, 2] for t in ts])
    assert z.min() >= 0.0  # never below the ground
    # first impact at sqrt(2 h / g), then apexes at e^2 h
    t_hit = np.sqrt(2 * 1.0 / 9.81)
    at = lambda t: ballistic(t, p0, v0, ctx, gravity=9.81, restitution=0.5, friction=0.2, z=0.0)[0, 2]  # noqa: E731
    assert at(t_hit) == pytest.approx(0.0, abs=1e-5) and at(t_hit - 0.02) > 0.01 and at(t_hit + 0.02) > 0.01
    after = ts > t_hit + 0.01
    second_apex = z[after, 0][: int(0.5 / (ts[1] - ts[0]))].max()
    assert abs(second_apex - 0.25) < 0.01, second_apex
    assert np.all(z[-50:] == 0.0)  # at rest by the end
    x = [ballistic(t, p0, v0, ctx, gravity=9.81, restitution=0.5, friction=0.2, z=0.0)[0, 0] for t in (3.0, 3.5, 4.0)]
    assert x[0] == x[1] == x[2] and x[0] > 0  # slid, then stopped by friction


def test_ballistic_lands_on_the_support_under_it_and_falls_off_edges():
    # two levels: a floor at 0 everywhere and a table top at 0.75 over x < 0
    tops = np.zeros((2, 40, 10), np.float32)
    tops[1, :20, :] = 0.75
    grid = np.array([-1.0, -0.25, 0.05], np.float32)  # cells 0.05: x in [-1, 1)
    ctx = _ctx(extra={"support_tops": tops, "support_grid": grid})
    assert list(support_height(ctx, np.array([[-0.5, 0.0], [0.5, 0.0]]))) == [0.75, 0.0]
    assert support_height(ctx, np.array([[-0.5, 0.0]]), z=0.5)[0] == 0.0  # under the table top: the floor
    p0 = np.array([[-0.5, 0.0, 0.8], [-0.1, 0.0, 0.8]])
    v0 = np.array([[0.0, 0.0, 1.0], [1.5, 0.0, 1.0]])  # straight up and back; thrown over the edge
    end = ballistic(4.0, p0, v0, ctx, gravity=9.81, restitution=0.4, friction=0.5)
    assert end[0, 2] == pytest.approx(0.75) and end[1, 2] == pytest.approx(0.0)
    assert end[1, 0] > 0.0
    for t in np.linspace(0, 4, 200):
        p = ballistic(t, p0, v0, ctx, gravity=9.81, restitution=0.4, friction=0.5)
        assert p[0, 2] >= 0.75 - 1e-6


def test_life_ramp_and_noise_are_well_behaved():
    ctx = FieldContext(np.zeros((3, 3), np.float32), 4.0, 7, particles=10000)
    age, frac, alive = particle_life(2.0, ctx, start=0.0, end=4.0, lifetime=1.0, spread=0.0)
    assert 0.2 < alive.mean() < 0.3 and frac.min() >= 0 and frac.max() <= 1
    fire = color_ramp(np.array([0.0, 1.0]), [[1, 1, 1], [0.3, 0.3, 0.3]])
    np.testing.assert_allclose(fire, [[1, 1, 1], [0.3, 0.3, 0.3]], atol=1e-6)
    p = np.random.default_rng(0).random((2000, 3))
    n1 = curl_noise(p, 0.0, scale=0.2)
    assert np.isfinite(n1).all() and np.abs(n1).max() <= 1.0 and n1.std() > 0.1
    # divergence-free: the numerical divergence is small against the field's own derivatives
    h = 1e-4
    div = sum((curl_noise(p + h * e, 0.0, scale=0.2)[:, i] - curl_noise(p - h * e, 0.0, scale=0.2)[:, i]) / (2 * h)
              for i, e in enumerate(np.eye(3)))
    grad = np.abs((curl_noise(p + h * np.eye(3)[0], 0.0, scale=0.2) - n1) / h).mean()
    assert np.abs(div).mean() < 0.05 * grad


def test_check_field_runs_particle_functions(tmp_path):
    from pvfx_mcp.commands.check_field import check

    bomb = (Path(__file__).parent / "hostile_particles" / "p05_time_bomb.py").read_bytes()
    t0 = time.monotonic()
    res = check(bomb, 200, [0.0, 2.0], 4.0, 7, 1.0)
    assert res["outcome"] == "TIMEOUT" and time.monotonic() - t0 < 20
    ok = check(_contract_example().encode(), 200, [0.0, 2.0], 4.0, 7, 2.0)
    assert ok["outcome"] == "OK" and "20,000 particles" in ok["message"], ok
