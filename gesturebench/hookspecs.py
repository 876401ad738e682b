"""The hooks a gesturebench plugin may implement.

Every hook is a *registrar*: it receives a ``register`` callable and calls it once per thing it
provides. Factories are called lazily, when a user asks for that name, so a plugin module must
import nothing heavy (torch models, open_clip, pytorchvideo) at import time.

``register(name, factory, summary="")``: ``name`` is the public, kebab-case name; ``factory``
is a callable returning the object (its keyword arguments are the user's options), or a
``"module:attr"`` string resolved on first use; ``summary`` is one line for
``gesturebench plugins``.
"""

from __future__ import annotations

from typing import Any

import pluggy

PROJECT = "gesturebench"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def gesturebench_register_encoders(register: Any) -> None:
    """Register video encoders.

    Each factory returns a :class:`gesturebench.interfaces.Encoder` whose ``spec`` declares the
    feature dimension, input size, normalisation and frames per clip. Options such as
    ``weights`` (``random``, a tag or a path) arrive as keyword arguments.
    """


@hookspec
def gesturebench_register_heads(register: Any) -> None:
    """Register temporal heads.

    Each factory takes ``in_dim`` and ``num_classes`` plus its own hyper-parameters and returns a
    :class:`gesturebench.interfaces.Head` (built-ins are also ``torch.nn.Module``).
    """


@hookspec
def gesturebench_register_datasets(register: Any) -> None:
    """Register datasets.

    Each factory takes ``root`` and its own options (``tasks``, ``capture``, ...) and returns a
    :class:`gesturebench.interfaces.Dataset` that reads that root lazily.
    """


@hookspec
def gesturebench_register_protocols(register: Any) -> None:
    """Register evaluation protocols.

    Each factory returns a :class:`gesturebench.interfaces.Protocol` that turns a dataset's folds
    into :class:`gesturebench.interfaces.FoldPlan` objects (tuning data, head train/test videos).
    """


@hookspec
def gesturebench_register_executors(register: Any) -> None:
    """Register executors.

    Each factory takes its options (``folder``, ``partition``, ``gpus``, ...) and returns an
    object with ``run(stages, work, on_done=None)``. ``stages`` come in dependency order, each
    with ``id``, ``kind``, ``deps`` and ``gpu``; ``work(stage)`` computes one (it is picklable,
    for other processes). The executor must run every stage after the stages it depends on,
    skip the dependents of a failed stage, call ``on_done(stage, error_or_None)`` as each one
    ends, and return the ids of the stages that failed or were skipped, mapped to their error.
    """
