"""Where a result came from: the source checkout's commit, for the results files and parameter files."""

from __future__ import annotations

import os
import subprocess

__all__ = ["source_commit"]


def source_commit() -> str:
    """The short commit of the checkout crowdrise runs from (``unknown`` without git, e.g. on the GPU machine)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            check=False,
            cwd=os.path.dirname(os.path.abspath(__file__)),
            capture_output=True,
            text=True,
            timeout=10,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
