"""Hardware adapters without hardware: UDP robot on loopback, NDI Aurora (fake tracker, the
library's dummy, a fake ndicapy), BTS FREEEMG (a fake BioDAQ SDK), LSL on loopback, C3D import.

Expected values are written out by hand from what the fakes send (mm -> m, frame numbers /
40 Hz, sample index / 1 kHz, thresholds), never taken from the adapters' own output.
"""

from __future__ import annotations

import socket
import sys
import time
import types
import uuid

import numpy as np
import pytest

from pipeline.acquisition import udp
from pipeline.acquisition.bts import FreeEmgDevice, load_biodaq
from pipeline.acquisition.device import (
    DeviceConfigError,
    DeviceConnectionError,
    DriverMissingError,
)
from pipeline.acquisition.ndi import AuroraDevice, parse_tools, pose_row
from pipeline.acquisition.recorder import Recorder
from pipeline.kinds import load_protocol
from pipeline.recording import load_recording

# Rate and model of each device, from the reference protocol as the recorder passes them.
DEVICES = load_protocol("nesm-gamma").devices
ROBOT = dict(rate_hz=DEVICES.robot.rate_hz, model=DEVICES.robot.model)
AURORA = dict(rate_hz=DEVICES.aurora.rate_hz, model=DEVICES.aurora.model)
EMG = dict(rate_hz=DEVICES.emg.rate_hz, model=DEVICES.emg.model)

TRIAL = {
    "subject": "sub-01",
    "condition": "unlocked",
    "task": "abd-frontal",
    "run": "1",
    "protocol": "nesm-gamma",
    "protocol_version": "1.0.0",
}


def _read_until(dev, n_blocks: int, timeout_s: float = 5.0):
    out, t_end = [], time.monotonic() + timeout_s
    while len(out) < n_blocks and time.monotonic() < t_end:
        out += dev.read(0.05)
    return out


# -- robot over UDP --------------------------------------------------------------------------


def test_udp_packet_layout_is_the_documented_one():
    pkt = udp.pack_joints(7, 1.25, range(9))
    assert len(pkt) == 92 and pkt[:4] == b"EXRB" and pkt[4] == 1 and pkt[5] == 1
    assert int.from_bytes(pkt[8:12], "little") == 7
    assert np.frombuffer(pkt[12:20], "<f8")[0] == 1.25
    assert np.frombuffer(pkt[20:], "<f8").tolist() == list(range(9))
    trg = udp.pack_trigger(2, 3.5, 1)
    assert len(trg) == 24 and trg[5] == 2 and trg[20] == 1
    assert udp.unpack(trg) == (2, 2, 3.5, (1,))
    assert udp.unpack(b"junk") is None


def test_udp_robot_on_loopback(tmp_path):
    dev = udp.RobotUdpDevice(0, "127.0.0.1", **ROBOT, serial="R-1")
    info = dev.open()
    port = dev.port
    assert [s.topic for s in info.streams] == ["/robot/joints", "/robot/trigger"]
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    values = np.arange(25 * 9, dtype=np.float64).reshape(25, 9) / 7.0
    try:
        dev.start()
        for i in range(25):  # sample 13 is lost, sample 5 arrives twice
            if i == 13:
                continue
            tx.sendto(udp.pack_joints(1000 + i, 50.0 + i / 100, values[i]), ("127.0.0.1", port))
            if i == 5:
                tx.sendto(udp.pack_joints(1005, 50.05, values[5]), ("127.0.0.1", port))
        tx.sendto(udp.pack_trigger(0, 50.2, 1), ("127.0.0.1", port))
        tx.sendto(b"not a robot packet", ("127.0.0.1", port))
        blocks = _read_until(dev, 3)
        blocks += dev.drain()
    finally:
        tx.close()
        dev.close()
    joints = [b for b in blocks if b.topic == "/robot/joints"]
    trig = [b for b in blocks if b.topic == "/robot/trigger"]
    assert [b.sequence for b in joints] == [0, 1, 2]
    assert [b.n_samples for b in joints] == [10, 10, 5]
    got = np.concatenate([b.data for b in joints])
    valid = np.concatenate(
        [np.ones(b.n_samples, bool) if b.valid is None else b.valid for b in joints]
    )
    assert valid.tolist() == [i != 13 for i in range(25)]
    assert np.array_equal(got[valid], values[np.arange(25) != 13])
    t = np.concatenate([b.time_s for b in joints])
    assert t[12] == 50.12 and abs(t[13] - 50.13) < 1e-9  # the lost sample at its nominal time
    assert len(trig) == 1 and trig[0].time_s.tolist() == [50.2] and trig[0].data[0, 0] == 1
    assert dev.ignored == 1


