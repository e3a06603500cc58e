"""The documentation site in a real headless browser (Chromium, from Debian's packages).

The built site is served on localhost and opened in Chromium through Playwright (its Python
package; the browser is the system's, never downloaded). The getting-started page must load
with every resource it asks for, and show the quick start's figure decoded and laid out at a
readable size. The checker itself is tested on a planted page whose figure is missing.

Slow (it builds the site, about a minute): ``python -m pytest -m slow tests/test_docs_browser.py``.
Needs the ``docs`` extra, ``playwright`` and Chromium (``apt-get install chromium``; another
binary through ``LYAPCERT_CHROMIUM``).
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
#: Chromium's flags on a machine with a closed network (no background connections, no sandbox as root).
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]


def chromium_path() -> str:
    path = os.environ.get("LYAPCERT_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not path:
        pytest.skip("no Chromium: apt-get install chromium (Debian), or set LYAPCERT_CHROMIUM")
    return path


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="the docs extra (playwright) is not installed; the browser is the system's")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium_path(), args=FLAGS)
        yield b
        b.close()


@pytest.fixture
def serve():
    """``serve(directory) -> base URL`` of a local HTTP server (stopped after the test)."""
    servers = []

    def start(directory: Path) -> str:
        handler = functools.partial(QuietHandler, directory=str(directory))
        srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        servers.append(srv)
        return f"http://127.0.0.1:{srv.server_address[1]}"

    yield start
    for srv in servers:
        srv.shutdown()


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):  # keep the test output clean
        pass


def page_problems(browser, url: str, figure: str, min_width: int = 300) -> tuple[list[str], dict]:
    """What is wrong with the page at ``url``: resources that failed (HTTP >= 400 or not
    delivered), and the figure (an ``<img>`` whose ``src`` ends with ``figure``) missing,
    not decoded, hidden, or narrower than ``min_width`` CSS pixels. Returns the problems and
    what was seen."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    failed: list[str] = []
    page.on("response", lambda r: failed.append(f"HTTP {r.status} {r.url}") if r.status >= 400 else None)
    page.on("requestfailed", lambda r: failed.append(f"failed {r.url}"))
    response = page.goto(url, wait_until="load")
    seen = {"status": response.status if response else None, "title": page.title()}
    img = page.locator(f"img[src$='{figure}']")
    problems = list(failed) + ([] if seen["status"] == 200 else [f"page status {seen['status']}"])
    if img.count() == 0:
        problems.append(f"no <img> with src ending {figure!r}")
    else:
        img.first.scroll_into_view_if_needed()
        natural = img.first.evaluate("el => el.complete ? el.naturalWidth : 0")
        box = img.first.bounding_box()
        seen.update(natural_width=natural, box=box)
        if not natural:
            problems.append(f"{figure} was not decoded (naturalWidth 0)")
        if not img.first.is_visible() or box is None or box["width"] < min_width:
            problems.append(f"{figure} is not shown at a readable size (box {box})")
    page.close()
    return problems, seen


def test_the_checker_finds_a_planted_missing_figure(browser, serve, tmp_path):
    (tmp_path / "index.html").write_text("<html><head><title>planted</title></head>"
                                         "<body><img src='assets/absent.png'></body></html>")
    problems, _ = page_problems(browser, serve(tmp_path) + "/index.html", "absent.png")
    assert any("HTTP 404" in p for p in problems) and any("not decoded" in p for p in problems)


def test_getting_started_loads_and_shows_its_figure(browser, serve, tmp_path):
    pytest.importorskip("mkdocs", reason='the docs extra is not installed: pip install -e ".[docs]"')
    site = tmp_path / "site"
    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)], cwd=ROOT,
                           capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stderr[-3000:]
    problems, seen = page_problems(browser, serve(site) + "/getting-started/", "quickstart-field.png")
    assert not problems, (problems, seen)
    assert "Getting started" in seen["title"]
    assert seen["natural_width"] >= 600  # the figure file itself, not a thumbnail
