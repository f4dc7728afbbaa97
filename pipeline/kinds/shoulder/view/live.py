"""The view's channels published live, block by block, while a trial plays or records.

``LiveView.feed(block, wall_s)`` turns each device block into the same messages as the file
(``pipeline.kinds.shoulder.view.publish``): robot links and CoR, the tracker frame, sensors and GH, the upper
arm, θ_lb, ΔP, CoR error, EMG envelopes, the trigger. Log times run on the trial's wall clock
(``wall_s``: host receive time since the start, times the playback speed).

Clocks: the reference device (the robot with the robot, else the EMG) is placed on the wall
clock by its first block; every other device by its own block arrival (the wall clock) until
a live sync estimate exists, then by that estimate mapped through the reference:
- EMG -> robot: the trigger's rising edges against the EMG digital input (``sync.sync_trigger``),
  re-estimated at every new edge;
- tracker -> robot: the abrupt movement (the analysis' own ``sync_abrupt_movement`` settings),
  tried once the robot has run past the sync search window and correlation reach.
Without the robot the tracker stays on the wall clock (its EMG-burst sync needs the whole
envelope of the sync window; the file view has it). ΔP live is relative to the first sample
shown (no cycles exist before the trial ends); EMG envelopes are computed over the last
seconds and shown half a second late, where the zero-phase filters have settled.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.config.layout import TrialId, recording_trial
from pipeline.core.errors import StageError
from pipeline.kinds.shoulder import trial as analysis
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.view import channels as ch
from pipeline.kinds.shoulder.view.publish import ViewChannels
from pipeline.kinds.shoulder.view.series import EMG_VIEW_RATE_HZ
from pipeline.robot.model import cached_device_model
from pipeline.stages import angles, calibrate, ghfit, sync
from pipeline.stages.emg_cycles import normalise_to_mvc
from pipeline.stages.emg_filters import emg_envelope

#: EMG seconds the live envelope is computed over, and how late (s) it is shown.
EMG_WINDOW_S = 3.0
EMG_SETTLE_S = 0.5


@dataclass
class _Buffer:
    """Samples of one topic so far: times (s, device clock) and values, in blocks; with
    ``keep_s`` only the blocks of the last ``keep_s`` seconds are kept (a live trial is long)."""

    keep_s: float | None = None
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)

    def add(self, t: np.ndarray, x: np.ndarray) -> None:
        self.t.append(np.asarray(t, float))
        self.x.append(np.asarray(x))
        if self.keep_s is not None:
            while len(self.t) > 1 and self.t[0][-1] < self.t[-1][-1] - self.keep_s:
                del self.t[0], self.x[0]

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.t:
            return np.empty(0), np.empty((0, 0))
        if len(self.t) > 1:  # keep one array: later calls are cheap
            self.t, self.x = [np.concatenate(self.t)], [np.concatenate(self.x)]
        return self.t[0], self.x[0]


def level_changes_with_previous(t: np.ndarray, level: np.ndarray, last: float | None):
    """The samples of a digital block where the level changes, each with the sample before it
    (so ``sync.rising_edges`` finds the same edges), given the previous block's last level."""
    prev = np.concatenate([[level[0] if last is None else last], level[:-1]])
    k = np.flatnonzero(level != prev)
    idx = np.unique(np.concatenate([k - 1, k]))
    idx = idx[idx >= 0]
    return t[idx], level[idx]


