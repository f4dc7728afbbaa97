"""See one task trial in 3D: an MCAP file of Foxglove's standard schemas (docs/view.md).

exocompat view TRIAL.mcap --out VIEW.mcap [--results OUT] writes the robot's link frames (DH
model and encoders), the tracker frame placed by the calibration, the sensors and the GH centre
on the reference clock (the trial's sync applied), the passive chain's centre of rotation,
scene entities (robot, upper arm, GH sphere, CoR, trunk axes), Plot channels (θ_lb, ΔP_GH,
ΔP_Trk, CoR-tracking error, EMG envelopes in % MVC, trigger) and a log line per cycle.
The subject's calib, cor and mvc trials are read from the trial's folder; with --results OUT
(the --out of exocompat run) the GH centre and MVCs come from OUT's tables.
exocompat view --layout FILE.json [--urdf ROBOT.urdf] writes the Foxglove layout.

Exit codes: 0 written; 1 the trial cannot be analysed; 2 usage, protocol or study error.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pipeline.core.errors import UsageError

HELP = "write a Foxglove view (MCAP) of one task trial, or the Foxglove layout"


def add_arguments(parser) -> None:
    parser.add_argument("trial", type=Path, nargs="?", help="task trial recording (.mcap)")
    parser.add_argument("--out", type=Path, help="the view file to write (.mcap)")
    parser.add_argument(
        "--results",
        type=Path,
        default=None,
        help="the --out folder of `exocompat run`: GH centre and MVCs from its tables",
    )
    parser.add_argument("--protocol", default=None, help="protocol (default: the study's)")
    parser.add_argument("--layout", type=Path, help="write the Foxglove layout JSON here")
    parser.add_argument("--urdf", type=Path, help="with --layout: the URDF its 3D panel loads")


def run(args) -> int:
    from pipeline.core.atomic import write_text

    if args.layout is not None:
        from pipeline.kinds.shoulder.view.layout import layout

        write_text(args.layout, json.dumps(layout(args.urdf), indent=2, ensure_ascii=False))
        print(f"exocompat view: layout -> {args.layout}")
        if args.trial is None:
            return 0
    if args.trial is None or args.out is None:
        raise UsageError("give TRIAL.mcap and --out VIEW.mcap (or --layout FILE.json)")
    if not args.trial.is_file():
        raise UsageError(f"{args.trial}: no such file")
    if args.results is not None and not (args.results / "tables").is_dir():
        raise UsageError(f"{args.results}: no tables/ folder (give the --out of exocompat run)")
    from pipeline.config.layout import recording_trial
    from pipeline.kinds.shoulder.view.file import write_view
    from pipeline.kinds.shoulder.view.inputs import find_protocol, view_inputs
    from pipeline.kinds.shoulder.view.series import view_series
    from pipeline.recording.reader import load_recording

    rec = load_recording(args.trial)
    protocol = find_protocol(rec, args.protocol)
    trial = recording_trial(rec.path.name, rec.trial)
    inputs = view_inputs(rec, protocol, args.results, trial)
    series = view_series(rec, trial, protocol, inputs.calibration, inputs.gh, inputs.mvc_v)
    m = protocol.movement
    write_view(
        series,
        args.out,
        first_cycle=m.repetitions - m.analysed_repetitions + 1,
        source=inputs.source,
    )
    missing = [x for x in protocol.devices.emg.muscles if x not in inputs.mvc_v]
    if missing:
        print(
            f"exocompat view: no MVC for {', '.join(missing)}: envelopes left out", file=sys.stderr
        )
    print(f"exocompat view: {trial.label} -> {args.out}")
    return 0
