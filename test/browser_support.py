"""Headless Chromium for the viewer's browser test: Debian's ``chromium`` package driven by
Playwright (``executable_path``: Playwright never downloads a browser here).

:func:`require_browser` returns the Chromium path; when Chromium or Playwright is missing it
FAILS under ``make test`` (``TRUSS_ASSEMBLY_REQUIRE_ROS=1``, as the ROS tests do; the
Makefile installs Chromium with apt-get when it can) and skips in a bare dev venv.
:func:`capture` opens a page, waits until the viewer has loaded its data (the 3-D view shows
the run and the page stopped changing), takes a screenshot and returns it with every console
message. :func:`console_errors` keeps the errors that are not on :data:`BENIGN`.

As a script, ``python test/browser_support.py URL OUT.png [WIDTH HEIGHT [AT_S]]`` saves a
screenshot of a served viewer, once it settled or ``AT_S`` s after the page loaded (how
docs/viewer.png is made: docs/viewer.md).
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

CHROMIUM = os.environ.get("TRUSS_ASSEMBLY_CHROMIUM", "/usr/bin/chromium")

# Headless on this closed machine: no sandbox (root), software GL (SwiftShader renders
# Rerun's WebGL 2), no background networking (its connections are refused here and it
# would add console noise), and no name resolution but loopback, so the test never
# reaches for the internet even where it could.
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"]

# Console errors that are expected here and harmless, each with its reason:
# (message start, host of the resource it is about, reason).
BENIGN = [
    ("Failed to load resource: net::ERR_NAME_NOT_RESOLVED", "fonts.googleapis.com",
     "the viewer page links the Inter web font from Google Fonts; outside hosts do not "
     "resolve here (FLAGS), and the viewer draws its UI with its own fonts"),
    ("Failed to load resource: net::ERR_NAME_NOT_RESOLVED", "app.rerun.io",
     "the welcome screen fetches its list of examples from app.rerun.io; unreachable "
     "offline, and not part of showing a run"),
]

# The web viewer's wgpu/naga print ~13,000 debug lines (2.6 MB) while compiling shaders:
# collecting them costs seconds of CPU on a 2-core machine. Debug level only: errors,
# warnings and info are all collected.
QUIET_DEBUG = "console.debug = () => {};"


def require_browser() -> str:
    """The Chromium executable (and Playwright importable), else fail (make test) or skip."""
    import pytest

    strict = os.environ.get("TRUSS_ASSEMBLY_REQUIRE_ROS") == "1"
    problem = None
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        problem = (f"Debian's chromium is not installed ({CHROMIUM} missing): `make test` "
                   "installs it with apt-get when run as root; else `apt-get install "
                   "chromium`")
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError as exc:
            problem = f"playwright not importable ({exc}): make venv (requirements.txt)"
    if problem:
        if strict:
            pytest.fail(problem)
        pytest.skip(problem)
    return CHROMIUM


@dataclass
class Capture:
    """A page as loaded: its screenshot (PNG bytes), console messages ``(type, text, url)``,
    page errors, whether it settled, and how long that took (s of wall time)."""

    png: bytes = b""
    console: list = field(default_factory=list)
    page_errors: list = field(default_factory=list)
    settled: bool = False
    load_s: float = 0.0
    stats: dict = field(default_factory=dict)


def view_region(rgb: np.ndarray) -> np.ndarray:
    """The 3-D view's pixels in a screenshot of the viewer's layout (recording.blueprint):
    the left 3/5 of the width, between the top bar and the time panel."""
    h, w = rgb.shape[:2]
    return rgb[int(0.10 * h):int(0.90 * h), int(0.02 * w):int(0.57 * w)]


def region_stats(png: bytes) -> dict:
    """Of the 3-D view's region: the share of saturated pixels (coloured data: robots,
    tracks, struts, keep-outs -- the background, grid and labels are grey), the share of
    pixels off the background colour, and the number of distinct colours."""
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    region = view_region(rgb)
    saturated = (region.max(axis=2) - region.min(axis=2)) > 60
    flat = region.reshape(-1, 3)
    colours, counts = np.unique(flat, axis=0, return_counts=True)
    background = colours[np.argmax(counts)]
    off = np.abs(region - background).sum(axis=2) > 30
    return {"saturated": float(saturated.mean()), "off_background": float(off.mean()),
            "colours": int(len(colours)), "std": float(region.std())}


def capture(url: str, *, width: int = 1024, height: int = 640, timeout_s: float = 180.0,
            min_saturated: float = 0.004, settle_polls: int = 3,
            at_s: float | None = None) -> Capture:
    """Open ``url`` in headless Chromium; poll a screenshot every second until the 3-D view
    holds data (``min_saturated`` of its pixels coloured) and the page has not changed for
    ``settle_polls`` polls in a row (the viewer follows the data as it arrives, so a still
    page has it all), or ``timeout_s``; with ``at_s``, the screenshot ``at_s`` s after
    the page loaded instead (a live run never settles). Every process it starts ends
    before it returns."""
    from playwright.sync_api import sync_playwright

    out = Capture()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile, \
            sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": width, "height": height}, device_scale_factor=1)
        try:
            context.add_init_script(QUIET_DEBUG)
            page = context.pages[0] if context.pages else context.new_page()
            page.on("console", lambda m: out.console.append(
                (m.type, m.text, (m.location or {}).get("url", ""))))
            page.on("pageerror", lambda e: out.page_errors.append(str(e)))
            page.goto(url, wait_until="load", timeout=60_000)
            previous, same = None, 0
            if at_s is not None:
                page.wait_for_timeout(1000 * at_s)
                out.png = page.screenshot(timeout=60_000)
                out.stats, out.settled = region_stats(out.png), True
            while not out.settled and time.monotonic() - t0 < timeout_s:
                page.wait_for_timeout(1000)
                png = page.screenshot(timeout=60_000)
                stats = region_stats(png)
                same = same + 1 if png == previous else 0
                previous = png
                out.png, out.stats = png, stats
                if same >= settle_polls and stats["saturated"] >= min_saturated:
                    out.settled = True
                    break
        finally:
            context.close()
    out.load_s = time.monotonic() - t0
    return out


def console_errors(cap: Capture) -> list[str]:
    """Console errors and page errors not on :data:`BENIGN`."""
    bad = []
    for kind, text, url in cap.console:
        if kind != "error":
            continue
        host = urlparse(url).hostname or ""
        if any(text.startswith(start) and host == where for start, where, _why in BENIGN):
            continue
        bad.append(f"{text} ({url})" if url else text)
    return bad + [f"page error: {e}" for e in cap.page_errors]


if __name__ == "__main__":
    size = [int(x) for x in sys.argv[3:5]] or [1600, 1000]
    at = float(sys.argv[5]) if len(sys.argv) > 5 else None
    shot = capture(sys.argv[1], width=size[0], height=size[1], at_s=at)
    Path(sys.argv[2]).write_bytes(shot.png)
    print(f"settled {shot.settled} after {shot.load_s:.1f} s, {shot.stats}, errors "
          f"{console_errors(shot)}")
