"""``exocompat import FILE --list`` and ``--write-map MAP.toml``: see a file before mapping it.

``--list`` prints each FILE's streams or channels, units, rates, sample counts and groups, as the
format's ``describe(path)`` reads them (``pipeline.importers.listing``). ``--write-map`` writes a
starting map for one FILE with every channel named and commented
(``pipeline.importers.map_writer``); the user edits it and passes it back with ``--map``.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from pipeline.core.atomic import write_text
from pipeline.core.errors import UsageError
from pipeline.importers.common import SourceError, detect_format
from pipeline.importers.listing import SourceStream, format_listing
from pipeline.importers.map_writer import starting_map

#: Format -> the importer module that provides ``describe(path)``.
MODULES = {
    "xdf": "pipeline.importers.xdf",
    "ndi-csv": "pipeline.importers.ndi_csv",
    "c3d": "pipeline.importers.c3d",
    "csv": "pipeline.importers.csv_table",
}


def _describe(path: Path, fmt: str | None) -> tuple[str, list[SourceStream]]:
    if not path.is_file():
        raise SourceError(f"{path}: no such source file")
    fmt = fmt or detect_format(path)
    return fmt, importlib.import_module(MODULES[fmt]).describe(path)


def _protocol(args):
    """The protocol whose muscles and sensors the map names: the study's, else --protocol."""
    from pipeline.importers.trial import study_protocol
    from pipeline.kinds import load_protocol

    if args.out is not None:
        return study_protocol(args.out, args.protocol)[0]
    return load_protocol(args.protocol)


def run_list(args) -> int:
    """``--list``: print each file's listing; ``--write-map``: write one file's starting map."""
    if not args.files:
        raise UsageError("give the FILE to list or to write a map for")
    if args.write_map is None:
        for path in args.files:
            fmt, streams = _describe(path, args.format)
            print("\n".join(format_listing(str(path), fmt, streams)))
        return 0
    if len(args.files) != 1:
        raise UsageError("--write-map takes one FILE")
    (path,) = args.files
    target = Path(args.write_map)
    if target.exists() and not args.force:
        raise UsageError(f"{target}: exists (use --force to replace it)")
    fmt, streams = _describe(path, args.format)
    proto = _protocol(args)
    aurora = proto.devices.aurora
    text = starting_map(
        str(path),
        fmt,
        streams,
        proto.devices.emg.muscles,
        (*aurora.sensors, aurora.calibration_sensor),
    )
    write_text(target, text)
    if args.list:
        print("\n".join(format_listing(str(path), fmt, streams)))
    print(f"import: wrote the starting map {target} ({fmt}); edit it, then --map {target}")
    return 0
