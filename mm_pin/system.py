"""What the operating system says about this process (internal): memory left, file mask.

Each figure is read without side effects where the OS allows (Linux ``/proc``, cgroup v2,
``RLIMIT_AS``) and is ``None`` (or a conventional default) elsewhere.
"""

from __future__ import annotations


def status_field(path: str, key: str, base: int = 10) -> int | None:
    """The first number after ``key`` on its line of a ``/proc``-style file, or None."""
    try:
        with open(path, encoding="ascii") as handle:
            for line in handle:
                if line.startswith(key):
                    return int(line.split()[1], base)
    except (OSError, ValueError, IndexError):
        pass
    return None


def umask() -> int:
    """The process's file-creation mask (``Umask`` of ``/proc/self/status``; 0o022 where unknown)."""
    mask = status_field("/proc/self/status", "Umask:", base=8)
    return 0o022 if mask is None else mask


def available_memory() -> int | None:
    """Memory in [bytes] this process may still allocate: the least of MemAvailable, cgroup and rlimit."""
    limits = []
    available_kb = status_field("/proc/meminfo", "MemAvailable:")
    if available_kb is not None:
        limits.append(available_kb * 1024)
    try:
        with (
            open("/sys/fs/cgroup/memory.max", encoding="ascii") as cap,
            open("/sys/fs/cgroup/memory.current", encoding="ascii") as used,
        ):
            text = cap.read().strip()
            if text != "max":
                limits.append(int(text) - int(used.read().strip()))
    except (OSError, ValueError):
        pass
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            limits.append(soft - 1024 * (status_field("/proc/self/status", "VmSize:") or 0))
    except (ImportError, OSError, ValueError):
        pass
    return min(limits) if limits else None