def test_udp_port_in_use_names_the_port():
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    try:
        dev = udp.RobotUdpDevice(busy.getsockname()[1], "127.0.0.1", **ROBOT)
        with pytest.raises(DeviceConnectionError, match="cannot listen on UDP 127.0.0.1"):
            dev.open()
    finally:
        busy.close()


# -- NDI Aurora ------------------------------------------------------------------------------


class FakeTracker:
    """scikit-surgerynditracker's public API: get_frame, get_tool_descriptions, start/stop, close.

    Frames (port handles 10, 11, 12): each frame is returned twice (polling faster than the
    tracker measures); frame 103 is never returned; tool 12 is out of volume in frame 102.
    """

    def __init__(self, config):
        self.config = config
        self.calls = 0
        self.closed = False
        frames = [100, 100, 101, 101, 102, 102, 104, 104]
        self._frames = iter(frames)

    def get_tool_descriptions(self):
        return [10, 11, 12], [0, 1, 2]

    def start_tracking(self):
        self.tracking = True

    def stop_tracking(self):
        self.tracking = False

    def close(self):
        self.closed = True

    def get_frame(self):
        f = next(self._frames, 104)
        poses, qual = [], []
        for h in (10, 11, 12):
            if h == 12 and f == 102:
                poses.append(np.full((1, 7), np.nan))
                qual.append(np.nan)
            else:  # qw qx qy qz, then x y z in mm
                poses.append(np.array([[1.0, 0.0, 0.0, 0.0, h * 10.0, f * 1.0, -5.0]]))
                qual.append(0.25)
        return [10, 11, 12], [0.0] * 3, [f] * 3, poses, qual


def test_aurora_dedups_frames_and_flags_missing_tools():
    made = []

    def factory(cfg):
        made.append(FakeTracker(cfg))
        return made[-1]

    dev = AuroraDevice(
        "/dev/ttyUSB9", ("SC", "UA", "AM"), tools={"SC": 11, "UA": 10, "AM": 12},
        **AURORA, block_s=0.1, tracker_factory=factory,
    )  # fmt: skip
    info = dev.open()
    cfg = made[0].config
    assert cfg["tracker type"] == "aurora" and cfg["use quaternions"] is True
    assert cfg["smoothing buffer"] == 1 and cfg["serial port"] == "/dev/ttyUSB9"
    assert [s.topic for s in info.streams] == ["/aurora/SC", "/aurora/UA", "/aurora/AM"]
    dev.start()
    blocks = []
    for _ in range(8):
        blocks += dev.read(0.0)
    blocks += dev.drain()
    dev.close()
    assert made[0].closed
    by = {b.topic: b for b in blocks if b.sequence == 0}
    tail = {b.topic: b for b in blocks if b.sequence == 1}
    assert set(by) == set(tail) == {"/aurora/SC", "/aurora/UA", "/aurora/AM"}
    assert len(blocks) == 6
    for b in tail.values():  # frame 104 opens block 1 (drained at the stop)
        assert b.time_s.tolist() == [104 / 40] and b.valid is None
    for b in by.values():  # frames 100, 101, 102, (103 never seen): block 0 of 4 samples
        assert b.n_samples == 4
        assert b.time_s.tolist()[:3] == [100 / 40, 101 / 40, 102 / 40]
        assert b.time_s[3] == 103 / 40
    sc = by["/aurora/SC"]
    assert sc.valid.tolist() == [True, True, True, False]  # frame 103 missing
    assert sc.data[0, :3].tolist() == [0.11, 0.1, -0.005]  # handle 11 -> SC, mm -> m
    assert sc.data[0, 3:].tolist() == [1.0, 0.0, 0.0, 0.0, 0.25]
    am = by["/aurora/AM"]
    assert am.valid.tolist() == [True, True, False, False]  # out of volume in frame 102
    assert np.isnan(am.data[2]).all()
    assert dev.out_of_volume == 1


