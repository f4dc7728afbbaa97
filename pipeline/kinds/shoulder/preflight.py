"""Files a run needs besides the recordings, resolved and read before any processing starts.

``validate`` and ``run`` both call ``reference_claims``, so a protocol whose reference results
are missing, binary or malformed (for instance a protocol copied into the study folder without
its ``reference/`` folder, README step 2) is rejected in seconds by either command, with the
protocol key and the file named, instead of after the whole study was processed.
"""

from __future__ import annotations

import stat
import tomllib
from pathlib import Path

from pipeline.core.errors import ProtocolError
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.statistics.replication import Claim, parse_reference


def reference_claims(protocol: Protocol) -> tuple[Claim, ...] | None:
    """The paper's reported comparisons named by ``protocol.reference_results``, or None.

    Raises ``ProtocolError`` naming ``PROTOCOL:protocol.reference_results`` and the file when it
    cannot be used (missing, not a regular file, not UTF-8 TOML, not a reference document).
    """
    path = getattr(protocol, "reference_results_path", None)
    if path is None:
        return None
    where = f"{protocol.path}:protocol.reference_results"
    text = _read_text(Path(path), where)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProtocolError(f"{where}: {path}: not valid TOML ({exc})") from None
    claims, _ = parse_reference(data, str(path))
    return claims


def _read_text(path: Path, where: str) -> str:
    try:
        if not stat.S_ISREG(path.stat().st_mode):
            raise ProtocolError(f"{where}: {path}: not a regular file")
        return path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ProtocolError(
            f"{where}: {path}: no such file (a relative path is taken from the protocol's "
            "folder: copy the file beside the protocol or give an absolute path)"
        ) from None
    except UnicodeDecodeError:
        raise ProtocolError(f"{where}: {path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise ProtocolError(f"{where}: {path}: cannot be read ({exc.strerror or exc})") from None
