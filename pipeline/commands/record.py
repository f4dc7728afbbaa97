"""Record one trial from live, simulated or replayed devices into a study folder.

Devices: ``sim`` (the synthetic generator's forward model for the subject, condition and task),
``replay:FILE`` (a recorded trial's streams), ``ndi[:PORT]`` (NDI Aurora), ``bts`` (BTS FREEEMG
via the BioDAQ SDK), ``lsl:NAME`` (a Lab Streaming Layer stream), ``udp:[HOST:]PORT`` (the
robot's UDP packets). The trial is written to STUDY/sub-XX/<BIDS name>.mcap, a chunk at least
every second; Ctrl-C stops cleanly and finishes the file. Simulated and replayed devices run in
real time or --speed N times faster.

Exit codes: 0 recorded; 1 recorded with dropped blocks, or a device failed mid-trial (the file
is left unfinished and reads as recovered); 2 usage, protocol or device set-up error.
"""

from __future__ import annotations

import math
import sys
import tomllib
from pathlib import Path

from pipeline.core import toml_write
from pipeline.core.errors import UsageError
from pipeline.recording.writer import trial_metadata

HELP = "record one trial from devices (sim, replay:FILE, ndi, bts, lsl:NAME, udp:PORT)"
RECORDER = "exocompat-record/1"


def add_arguments(parser) -> None:
    parser.add_argument("--protocol", required=True, help="protocol name or TOML file")
    parser.add_argument("--subject", required=True, help="subject label, e.g. sub-01")
    parser.add_argument("--condition", default="", help="baseline, unlocked or locked (tasks)")
    parser.add_argument("--task", required=True, help="abd-frontal, ..., cor, calib, mvc-TD")
    parser.add_argument("--run", default="1", help="repetition number of the trial (default 1)")
    parser.add_argument(
        "--devices",
        nargs="+",
        required=True,
        metavar="DEVICE",
        help="sim | replay:FILE | ndi[:PORT] | bts | lsl:NAME | udp:[HOST:]PORT",
    )
    parser.add_argument("--out", required=True, help="study folder")
    parser.add_argument(
        "--speed", type=float, default=1.0, help="playback speed of sim/replay devices (1)"
    )
    parser.add_argument("--duration", type=float, default=None, help="stop after S trial seconds")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing trial file")
    parser.add_argument("--quiet", action="store_true", help="no live status")
    parser.add_argument(
        "--foxglove",
        action="store_true",
        help="publish the live view (docs/view.md) on a Foxglove WebSocket server",
    )
    parser.add_argument("--host", default="127.0.0.1", help="Foxglove server address")
    parser.add_argument("--port", type=int, default=8765, help="Foxglove server port")
    g = parser.add_argument_group("sim")
    g.add_argument("--cohort", default=None, help="cohort spec (default paper-cohort.toml)")
    g.add_argument("--seed", type=int, default=1, help="master seed of the simulation (1)")
    g = parser.add_argument_group("ndi (NDI Aurora)")
    g.add_argument("--ndi-port", default=None, help="serial port, e.g. /dev/ttyUSB0 or COM3")
    g.add_argument("--ndi-tools", default=None, help="sensor=port-handle map, e.g. SC=10,UA=11")
    g = parser.add_argument_group("bts (BTS FREEEMG)")
    g.add_argument("--bts-sdk", default=None, help="folder of the BioDAQ SDK DLLs")
    g.add_argument("--bts-channels", default=None, help="muscle=SDK channel, e.g. TD=0,MD=1")
    g.add_argument("--bts-digital-channel", type=int, default=None, help="trigger input channel")
    g.add_argument("--bts-scale", type=float, default=1.0, help="SDK value -> V factor (1)")
    g = parser.add_argument_group("lsl")
    g.add_argument("--lsl-timeout", type=float, default=5.0, help="s to look for the stream")


