"""compile_field: validated, compiled field programs, cached by source hash."""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from types import CodeType

from pvfx_mcp.executor.validator import validate

FILENAME = "<field>"


@dataclass(frozen=True)
class FieldProgram:
    source: str
    functions: frozenset  # subset of {"centers", "colors", "opacities"}
    style: str  # "pvfx" | "paper"
    sha256: str
    entry_names: dict = field(repr=False)  # output name -> function name in the source
    code: CodeType = field(repr=False, compare=False)
    particles: int = 0  # PARTICLES: the emitter's pool size (0: none)
    particle_functions: frozenset = frozenset()  # subset of contract.PARTICLE_FUNCTIONS defined

    @property
    def is_emitter(self) -> bool:
        return self.particles > 0


_CACHE: "OrderedDict[str, FieldProgram]" = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 256


def compile_field(source) -> FieldProgram:
    """Validate and compile field source (bytes or str); raises FieldRefused."""
    raw = source.encode("utf-8", "surrogatepass") if isinstance(source, str) else bytes(source)
    key = hashlib.sha256(raw).hexdigest()
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    text, checked = validate(source)
    try:
        code = compile(checked.tree, FILENAME, "exec", dont_inherit=True, optimize=0)
    except (SyntaxError, ValueError, RecursionError, MemoryError, OverflowError) as e:
        from pvfx_mcp.executor.outcomes import FieldRefused

        raise FieldRefused(f"the program could not be compiled ({type(e).__name__}); simplify it",
                           line=getattr(e, "lineno", None), rule="compile") from None
    prog = FieldProgram(source=text, functions=checked.functions, style=checked.style,
                        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
                        entry_names=dict(checked.entry_names), code=code, particles=checked.particles,
                        particle_functions=checked.particle_functions)
    with _CACHE_LOCK:
        _CACHE[key] = prog
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return prog
