"""docs/api.md's examples, run as doctests from the repository's root folder."""

from __future__ import annotations

import doctest
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_api_page_examples_run(monkeypatch):
    monkeypatch.chdir(REPO)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    result = doctest.testfile(str(REPO / "docs/api.md"), module_relative=False, optionflags=flags)
    assert result.attempted >= 20 and result.failed == 0
