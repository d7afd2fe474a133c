"""Track kinds beyond ``selection``: one module per kind with ``build(env: TrackEnv) -> TrackSource``
(``animation.timeline`` imports ``track_kinds.<kind>`` on first use)."""
