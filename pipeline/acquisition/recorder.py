"""Record one trial: every device read concurrently, one thread writing the MCAP file.

One reader thread per device calls ``Device.read`` in a loop and puts its blocks on a bounded
queue; a single writer thread takes them off and writes them (an MCAP writer is not
thread-safe), ending a chunk at least every ``flush_interval_s`` of trial time, so a recorder that
is killed loses at most about that much data (the reader recovers every complete chunk). The
main thread opens and starts the devices, shows the live status and waits for the end: every
finite source finished, ``duration_s`` reached, or a stop request (Ctrl-C). A clean stop
finishes the file; a device failure leaves it unfinished (reads as recovered) and raises.

Sequence numbers: a block that carries the device's own block number keeps it (a jump is a block
the device lost); otherwise blocks are numbered consecutively. A block that finds the queue full
is dropped and its number skipped, so every loss is visible in the file.

Log times: a block's MCAP log time is its host receive time since the recording started,
multiplied by ``time_scale`` (the playback speed of simulated or replayed devices, 1 for
hardware), so log times run on the trial's time scale whatever the speed.
"""

from __future__ import annotations

import os
import queue
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.acquisition.device import (
    Block,
    Device,
    DeviceConfigError,
    DeviceInfo,
    DeviceRuntimeError,
    monotonic,
)
from pipeline.acquisition.status import DeviceLine, LiveStatus
from pipeline.core.errors import ExocompatError, UsageError
from pipeline.recording.writer import RecordingWriter

#: Trial seconds between two chunk flushes: what a killed recorder loses at most (about).
FLUSH_INTERVAL_S = 1.0
#: Blocks the queue between readers and writer holds (minutes of a full trial's blocks).
QUEUE_BLOCKS = 20000
#: Host seconds a reader waits in ``Device.read`` before checking for a stop request.
READ_TIMEOUT_S = 0.05
_STOP = object()


@dataclass
class _Topic:
    """Counters of one topic; written by its reader thread, read by the status display."""

    topic: str
    event: bool
    next_sequence: int = 0
    blocks: int = 0
    samples: int = 0
    dropped: int = 0  # blocks lost at the queue (writer too slow)
    lost: int = 0  # blocks the device reported lost (sequence jumps)


@dataclass(frozen=True)
class DeviceStats:
    """What one device delivered. rate_hz: samples of its first stream per trial second."""

    name: str
    blocks: int
    samples: int
    dropped: int
    rate_hz: float
    nominal_rate_hz: float


@dataclass(frozen=True)
class RecordResult:
    """Outcome of one recording.

    finished: the file was closed with its summary and footer.
    interrupted: the recording was stopped (Ctrl-C, stop request) before the sources ended.
    elapsed_s: trial time recorded (host time x time_scale); wall_s: host seconds;
    cpu_s: CPU seconds of this process during the recording (all threads).
    """

    path: Path
    finished: bool
    interrupted: bool
    elapsed_s: float
    wall_s: float
    cpu_s: float
    devices: tuple[DeviceStats, ...] = field(default_factory=tuple)

    @property
    def dropped(self) -> int:
        return sum(d.dropped for d in self.devices)


