"""`RunRecorder`: the tick's non-blocking hand-off to a writer thread that owns the log.

Backpressure policy (docs/decisions/0153): every call copies its data into
an in-memory FIFO and returns. The FIFO is bounded in bytes twice over:
past `backlog_limit_bytes` the writer is behind, and the recorder records a
`recorder-backlog` event (and `recorder-caught-up` when it drains again) but
keeps every sample; past `stall_limit_bytes` the producer waits for room, the
last resort, recorded once per backlog episode as a `recorder-stall` event
(the `recorder-caught-up` event gives the total wait). A paced run, whose
tick must never wait, is told instead (`LogWriterBehindError`) and ends.
Nothing is ever dropped.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from rig.record import layout
from rig.record.spec import ClockedGroup, RunInfo
from rig.record.writer import LogWriter, room_bytes

#: Bytes the writer takes from the FIFO at a time: consecutive blocks of one
#: group are joined up to this size so HDF5 sees few, large writes.
_BATCH_BYTES = 8 << 20

#: Bytes queued that wake the writer before its flush deadline (decision 0153).
_WAKE_BYTES = 1 << 20


class RecorderError(RuntimeError):
    """The writer thread failed (disk full, I/O error); the log stops growing."""


class LogShortOfRoomError(RecorderError):
    """The log is close to filling its disk: the run must end, and the log can still close."""


class LogWriterBehindError(RecorderError):
    """A paced run's writer is so far behind that the tick would have to wait: the run ends."""


@dataclass
class _Block:
    group: str
    values: np.ndarray
    raw: np.ndarray | None


@dataclass
class _Call:
    method: str
    args: tuple[Any, ...]


_Item = _Block | _Call


@dataclass
class RecorderStats:
    """What the FIFO has seen so far: for the run summary and the backpressure test."""

    queued_bytes: int = 0
    peak_queued_bytes: int = 0
    backlog_episodes: int = 0
    stall_seconds: float = 0.0


class _ByteBoundedFifo:
    """A FIFO of items with a byte count, where `put` never blocks below a hard limit.

    The writer is woken only when a batch worth writing has gathered
    (`wake_bytes`) or an urgent item (a flush or the close) arrives; otherwise
    it sleeps to its flush deadline. Fewer, larger HDF5 writes cost the writer
    less, and each wake-up costs the tick a hand-over of the interpreter lock.
    """

    def __init__(self, stall_limit_bytes: int, wake_bytes: int, wait_when_full: bool) -> None:
        self._items: deque[tuple[_Item, int]] = deque()
        self._condition = threading.Condition()
        self._stall_limit_bytes = stall_limit_bytes
        self._wait_when_full = wait_when_full
        self._wake_bytes = wake_bytes
        self._urgent = 0
        self.queued_bytes = 0
        self.peak_bytes = 0

    @property
    def let_past_limit(self) -> bool:
        """Over the hard limit with a producer that may not wait for room."""
        return self.queued_bytes > self._stall_limit_bytes and not self._wait_when_full

    def put(self, item: _Item, nbytes: int, urgent: bool = False) -> float:
        """Queue an item, waiting (if allowed) while over the hard limit; the seconds waited."""
        with self._condition:
            waited_s = self._wait_for_room()
            self._items.append((item, nbytes))
            self.queued_bytes += nbytes
            self.peak_bytes = max(self.peak_bytes, self.queued_bytes)
            self._urgent += urgent
            if urgent or self.queued_bytes >= self._wake_bytes:
                self._condition.notify_all()
            return waited_s

    def wait_for_room(self) -> float:
        """Wait while the queue is over the hard limit; return the seconds waited."""
        with self._condition:
            return self._wait_for_room()

    def _wait_for_room(self) -> float:
        if self.queued_bytes <= self._stall_limit_bytes or not self._wait_when_full:
            return 0.0
        start = time.monotonic()
        while self.queued_bytes > self._stall_limit_bytes:
            self._condition.wait()
        return time.monotonic() - start

    def take(self, max_bytes: int, timeout_s: float) -> list[tuple[_Item, int]]:
        """Up to `max_bytes` of items (at least one if any).

        Waits up to `timeout_s` unless a batch worth writing or an urgent item
        is already queued.
        """
        with self._condition:
            self._condition.wait_for(
                lambda: self._urgent or self.queued_bytes >= self._wake_bytes, timeout_s
            )
            taken: list[tuple[_Item, int]] = []
            total = 0
            while self._items and (not taken or total + self._items[0][1] <= max_bytes):
                item, nbytes = self._items.popleft()
                taken.append((item, nbytes))
                total += nbytes
                self._urgent -= _is_urgent(item)
            return taken

    def release(self, nbytes: int) -> None:
        """Mark `nbytes` of taken items as written, making room for the producer."""
        with self._condition:
            self.queued_bytes -= nbytes
            self._condition.notify_all()