class LiveView:
    """Derived view channels of one trial from its device blocks (see the module docstring).

    channels: topic -> channel names of every stream; calib, gh, mvc_v: the subject's tracker
    calibration, GH fit and MVCs (V) where known (None / empty: those channels are left out).
    """

    def __init__(
        self,
        protocol: Protocol,
        trial: TrialId,
        view: ViewChannels,
        channels: dict[str, tuple[str, ...]],
        *,
        calib: calibrate.TrackerCalibration | None = None,
        gh: ghfit.SphereFit | None = None,
        mvc_v: dict[str, float] | None = None,
    ):
        self.p, self.trial, self.view, self.channels = protocol, trial, view, channels
        self.calib, self.gh, self.mvc_v = calib, gh, dict(mvc_v or {})
        self.robot = trial.condition in protocol.robot_conditions
        self.model = cached_device_model(str(protocol.robot_model_path)) if self.robot else None
        self.ref_to_wall: float | None = None  # wall = reference time + ref_to_wall (s)
        self.syncs: dict[str, sync.SyncResult] = {}
        self._tried_abrupt = 0
        self._emg_edges = 0  # robot trigger edges the EMG sync was last estimated from
        self._cor_pending: list[tuple] = []  # tracker samples waiting for the robot's CoR
        self.buffers: dict[str, _Buffer] = {}
        self._first = {}  # ΔP origin per quantity
        self._emg_shown = -np.inf
        self._scene_done = False
        self.n_blocks = 0

    # -- clocks -------------------------------------------------------------------------------
    def _ref_device(self) -> str:
        return "robot" if self.robot else "emg"

    @staticmethod
    def _device(topic: str) -> str:
        return topic.strip("/").split("/")[0]

    def _wall(self, device: str, t: np.ndarray, wall_s: float) -> np.ndarray:
        """Wall-clock times (s) of device samples ``t`` from a block received at ``wall_s``."""
        if device == self._ref_device():
            if self.ref_to_wall is None:
                self.ref_to_wall = wall_s - float(t[-1])
            return t + self.ref_to_wall
        res = self.syncs.get(device)
        if res is not None and self.ref_to_wall is not None:
            return sync.to_reference_time(res, t) + self.ref_to_wall
        return wall_s - (float(t[-1]) - t)

    def _ns(self, t_wall: np.ndarray) -> np.ndarray:
        return np.maximum(0, np.round(np.asarray(t_wall) * 1e9)).astype(np.int64)

    # -- entry point --------------------------------------------------------------------------
    def feed(self, block, wall_s: float) -> None:
        """Publish what ``block`` (an acquisition ``Block``) adds; ``wall_s`` its log time (s)."""
        if block.n_samples == 0:
            return
        self.n_blocks += 1
        d = self.p.devices
        topic = block.topic
        self._buffer(topic, block)
        if not self._scene_done:
            self._scene(wall_s)
        if topic == d.robot.joints_topic and self.robot:
            self._robot(block, wall_s)
            self._try_tracker_sync(wall_s)
        elif topic == d.robot.trigger_topic and self.robot:
            self._trigger(block, wall_s, "robot")
            self._try_emg_sync(wall_s)
        elif topic.startswith(d.aurora.topic_prefix):
            self._sensor(topic.removeprefix(d.aurora.topic_prefix), block, wall_s)
        elif topic == d.emg.digital_topic:
            if self.robot:
                self._try_emg_sync(wall_s)
            else:
                self._trigger(block, wall_s, "emg")
        elif topic == d.emg.raw_topic:
            self._emg(wall_s)

    def _buffer(self, topic: str, block) -> None:
        """Keep what the live estimates need: the whole start of the robot and UA streams until
        the tracker sync is found, the digital input's level changes, the last EMG seconds."""
        d = self.p.devices
        if topic == d.emg.digital_topic:
            buf = self.buffers.setdefault(topic, _Buffer())
            last = float(buf.x[-1][-1, 0]) if buf.x and len(buf.x[-1]) else None
            t, level = level_changes_with_previous(block.time_s, block.data[:, 0], last)
            buf.add(np.append(t, block.time_s[-1]), np.append(level, block.data[-1, 0])[:, None])
            return
        if topic == d.emg.raw_topic:
            keep = EMG_WINDOW_S + 1.0
        elif topic in (d.robot.joints_topic, d.aurora.topic(d.aurora.arm_sensor)):
            keep = None if self._tracker_sync_pending() else 2.0
        elif topic == d.robot.trigger_topic:
            keep = None
        else:
            return
        buf = self.buffers.setdefault(topic, _Buffer(keep))
        buf.keep_s = keep
        buf.add(block.time_s, block.data)

    def _tracker_sync_pending(self) -> bool:
        return self.robot and "aurora" not in self.syncs and self._tried_abrupt < 3

    def _scene(self, wall_s: float) -> None:
        t = int(self._ns(wall_s))
        if self.robot:
            self.view.robot_joints(self.model, t)
        radius = None if self.gh is None else self.gh.radius_m
        self.view.marker_scene(t, radius, self.p.devices.aurora.trunk_sensor, self.robot)
        self._scene_done = True

    # -- robot --------------------------------------------------------------------------------
    def _q(self, block) -> np.ndarray:
        names = self.channels[block.topic]
        return np.column_stack([block.data[:, names.index(j)] for j in self.model.joint_names])

    def _robot(self, block, wall_s: float) -> None:
        q = self._q(block)
        t_wall = self._wall("robot", block.time_s, wall_s)
        names = self.channels[block.topic]
        cor = analysis.robot_cor(self.model, lambda j: block.data[:, names.index(j)], self.p)
        self.buffers.setdefault("cor", _Buffer(5.0)).add(block.time_s, cor)
        self._cor_error()
        t_ns = self._ns(t_wall)
        self.view.robot_frames(self.model, t_ns, q, cor)
        enc = {
            s: block.data[:, names.index(c)]
            for s, c in zip(
                angles.ENCODER_ANGLES, self.p.devices.robot.limb_angle_joints, strict=True
            )
        }
        theta = angles.limb_angle_from_encoders(self.trial.task, **enc)
        for t, tn, th in zip(block.time_s, t_ns, theta, strict=True):
            self.view.plot(ch.TOPIC_THETA, int(tn), t, deg=np.rad2deg(th), cycle=0, excluded=0)

    def _trigger(self, block, wall_s: float, device: str) -> None:
        t_ns = self._ns(self._wall(device, block.time_s, wall_s))
        for t, tn, level in zip(block.time_s, t_ns, block.data[:, 0], strict=True):
            self.view.plot(ch.TOPIC_TRIGGER, int(tn), t, level=level)

    def _try_emg_sync(self, wall_s: float) -> None:
        d = self.p.devices
        trig, dig = self.buffers.get(d.robot.trigger_topic), self.buffers.get(d.emg.digital_topic)
        if trig is None or dig is None:
            return
        tt, tl = trig.arrays()
        edges = np.unique(tt[tl[:, 0] >= self.p.sync.trigger_threshold])
        if len(edges) == 0 or len(edges) == self._emg_edges:
            return
        dt, dl = dig.arrays()
        try:
            res = sync.sync_trigger(
                edges,
                dt,
                dl[:, 0],
                threshold=self.p.sync.trigger_threshold,
                pair_tolerance_s=self.p.sync.pair_tolerance_s,
            )
        except StageError:
            return  # the EMG side of the edge has not arrived yet: tried again
        self._emg_edges = len(edges)
        first = "emg" not in self.syncs
        self.syncs["emg"] = res
        if first:
            self.view.message(
                int(self._ns(wall_s)), f"EMG synchronised: offset {res.offset_s:.4f} s"
            )

    def _try_tracker_sync(self, wall_s: float) -> None:
        """The abrupt-movement sync once the robot has run past its reach (a few tries)."""
        if not self._tracker_sync_pending():
            return
        s, m, d = self.p.sync, self.p.movement, self.p.devices
        robot = self.buffers[d.robot.joints_topic]
        reach = m.sync_event_window_s[1] + s.window_s + s.max_lag_s + 1.0 + self._tried_abrupt
        if robot.t[-1][-1] - robot.t[0][0] < reach:  # no concatenation until then
            return
        self._tried_abrupt += 1
        ua = self.buffers.get(d.aurora.topic(d.aurora.arm_sensor))
        if ua is None:
            self.view.message(
                int(self._ns(wall_s)), "tracker sync not yet: no UA samples", "Warning"
            )
            return
        rt, rq = robot.arrays()
        ut, ux = ua.arrays()
        names = self.channels[d.robot.joints_topic]
        cols = [names.index(j) for j in d.robot.sync_joints]
        try:
            res = analysis._abrupt(
                self.p,
                rt,
                sync.joint_speed(rt, rq[:, cols]),
                ut,
                sync.angular_speed(ut, ux[:, 3:7]),
                delay_s=0.0,
                smooth_s=s.smooth_s,
            )
        except StageError as exc:
            self.view.message(int(self._ns(wall_s)), f"tracker sync not yet: {exc}", "Warning")
            return
        self.syncs["aurora"] = res
        self.view.message(
            int(self._ns(wall_s)), f"tracker synchronised: offset {res.offset_s:.4f} s"
        )

    # -- tracker ------------------------------------------------------------------------------
    def _sensor(self, name: str, block, wall_s: float) -> None:
        a = self.p.devices.aurora
        p_s, q_s = block.data[:, 0:3], block.data[:, 3:7]
        if block.valid is not None:
            p_s = np.where(block.valid[:, None], p_s, np.nan)
        t_wall = self._wall("aurora", block.time_s, wall_s)
        t_ns = self._ns(t_wall)
        base = self.model.base_frame if self.robot else "O"
        T_S_O = None if self.calib is None else self.calib.T_S_O
        gh_am = None if self.gh is None else self.gh.center_m
        self.view.tracker_frames(t_ns, base, T_S_O, {name: (p_s, q_s)}, a.acromion_sensor, gh_am)
        if T_S_O is None:
            return
        p_o, _ = calibrate.poses_to_frame_o(T_S_O, p_s, q_s)
        self.buffers.setdefault(f"o:{name}", _Buffer(2.0)).add(block.time_s, p_o)
        if name == a.trunk_sensor:
            self._delta(ch.TOPIC_DELTA_TRK, block.time_s, t_ns, p_o)
        if name != a.acromion_sensor or gh_am is None:
            return
        p_gh = ghfit.gh_trajectory(T_S_O, p_s, q_s, gh_am)
        self._delta(ch.TOPIC_DELTA_GH, block.time_s, t_ns, p_gh)
        ua = self.buffers.get(f"o:{a.arm_sensor}")
        if ua is not None:
            ut, ux = ua.arrays()
            k = np.clip(np.searchsorted(ut, block.time_s), 0, len(ut) - 1)
            same = ut[k] == block.time_s
            for i in np.flatnonzero(same):
                self.view.upper_arm(int(t_ns[i]), base, p_gh[i], ux[k[i]])
        if self.robot and self.ref_to_wall is not None:
            self._cor_pending.append((t_wall - self.ref_to_wall, t_ns, block.time_s, p_gh))
            self._cor_error()

    def _cor_error(self) -> None:
        """CoR - P_GH at the tracker samples the robot has reached (the CoR interpolated at
        their reference times); later samples wait for the next robot block."""
        if "cor" not in self.buffers or not self._cor_pending:
            return
        ct, cx = self.buffers["cor"].arrays()
        t_ref = np.concatenate([x[0] for x in self._cor_pending])
        t_ns, t_dev, p_gh = (np.concatenate([x[i] for x in self._cor_pending]) for i in (1, 2, 3))
        ready = t_ref <= ct[-1]
        self._cor_pending = [(t_ref[~ready], t_ns[~ready], t_dev[~ready], p_gh[~ready])]
        cor = np.column_stack(
            [np.interp(t_ref[ready], ct, cx[:, j], np.nan, np.nan) for j in range(3)]
        )
        err = (cor - p_gh[ready]) * 1e3
        for t, tn, e in zip(t_dev[ready], t_ns[ready], err, strict=True):
            if np.all(np.isfinite(e)):
                self.view.plot(
                    ch.TOPIC_COR_ERROR, int(tn), t, x_mm=e[0], y_mm=e[1], z_mm=e[2],
                    norm_mm=np.linalg.norm(e),
                )  # fmt: skip

    def _delta(self, topic: str, t, t_ns, p: np.ndarray) -> None:
        for tt, tn, v in zip(t, t_ns, p, strict=True):
            if not np.all(np.isfinite(v)):
                continue
            origin = self._first.setdefault(topic, v)
            d = (v - origin) * 1e3
            self.view.plot(topic, int(tn), tt, x_mm=d[0], y_mm=d[1], z_mm=d[2])

    # -- EMG ----------------------------------------------------------------------------------
    def _emg(self, wall_s: float) -> None:
        e = self.p.devices.emg
        buf = self.buffers[e.raw_topic]
        t, x = buf.arrays()
        muscles = [m for m in self.channels[e.raw_topic] if m in self.mvc_v]
        if not muscles or t[-1] - max(self._emg_shown, t[0]) < 0.2 + EMG_SETTLE_S:
            return
        keep = t >= t[-1] - EMG_WINDOW_S
        if keep.sum() < 3 * e.rate_hz * self.p.emg.envelope_window_s:
            return
        tw, xw = t[keep], x[keep].astype(np.float64)
        env = emg_envelope(tw, xw, e.rate_hz, self.p.emg, (), np.ones(len(tw), bool))
        step = max(1, int(np.ceil(e.rate_hz / EMG_VIEW_RATE_HZ)))
        idx = np.arange(0, len(tw), step)
        show = idx[(tw[idx] > self._emg_shown) & (tw[idx] <= tw[-1] - EMG_SETTLE_S)]
        if not len(show):
            return
        names = list(self.channels[e.raw_topic])
        t_ns = self._ns(self._wall("emg", tw, wall_s)[show])
        pct = {
            m: normalise_to_mvc(env.envelope[show, names.index(m)], self.mvc_v[m]) for m in muscles
        }
        for k, (tt, tn) in enumerate(zip(tw[show], t_ns, strict=True)):
            self.view.plot(ch.TOPIC_EMG, int(tn), tt, **{m: pct[m][k] for m in muscles})
        self._emg_shown = float(tw[show[-1]])


