"""Folders of package data (protocols, device models, import maps, cohort specs), found with
``importlib.resources`` so they resolve inside the repository and in an installed wheel alike.

The data are read as ordinary files (relative paths inside a protocol, globbing a folder), so the
package must be installed as files, as pip installs a wheel; a zipped import is refused clearly.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def package_folder(package: str, *parts: str) -> Path:
    """The folder ``parts`` of ``package``'s data as a ``Path``."""
    folder = files(package).joinpath(*parts)
    if not isinstance(folder, Path):  # e.g. a zipimport Traversable
        raise RuntimeError(f"{package}: package data must be installed as files, got {folder!r}")
    return folder