def test_aurora_tool_map_errors():
    dev = AuroraDevice(
        None, ("SC", "UA", "AM"), tracker_factory=FakeTracker, tools={"SC": 10}, **AURORA
    )
    with pytest.raises(DeviceConfigError, match="no port handle given for UA, AM"):
        dev.open()
    dev = AuroraDevice(
        None, ("SC", "UA", "AM", "CAL"), tracker_factory=FakeTracker, **AURORA
    )  # four sensors, three tools
    with pytest.raises(DeviceConfigError, match="3 tool.* 4 sensors needed"):
        dev.open()
    assert parse_tools("SC=10, UA=0x0B") == {"SC": 10, "UA": 11}
    row, ok = pose_row([0.5, 0.5, 0.5, 0.5, 1000.0, -2000.0, 3.0], 0.1)
    assert ok and row.tolist() == [1.0, -2.0, 0.003, 0.5, 0.5, 0.5, 0.5, 0.1]


def test_aurora_with_the_librarys_dummy_tracker(tmp_path):
    pytest.importorskip("sksurgerynditracker", reason="scikit-surgerynditracker not installed")
    dev = AuroraDevice(None, ("CAL",), tracker_type="dummy", **AURORA)
    with pytest.raises(DeviceConfigError, match="0 tool"):
        dev.open()  # the dummy has no tool without ROM files
    rom = tmp_path / "tool.rom"
    rom.write_bytes(b"\0")
    dev = AuroraDevice(
        None, ("CAL",), tracker_type="dummy", extra_config={"romfiles": [str(rom)]}, **AURORA
    )
    with dev:
        dev.start()
        blocks = dev.read(0.0) + dev.read(0.0) + dev.drain()  # frame 0 twice: one sample
    assert len(blocks) == 1 and blocks[0].n_samples == 1
    assert blocks[0].valid.tolist() == [False]  # the dummy reports NaN poses


@pytest.fixture
def fake_ndicapy(monkeypatch):
    """Replace the ndicapy functions the Aurora path calls: 3 wired tools (0x0A-0x0C)."""
    ndicapy = pytest.importorskip("ndicapy", reason="ndicapi not installed")
    pytest.importorskip("sksurgerynditracker", reason="scikit-surgerynditracker not installed")
    state = {"initialised": set(), "frame": 500, "commands": [], "probe_ok": True}
    handles = [0x0A, 0x0B, 0x0C]
    phsr = {}

    def command(dev, cmd):
        state["commands"].append(cmd)
        if cmd.startswith("PHSR:02"):
            phsr["list"] = [h for h in handles if h not in state["initialised"]]
        elif cmd.startswith("PHSR:03"):
            phsr["list"] = list(handles)
        elif cmd.startswith("PINIT:"):
            state["initialised"].add(int(cmd[6:], 16))
        elif cmd.startswith(("BX", "TX")):
            state["frame"] += 1
        return "OKAY"

    def transform(dev, handle):
        h = handle[0]
        if h == 0x0C and state["frame"] == 502:
            return "MISSING"
        return (1.0, 0.0, 0.0, 0.0, float(h), 2.0 * state["frame"], 3.0, 0.125)

    fns = {
        "ndiProbe": lambda name: ndicapy.NDI_OKAY if state["probe_ok"] else 1,
        "ndiOpen": lambda name: object(),
        "ndiClose": lambda dev: None,
        "ndiCommand": command,
        "ndiGetError": lambda dev: ndicapy.NDI_OKAY,
        "ndiErrorString": lambda e: "fake error",
        "ndiVER": lambda dev, n: "Freeze Tag: AURORA Rev 010\n",
        "ndiGetPHSRNumberOfHandles": lambda dev: len(phsr.get("list", [])),
        "ndiGetPHSRHandle": lambda dev, i: phsr["list"][i],
        "ndiGetBXFrame": lambda dev, handle: state["frame"],
        "ndiGetBXTransform": transform,
    }
    for name, fn in fns.items():
        monkeypatch.setattr(ndicapy, name, fn)
    return state


