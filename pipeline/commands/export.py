"""Export a study for other tools: a BIDS dataset, OpenSim .trc/.mot files or C3D files.

--to bids: a BIDS dataset (motion datatype for the tracker and the robot, EMG datatype for the
  surface EMG, events, participants and scans tables) that the BIDS validator accepts. With
  --results OUT (the --out folder of ``exocompat run`` on this study) the results tables go to
  derivatives/exocompat/ and the cycle boundaries into the events files; without it the dataset
  holds the recordings and their sync events only. ``sourcedata/`` keeps what the way back
  (``pipeline.importers.bids``) needs to rebuild the recordings exactly.
--to opensim: per task trial a .trc (tracker sensor origins and the GH centre P_GH as markers
  in the robot frame O, mm) and a .mot (limb angle and robot joint angles, deg), after the
  subject's tracker calibration and GH sphere fit.
--to c3d: per task trial a .c3d (points: sensor origins and P_GH in frame O, mm; analogs: raw
  EMG, V; events: cycle boundaries).

OUTDIR is written whole into a new folder beside it and then moved into place: an earlier
export there is replaced (no stale file survives), any other non-empty folder needs --force.
An EMG stream whose samples are not one regular sequence at its rate gets no EDF file (a note
says why) and is kept in the lossless sourcedata copy. Recordings are read, never modified. A trial that cannot be read or analysed is left out and
named on stderr; the rest is exported. See docs/export.md.
Exit 0 when every trial was exported, 1 when some were left out, 2 for usage or study errors.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.core.errors import UsageError

HELP = "export a study as a BIDS dataset, OpenSim .trc/.mot or C3D files"
TARGETS = ("bids", "opensim", "c3d")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("study", type=Path, help="study folder containing study.toml")
    parser.add_argument("--to", required=True, choices=TARGETS, help="export format")
    parser.add_argument("outdir", type=Path, help="folder to write (created if missing)")
    parser.add_argument(
        "--results",
        type=Path,
        default=None,
        help="bids only: the --out folder of `exocompat run` on this study; its tables go to "
        "derivatives/exocompat/ and its cycle boundaries into events.tsv (without it: no "
        "derivatives, sync events only)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace OUTDIR even when it is not empty and not an earlier export (an earlier "
        "export is always replaced whole)",
    )


def run(args) -> int:
    if args.results is not None and args.to != "bids":
        raise UsageError("--results is used by --to bids only")
    if args.results is not None and not (args.results / "tables").is_dir():
        raise UsageError(f"{args.results}: no tables/ folder (give the --out of exocompat run)")
    if args.to == "bids":
        from pipeline.export.bids import export_bids

        result = export_bids(args.study, args.outdir, args.results, force=args.force)
    elif args.to == "opensim":
        from pipeline.export.source import open_study
        from pipeline.kinds.shoulder.export.opensim import export_opensim

        result = export_opensim(open_study(args.study), args.outdir, force=args.force)
    else:
        from pipeline.export.source import open_study
        from pipeline.kinds.shoulder.export.c3d import export_c3d

        result = export_c3d(open_study(args.study), args.outdir, force=args.force)
    for line in result.skipped:
        print(f"exocompat export: {line}", file=sys.stderr)
    for line in result.notes:
        print(f"exocompat export: note: {line}", file=sys.stderr)
    print(f"exported {result.written} trial(s) to {args.outdir.resolve()} ({args.to})")
    return 1 if result.skipped else 0
