"""What machine a benchmark ran on (for the "Machine:" lines the bench scripts print)."""

from __future__ import annotations

import platform
from pathlib import Path


def cpu_name(cpuinfo: str | None = None) -> str:
    """The CPU model from /proc/cpuinfo (or the text ``cpuinfo``), else what
    :mod:`platform` knows.

    Under a hypervisor the model name is often generic ("AMD EPYC", "Intel(R) Xeon(R)
    Processor"), so hosts of different generations print the same name: the CPU family,
    model and stepping are appended then (e.g. ``AMD EPYC (family 26 model 2 stepping
    1)``, a Zen 5 part), which tell benchmark machine kinds apart."""
    try:
        text = Path("/proc/cpuinfo").read_text() if cpuinfo is None else cpuinfo
    except OSError:
        text = ""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        key, sep, value = line.partition(":")
        key = key.strip()
        if not sep:
            if fields:                      # (a blank line ends the first processor)
                break
            continue
        fields.setdefault(key, value.strip())
    name = fields.get("model name")
    if not name:
        return platform.processor() or platform.machine() or "unknown CPU"
    if any(ch.isdigit() for ch in name):    # a full model name already says which part
        return name
    ids = [(label, fields[key]) for key, label in (("cpu family", "family"),
                                                   ("model", "model"),
                                                   ("stepping", "stepping")) if key in fields]
    return f"{name} ({' '.join(f'{k} {v}' for k, v in ids)})" if ids else name


#: glibc mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: environment variable: set to "default" to leave glibc's allocator settings alone
MALLOC_ENV = "TRUSS_ASSEMBLY_MALLOC"


def keep_freed_memory(mmap_threshold_bytes: int = 64 << 20,
                      trim_threshold_bytes: int = 128 << 20) -> bool:
    """Let a planning process reuse the memory of its freed numpy temporaries (glibc).

    A plan request allocates and frees many arrays of 0.1-10 MB (candidate tables,
    pools, gathers). By default glibc serves those from fresh ``mmap`` regions (or trims
    the heap top after a free), so every request page-faults them in again: ~3,000 minor
    faults and 4-5 % of the CPU time of a Table 7 row at dt = 2 s. With a 64 MiB mmap
    threshold and a 128 MiB trim threshold they come from the heap and stay there (the
    process keeps its peak working set, ~100 MB for the paper scenario). Called by the
    cell's nodes (:func:`truss_assembly.nodes.base.run_node`), ``truss-cell`` and the
    bench scripts; ``TRUSS_ASSEMBLY_MALLOC=default`` in the environment skips it. Returns
    True if the settings were applied (False off glibc, or skipped).
    """
    import ctypes
    import ctypes.util
    import os
    import sys

    if os.environ.get(MALLOC_ENV, "") == "default" or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold_bytes))
                and mallopt(_M_TRIM_THRESHOLD, int(trim_threshold_bytes)))