def test_aurora_through_the_real_library_on_a_fake_ndicapy(fake_ndicapy):
    dev = AuroraDevice("/dev/ttyFAKE", ("SC", "UA", "AM"), **AURORA)
    info = dev.open()
    assert info.extra["port_handles"] == {"SC": 10, "UA": 11, "AM": 12}
    assert info.extra["firmware"] == "AURORA Rev 010"
    dev.start()
    blocks = []
    for _ in range(4):
        blocks += dev.read(0.0)
    dev.stop()
    dev.close()
    assert "TSTART:" in fake_ndicapy["commands"] and "TSTOP:" in fake_ndicapy["commands"]
    by = {b.topic: b for b in blocks}
    am = by["/aurora/AM"]  # frames 501..504, tool 0x0C missing in frame 502
    assert am.time_s.tolist() == [501 / 40, 502 / 40, 503 / 40, 504 / 40]
    assert am.valid.tolist() == [True, False, True, True]
    ua = by["/aurora/UA"]
    assert ua.valid is None and ua.data[:, 0].tolist() == [0.011] * 4
    assert ua.data[:, 1].tolist() == [2 * f / 1000 for f in (501, 502, 503, 504)]


def test_aurora_probe_failure_says_what_to_check(fake_ndicapy):
    fake_ndicapy["probe_ok"] = False
    with pytest.raises(DeviceConnectionError, match=r"/dev/ttyFAKE.*check: serial port name"):
        AuroraDevice("/dev/ttyFAKE", ("SC",), **AURORA).open()


def test_aurora_without_the_library_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "sksurgerynditracker.nditracker", None)
    with pytest.raises(DriverMissingError, match=r"exocompat\[ndi\]"):
        AuroraDevice("/dev/ttyUSB0", ("SC",), **AURORA).open()


# -- BTS FREEEMG (fake BioDAQ SDK) -----------------------------------------------------------


def fake_biodaq(n_probes: int = 6, connected=None, attach_ok: bool = True):
    """A module with the BioDAQ SDK's public names. Channel c of sample n has value
    (c + 1) * 1e-3 + n * 1e-6, except channel 5 (trigger input): 1.0 for 300 <= n < 450.
    Channels deliver their samples in uneven chunks (channel c gets 37 + 11 c per read)."""
    connected = [True] * n_probes if connected is None else connected

    class Status:
        Success = "Success"
        Failed = "Failed"

    class TriggerSource:
        Software = "Software"

    class QueueSink:
        total = 700

        def Init(self):
            self.sent = [0] * 8

        def QueueSize(self, ch):
            return self.total - self.sent[ch]

        def ReadDataBufferByChannel(self, ch):
            n0 = self.sent[ch]
            n1 = min(self.total, n0 + 37 + 11 * ch)
            self.sent[ch] = n1
            n = np.arange(n0, n1)
            if ch == 5:
                vals = ((n >= 300) & (n < 450)).astype(float)
            else:
                vals = (ch + 1) * 1e-3 + n * 1e-6
            return Status.Success, list(vals)

    class View:
        def __init__(self, ok):
            self.Connected = ok
            self.Label = "x"

    class Sinks(list):
        def Add(self, s):
            self.append(s)

        def Clear(self):
            self.clear()

    class BioDAQ:
        SerialNumber = "FE-1234"

        def __init__(self):
            self.Sinks = Sinks()
            self.SensorsView = types.SimpleNamespace(Values=[View(c) for c in connected])
            self.calls = []

        def Attach(self):
            return Status.Success if attach_ok else Status.Failed

        def UpdateStatusInfo(self):
            pass

        def Trigger(self, src):
            self.calls.append(("Trigger", src))

        def Arm(self):
            return Status.Success

        def Start(self):
            return Status.Success

        def Stop(self):
            self.calls.append("Stop")

        def Reset(self):
            pass

        def Dispose(self):
            pass

    return types.SimpleNamespace(
        BioDAQ=BioDAQ, QueueSink=QueueSink, BioDAQExitStatus=Status, TriggerSource=TriggerSource
    )


