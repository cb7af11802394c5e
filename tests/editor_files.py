"""Copies of test task files in a temporary folder, for the editor tests that save into them."""

from __future__ import annotations

from pathlib import Path

DATA = Path(__file__).resolve().parent / "data"


def task_copy(folder: Path, name: str) -> Path:
    """tests/data/<name> copied into `folder`, its robot and environment paths made absolute."""
    from contactplan.spec.yaml_source import load_yaml

    source = DATA / name
    data = load_yaml(source).data
    text = source.read_text()
    for key in ("robot", "environment"):
        relative = data[key]
        absolute = (source.parent / relative).resolve()
        text = text.replace(f"{key}: {relative}\n", f"{key}: {absolute}\n", 1)
    target = folder / name
    target.write_text(text)
    return target