class Recorder:
    """Record ``devices`` into the trial file ``path``.

    trial: the ``trial`` metadata record (subject, condition, task, run, protocol, version, ...).
    time_scale: trial seconds per host second (playback speed; 1 for hardware).
    duration_s: stop after this much trial time (None: when the sources end or on stop()).
    status: live display (None: silent).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        devices: Sequence[Device],
        *,
        trial: Mapping[str, str],
        time_scale: float = 1.0,
        duration_s: float | None = None,
        flush_interval_s: float = FLUSH_INTERVAL_S,
        queue_blocks: int = QUEUE_BLOCKS,
        status: LiveStatus | None = None,
        status_interval_s: float = 1.0,
        overwrite: bool = False,
        observer=None,
    ):
        if not devices:
            raise UsageError("record: no device given")
        if not time_scale > 0:
            raise UsageError(f"record: time scale must be > 0, got {time_scale!r}")
        self.path = Path(path)
        self.devices = list(devices)
        self.trial = dict(trial)
        self.time_scale = float(time_scale)
        self.duration_s = duration_s
        self.flush_interval_s = float(flush_interval_s)
        self.status = status
        self.status_interval_s = float(status_interval_s)
        self.overwrite = overwrite
        self.observer = observer  # start(infos), offer(block, log_s), close(): e.g. a live view
        self._queue: queue.Queue = queue.Queue(maxsize=queue_blocks)
        self._stop = threading.Event()
        self._quit = threading.Event()  # the writer thread must return now (abort)
        self._errors: list[BaseException] = []
        self._topics: dict[str, _Topic] = {}
        self._device_topics: dict[str, list[_Topic]] = {}
        self._t0 = 0.0

    def request_stop(self) -> None:
        """Ask the recording to end cleanly (safe from a signal handler or another thread)."""
        self._stop.set()

    # -- the recording -----------------------------------------------------------------------

    def run(self, handle_sigint: bool = True) -> RecordResult:
        """Record until the end; returns the result or raises the first device error."""
        infos = self._open_all()
        try:
            writer = self._make_writer(infos)
        except BaseException:
            self._close_all()
            raise
        if self.observer is not None:
            self.observer.start(infos)
        previous = self._install_sigint() if handle_sigint else None
        cpu0, wall0 = time.process_time(), monotonic()
        interrupted = False
        writer_thread = None
        try:
            self._t0 = monotonic()
            for dev in self.devices:
                dev.start()
            writer_thread = threading.Thread(
                target=self._write_loop, args=(writer,), name="exocompat-writer", daemon=True
            )
            writer_thread.start()
            readers = [
                threading.Thread(
                    target=self._read_loop, args=(dev,), name=f"exocompat-{dev.name}", daemon=True
                )
                for dev in self.devices
            ]
            for r in readers:
                r.start()
            interrupted = self._supervise(readers, infos)
            self._stop.set()
            for r in readers:
                r.join()
            self._queue.put(_STOP)
            writer_thread.join()
        except BaseException:
            # Second Ctrl-C or a bug: stop the writer thread before touching the file.
            self._stop.set()
            self._quit.set()
            if writer_thread is not None:
                writer_thread.join(timeout=5.0)
            writer.abort()
            self._close_all()
            raise
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            if self.observer is not None:
                self.observer.close()
        self._close_all()
        if self._errors:
            writer.abort()
            raise self._errors[0]
        writer.close()
        elapsed = (monotonic() - self._t0) * self.time_scale
        result = RecordResult(
            path=self.path,
            finished=True,
            interrupted=interrupted,
            elapsed_s=elapsed,
            wall_s=monotonic() - wall0,
            cpu_s=time.process_time() - cpu0,
            devices=tuple(self._stats(info, elapsed) for info in infos),
        )
        if self.status is not None:
            self.status.update(elapsed, self._lines(infos, {}, 0.0), final=True)
        return result

    # -- steps -------------------------------------------------------------------------------

    def _open_all(self) -> list[DeviceInfo]:
        infos: list[DeviceInfo] = []
        try:
            for dev in self.devices:
                infos.append(dev.open())
        except BaseException:
            self._close_all()
            raise
        names = [i.name for i in infos]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            self._close_all()
            raise DeviceConfigError(dup[0], "given twice (one device per name)", ("--devices",))
        seen: dict[str, str] = {}
        for info in infos:
            topics = []
            for s in info.streams:
                if s.topic in seen:
                    self._close_all()
                    raise DeviceConfigError(
                        info.name, f"topic {s.topic} is also produced by {seen[s.topic]!r}"
                    )
                seen[s.topic] = info.name
                t = _Topic(s.topic, event=s.kind == "trigger")
                self._topics[s.topic] = t
                topics.append(t)
            self._device_topics[info.name] = topics
        return infos

    def _make_writer(self, infos: list[DeviceInfo]) -> RecordingWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            writer = RecordingWriter(
                self.path,
                trial=self.trial,
                devices={i.name: i.record() for i in infos},
                overwrite=self.overwrite,
            )
        except FileExistsError:
            raise UsageError(
                f"{self.path}: exists; raw recordings are never replaced (use --overwrite)"
            ) from None
        try:
            for info in infos:
                for s in info.streams:
                    writer.add_stream(
                        s.topic,
                        kind=s.kind,
                        channels=s.channels,
                        units=s.units,
                        nominal_rate_hz=s.nominal_rate_hz,
                    )
        except ValueError as exc:
            writer.abort()
            raise DeviceConfigError(infos[0].name, f"stream description rejected: {exc}") from None
        return writer

    def _close_all(self) -> None:
        for dev in self.devices:
            try:
                dev.close()
            except Exception as exc:  # closing must not hide the real outcome
                self._errors.append(
                    DeviceRuntimeError(dev.name, f"close failed: {exc}", ("driver",))
                )

    def _install_sigint(self):
        if threading.current_thread() is not threading.main_thread():
            return None

        def handler(signum, frame):
            if self._stop.is_set():
                raise KeyboardInterrupt  # second Ctrl-C: give up at once
            self._stop.set()

        return signal.signal(signal.SIGINT, handler)

    def _supervise(self, readers: list[threading.Thread], infos: list[DeviceInfo]) -> bool:
        """Wait for the end, refreshing the status; True when stopped before the sources ended."""
        last_draw = monotonic()
        last_counts = {t: 0 for t in self._topics}
        while True:
            self._stop.wait(min(0.1, self.status_interval_s))
            now = monotonic()
            if self._stop.is_set():
                return not self._errors and not all(d.finished for d in self.devices)
            if not any(r.is_alive() for r in readers):
                return False
            elapsed = (now - self._t0) * self.time_scale
            if self.duration_s is not None and elapsed >= self.duration_s:
                return True
            if self.status is not None and now - last_draw >= self.status_interval_s:
                window = (now - last_draw) * self.time_scale
                self.status.update(elapsed, self._lines(infos, last_counts, window))
                last_counts = {t: s.samples for t, s in self._topics.items()}
                last_draw = now

    def _read_loop(self, dev: Device) -> None:
        try:
            while not self._stop.is_set():
                for block in dev.read(READ_TIMEOUT_S):
                    self._enqueue(block)
                if dev.finished:
                    break
            for block in dev.drain():
                self._enqueue(block)
            dev.stop()
        except ExocompatError as exc:
            self._errors.append(exc)
            self._stop.set()
        except Exception as exc:  # a driver raising anything: name the device, keep the data
            self._errors.append(
                DeviceRuntimeError(dev.name, f"failed while sampling: {exc!r}", ("driver",))
            )
            self._stop.set()

    def _enqueue(self, block: Block) -> None:
        st = self._topics.get(block.topic)
        if st is None:
            raise DeviceRuntimeError(block.topic, "block for a topic no device described")
        seq = st.next_sequence if block.sequence is None else int(block.sequence)
        if seq < st.next_sequence:
            seq = st.next_sequence  # the device restarted its counter: keep numbers increasing
        st.lost += seq - st.next_sequence
        st.next_sequence = seq + (block.n_samples if st.event else 1)
        try:
            self._queue.put_nowait((block, seq))
        except queue.Full:
            st.dropped += 1
            return
        st.blocks += 1
        st.samples += block.n_samples

    def _write_loop(self, writer: RecordingWriter) -> None:
        last_flush = monotonic()
        scale = self.time_scale
        while True:
            try:
                item = self._queue.get(timeout=0.05)
            except queue.Empty:
                item = None
            if item is _STOP or self._quit.is_set():
                return
            if item is not None and not self._errors:
                block, seq = item
                log_ns = max(0, round((block.host_time_s - self._t0) * scale * 1e9))
                try:
                    writer.write_block(
                        block.topic,
                        time_s=block.time_s,
                        data=block.data,
                        valid=block.valid,
                        log_time_ns=log_ns,
                        sequence=seq,
                    )
                except ValueError as exc:
                    self._errors.append(
                        DeviceRuntimeError(block.topic, f"delivered a bad block: {exc}")
                    )
                    self._stop.set()
                else:
                    if self.observer is not None:
                        self.observer.offer(block, log_ns / 1e9)
            now = monotonic()
            if (now - last_flush) * scale >= self.flush_interval_s:
                writer.flush()
                last_flush = now

    # -- figures -----------------------------------------------------------------------------

    def _primary(self, info: DeviceInfo) -> tuple[_Topic, float]:
        for s in info.streams:
            if s.nominal_rate_hz:
                return self._topics[s.topic], float(s.nominal_rate_hz)
        return self._topics[info.streams[0].topic], float(info.nominal_rate_hz)

    def _lines(self, infos, last_counts: dict, window_s: float) -> list[DeviceLine]:
        lines = []
        for info in infos:
            st, nominal = self._primary(info)
            dropped = sum(t.dropped + t.lost for t in self._device_topics[info.name])
            if window_s > 0:
                rate = (st.samples - last_counts.get(st.topic, 0)) / window_s
            else:
                elapsed = (monotonic() - self._t0) * self.time_scale
                rate = st.samples / elapsed if elapsed > 0 else 0.0
            lines.append(DeviceLine(info.name, rate, nominal, st.samples, dropped))
        return lines

    def _stats(self, info: DeviceInfo, elapsed_s: float) -> DeviceStats:
        topics = self._device_topics[info.name]
        st, nominal = self._primary(info)
        return DeviceStats(
            name=info.name,
            blocks=sum(t.blocks for t in topics),
            samples=sum(t.samples for t in topics),
            dropped=sum(t.dropped + t.lost for t in topics),
            rate_hz=st.samples / elapsed_s if elapsed_s > 0 else 0.0,
            nominal_rate_hz=nominal,
        )
