"""Caps on every numpy allocation in the worker process, checked before the memory is taken.

numpy lets a process replace the allocator behind every array's data (NEP 49,
``PyDataMem_SetHandler``). The worker installs one whose ``malloc``/``calloc``/``realloc``
refuse a request over the per-array cap, or one that would take the process's heap past the
live cap, and otherwise call numpy's own default allocator (its ``free`` is used as is, in C).
So the caps see every way field code can make an array (constructors, positional sub-array
dtypes, ``astype``, broadcasting operators, fancy indexing, ``*_like`` on broadcast views, rng
draws with broadcast parameters, stacking, cumulative sums...), not only the calls we thought
of. A refused request makes numpy raise its MemoryError, and ``take_refusal()`` tells the
runtime it was the cap (a clear message) rather than the address-space limit.

There is no maintained library for this; ctypes and numpy's stable C-API table are enough.
Where anything here is unavailable ``install`` returns False and the worker reports the
protection missing (the address-space limit is then the only bound).
"""

from __future__ import annotations

import ctypes

import numpy as np

HANDLER_NAME = b"pvfx_capped"
_SET_HANDLER_SLOT = 304  # PyDataMem_SetHandler in numpy's C-API table (numpy >= 1.22, stable)
_DEFAULT_HANDLER_SLOT = 306  # PyDataMem_DefaultHandler (a PyObject* to the default handler capsule)
_LIVE_CHECK_FROM = 1 << 20  # small requests cannot move the live total much: skip the heap query

_MALLOC = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t)
_CALLOC = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t)
_REALLOC = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t)
_FREE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t)
# numpy's default allocator releases the GIL itself for big calloc()s: call it holding the GIL.
_PY_MALLOC = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t)
_PY_CALLOC = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t)
_PY_REALLOC = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t)


class _Allocator(ctypes.Structure):
    _fields_ = [("ctx", ctypes.c_void_p), ("malloc", _MALLOC), ("calloc", _CALLOC),
                ("realloc", _REALLOC), ("free", _FREE)]


class _Handler(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char * 127), ("version", ctypes.c_uint8), ("allocator", _Allocator)]


class _MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in
                "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks keepcost".split()]


class _State:
    max_array = 0
    max_live = 0
    refusal: tuple | None = None  # (requested bytes, "array" | "live", live bytes or None)
    keep: list = []  # the handler struct, callbacks and capsule must outlive every array


def _heap_in_use():
    """Bytes the C heap holds (glibc: arena blocks in use + mmapped blocks), or None where unknown."""
    return None


def _request_ok(size: int) -> bool:
    if size > _State.max_array:
        _State.refusal = (size, "array", None)
        return False
    if size >= _LIVE_CHECK_FROM:
        live = _heap_in_use()
        if live is not None and live + size > _State.max_live:
            _State.refusal = (size, "live", live)
            return False
    return True


def take_refusal() -> tuple | None:
    """The last request the caps refused since the last call, then forgets it."""
    r, _State.refusal = _State.refusal, None
    return r


def heap_in_use() -> int | None:
    return _heap_in_use()


def installed() -> bool:
    try:
        return np._core.multiarray.get_handler_name() == HANDLER_NAME.decode()
    except Exception:
        return False


def install(max_array_bytes: int, max_live_bytes: int) -> bool:
    """Route this thread's (the worker's main context's) numpy allocations through the caps."""
    global _heap_in_use
    _State.max_array = int(max_array_bytes)
    _State.max_live = int(max_live_bytes)
    try:
        api = ctypes.pythonapi
        api.PyCapsule_GetPointer.restype = ctypes.c_void_p
        api.PyCapsule_GetPointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
        api.PyCapsule_New.restype = ctypes.py_object
        api.PyCapsule_New.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_void_p]
        table = ctypes.cast(api.PyCapsule_GetPointer(np._core._multiarray_umath._ARRAY_API, None),
                            ctypes.POINTER(ctypes.c_void_p))
        default_capsule = ctypes.cast(table[_DEFAULT_HANDLER_SLOT], ctypes.POINTER(ctypes.py_object)).contents.value
        default = ctypes.cast(api.PyCapsule_GetPointer(default_capsule, b"mem_handler"),
                              ctypes.POINTER(_Handler)).contents
        if default.version != 1:
            return False

        def addr(fn):
            return ctypes.cast(fn, ctypes.c_void_p).value

        d_malloc = _PY_MALLOC(addr(default.allocator.malloc))
        d_calloc = _PY_CALLOC(addr(default.allocator.calloc))
        d_realloc = _PY_REALLOC(addr(default.allocator.realloc))

        small = min(_LIVE_CHECK_FROM, _State.max_array)  # below this no check can refuse: the fast path

        def c_malloc(ctx, size, small=small):
            return d_malloc(ctx, size) if size < small or _request_ok(size) else None

        def c_calloc(ctx, nelem, elsize, small=small):
            return d_calloc(ctx, nelem, elsize) if nelem * elsize < small or _request_ok(nelem * elsize) else None

        def c_realloc(ctx, ptr, size, small=small):
            return d_realloc(ctx, ptr, size) if size < small or _request_ok(size) else None

        callbacks = (_MALLOC(c_malloc), _CALLOC(c_calloc), _REALLOC(c_realloc))
        handler = _Handler(HANDLER_NAME, 1, _Allocator(default.allocator.ctx, *callbacks, default.allocator.free))
        capsule = api.PyCapsule_New(ctypes.addressof(handler), b"mem_handler", None)
        set_handler = ctypes.PYFUNCTYPE(ctypes.py_object, ctypes.py_object)(table[_SET_HANDLER_SLOT])
        _State.keep = [handler, callbacks, capsule, d_malloc, d_calloc, d_realloc, default_capsule]
        libc = ctypes.CDLL(None)
        if hasattr(libc, "mallinfo2"):
            libc.mallinfo2.restype = _MallInfo2
            libc.mallinfo2.argtypes = []

            def glibc_heap():
                mi = libc.mallinfo2()
                return int(mi.hblkhd + mi.uordblks)

            _heap_in_use = glibc_heap
        set_handler(capsule)
    except (AttributeError, OSError, ValueError, TypeError, ctypes.ArgumentError):
        return False
    return installed()
