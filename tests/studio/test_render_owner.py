"""A sheet's field evaluations run as the calling session (fair scheduling between sessions)."""

from __future__ import annotations

from .conftest import start


def test_render_snapshots_evaluates_fields_as_the_caller(studio):
    scene, sel, anim = start(studio)  # the local owner's animation
    sched = studio.executor._scheduler
    before = sched.usage("local")
    studio.render_snapshots(anim, times=[0.5, 1.5], views=["front"], size=96)
    assert sched.usage("local") > before  # the sheet's field time is counted against its session
    assert not [o for o in sched._usage if str(o).startswith("thread:")]  # no call ran as a bare thread
