"""The hooks a gesturebench plugin may implement.

Every hook is a *registrar*: it receives a ``register`` callable and calls it once per thing it
provides. Factories are called lazily, when a user asks for that name, so a plugin module must
import nothing heavy (torch models, open_clip, pytorchvideo) at import time.

``register(name, factory, summary="", *, options=None, label=None, family=None,
tuning="none", capabilities=(), catalogue=None, weights_files=None, override=False,
needs=())``:

- ``name``: the public, kebab-case name, global per kind.
- ``factory``: a callable returning the object (its keyword arguments are the user's options),
  or a ``"module:attr"`` string resolved on first use.
- ``summary``: one line for ``gesturebench plugins``.
- ``options``: a pydantic model (or ``"module:attr"``) of every option the factory accepts; the
  core checks a suite's options against it, with file:line and "did you mean", before any work.
  Keep it in a module that does not import torch.
- ``label``: the display label in reports; ``family``: a group of related entries.
- ``tuning`` (encoders): ``"none"`` or the name of the tuning phase, or a callable
  ``(options) -> mode`` (or ``"module:attr"``) when the options decide it.
- ``capabilities``: names of optional features the object has (for example ``"text"`` for an
  encoder with ``embed_texts``, ``"in-process"`` for an executor that runs stages in the
  calling process). The set is closed: :data:`gesturebench.capabilities.CAPABILITIES` holds
  every name, what it promises and which kinds may declare it; ``register`` raises a one-line
  :class:`~gesturebench.plugins.PluginError` (with "did you mean") for any other name, or one
  meant for another kind, and the plugin is listed as broken.
- ``catalogue`` (datasets): a factory of the dataset's catalogue (folds and vocabularies
  without the data), so that ``--dry-run`` plans without data.
- ``weights_files`` (encoders): a callable ``(options) -> [(path, note), ...]`` (or
  ``"module:attr"``) naming the local weights files those options read, so that
  ``validate`` notes those this machine lacks and ``run --dry-run`` lists them, present or
  missing, without building the encoder (keep it in a module without torch).
- ``override``: ``True`` to take a name another plugin registers too (a built-in keeps its
  names otherwise).
- ``needs``: the other plugins (entry-point names, as ``gesturebench plugins`` lists them)
  whose modules this entry's code imports, e.g. ``needs=("clip",)``. A plugin's needs are the
  union over its entries, because its modules share their imports: when one of them is
  disabled (``GESTUREBENCH_DISABLE_PLUGINS``), broken or not installed, the whole plugin is
  disabled too, transitively, and ``gesturebench plugins`` says so ("disabled: needs 'clip',
  which is disabled"); only its registration module was imported. A built-in that imports
  another plugin without declaring it fails ``tests/test_plugin_needs.py``.

Every hook must be decorated with ``@hookimpl`` (below): pluggy never calls a function
without it, and ``gesturebench plugins`` says so.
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

    Each factory takes its options (``folder``, ``partition``, ``gpus``, ...) and returns a
    :class:`gesturebench.interfaces.Executor`. Its ``run(stages, work, on_done=None)`` gets
    ``stages`` in dependency order, each
    with ``id``, ``kind``, ``deps`` and ``gpu``; ``work(stage)`` computes one (it is picklable,
    for other processes). The executor must run every stage after the stages it depends on,
    skip the dependents of a failed stage, call ``on_done(stage, error_or_None)`` as each one
    ends, and return the ids of the stages that failed or were skipped, mapped to their error.
    """


@hookspec
def gesturebench_register_tables(register: Any) -> None:
    """Register report table layouts.

    Each factory (called without arguments) returns a
    :class:`gesturebench.report.layouts.TableLayout`: ``claims(result)`` picks the results it
    lays out (the paper's layout: those whose ``table:`` is one of its numbers), ``build``
    makes its tables, and ``reference_values()`` may give published numbers for
    ``report --reference NAME``. Results that no layout claims get the generic
    per-experiment table.
    """


#: Every hook name, for typo detection in plugins.
HOOKS: list[str] = sorted(name for name in dir() if name.startswith("gesturebench_register_"))
