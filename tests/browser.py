"""A headless Chromium for tests that must see a page draw: Debian's build, driven by playwright.

The flags keep it off the network and out of the user's profile: no sync, no component updates,
no QUIC, a fresh profile folder per launch.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

CHROMIUM_FLAGS = ("--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync")


def chromium_path() -> str:
    """The system Chromium; a clear failure (not a skip) where the set-up did not install it."""
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    pytest.fail("no chromium on PATH: tools/bootstrap.sh installs the Debian package 'chromium'")


@contextmanager
def headless_page(width: int = 1400, height: int = 900) -> Iterator[object]:
    """A playwright page in a fresh headless Chromium, closed afterwards."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile, \
            sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            profile, executable_path=chromium_path(), headless=True, args=list(CHROMIUM_FLAGS),
            viewport={"width": width, "height": height})
        try:
            yield context.pages[0] if context.pages else context.new_page()
        finally:
            context.close()
