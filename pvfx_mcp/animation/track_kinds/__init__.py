"""Track kinds beyond ``selection``: one module per kind, named after it (``emitter.py``,
``generated.py``), each with ``build(env: pvfx_mcp.animation.timeline.TrackEnv) -> TrackSource``.
``pvfx_mcp.animation.timeline.build_source`` imports the module the first time a track of that kind
is played; see docs/architecture.md ("Tracks and frame composition")."""