def _is_urgent(item: _Item) -> bool:
    """A flush or the close: someone waits for it, so the writer must not sleep on it."""
    return isinstance(item, _Call) and item.method in ("flush", "close")


#: Room left for a log below which its run is ended while the log can still be closed
#: whole: a minute of the fastest scan the stand records (13 channels at 25 kHz), and more.
MIN_ROOM_BYTES = 128 << 20


class RunRecorder:
    """Records one run to an HDF5 log from a writer thread; see the `rig.record` docstring."""

    def __init__(
        self,
        path: str | Path,
        info: RunInfo,
        groups: Sequence[ClockedGroup],
        *,
        flush_interval_s: float = 1.0,
        reopen_interval_s: float = 300.0,
        reopen_every_bytes: int = 1 << 30,
        backlog_limit_bytes: int = 64 << 20,
        stall_limit_bytes: int = 256 << 20,
        min_room_bytes: int = MIN_ROOM_BYTES,
        wait_when_full: bool = True,
    ) -> None:
        """`wait_when_full` False is for a paced run: over the stall limit it is told, not held."""
        if flush_interval_s <= 0:
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s}")
        if not 0 < backlog_limit_bytes <= stall_limit_bytes:
            raise ValueError("need 0 < backlog_limit_bytes <= stall_limit_bytes")
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        self.reopen_interval_s = reopen_interval_s
        self.reopen_every_bytes = reopen_every_bytes
        self._groups = {group.name: group for group in groups}
        self._samples_queued = dict.fromkeys(self._groups, 0)
        self._writer = LogWriter(self.path, info, groups)
        self._fifo = _ByteBoundedFifo(
            stall_limit_bytes, min(_WAKE_BYTES, backlog_limit_bytes), wait_when_full
        )
        self._behind_said = False
        self._backlog_limit_bytes = backlog_limit_bytes
        self._in_backlog = False
        self._stalled_this_episode = False
        self._episode_stall_s = 0.0
        self._closing = False
        self._closed = False
        self._error: BaseException | None = None
        self._min_room_bytes = min_room_bytes
        #: Why the log is running out of room, once it is; said once to the producer.
        self._short_of_room: str | None = None
        self._short_of_room_said = False
        self.stats = RecorderStats()
        self._thread = threading.Thread(target=self._run_writer, name="rig-recorder", daemon=True)
        self._thread.start()

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if not self._closed:
            self.close("completed" if exc_type is None else "aborted")

    # --- the hand-off, called from the tick -----------------------------------------------

    def append(self, group: str, values: np.ndarray, raw: np.ndarray | None = None) -> None:
        """Queue a block (n_samples, n_channels) of a clocked group; copies, never blocks.

        `values` are engineering units in the order of the group's channels;
        `raw` the uint16 codes of the same shape for a group with `has_raw`.
        """
        spec = self._groups.get(group)
        if spec is None:
            raise KeyError(f"no clocked group {group!r}; declared: {sorted(self._groups)}")
        block = np.array(values, dtype=np.float64 if _wants_float64(spec) else np.float32)
        if block.ndim == 1 and len(spec.channels) == 1:
            block = block[:, None]
        if block.ndim != 2 or block.shape[1] != len(spec.channels):
            raise ValueError(
                f"group {group!r} expects blocks of shape (n, {len(spec.channels)}),"
                f" got {np.shape(values)}"
            )
        raw_block = None
        if spec.has_raw:
            if raw is None or np.shape(raw) != block.shape:
                raise ValueError(f"group {group!r} needs raw codes of shape {block.shape}")
            raw_block = np.array(raw, dtype=np.uint16)
        nbytes = block.nbytes + (raw_block.nbytes if raw_block is not None else 0)
        self._put(_Block(group, block, raw_block), nbytes)
        self._samples_queued[group] += block.shape[0]
        if self._short_of_room is not None and not self._short_of_room_said:
            # once: the run that hears it ends, and its last samples and events still fit
            self._short_of_room_said = True
            raise LogShortOfRoomError(self._short_of_room)
        if self._fifo.let_past_limit and not self._behind_said:
            # once, likewise: the ending's samples and events are queued past the limit
            self._behind_said = True
            raise LogWriterBehindError(
                f"the log's writer is {self._fifo.queued_bytes / 1e6:.1f} MB behind (a disk or"
                " file system that no longer keeps up): the run ends rather than let the"
                " tick wait for it"
            )

    @property
    def failed(self) -> bool:
        """True once the writer has failed: nothing more reaches the log."""
        return self._error is not None

    def event(self, t_s: float, severity: str, kind: str, source: str, message: str) -> None:
        """Queue one row of the events table (severity: info | warning | error | trip)."""
        row = np.array([(t_s, severity, kind, source, message)], dtype=layout.EVENT_DTYPE)
        self._put(_Call("add_events", (row,)), 256 + len(message))

    def step_started(self, index: int, name: str, kind: str, t_start_s: float) -> None:
        """Queue the start of a sequence step."""
        self._put(_Call("start_step", (index, name, kind, t_start_s)), 256)

    def step_finished(self, index: int, t_end_s: float, outcome: str) -> None:
        """Queue the end of a step and its outcome (e.g. passed, failed, tripped, skipped)."""
        self._put(_Call("finish_step", (index, t_end_s, outcome)), 256)

    def cycles(
        self,
        name: str,
        cycle_index: np.ndarray,
        t_s: np.ndarray,
        peak: np.ndarray,
        valley: np.ndarray,
        *,
        units: str = "",
        channel: str = "",
    ) -> None:
        """Queue per-cycle peak/valley rows of a cyclic step into `/cycles/<name>`."""
        rows = np.zeros(len(np.atleast_1d(cycle_index)), dtype=layout.CYCLE_DTYPE)
        rows["cycle"], rows["t_s"] = np.atleast_1d(cycle_index), np.atleast_1d(t_s)
        rows["peak"], rows["valley"] = np.atleast_1d(peak), np.atleast_1d(valley)
        attrs = {"units": units, "channel": channel}
        path = f"{layout.CYCLES_GROUP}/{name}"
        self._put(_Call("add_table_rows", (path, layout.CYCLE_DTYPE, rows, attrs)), rows.nbytes)

    def health_points(
        self, name: str, t_s: np.ndarray, values: np.ndarray, *, units: str = ""
    ) -> None:
        """Queue irregular (t_s, value) estimator outputs into the table `/health/<name>`."""
        rows = np.zeros(len(np.atleast_1d(t_s)), dtype=layout.HEALTH_POINT_DTYPE)
        rows["t_s"], rows["value"] = np.atleast_1d(t_s), np.atleast_1d(values)
        path = f"{layout.HEALTH_GROUP}/{name}"
        call = _Call("add_table_rows", (path, layout.HEALTH_POINT_DTYPE, rows, {"units": units}))
        self._put(call, rows.nbytes)

    def results(self, results: Mapping[str, Any]) -> None:
        """Queue the analysis results (a nested dict of numbers, strings, bools, arrays)."""
        self._put(_Call("write_results", (dict(results),)), 4096)

    def time_s(self, group: str) -> float:
        """Run time just after the last sample queued for `group`."""
        spec = self._groups[group]
        return spec.t0_s + self._samples_queued[group] / spec.rate_hz

    def flush(self) -> None:
        """Wait until everything queued so far is written and flushed to disk.

        Not for the tick (it waits); for step boundaries and tests.
        """
        written = threading.Event()
        self._put(_Call("flush", (written,)), 0)
        while not written.wait(0.05):
            self._raise_if_failed()

    def close(self, status: str = "completed") -> None:
        """Drain the FIFO, write `/status` last and close the file; raise if the writer failed.

        After a failure the writer has nothing more to write, but it is waited
        for all the same until it has let go of the file.
        """
        if self._closed:
            return
        if self._error is None:
            # Room first, so the notes a wait brings are queued before the close: after
            # the close the file is shut and nothing more can be written to it.
            self._note_backlog(self._fifo.wait_for_room())
            self._fifo.put(_Call("close", (status,)), 0, urgent=True)
        self._closing = True
        # Joined even after a failure: the writer is still letting go of the file, and
        # a program that exits while HDF5 is mid-close hangs or crashes.
        self._thread.join()
        self._closed = True
        self._raise_if_failed()

    # --- internals ---------------------------------------------------------------------------

    def _put(self, item: _Item, nbytes: int) -> None:
        """Queue an item, noting backlog episodes and stalls as events."""
        self._raise_if_failed()
        if self._closing:
            raise RecorderError(f"recorder of {self.path} is closed")
        self._note_backlog(self._fifo.put(item, nbytes, urgent=_is_urgent(item)))

    def _note_backlog(self, waited_s: float) -> None:
        """Count a wait for the writer, and note when a backlog or a stall begins or ends."""
        queued = self._fifo.queued_bytes
        self.stats.queued_bytes = queued
        self.stats.peak_queued_bytes = self._fifo.peak_bytes
        if waited_s > 0:
            self.stats.stall_seconds += waited_s
            self._episode_stall_s += waited_s
            if not self._stalled_this_episode:
                self._stalled_this_episode = True
                self._note(
                    "warning",
                    "recorder-stall",
                    f"queue full at {queued / 1e6:.1f} MB: the tick now waits for the writer",
                )
        if not self._in_backlog and queued > self._backlog_limit_bytes:
            self._in_backlog = True
            self.stats.backlog_episodes += 1
            self._note(
                "warning",
                "recorder-backlog",
                f"writer is behind: {queued / 1e6:.1f} MB queued; samples are kept, none dropped",
            )
        elif self._in_backlog and queued < self._backlog_limit_bytes // 2:
            self._in_backlog = False
            self._note(
                "info",
                "recorder-caught-up",
                f"writer caught up; peak backlog {self._fifo.peak_bytes / 1e6:.1f} MB,"
                f" tick waited {self._episode_stall_s:.3f} s in all",
            )
            self._stalled_this_episode = False
            self._episode_stall_s = 0.0

    def _note(self, severity: str, kind: str, message: str) -> None:
        """Record an event about the recorder itself, at the latest queued sample time."""
        t_s = max((self.time_s(name) for name in self._groups), default=0.0)
        row = np.array([(t_s, severity, kind, "recorder", message)], dtype=layout.EVENT_DTYPE)
        self._fifo.put(_Call("add_events", (row,)), 256)

    def _watch_room(self) -> None:
        """After a flush: note when the log's room falls below the margin (writer thread)."""
        if self._short_of_room is not None:
            return
        try:
            room = room_bytes(self.path.parent, self.path)
        except OSError:  # a file system that will not say now: asked again at the next flush
            return
        if room < self._min_room_bytes:
            self._short_of_room = (
                f"the log has {room / 1e6:.0f} MB of room left (disk space or file-size"
                f" limit), under the {self._min_room_bytes / 1e6:.0f} MB a run keeps in hand:"
                " the run ends while its log can still be closed whole"
            )

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise RecorderError(f"recording to {self.path} failed: {self._error}") from self._error

    def _run_writer(self) -> None:
        """Writer thread: take batches, join blocks, write, flush on schedule, close last."""
        next_flush = time.monotonic() + self.flush_interval_s
        next_reopen = time.monotonic() + self.reopen_interval_s
        try:
            while True:
                timeout_s = max(0.0, next_flush - time.monotonic())
                taken = self._fifo.take(_BATCH_BYTES, timeout_s)
                finished = False
                for item in _join_blocks([item for item, _ in taken]):
                    if isinstance(item, _Block):
                        self._writer.append_block(item.group, item.values, item.raw)
                    elif item.method == "close":
                        self._writer.close(*item.args)
                        finished = True
                    elif item.method == "flush":
                        self._writer.flush()
                        item.args[0].set()
                    else:
                        getattr(self._writer, item.method)(*item.args)
                self._fifo.release(sum(nbytes for _, nbytes in taken))
                if finished:
                    return
                if (
                    time.monotonic() >= next_reopen
                    or self._writer.bytes_since_reopen >= self.reopen_every_bytes
                ):
                    self._writer.reopen()
                    next_reopen = time.monotonic() + self.reopen_interval_s
                    next_flush = time.monotonic() + self.flush_interval_s
                elif time.monotonic() >= next_flush:
                    self._writer.flush()
                    next_flush = time.monotonic() + self.flush_interval_s
                    self._watch_room()
        except BaseException as exc:
            self._error = exc
            self._fifo.release(self._fifo.queued_bytes)
            if not self._close_after_failure(exc):
                self._writer.abandon()

    def _close_after_failure(self, exc: BaseException) -> bool:
        """Close the log as aborted, saying why, after a failure that was not the file's own.

        An I/O failure (an OSError, or the RuntimeError h5py raises for one) or
        running out of memory leaves the file as its last flush did: writing
        more could spoil it. Any other failure, of the writer's own code, leaves
        a sound file that can take one last event and its status. True once closed.
        """
        if isinstance(exc, OSError | RuntimeError | MemoryError) or not isinstance(exc, Exception):
            return False
        t_s = max((self.time_s(name) for name in self._groups), default=0.0)
        message = f"the log's writer failed ({type(exc).__name__}: {exc}); nothing later is in it"
        row = np.array([(t_s, "error", "recording", "recorder", message)], layout.EVENT_DTYPE)
        try:
            self._writer.add_events(row)
            self._writer.close("aborted")
        except Exception:
            return False
        return True


def _wants_float64(group: ClockedGroup) -> bool:
    """True when any channel of the group is stored as float64."""
    return any(channel.dtype == "float64" for channel in group.channels)


def _join_blocks(items: list[_Item]) -> list[_Item]:
    """Blocks first, one per group with that group's blocks joined in order; then the calls.

    Groups write to separate datasets and calls to tables, so only the order
    within a group and among calls matters; `close` is always the last call.
    """
    by_group: dict[str, list[_Block]] = {}
    calls: list[_Item] = []
    for item in items:
        if isinstance(item, _Block):
            by_group.setdefault(item.group, []).append(item)
        else:
            calls.append(item)
    joined: list[_Item] = []
    for group, blocks in by_group.items():
        if len(blocks) == 1:
            joined.append(blocks[0])
            continue
        raws = [block.raw for block in blocks if block.raw is not None]
        joined.append(
            _Block(
                group,
                np.concatenate([block.values for block in blocks]),
                np.concatenate(raws) if raws else None,
            )
        )
    return joined + calls
