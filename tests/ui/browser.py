"""A real headless Chromium (Debian's /usr/bin/chromium) driven by Playwright.

Flags as the machine facts require (docs/ui.md): headless, no sandbox (root), no GPU, and
no background networking / component updates / sync, whose connection attempts this closed
network refuses; a fresh ``--user-data-dir`` per browser. Playwright never downloads a
browser here: it is given the system's executable.

Skipping: only when ``REHAB_SKIP_BROWSER=1`` (a machine without root, where
tools/setup_env.sh could not install Chromium); a missing browser otherwise fails.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = Path('/usr/bin/chromium')
FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
         '--disable-background-networking', '--disable-component-update', '--disable-sync',
         '--disable-dev-shm-usage']
#: Wait for a page condition (s): pages update 30 times a second, the graph may be slow.
PAGE_WAIT = 30.0


def require_browser() -> None:
    if CHROMIUM.is_file() and os.access(CHROMIUM, os.X_OK):
        return
    if os.environ.get('REHAB_SKIP_BROWSER') == '1':
        pytest.skip('REHAB_SKIP_BROWSER=1: no Chromium on this machine (tools/setup_env.sh '
                    'skipped installing Debian chromium)')
    pytest.fail(f'{CHROMIUM} is missing: run tools/setup_env.sh (it installs Debian chromium '
                'and chromium-driver), or set REHAB_SKIP_BROWSER=1 to skip browser tests')


@contextmanager
def chromium(width: int = 1280, height: int = 720) -> Iterator[Any]:
    """A browser context with a fresh profile; closed (and its profile removed) after."""
    require_browser()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix='rehab-chromium-') as profile, \
            sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), headless=True, args=FLAGS,
            viewport={'width': width, 'height': height})
        try:
            yield ctx
        finally:
            ctx.close()


def open_page(ctx: Any, url: str) -> Any:
    page = ctx.new_page()
    page.errors = []  # type: ignore[attr-defined]
    page.on('pageerror', lambda exc: page.errors.append(str(exc)))
    page.on('console', lambda m: page.errors.append(m.text) if m.type == 'error'
            and 'favicon' not in m.text and '404' not in m.text else None)
    page.goto(url)
    return page


def wait_js(page: Any, expression: str, what: str, timeout: float = PAGE_WAIT,
            spin: Any = None) -> Any:
    """Evaluate ``expression`` (a JS arrow function) until it returns a truthy value.

    ``spin(seconds)`` runs between polls (the test's ROS client, so its subscriptions keep
    up); the page's CSP forbids eval, so this polls with evaluate instead of
    wait_for_function.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = page.evaluate(expression)
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout:.0f} s waiting for {what} '
                               f'(page errors: {getattr(page, "errors", [])[-5:]})')
        if spin is not None:
            spin(0.05)
        else:
            page.wait_for_timeout(50)
