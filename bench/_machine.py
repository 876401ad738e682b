"""What every benchmark prints about the machine it ran on."""

from __future__ import annotations

import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (``platform.processor()`` is often empty),
    with its family and model numbers, which tell generations apart where a VM names the CPU
    only "AMD EPYC" (family 25 is Zen 3/4, 26 is Zen 5)."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
            if not key.strip():
                break  # the first processor's block is enough
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or "unknown CPU"
    if "cpu family" in fields and "model" in fields:
        name += f" (family {fields['cpu family']}, model {fields['model']})"
    return name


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
