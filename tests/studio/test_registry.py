"""One registry, one read-modify-write under its lock: no acknowledged change is ever lost.

The first two tests pin the lost update the old code had (score and revert read the animation
before taking the lock and wrote their stale copy back after it): a mutation is held at the
lock's door while another one is acknowledged, then let in. The last test runs every kind of
mutation at once and checks that memory and the workspace both hold every acknowledged one.
"""

from __future__ import annotations

import threading

import pytest

from pvfx_mcp.errors import InvalidArgument
from tests.server.common import RISE_AND_FADE, SPIN
from tests.studio.conftest import start


class HeldAtTheDoor:
    """Wraps the registry lock: the first entry from thread ``name`` waits until ``release`` is set."""

    def __init__(self, lock, name: str):
        self.lock, self.name = lock, name
        self.waiting, self.release = threading.Event(), threading.Event()

    def __enter__(self):
        if threading.current_thread().name == self.name and not self.waiting.is_set():
            self.waiting.set()
            assert self.release.wait(60)
        return self.lock.__enter__()

    def __exit__(self, *exc):
        return self.lock.__exit__(*exc)


def run_held(studio, name: str, mutation, meanwhile):
    """Start ``mutation`` in a thread held at the lock, run ``meanwhile`` (acknowledged), then let it in."""
    door = HeldAtTheDoor(studio.registry.lock, name)
    studio.registry.lock = door
    errors = []

    def target():
        try:
            mutation()
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    t = threading.Thread(target=target, name=name)
    t.start()
    assert door.waiting.wait(60)
    acknowledged = meanwhile()
    door.release.set()
    t.join(60)
    studio.registry.lock = door.lock
    assert not errors, errors
    return acknowledged


@pytest.mark.parametrize("kind", ["score", "revert"])
def test_a_version_acknowledged_meanwhile_survives(studio, make_studio, kind):
    scene, sel, anim = start(studio)
    mutation = {"score": lambda: studio.score(anim, "A", 80),
                "revert": lambda: studio.revert(anim, "A", 1)}[kind]
    v = run_held(studio, kind, mutation, lambda: studio.set_field(anim, SPIN)["version"])
    assert v == 2
    hyp = studio.animation(anim).hypothesis("A")
    numbers = [x.number for x in hyp.versions]
    assert numbers == ([1, 2] if kind == "score" else [1, 2, 3]), numbers  # version 2 was not lost
    if kind == "score":
        assert [s.score for s in hyp.scores] == [80]
    else:
        assert hyp.current_version().origin == "revert" and hyp.current_version().code == RISE_AND_FADE
    # ... and it is on disk: a restarted studio sees the same animation.
    assert make_studio().animation(anim) == studio.animation(anim)


def test_a_failed_mutation_changes_nothing(studio):
    scene, sel, anim = start(studio)
    before = studio.animation(anim)
    with pytest.raises(Exception):
        studio.revert(anim, "A", 7)  # no version 7
    with pytest.raises(InvalidArgument):
        studio.score(anim, "no such!", 50)
    assert studio.animation(anim) == before


def test_published_animations_are_never_changed_in_place(studio):
    scene, sel, anim = start(studio)
    seen = studio.animation(anim)
    studio.score(anim, "A", 60)
    assert seen.hypothesis("A").scores == []  # a reader's snapshot stays consistent
    assert [s.score for s in studio.animation(anim).hypothesis("A").scores] == [60]
    with pytest.raises(TypeError):
        studio.animations[anim] = seen  # the views are read-only: changes go through the registry


