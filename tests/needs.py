"""Tests that need a system tool: skipped with the tool and its Debian packages named, except
under CI (``CI`` set), where a skip would hide a failure and is an error."""

from __future__ import annotations

import os

import pytest

from labkit import toolchain


def need_tools(*tools: str) -> None:
    """Skip (or, under CI, fail) the calling test unless every tool of ``tools`` is there."""
    gone = toolchain.missing(tools)
    if not gone:
        return
    msg = (f"needs {', '.join(gone)}, not installed (Debian: {toolchain.install_hint(gone)})")
    if os.environ.get("CI"):
        pytest.fail(msg + " and CI is set: .ci/run installs them")
    pytest.skip(msg)