MUSCLES = ("TD", "MD", "AD", "PD", "PM")


def test_freeemg_channels_trigger_and_sample_clock():
    dev = FreeEmgDevice(MUSCLES, sdk=fake_biodaq(), scale_to_v=1.0, **EMG)
    info = dev.open()
    assert info.serial == "FE-1234" and dev.digital_channel == 5
    dev.start()
    blocks = []
    for _ in range(40):
        blocks += dev.read(0.0)
    blocks += dev.drain()
    dev.close()
    raw = [b for b in blocks if b.topic == "/emg/raw"]
    dig = [b for b in blocks if b.topic == "/emg/digital"]
    assert [b.sequence for b in raw] == list(range(7)) and [b.n_samples for b in raw] == [100] * 7
    t = np.concatenate([b.time_s for b in raw])
    assert np.array_equal(t, np.arange(700) / 1000.0)
    x = np.concatenate([b.data for b in raw])
    n = np.arange(700)[:, None]
    want = ((np.arange(5) + 1) * 1e-3 + n * 1e-6).astype(np.float32)
    assert x.dtype == np.float32 and np.array_equal(x, want)
    level = np.concatenate([b.data for b in dig])[:, 0]
    assert np.flatnonzero(np.diff(level)).tolist() == [299, 449]


def test_freeemg_channel_map_and_errors():
    dev = FreeEmgDevice(("TD", "MD"), channels={"TD": 3, "MD": 1}, digital_channel=5,
                        sdk=fake_biodaq(), **EMG)  # fmt: skip
    dev.open()
    dev.start()
    blocks = []
    for _ in range(40):
        blocks += dev.read(0.0)
    dev.close()
    first = next(b for b in blocks if b.topic == "/emg/raw")
    assert first.data[0].tolist() == [np.float32(4e-3), np.float32(2e-3)]
    off = FreeEmgDevice(
        MUSCLES, sdk=fake_biodaq(connected=[True, True, False, True, True, True]), **EMG
    )
    with pytest.raises(DeviceConfigError, match="probe.* for AD not connected"):
        off.open()
    with pytest.raises(DeviceConnectionError, match=r"Attach failed.*check: receiver USB"):
        FreeEmgDevice(MUSCLES, sdk=fake_biodaq(attach_ok=False), **EMG).open()


def test_biodaq_loader_goes_through_pythonnet(monkeypatch, tmp_path):
    sdk = fake_biodaq()
    refs = []
    clr = types.SimpleNamespace(AddReference=refs.append)
    core = types.ModuleType("BTS.BioDAQ.Core")
    for name in ("BioDAQ", "QueueSink", "BioDAQExitStatus", "TriggerSource"):
        setattr(core, name, getattr(sdk, name))
    monkeypatch.setitem(sys.modules, "clr", clr)
    monkeypatch.setitem(sys.modules, "BTS", types.ModuleType("BTS"))
    monkeypatch.setitem(sys.modules, "BTS.BioDAQ", types.ModuleType("BTS.BioDAQ"))
    monkeypatch.setitem(sys.modules, "BTS.BioDAQ.Core", core)
    (tmp_path / "bts.biodaq.core.dll").write_bytes(b"MZ")
    loaded = load_biodaq(tmp_path)
    assert refs == [str(tmp_path / "bts.biodaq.core.dll")] and loaded.BioDAQ is sdk.BioDAQ
    with pytest.raises(DriverMissingError, match="bts.biodaq.core.dll not found"):
        load_biodaq(tmp_path / "nowhere")
    monkeypatch.setitem(sys.modules, "clr", None)
    with pytest.raises(DriverMissingError, match=r"pythonnet.*exocompat\[bts\]"):
        load_biodaq(tmp_path)


