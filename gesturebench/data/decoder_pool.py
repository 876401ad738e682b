"""Decoders for an extraction: worker processes (or one thread) that decode whole videos.

Why its own module: the extract stage (:mod:`gesturebench.stages.extract`) batches frames
through a model; getting the frames it needs, from many videos at once, with bounded memory
and no process outliving its extraction, is a data-layer job of its own.

Each decoder takes one whole video at a time, decodes every frame it needs once, in order
(never seeking: see :mod:`gesturebench.data.video`), resized and centre-cropped, and sends
them in chunks of :data:`DECODE_CHUNK` frames. At most ``depth`` chunks per decoder are in
flight: a full queue blocks the decoders, which is what bounds memory, however long the
videos. Messages are ``(kind, call, index, ids or error line, frames)`` with ``kind`` one of
``frames``, ``done``, ``error`` (the consumer's to raise) and ``exit`` (a decoder died).
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import os
import queue
import signal
import threading
from collections.abc import Iterator
from dataclasses import astuple, dataclass
from typing import Any

import numpy as np

from gesturebench.data.handoff import Handoff
from gesturebench.data.video import iter_frames
from gesturebench.errors import GestureBenchError

__all__ = ["DECODE_CHUNK", "QUEUE_DEPTH", "DecodeTask", "ProcessPool", "ThreadDecoder",
           "clip_indices", "decoder_main", "new_call", "open_decoders", "output_indices"]


# --------------------------------------------------------------------------------------------
# Which frames
# --------------------------------------------------------------------------------------------


def output_indices(n_frames: int, stride: int = 1) -> np.ndarray:
    """The frames that get a feature: ``0, stride, 2·stride, …`` (``ceil(n / stride)`` of them)."""
    if stride < 1:
        raise GestureBenchError(f"stride must be >= 1, got {stride}")
    return np.arange(0, max(0, n_frames), stride, dtype=np.int64)


def clip_indices(centres: np.ndarray, n_frames: int, frames_per_clip: int,
                 clip_stride: int) -> np.ndarray:
    """``(len(centres), frames_per_clip)`` frame indices of the clip centred on each frame:
    offsets ``(k - T//2) · clip_stride``, clamped to the video."""
    offsets = (np.arange(frames_per_clip, dtype=np.int64) - frames_per_clip // 2) * clip_stride
    return np.clip(np.asarray(centres, dtype=np.int64)[:, None] + offsets[None, :], 0,
                   max(0, n_frames - 1))


# --------------------------------------------------------------------------------------------
# Decoders
# --------------------------------------------------------------------------------------------

DECODE_CHUNK = 16  #: frames per message from a decoder
QUEUE_DEPTH = 4  #: messages a decoder may have in flight; with the chunk, its memory bound


@dataclass(frozen=True)
class DecodeTask:
    """One video for a decoder: plain data, so it pickles to another process."""

    call: int  #: which extract_videos call it belongs to (stale messages are told apart)
    index: int
    path: str
    n_frames: int
    stride: int
    frames_per_clip: int
    clip_stride: int
    size: int
    chunk: int
    crop: str = "resize"  #: ``EncoderSpec.frame_crop``


def needed_frames(task: DecodeTask) -> np.ndarray:
    """The frames to decode: each output frame, or every frame some clip uses (once each)."""
    centres = output_indices(task.n_frames, task.stride)
    if task.frames_per_clip == 1:
        return centres
    return np.unique(clip_indices(centres, task.n_frames, task.frames_per_clip,
                                  task.clip_stride))


def _decode(task: DecodeTask) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``(frame ids, (k, size, size, 3) uint8 RGB)`` chunks of the task's frames, in order."""
    ids: list[int] = []
    buf = np.empty((task.chunk, task.size, task.size, 3), dtype=np.uint8)
    for i, frame in iter_frames(task.path, indices=needed_frames(task).tolist(),
                                size=task.size, crop=task.crop):
        buf[len(ids)] = frame
        ids.append(i)
        if len(ids) == task.chunk:
            yield np.asarray(ids, dtype=np.int64), buf
            ids, buf = [], np.empty_like(buf)
    if ids:
        yield np.asarray(ids, dtype=np.int64), buf[:len(ids)]


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _serve(tasks: Iterator[DecodeTask | None], put: Any) -> None:
    """Decode tasks until a ``None``; ``put(message) -> bool`` (False: stop now)."""
    for task in tasks:
        if task is None:
            return
        try:
            for ids, frames in _decode(task):
                if not put(("frames", task.call, task.index, ids, frames)):
                    return
            message: tuple[Any, ...] = ("done", task.call, task.index, None, None)
        except Exception as exc:  # noqa: BLE001 - reported to the consumer, in one line
            message = ("error", task.call, task.index, _one_line(exc), None)
        if not put(message):
            return


def decoder_main() -> None:
    """A decoder process (``python -c``, so no script of the parent's is re-imported): tasks
    arrive pickled on stdin, one at a time; messages go back pickled on stdout. A full pipe
    blocks it, which is what bounds the frames in flight."""
    import pickle
    import sys

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # nothing printed by a library may corrupt the message stream
    stdin = sys.stdin.buffer

    def tasks() -> Iterator[DecodeTask | None]:
        while True:
            try:
                fields = pickle.load(stdin)
            except EOFError:  # the parent is gone
                return
            yield None if fields is None else DecodeTask(*fields)

    def put(message: tuple[Any, ...]) -> bool:
        try:
            pickle.dump(message, out, protocol=pickle.HIGHEST_PROTOCOL)
            out.flush()
            return True
        except (BrokenPipeError, OSError):
            return False

    _serve(tasks(), put)
    with contextlib.suppress(OSError):
        out.flush()
    # nothing left to clean up: skipping the interpreter's teardown (numpy, OpenCV) halves the
    # time an extraction waits for its pool to close
    os._exit(0)


class ThreadDecoder:
    """One decoder in a thread of this process (``workers: 1``): no process to start."""

    def __init__(self, depth: int) -> None:
        self.workers, self.depth = 1, depth

    def run(self, tasks: list[DecodeTask]) -> Iterator[tuple[Any, ...]]:
        q: Handoff[tuple[Any, ...]] = Handoff(self.depth)
        thread = threading.Thread(target=_serve, args=(iter([*tasks, None]), q.put),
                                  name="gesturebench-decode", daemon=True)
        thread.start()
        try:
            for _ in range(len(tasks)):
                while True:
                    message = q.get()
                    yield message
                    if message[0] != "frames":
                        break
        finally:
            q.stop()
            thread.join()

    def close(self, kill: bool = False) -> None:
        """Nothing to stop: the thread ends with its :meth:`run`."""


class ProcessPool:
    """``workers`` decoder processes, each given one whole video at a time (the next goes to
    whichever finishes first). A reader thread per process moves its messages into one queue
    of ``workers x depth`` messages; when that is full the readers wait and the decoders
    block on their pipes, which bounds the decoded frames in flight. One pool serves one
    extraction (every video of a stage) and is closed when it ends, on errors too, so no
    decoder process outlives its extraction."""

    def __init__(self, workers: int, depth: int) -> None:
        import subprocess
        import sys

        self.workers, self.depth = workers, depth
        self.queue: Handoff[tuple[int, Any]] = Handoff(workers * depth, poll=0.1)
        # the child imports the same gesturebench as this process, whatever put it on sys.path
        env = dict(os.environ, OMP_NUM_THREADS="1",
                   PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        code = "from gesturebench.data.decoder_pool import decoder_main; decoder_main()"
        self.owner = os.getpid()
        self.procs = [subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, env=env)
                      for _ in range(workers)]
        self.readers = [threading.Thread(target=self._read, args=(k,), daemon=True,
                                         name=f"gesturebench-decode-reader-{k}")
                        for k in range(workers)]
        for t in self.readers:
            t.start()
        self.broken = False
        _LIVE.add(self)

    def _read(self, k: int) -> None:
        import pickle

        stream = self.procs[k].stdout
        while not self.queue.stopped:
            try:
                message: Any = pickle.load(stream)
            except Exception as exc:  # EOF: the process exited (or was killed)
                message = ("exit", -1, -1, _one_line(exc), None)
            if not self.queue.put((k, message)) or message[0] == "exit":
                return

    def _send(self, k: int, fields: tuple[Any, ...] | None) -> None:
        import pickle

        stdin = self.procs[k].stdin
        stdin.write(pickle.dumps(fields, protocol=pickle.HIGHEST_PROTOCOL))
        stdin.flush()

    def run(self, tasks: list[DecodeTask]) -> Iterator[tuple[Any, ...]]:
        todo = list(reversed(tasks))
        call = tasks[0].call if tasks else -1
        remaining = len(tasks)
        clean = False
        try:
            for k in range(self.workers):
                if todo:
                    self._send(k, astuple(todo.pop()))
            while remaining:
                try:
                    k, message = self.queue.get(timeout=1.0)
                except queue.Empty:
                    if not any(t.is_alive() for t in self.readers):
                        raise GestureBenchError("every decode worker is gone") from None
                    continue
                if message[0] == "exit":
                    proc = self.procs[k]
                    try:
                        code: Any = proc.wait(timeout=1.0)
                    except Exception:
                        code = f"none yet; its stream broke: {message[3]}"
                    raise GestureBenchError(f"decode worker {k} (pid {proc.pid}) exited "
                                            f"(code {code})")
                if message[1] != call:
                    continue  # left over from an abandoned call
                if message[0] != "frames":
                    remaining -= 1
                    if todo:
                        self._send(k, astuple(todo.pop()))
                yield message
            clean = True
        finally:
            if not clean:
                self.close(kill=True)  # tasks may be in flight: never reuse this pool

    def close(self, kill: bool = False) -> None:
        """Stop the decoders: idle ones exit on EOF; busy ones (``kill``) are killed."""
        _LIVE.discard(self)
        self.broken = True
        self.queue.stop()
        if os.getpid() != self.owner:
            return  # a forked copy: the processes are the parent's
        for p in self.procs:
            if kill:
                p.kill()
            with contextlib.suppress(OSError, ValueError):
                p.stdin.close()  # an idle decoder reads EOF and exits
        for p in self.procs:
            try:
                p.wait(timeout=2.0)
            except Exception:  # still busy, writing into a pipe nobody reads
                p.kill()
                p.wait()
            with contextlib.suppress(OSError, ValueError):
                p.stdout.close()
        for t in self.readers:
            t.join(timeout=1.0)


#: pools whose processes are running (closed at exit, whatever left them open)
_LIVE: set[ProcessPool] = set()
_CALLS = itertools.count()


def new_call() -> int:
    """A number for one extraction's tasks, so that a message left over from an abandoned
    one is told apart."""
    return next(_CALLS)


def open_decoders(workers: int, depth: int) -> ThreadDecoder | ProcessPool:
    """The decoder(s) of one extraction: a thread for one worker, else a process pool that
    the extraction closes when it ends."""
    if workers <= 1:
        return ThreadDecoder(depth)
    return ProcessPool(workers, depth)


@atexit.register
def _close_pools() -> None:
    for pool in list(_LIVE):
        pool.close(kill=True)