def live_view(source, channels: dict[str, tuple[str, ...]], context=None, warn=print):
    """A ``LiveView`` of the trial ``source`` (anything with ``.path`` and the ``.trial``
    metadata: a Recording, a replay's FileTrial, a recording being written), or None when it
    is not a task trial of the reference protocol. The subject's calib, cor and mvc trials are
    read from beside it (``pipeline.kinds.shoulder.view.inputs``) where they exist; ``warn`` gets one line
    saying what is left out when they do not."""
    from pipeline.core.errors import ExocompatError
    from pipeline.kinds.shoulder.view.inputs import find_protocol, view_inputs

    try:
        protocol = find_protocol(source, None)
    except ExocompatError as exc:
        warn(f"no derived view channels: {exc}")
        return None
    trial = recording_trial(source.path.name, source.trial)
    if not trial.condition:
        return None
    calib = gh = None
    mvc: dict[str, float] = {}
    try:
        inputs = view_inputs(source, protocol, None, trial)
        calib, gh, mvc = inputs.calibration, inputs.gh, inputs.mvc_v
    except ExocompatError as exc:
        warn(f"view without the tracker calibration and GH centre: {exc}")
    muscles = [m for m in protocol.devices.emg.muscles if m in mvc]
    view = ViewChannels(context, muscles)
    return LiveView(protocol, trial, view, channels, calib=calib, gh=gh, mvc_v=mvc)


