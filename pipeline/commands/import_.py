"""Import recordings a lab already has (XDF, NDI Track CSV, C3D, CSV) into a study folder.

One trial: ``exocompat import FILE [FILE ...] --subject S --task T [--condition C] [--run N]
--out STUDY`` converts the trial's source files, in any mix of formats, into one recording in
the documented format (docs/recording-format.md) and adds the subject to STUDY/study.toml. The
format of each file comes from its content (``--format`` overrides); map files (``--map``, one
per format; defaults in pipeline/importers/maps/) say which stream or column goes where. Source streams
or columns that map to nothing are listed. Source files are only read.

Whole study: ``exocompat import --batch IMPORT.toml`` with one ``[[trial]]`` table per trial
(docs/import.md). A trial that fails is reported and the others are still imported.

A BIDS dataset: ``exocompat import --format bids DIR --out STUDY`` rebuilds a study exported by
``exocompat export --to bids`` exactly (docs/export.md); a dataset from other software (EMG
EDF/BDF, motion TSV) is read with its channels.tsv and sidecars, its entities mapped to trials
by ``--map BIDS-MAP.toml`` (docs/import.md).

``exocompat import FILE --list`` prints what FILE holds; ``--write-map MAP.toml`` writes a
starting map for it (docs/import.md).

Exit 0 when every trial was imported, 1 when a source could not be imported, 2 for usage errors.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from pipeline.config.layout import TrialId
from pipeline.core.errors import ExocompatError, UsageError
from pipeline.importers.batch import load_batch
from pipeline.importers.bids import import_bids_dataset
from pipeline.importers.common import DEFAULT_MAPS, load_map, maps_by_format
from pipeline.importers.trial import import_trial, study_protocol
from pipeline.kinds import DEFAULT_PROTOCOL

HELP = "import XDF, NDI Track CSV, C3D, CSV or exocompat BIDS recordings into a study folder"

#: Formats imported a whole dataset folder at a time: name -> function(source_dir, study_dir).
DATASET_FORMATS: dict[str, Callable[..., list[Path]]] = {"bids": import_bids_dataset}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="*", type=Path, help="source files of one trial")
    parser.add_argument("--subject", help="subject label, e.g. sub-01")
    parser.add_argument("--task", help="task, e.g. abd-frontal, cor, calib, mvc-TD")
    parser.add_argument("--condition", default="", help="baseline, unlocked or locked (tasks)")
    parser.add_argument("--run", type=int, default=1, help="repetition of the trial (default 1)")
    parser.add_argument(
        "--format",
        choices=[*DEFAULT_MAPS, *DATASET_FORMATS],
        help="format of every FILE (default: detected from each file's content)",
    )
    parser.add_argument(
        "--map",
        action="append",
        default=[],
        type=Path,
        help="map file (repeatable, one per format; default pipeline/importers/maps/*.toml)",
    )
    parser.add_argument("--batch", type=Path, help="IMPORT.toml listing the sources per trial")
    parser.add_argument("--out", type=Path, help="study folder to write into (created)")
    parser.add_argument(
        "--protocol",
        default=DEFAULT_PROTOCOL,
        help=f"protocol of a new study (default {DEFAULT_PROTOCOL})",
    )
    parser.add_argument("--force", action="store_true", help="replace existing recordings")
    parser.add_argument(
        "--list",
        action="store_true",
        help="print each FILE's streams, channels, units, rates and sample counts; import nothing",
    )
    parser.add_argument(
        "--write-map",
        type=Path,
        metavar="MAP.toml",
        help="write a starting map for FILE, every channel named and commented; import nothing",
    )
    parser.add_argument(
        "--allow-missing",
        action="store_true",
        help="write the recording even if a topic the trial's analysis needs is absent",
    )


def _report(label: str, result) -> None:
    print(f"import: {label} -> {result.path} ({', '.join(result.topics)})")
    for u in result.unmapped:
        print(f"import:   unmapped: {u}")
    for n in result.notes:
        print(f"import:   note: {n}")


def _one(args, maps) -> int:
    missing = [k for k in ("subject", "task", "out") if not getattr(args, k)]
    if missing or not args.files:
        need = ", ".join(["FILE"] * (not args.files) + [f"--{k}" for k in missing])
        raise UsageError(f"give {need} (or --batch IMPORT.toml)")
    trial = TrialId(args.subject, args.task, args.condition)
    result = import_trial(
        [(f, args.format) for f in args.files],
        trial,
        args.run,
        args.out,
        maps,
        protocol=args.protocol,
        overwrite=args.force,
        allow_missing=args.allow_missing,
        where=lambda key: f"--{key}",
    )
    _report(trial.label, result)
    return 0


def _protocol_of(study: Path, default: str):
    return study_protocol(study, default)[0]


def _batch(args) -> int:
    batch = load_batch(args.batch, args.out, args.protocol, _protocol_of)
    # The ready maps, then the batch's [import] maps, then --map: the later wins.
    maps = {**maps_by_format([]), **batch.maps, **{m["format"]: m for m in map(load_map, args.map)}}
    failed = 0
    for t in batch.trials:
        try:
            result = import_trial(
                list(t.sources),
                t.trial,
                t.run,
                batch.study,
                {**maps, **t.maps},
                protocol=batch.protocol,
                overwrite=args.force,
                allow_missing=args.allow_missing if t.allow_missing is None else t.allow_missing,
            )
            _report(t.trial.label, result)
        except ExocompatError as exc:
            failed += 1
            print(f"exocompat import: error: {t.where}: {exc}", file=sys.stderr)
    n = len(batch.trials)
    print(f"import: {n - failed} of {n} trials imported into {batch.study}")
    return 1 if failed else 0


def run(args) -> int:
    if args.list or args.write_map is not None:
        from pipeline.commands.import_list import run_list

        return run_list(args)
    if args.format in DATASET_FORMATS:
        if len(args.files) != 1 or not args.out or len(args.map) > 1:
            raise UsageError(
                f"--format {args.format} takes one DIR, --out STUDY, at most one --map"
            )
        failed = []

        def report(line: str, ok: bool) -> None:
            print(
                f"import: {line}" if ok else f"exocompat import: {line}",
                file=None if ok else sys.stderr,
            )
            failed.extend([line] * (not ok))

        written = DATASET_FORMATS[args.format](
            args.files[0], args.out, *args.map, allow_missing=args.allow_missing, report=report
        )
        print(f"import: {len(written)} recording(s) written into {args.out}")
        return 1 if failed else 0
    if args.batch:
        return _batch(args)
    return _one(args, maps_by_format(args.map))