def test_every_kind_of_mutation_at_once(studio, make_studio):
    scene, sel, anim = start(studio)
    studio.set_field(anim, SPIN, hypothesis="B")
    bundle_job = studio.export(anim, format="bundle")["job_id"]
    bundle = studio.jobs.wait(bundle_job, 60)["result"]["files"][0]
    acked: dict[str, list] = {k: [] for k in ("set_field", "score", "revert", "plan", "scene", "selection",
                                              "share", "import", "objects")}
    errors: list[BaseException] = []

    def worker(kind, fn, times):
        def run():
            try:
                for i in range(times):
                    acked[kind].append(fn(i))
            except BaseException as exc:  # noqa: BLE001
                errors.append(exc)
        return threading.Thread(target=run, name=kind)

    from tests.server.common import PHASES

    threads = [
        worker("set_field", lambda i: studio.set_field(anim, RISE_AND_FADE.replace("0.5 *", f"0.{i + 2} *"))["version"], 3),
        worker("score", lambda i: studio.score(anim, "A", 50 + i)["animation_id"] and 50 + i, 6),
        worker("revert", lambda i: studio.revert(anim, "B", 1)["version"], 3),
        worker("plan", lambda i: studio.propose_phases(None, f"rise {i}", phases=PHASES, animation_id=anim)
               ["plan_revision"], 3),
        worker("scene", lambda i: studio.load_scene("tabletop", overview=False)[0]["scene_id"], 2),
        worker("selection", lambda i: studio.select(scene, label="vase", preview=False)[0]["selection_id"], 3),
        worker("share", lambda i: studio.share_scene(scene, i % 2 == 0)["shared"], 4),
        worker("import", lambda i: studio.import_bundle(bundle)["animation_id"], 1),
        worker("objects", lambda i: len(studio.find_objects(scene, size=128)[0]["candidates"]), 1),
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    assert not errors, errors

    final = studio.animation(anim)
    a, b = final.hypothesis("A"), final.hypothesis("B")
    assert sorted(acked["set_field"]) == [2, 3, 4]
    assert {v.number for v in a.versions} == {1, 2, 3, 4}
    assert sorted(s.score for s in a.scores) == list(range(50, 56))
    assert sorted(acked["revert"]) == [2, 3, 4] and [v.origin for v in b.versions] == ["initial"] + ["revert"] * 3
    assert sorted(acked["plan"]) == [2, 3, 4] and final.plan_revision == 4
    assert studio.scene_entry(scene).shared is False  # the last of True, False, True, False
    assert studio.scene_entry(scene).candidates  # find_objects' candidates were not dropped by share_scene
    ids = {s["scene_id"] for s in studio.list_scenes()}
    assert set(acked["scene"]) | {scene} <= ids
    assert set(acked["selection"]) <= set(studio.selections)
    assert acked["import"][0] in studio.animations

    # What memory holds is what the workspace holds.
    again = make_studio()
    for anim_id, model in studio.animations.items():
        assert again.animation(anim_id) == model
    assert set(again.selections) == set(studio.selections)
    assert {e["scene_id"]: e["shared"] for e in again.list_scenes()} == \
        {e["scene_id"]: e["shared"] for e in studio.list_scenes()}


def test_scene_data_beyond_the_memory_budget_is_dropped_and_reloaded(studio):
    studio.registry.scene_memory_bytes = 10 * 2**20  # one tabletop (7 MB), not two
    first = studio.load_scene("tabletop", up="+y", center=True, overview=False)[0]
    sel = studio.select(first["scene_id"], label="vase", preview=False)[0]
    second = studio.load_scene("tabletop", overview=False)[0]
    assert studio.scene_entry(first["scene_id"]).data.nbytes == 0  # dropped: only the second is in memory
    assert studio.scene_entry(second["scene_id"]).data.nbytes > 5 * 2**20
    again = studio.describe_scene(first["scene_id"])  # loads it again, with its own up axis and centring
    assert again["count"] == first["count"] and again["bbox_min"] == first["bbox_min"]
    assert studio.resolve_selection(first["scene_id"], sel["selection_id"]).sum() == sel["count"]
    assert studio.scene_entry(second["scene_id"]).data.nbytes == 0


def test_builtin_scene_honours_up_and_center(studio):
    plain = studio.load_scene("tabletop", overview=False)[0]
    turned = studio.load_scene("tabletop", up="+y", overview=False)[0]
    centred = studio.load_scene("builtin:tabletop", center=True, overview=False)[0]
    assert turned["up_axis_in_file"] == "+y" and plain["up_axis_in_file"] == "+z"
    assert turned["extent"] != plain["extent"]  # y became the vertical axis
    assert abs(sum(centred["bbox_min"][:2]) + sum(centred["bbox_max"][:2])) < 1e-3  # centred on the origin
    with pytest.raises(InvalidArgument, match="no built-in scene"):
        studio.load_scene("builtin:nope", overview=False)