def test_freeemg_recorded_to_a_file(tmp_path):
    path = tmp_path / "emg.mcap"
    dev = FreeEmgDevice(MUSCLES, sdk=fake_biodaq(), **EMG)
    rec = Recorder(path, [dev], trial=TRIAL, duration_s=0.6).run(handle_sigint=False)
    assert rec.finished
    r = load_recording(path)
    emg = r.stream("/emg/raw")
    assert emg.n_samples == 700 and emg.time_s[-1] == 0.699
    assert r.devices["emg"]["serial"] == "FE-1234"


# -- Lab Streaming Layer ---------------------------------------------------------------------


def _lsl_outlet(pylsl, stype: str, labels, unit: str | None, n: int | None = None):
    """(stream name, outlet) of a loopback LSL stream at 1000 Hz whose channels carry
    ``labels`` and, unless None, ``<unit>``."""
    name = f"exocompat-test-{uuid.uuid4().hex[:8]}"
    info = pylsl.StreamInfo(name, stype, n or len(labels), 1000.0, "float32", name)
    chans = info.desc().append_child("channels")
    for m in labels:
        ch = chans.append_child("channel")
        ch.append_child_value("label", m)
        if unit is not None:
            ch.append_child_value("unit", unit)
    return name, pylsl.StreamOutlet(info, chunk_size=50)


def _lsl_open(name: str):
    from pipeline.acquisition.lsl import LslDevice

    dev = LslDevice(name, resolve_timeout_s=5.0)
    try:
        return dev, dev.open()
    except DeviceConnectionError as exc:
        pytest.skip(f"LSL discovery does not work here: {exc}")


def test_lsl_stream_on_loopback():
    """An EMG stream in mV: recorded in V (values x 1e-3, as the XDF importer scales them),
    on the host's de-jittered LSL clock."""
    pylsl = pytest.importorskip("pylsl", reason="pylsl not installed")
    name, outlet = _lsl_outlet(pylsl, "EMG", MUSCLES, "mV")
    dev, dinfo = _lsl_open(name)
    try:
        assert dinfo.name == "emg" and dinfo.streams[0].topic == "/emg/raw"
        assert dinfo.streams[0].channels == MUSCLES
        assert dinfo.streams[0].units == ("V",) * len(MUSCLES)
        dev.start()
        time.sleep(0.2)  # let the inlet connect before samples are pushed
        values = (np.arange(300 * 5).reshape(300, 5) * 1e-1).astype(np.float32)  # mV
        t_push = pylsl.local_clock()
        for i in range(0, 300, 50):  # at the nominal rate: 50 samples every 50 ms
            outlet.push_chunk(values[i : i + 50].tolist())
            time.sleep(0.05)
        blocks = _read_until(dev, 3, timeout_s=5.0)
    finally:
        dev.close()
        del outlet
    got = np.concatenate([b.data for b in blocks])
    want = np.float32(values.astype(np.float64) * 1e-3)
    assert got.dtype == np.float32 and np.array_equal(got, want[: got.shape[0]])
    assert got.shape[0] == 300
    t = np.concatenate([b.time_s for b in blocks])  # the host's LSL clock, de-jittered
    assert np.all(np.diff(t) > 0) and t_push - 1.0 < t[0] < t[-1] < pylsl.local_clock()


