"""The golden session folders (three real records-finger-aan runs of one virtual subject,
each starting from the adaptation state the previous one ended with; make_golden.py)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

DATA = Path(__file__).resolve().parent / 'data'
SESSIONS = DATA / 'sessions'
SUBJECT = 'healthy-s00'


def folders() -> list[Path]:
    found = sorted(p for p in SESSIONS.iterdir() if (p / 'metrics.json').is_file())
    assert len(found) == 3, f'expected 3 golden sessions in {SESSIONS}, found {found}'
    return found


def metrics_doc(folder: Path) -> dict[str, Any]:
    return json.loads((folder / 'metrics.json').read_text())


def copy_session(src: Path, parent: Path, name: str | None = None) -> Path:
    """A writable copy of a golden folder (optionally under another session name)."""
    dst = parent / (name or src.name)
    shutil.copytree(src, dst)
    return dst


def same(a: float, b: float) -> bool:
    """Exactly equal, NaN equal to NaN."""
    return (math.isnan(a) and math.isnan(b)) or a == b
