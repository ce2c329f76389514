"""The patient display's frame rate in headless Chromium and ui_node's CPU share, on a live
real-time 1 kHz elbow station (issue 17), each beside a limit measured in the same run.

- frame rate: canvas frames per second the patient page draws while the station runs;
  limit: the same browser drawing an empty canvas page (its own frame rate here).
- updates: state updates per second the page received (the server's decimated stream).
- ui_node CPU: its share of one core (/proc utime + stime) while the page is open; limit:
  the same node with no page connected, in the same run (subscriptions alone).
- loop: robot_state ticks per second the station achieved (from the ticks the page got).

    .venv/bin/python bench/ui.py [--seconds 20] [--json PATH] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import VENV_BIN, Output, format_table  # noqa: E402

FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
         '--disable-background-networking', '--disable-component-update', '--disable-sync',
         '--disable-dev-shm-usage']
EMPTY_PAGE = ('<!doctype html><canvas id="c" width="1280" height="720"></canvas><script>'
              'window.frames_drawn = 0; const ctx = document.getElementById("c").getContext("2d");'
              'function f(){ ctx.fillStyle = (window.frames_drawn % 2) ? "#000" : "#111";'
              'ctx.fillRect(0, 0, 1280, 720); window.frames_drawn += 1; requestAnimationFrame(f);}'
              'requestAnimationFrame(f);</script>')


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def ui_pid(folder: Path) -> int:
    from rehab_bringup.process import session_processes
    for pid in session_processes(str(folder)):
        try:
            cmd = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if any(part.endswith(b'ui_node') for part in cmd):
            return pid
    raise RuntimeError('ui_node process not found')


def share(pid: int, seconds: float) -> float:
    c0, t0 = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)   # the measurement window
    return (cpu_seconds(pid) - c0) / (time.monotonic() - t0)


def page_rate(page: Any, expr: str, seconds: float) -> float:
    n0, t0 = page.evaluate(expr), time.monotonic()
    page.wait_for_timeout(seconds * 1000)
    return (page.evaluate(expr) - n0) / (time.monotonic() - t0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--json', type=Path)
    ap.add_argument('--quick', action='store_true')
    args = ap.parse_args(argv)
    seconds = 5.0 if args.quick else args.seconds
    out = Output('ui', args.quick)
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix='rehab-bench-ui-') as tmp:
        log = open(Path(tmp) / 'station.log', 'wb')  # noqa: SIM115 - closed below
        station = subprocess.Popen(
            [str(VENV_BIN / 'rehab-station'), 'elbow', '--realtime', '--port', '0',
             '--patient', 'healthy', '--exercise', 'elbow_flexion_20s', '--out', tmp],
            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            deadline = time.monotonic() + 120.0
            while not list(Path(tmp).glob('*/station.json')):
                if station.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError((Path(tmp) / 'station.log').read_text())
                time.sleep(0.2)
            info = json.loads(next(Path(tmp).glob('*/station.json')).read_text())
            folder = Path(info['folder'])
            pid = ui_pid(folder)
            idle = share(pid, seconds)          # no page connected
            with sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
                ctx = pw.chromium.launch_persistent_context(
                    profile, executable_path='/usr/bin/chromium', headless=True, args=FLAGS,
                    viewport={'width': 1280, 'height': 720})
                empty = ctx.new_page()
                empty.set_content(EMPTY_PAGE)
                limit_fps = page_rate(empty, '() => window.frames_drawn', seconds)
                empty.close()
                page = ctx.new_page()
                page.goto(info['patient'])
                page.wait_for_timeout(3000)
                tick0 = page.evaluate('() => rehab.frames.length ? rehab.frames.slice(-1)[0]'
                                      '.robot.tick : 0')
                t0 = time.monotonic()
                c0, w0 = cpu_seconds(pid), time.monotonic()
                fps = page_rate(page, '() => rehab.frameCount', seconds / 2)
                ups = page_rate(page, '() => rehab.received', seconds / 2)
                busy = (cpu_seconds(pid) - c0) / (time.monotonic() - w0)
                tick1 = page.evaluate('() => rehab.frames.slice(-1)[0].robot.tick')
                loop_hz = (tick1 - tick0) / (time.monotonic() - t0)
                state = page.evaluate('() => rehab.supervisor ? rehab.supervisor.name : ""')
                ctx.close()
        finally:
            station.send_signal(signal.SIGINT)
            try:
                station.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(station.pid, signal.SIGKILL)
            log.close()
    out.add('patient display frame rate (headless Chromium)', fps, 'frames/s', limit=limit_fps,
            target='>= 30')
    out.add('state updates received by the page', ups, 'updates/s', limit=30.0)
    out.add('ui_node CPU, page open', busy * 100, '% of a core', limit=idle * 100,
            target='<= 25')
    out.add('station loop with the page open', loop_hz, 'ticks/s', limit=1000.0)
    out.details.update({'supervisor_state': state, 'seconds': seconds})
    print(format_table(out.results))
    out.write(args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
