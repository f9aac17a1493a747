"""Shared fixtures for the unit tests: a writer of small diagrams in ``tmp_path``.

``tests/`` is put on ``sys.path`` so that diagrams can name the test-only blocks of
``rftest_kit`` as ``type: "rftest_kit:VectorSource"`` (the ``module:Class`` door of the
registry) and so test modules can ``import rftest_kit``.
"""

from __future__ import annotations

import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

from rftest_kit import Files  # noqa: E402 - needs the path above


@pytest.fixture
def files(tmp_path) -> Files:
    """``files.write("d.yaml", text)`` writes a dedented file and returns a :class:`Doc`."""
    return Files(tmp_path)