def run(args) -> int:
    from pipeline.acquisition.playback import PlaybackDevice
    from pipeline.acquisition.recorder import Recorder
    from pipeline.acquisition.status import LiveStatus
    from pipeline.config.layout import TrialId, check_inside
    from pipeline.core.labels import parse_run, subject_problem
    from pipeline.kinds import load_protocol
    from pipeline.kinds.shoulder.devices import Options, build_devices
    from pipeline.kinds.trials import check_trial

    if (why := subject_problem(args.subject)) is not None:  # before the protocol is read
        raise UsageError(f"--subject: {why}")
    if not (args.speed > 0 and math.isfinite(args.speed)):
        raise UsageError(f"--speed must be a finite number > 0, got {args.speed:g}")
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise UsageError(
            f"--duration must be a finite number of seconds > 0, got {args.duration:g}"
        )
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a folder (give the study folder)")
    protocol = load_protocol(args.protocol)
    trial = TrialId(args.subject, args.task, args.condition)
    run = parse_run(args.run)
    check_trial(protocol, trial, run, lambda key: f"--{key}")
    opt = Options(
        speed=args.speed,
        cohort=args.cohort,
        seed=args.seed,
        ndi_port=args.ndi_port,
        ndi_tools=args.ndi_tools,
        bts_sdk=args.bts_sdk,
        bts_channels=args.bts_channels,
        bts_digital_channel=args.bts_digital_channel,
        bts_scale=args.bts_scale,
        lsl_timeout=args.lsl_timeout,
    )
    devices, paced = build_devices(args.devices, protocol, trial, opt)
    live = any(not isinstance(d, PlaybackDevice) for d in devices)
    if args.speed != 1.0 and live:
        raise UsageError("--speed applies to sim/replay devices only; live devices run at 1")
    out = Path(args.out)
    path = trial.path(out)
    check_inside(out, path)
    meta = trial_metadata(trial, run, protocol, **{**opt.tags, "recorder": RECORDER})
    note = _study_file(out, protocol.name, trial.subject)
    server = observer = None
    if args.foxglove:
        from pipeline.acquisition.device import import_driver
        from pipeline.kinds.shoulder.view.live import LiveObserver

        fox = import_driver("foxglove", "foxglove", "viewer", "foxglove-sdk")
        server = fox.start_server(host=args.host, port=args.port, name="exocompat record")
        print(f"record: Foxglove server on ws://{args.host}:{server.port}", file=sys.stderr)
        observer = LiveObserver(
            path, meta, warn=lambda line: print(f"record: {line}", file=sys.stderr)
        )
    recorder = Recorder(
        path,
        devices,
        trial=meta,
        time_scale=args.speed if paced else 1.0,
        duration_s=args.duration,
        status=LiveStatus(quiet=args.quiet),
        overwrite=args.overwrite,
        observer=observer,
    )
    try:
        result = recorder.run()
    finally:
        if server is not None:
            server.stop()
    how = "stopped" if result.interrupted else "recorded"
    print(
        f"record: {how} {result.elapsed_s:.1f} s to {path} "
        f"({result.dropped} dropped block(s), {result.cpu_s:.1f} s CPU)",
        file=sys.stderr,
    )
    if note:
        print(f"record: note: {note}", file=sys.stderr)
    return 1 if result.dropped else 0


def _study_file(out: Path, protocol: str, subject: str) -> str:
    """Create STUDY/study.toml if absent, add the subject to one the recorder wrote; else a note."""
    from pipeline.core.atomic import write_text

    path = out / "study.toml"
    if not path.exists():
        out.mkdir(parents=True, exist_ok=True)
        write_text(path, _study_text(out.name, protocol, [subject]))
        return ""
    try:
        table = tomllib.loads(path.read_text("utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UsageError(f"{path}: cannot be read ({exc})") from None
    study = table.get("study", {})
    if study.get("protocol") not in (None, protocol):
        raise UsageError(
            f"{path}: the study uses protocol {study.get('protocol')!r}, not {protocol!r}"
        )
    subjects = list(study.get("subjects", []))
    if subject in subjects:
        return ""
    if table.get("acquisition", {}).get("recorder") == RECORDER and set(table) <= {
        "study",
        "acquisition",
    }:
        write_text(path, _study_text(study.get("name", out.name), protocol, subjects + [subject]))
        return ""
    return f"{subject} is not listed in {path}; add it to study.subjects to analyse it"


def _study_text(name: str, protocol: str, subjects: list[str]) -> str:
    study = {"name": name, "protocol": protocol, "subjects": sorted(subjects)}
    return toml_write.dumps({"study": study, "acquisition": {"recorder": RECORDER}})