class LiveObserver:
    """The live view of a trial being recorded, fed from the recorder's writer thread.

    ``start(infos)`` (the opened devices) builds the ``LiveView``; ``offer(block, wall_s)``
    hands a written block over without blocking (a full queue drops it from the view, never
    from the recording); ``close()`` drains the queue and ends the view's thread.
    """

    QUEUE_BLOCKS = 2000

    def __init__(self, path, trial: dict[str, str], warn=print):
        import queue
        from types import SimpleNamespace

        self._source = SimpleNamespace(path=Path(path), trial=dict(trial))
        self._warn = warn
        self._queue: queue.Queue = queue.Queue(maxsize=self.QUEUE_BLOCKS)
        self._thread: threading.Thread | None = None
        self.view: LiveView | None = None
        self.dropped = 0

    def start(self, infos) -> None:
        channels = {s.topic: s.channels for info in infos for s in info.streams}
        self.view = live_view(self._source, channels, warn=self._warn)
        if self.view is not None:
            self._thread = threading.Thread(target=self._run, name="exocompat-view", daemon=True)
            self._thread.start()

    def offer(self, block, wall_s: float) -> None:
        import queue

        if self._thread is None:
            return
        try:
            self._queue.put_nowait((block, wall_s))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self.view.feed(*item)
            except Exception as exc:  # a view fault must never stop the recording
                self._warn(f"live view stopped: {exc!r}")
                return

    def close(self) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout=10.0)
            self._thread = None