@pytest.mark.parametrize("unit", ["counts", None])
def test_lsl_emg_not_in_volts_is_refused_in_one_line(unit):
    """EMG in counts, or with no <unit>, is never labelled V: open() refuses, naming the
    stream, the channel and the unit."""
    pylsl = pytest.importorskip("pylsl", reason="pylsl not installed")
    name, outlet = _lsl_outlet(pylsl, "EMG", MUSCLES, unit)
    try:
        with pytest.raises(DeviceConfigError) as err:
            _lsl_open(name)
    finally:
        del outlet
    (line,) = str(err.value).splitlines()
    assert name in line and f"EMG channel {MUSCLES[0]!r}" in line
    assert repr(unit or "not given") in line and "not V, mV or µV" in line


def test_lsl_units_of_other_streams():
    """A stream of no exocompat type keeps the unit it states (was ""); a pose stream in mm
    is refused (the recording's pose is in m)."""
    pylsl = pytest.importorskip("pylsl", reason="pylsl not installed")
    from pipeline.recording.schema import POSE_CHANNELS

    name, outlet = _lsl_outlet(pylsl, "EEG", ("C3", "C4"), "uV")
    try:
        dev, dinfo = _lsl_open(name)
        dev.close()
        assert dinfo.streams[0].topic == f"/lsl/{name}" and dinfo.streams[0].units == ("uV",) * 2
    finally:
        del outlet
    name, outlet = _lsl_outlet(pylsl, "Pose", POSE_CHANNELS, "mm")
    try:
        with pytest.raises(DeviceConfigError, match=r"channel 'x': unit 'mm', /aurora/.* in m"):
            _lsl_open(name)
    finally:
        del outlet


def test_lsl_missing_stream_names_what_to_check():
    pytest.importorskip("pylsl", reason="pylsl not installed")
    from pipeline.acquisition.lsl import LslDevice

    with pytest.raises(DeviceConnectionError, match=r"no LSL stream named .*check: the sending"):
        LslDevice(f"absent-{uuid.uuid4().hex[:8]}", resolve_timeout_s=0.2).open()


# -- C3D import ------------------------------------------------------------------------------


def test_c3d_import(tmp_path):
    ezc3d = pytest.importorskip("ezc3d", reason="ezc3d not installed")
    from pipeline.importers.c3d import read_c3d
    from pipeline.importers.common import maps_by_format, write_trial

    n_frames, per_frame = 20, 10  # 100 Hz points, 1 kHz analogs
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = ()
    c["parameters"]["ANALOG"]["RATE"]["value"] = [1000]
    labels = ("EMG1 TD", "EMG2 MD", "EMG3 AD", "EMG4 PD", "EMG5 PM", "Trigger")
    c["parameters"]["ANALOG"]["LABELS"]["value"] = labels
    c["parameters"]["ANALOG"]["UNITS"]["value"] = ("mV",) * 5 + ("V",)
    n = n_frames * per_frame
    analogs = np.zeros((1, 6, n))
    for j in range(5):
        analogs[0, j] = (j + 1) * 0.25 + np.arange(n) * 0.001  # mV
    analogs[0, 5, 50:120] = 5.0
    c["data"]["points"] = np.zeros((4, 0, n_frames))
    c["data"]["analogs"] = analogs
    src = tmp_path / "emg.c3d"
    c.write(str(src))
    out = tmp_path / "t.mcap"
    write_trial(out, TRIAL, [read_c3d(src, maps_by_format([])["c3d"], MUSCLES)], ())
    rec = load_recording(out)
    emg = rec.stream("/emg/raw")
    assert emg.channels == MUSCLES and emg.n_samples == n
    assert np.allclose(emg.data[:, 2], (0.75 + np.arange(n) * 0.001) * 1e-3, rtol=1e-6)
    assert np.allclose(emg.time_s, np.arange(n) / 1000.0, atol=1e-12)
    level = rec.stream("/emg/digital").data[:, 0]
    assert np.flatnonzero(level).tolist() == list(range(50, 120))
