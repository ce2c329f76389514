"""Regenerate the golden session folders of tests/records from real rehab-session runs.

    .venv/bin/python tests/records/data/make_golden.py            # 3 new runs (~1.5 min)
    .venv/bin/python tests/records/data/make_golden.py DIR DIR DIR  # trim existing folders

Three runs of records-finger-aan.yaml (one short finger-aan trial, same virtual subject)
into one records store, so each session starts from the adaptation state the previous one
ended with and the metrics differ from session to session. Each folder is trimmed to what
the records tests read: metrics.json (summaries cut to joints, units, series, notes),
config.yaml, verdicts.json, versions.json and adaptation/. Review changes like code.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / 'sessions'
EXE = Path(sys.executable).parent / 'rehab-session'
KEEP = ('config.yaml', 'verdicts.json', 'versions.json')


def trim_summary(s: dict) -> dict:
    return {'joints': s.get('joints'), 'force_channels': s.get('force_channels'),
            'session': {'units': (s.get('session') or {}).get('units')},
            'trials': [{'units': t.get('units')} for t in s.get('trials') or []],
            'series': s.get('series'), 'notes': s.get('notes') or []}


def trim(src: Path, dst: Path) -> None:
    dst.mkdir(parents=True)
    doc = json.loads((src / 'metrics.json').read_text())
    for t in doc['trials']:
        t['summary'] = trim_summary(t.get('summary') or {})
    (dst / 'metrics.json').write_text(json.dumps(doc, indent=1) + '\n')
    for name in KEEP:
        if (src / name).is_file():
            shutil.copy(src / name, dst / name)
    if (src / 'adaptation').is_dir():
        shutil.copytree(src / 'adaptation', dst / 'adaptation')


def main(argv: list[str]) -> int:
    if argv:
        folders = [Path(a) for a in argv]
    else:
        work = Path(tempfile.mkdtemp(prefix='rehab-golden-'))
        folders = []
        for _ in range(3):
            out = subprocess.run([str(EXE), str(HERE / 'records-finger-aan.yaml'), '--quiet',
                                  '--jobs', '1', '--out', str(work / 'out'),
                                  '--records', str(work / 'store.sqlite'),
                                  '--carry-adaptation'],
                                 capture_output=True, text=True, check=True)
            folders.append(Path(out.stdout.strip().splitlines()[-1]))
    if OUT.exists():
        shutil.rmtree(OUT)
    for f in folders:
        trim(f, OUT / f.name)
        print(OUT / f.name)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
