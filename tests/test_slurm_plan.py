"""What the slurm executor submits, without a cluster: job arrays, direct dependencies, what a
failure cancels, and how it reads Slurm's and submitit's answers."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

pytest.importorskip("submitit")

from gesturebench_executors.slurm import (  # noqa: E402
    _one_line,
    _task_in,
    direct_deps,
    downstream,
    job_arrays,
)


@dataclass
class S:
    id: str
    deps: tuple[str, ...] = ()
    gpu: bool = True
    kind: str = "x"


def plan() -> list[S]:
    """Two tunings, their extractions and an untuned one; fits per extraction; scores."""
    return [S("t1", kind="tune"), S("t2", kind="tune"), S("e0", kind="extract"),
            S("e1", ("t1",), kind="extract"), S("e2", ("t2",), kind="extract"),
            S("f0a", ("e0",)), S("f0b", ("e0",)), S("f1", ("e1",)),
            S("s0a", ("f0a", "e0"), gpu=False), S("s0b", ("f0b", "e0"), gpu=False),
            S("s1", ("f1", "e1"), gpu=False)]


def test_arrays_group_a_levels_stages_by_inputs_and_node() -> None:
    arrays = [[s.id for s in a] for a in job_arrays(plan())]
    assert arrays == [["t1", "t2", "e0"], ["e1"], ["e2"], ["f0a", "f0b"], ["f1"],
                      ["s0a"], ["s0b"], ["s1"]]
    mixed = [S("a"), S("b", gpu=False)]
    assert [[s.id for s in a] for a in job_arrays(mixed)] == [["a"], ["b"]]


def test_a_job_waits_only_for_its_direct_inputs() -> None:
    deps = direct_deps(plan())
    assert deps["s0a"] == ("f0a",)  # e0 is upstream of f0a already
    assert deps["e1"] == ("t1",) and deps["t1"] == () and deps["f0b"] == ("e0",)
    assert direct_deps([S("a"), S("b", ("a", "gone"))])["b"] == ("a",)  # unknown: not a job


def test_a_failure_reaches_everything_downstream_and_nothing_else() -> None:
    assert downstream(plan(), "t1") == ["e1", "f1", "s1"]
    assert downstream(plan(), "e0") == ["f0a", "f0b", "s0a", "s0b"]
    assert downstream(plan(), "s1") == []


def test_array_task_ranges() -> None:
    assert _task_in("3", "3") and not _task_in("3", "4")
    assert _task_in("0-4", "4") and _task_in("1,3-5%2", "5") and not _task_in("1,3-5%2", "2")
    assert not _task_in("4294967294", "0")  # a cancelled array's placeholder id


def test_the_error_line_of_a_job_that_raised() -> None:
    message = ("Job (task=0) failed during processing with trace:\n" + "-" * 22 + "\n"
               "Traceback (most recent call last):\n  File \"x.py\", line 1\n"
               "ValueError: bad video\n" + "-" * 22 + "\nYou can check full logs with "
               "'job.stderr(0)'or at paths:\n  - /logs/1_0_log.err\n  - /logs/1_0_log.out")
    assert _one_line(RuntimeError(message)) == "ValueError: bad video"
    assert _one_line(RuntimeError("plain\nlast line")) == "last line"
