"""The README's Python example runs as written (load scene → build → simulate → USD → preview → metrics)."""

from __future__ import annotations

import os
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_readme_python_flow(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    flow = next(b for b in blocks if "load_scene" in b)
    monkeypatch.chdir(tmp_path)
    exec(compile(flow, "README.md", "exec"), {})
    out = tmp_path / "out"
    for name in ("crowd.usd", "metrics.json", "metrics.csv"):
        assert (out / name).stat().st_size > 0, name
    assert any(p.suffix == ".png" for p in out.iterdir())
    assert any(p.suffix == ".mp4" for p in out.iterdir())
    from crowdrise.export_usd import validate_stage

    assert validate_stage(os.fspath(out / "crowd.usd")) == []
