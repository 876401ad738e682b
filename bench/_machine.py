"""What every benchmark prints about the machine it ran on."""

from __future__ import annotations

import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (``platform.processor()`` is often empty)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"



#: the fields of /proc/stat's ``cpu`` line, in order
_CPU_FIELDS = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")


def cpu_times() -> dict[str, int] | None:
    """The machine's CPU time so far by kind (clock ticks, all CPUs), from /proc/stat;
    ``None`` where there is none."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except (OSError, IndexError):
        return None
    return dict(zip(_CPU_FIELDS, (int(v) for v in fields), strict=False))


def stolen_share(before: dict[str, int] | None, after: dict[str, int] | None) -> float | None:
    """The share of the machine's CPU time that the hypervisor gave to other guests between
    two :func:`cpu_times` readings (``steal``): on a shared virtual machine a timing taken
    while much was stolen measures the neighbours, not the code."""
    if before is None or after is None:
        return None
    d = {k: after[k] - before[k] for k in _CPU_FIELDS if k in before and k in after}
    total = sum(d.values())
    return d.get("steal", 0) / total if total > 0 else None
