"""Landlock (Linux >= 5.13) through raw syscalls: drop all file-system access.

After `restrict_self()` the calling process cannot open, create, truncate or
execute any file (file descriptors it already holds keep working), and, with
ABI >= 4, cannot bind or connect TCP sockets; with ABI >= 6 it cannot signal
processes outside its domain or reach abstract Unix sockets. Where the kernel
lacks Landlock this returns 0 and the caller relies on rlimits only.
"""

from __future__ import annotations

import ctypes
import os
import platform

_SYS = {"x86_64": (444, 445, 446), "aarch64": (444, 445, 446)}
_PR_SET_NO_NEW_PRIVS = 38
_CREATE_RULESET_VERSION = 1


class _RulesetAttr(ctypes.Structure):
    _fields_ = [("handled_access_fs", ctypes.c_uint64), ("handled_access_net", ctypes.c_uint64),
                ("scoped", ctypes.c_uint64)]


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def abi_version() -> int:
    nums = _SYS.get(platform.machine())
    if nums is None:
        return 0
    libc = _libc()
    libc.syscall.restype = ctypes.c_long
    v = libc.syscall(ctypes.c_long(nums[0]), None, ctypes.c_size_t(0), ctypes.c_uint32(_CREATE_RULESET_VERSION))
    return int(v) if v > 0 else 0


def restrict_self() -> int:
    """Apply a deny-all ruleset to this process; returns the ABI used (0: not available)."""
    abi = abi_version()
    if abi <= 0:
        return 0
    nums = _SYS[platform.machine()]
    fs = (1 << 13) - 1  # EXECUTE .. MAKE_SYM
    if abi >= 2:
        fs |= 1 << 13  # REFER
    if abi >= 3:
        fs |= 1 << 14  # TRUNCATE
    if abi >= 5:
        fs |= 1 << 15  # IOCTL_DEV
    attr = _RulesetAttr(handled_access_fs=fs)
    size = 8
    if abi >= 4:
        attr.handled_access_net = 0b11  # BIND_TCP | CONNECT_TCP
        size = 16
    if abi >= 6:
        attr.scoped = 0b11  # ABSTRACT_UNIX_SOCKET | SIGNAL
        size = 24
    libc = _libc()
    libc.syscall.restype = ctypes.c_long
    fd = libc.syscall(ctypes.c_long(nums[0]), ctypes.byref(attr), ctypes.c_size_t(size), ctypes.c_uint32(0))
    if fd < 0:
        return 0
    try:
        if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
            return 0
        if libc.syscall(ctypes.c_long(nums[2]), ctypes.c_int(fd), ctypes.c_uint32(0)) != 0:
            return 0
    finally:
        os.close(fd)
    return abi
