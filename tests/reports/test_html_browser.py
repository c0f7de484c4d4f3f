"""The HTML report of a smoke run in a real browser (headless Chromium, driven by Playwright):
figures render and tables sort; nightly, a replay opens Rerun's web viewer in the page, which
loads its recording. Screenshots are kept (``$QUADMIMIC_ARTIFACTS``, else the test's temp dir).

Runs where the system's ``chromium`` (or ``$QUADMIMIC_CHROMIUM``) and ``playwright`` exist
(``apt-get install chromium``, ``pip install -e ".[browser]"``); skips otherwise. Never
``playwright install``: the test drives the system browser. ``$QUADMIMIC_CHROMIUM_WAIT`` names
a file that an install running beside the tests creates when it ends (``.ci/run`` installs
Chromium while pip installs the project): the browser is looked up once that file exists.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from quadmimic.reports.html import build_html
from quadmimic.reports.report import build_report
from quadmimic.reports.serve import make_server, page_url

pytestmark = pytest.mark.browser
# An apt install of Chromium took 2 min 12 s here (2026-12-19).
INSTALL_WAIT_S = 600
sync_api = pytest.importorskip(
    "playwright.sync_api", reason="playwright not installed (pip install -e '.[browser]')"
)

# Software WebGL: without these the GPU process exits on a machine without a GPU and the
# viewer never starts.
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--ignore-gpu-blocklist"]  # fmt: skip
LOCAL = ("http://127.0.0.1", "data:", "blob:", "file:")
# Compiling the viewer's 49 MB wasm with software rendering takes tens of seconds on 2 cores.
START_S, LOAD_S = 240, 300


def _chromium() -> str:
    """The browser to drive (``$QUADMIMIC_CHROMIUM``: another build, e.g. a CI runner's
    google-chrome; else the system's), after the install ``$QUADMIMIC_CHROMIUM_WAIT`` waits
    for has ended; the test skips without one."""
    done = os.environ.get("QUADMIMIC_CHROMIUM_WAIT")
    deadline = time.monotonic() + INSTALL_WAIT_S
    while done and not Path(done).exists():
        if time.monotonic() > deadline:
            pytest.fail(f"the Chromium install did not end within {INSTALL_WAIT_S} s ({done})")
        time.sleep(1.0)
    found = (
        os.environ.get("QUADMIMIC_CHROMIUM")
        or shutil.which("chromium")
        or shutil.which("chromium-browser")
    )
    if found is None:
        pytest.skip("no system chromium (apt-get install chromium)")
    return found


def _artifacts(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("QUADMIMIC_ARTIFACTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="module")
def report(smoke_home, tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("QUADMIMIC_HOME", str(smoke_home))
        out = tmp_path_factory.mktemp("browser_report")
        yield build_html(build_report(["friction_sweep"], out_dir=out))


@pytest.fixture(scope="module")
def browser():
    executable = _chromium()
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=ARGS)
        yield browser
        browser.close()


def _page(browser, problems: list[str], responses: list | None = None):
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    if responses is not None:  # the iframe's requests too
        page.on("response", lambda response: responses.append((response.status, response.url)))
    # No network here: outside hosts (the viewer's web fonts and analytics) fail at once
    # instead of hanging until a timeout; their failures are not the report's.
    page.route(
        "**/*",
        lambda route: route.continue_() if route.request.url.startswith(LOCAL) else route.abort(),
    )
    page.on("pageerror", lambda error: problems.append(f"uncaught: {error}"))

    def console(message):
        # "Failed to load resource" names no URL; the response and requestfailed handlers
        # below judge those by their URL (outside hosts fail by design here).
        where = message.location.get("url", "") if message.location else ""
        if (
            message.type == "error"
            and where.startswith(LOCAL)
            and "Failed to load" not in message.text
        ):
            problems.append(f"console: {message.text[:300]} ({where})")

    page.on("console", console)
    page.on(
        "response",
        # The browser asks every page for /favicon.ico; the report has none.
        lambda response: (
            problems.append(f"{response.status}: {response.url}")
            if response.url.startswith(LOCAL)
            and response.status >= 400
            and not response.url.endswith("/favicon.ico")
            else None
        ),
    )
    page.on(
        "requestfailed",
        lambda request: (
            problems.append(f"failed: {request.url}") if request.url.startswith(LOCAL) else None
        ),
    )
    return page


def _figures_rendered(page) -> None:
    sizes = page.evaluate("Array.from(document.images, i => [i.complete, i.naturalWidth])")
    assert sizes and all(done and width > 100 for done, width in sizes), sizes


@contextlib.contextmanager
def _serving(folder: Path) -> Iterator[object]:
    """``bench report serve``'s server on ``folder`` (a free port), in a thread."""
    server = make_server(folder, 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield server
    finally:
        server.shutdown()
        server.server_close()


def _shot(page, tmp_path: Path, name: str) -> Path:
    """A screenshot of ``page`` in the artifacts folder (a few frames into the playback)."""
    shot = _artifacts(tmp_path) / name
    page.screenshot(path=str(shot), timeout=120_000)
    assert shot.stat().st_size > 20_000
    return shot


def _replay_loads(page, server, folder: Path, responses: list, began: float) -> float:
    """Click the page's first replay button; wait until the viewer has read its recording.
    Seconds from ``began`` to the recording's load."""
    page.locator("button.replay").first.click()
    frame_element = page.wait_for_selector("iframe.rerun-viewer", state="attached")
    frame = frame_element.content_frame()
    # The viewer's page sets window._handle once the wasm app has started.
    frame.wait_for_function("window._handle !== undefined", timeout=START_S * 1000)
    canvas = frame.locator("#the_canvas_id")
    assert canvas.is_visible() and canvas.bounding_box()["width"] > 400
    recording = folder / page.locator("button.replay").first.get_attribute("data-rrd")
    # The viewer's state names the opened recording (our app id); it says "Waiting for
    # data" until the .rrd has been read.
    state = ""
    deadline = time.perf_counter() + LOAD_S
    while time.perf_counter() < deadline:
        state = bytes(frame.evaluate("Array.from(window._handle.viewer_state())")).decode("latin-1")
        if "recording_id=" in state and "Waiting for data" not in state:
            break
        time.sleep(1)
    assert "app_id=quadmimic&recording_id=" in state, state[:300]
    assert "Waiting for data" not in state
    base = page_url(server).rsplit("/", 1)[0]
    assert (200, f"{base}/{recording.relative_to(folder).as_posix()}") in responses
    loaded = time.perf_counter() - began
    time.sleep(3)  # a few frames of playback, so the screenshot shows the robot moving
    frame_element.evaluate("e => e.scrollIntoView({block: 'center'})")
    return loaded


def test_report_page_renders_and_its_tables_sort(report, browser, tmp_path):
    problems: list[str] = []
    with _serving(report.parent) as server:
        page = _page(browser, problems)
        page.goto(page_url(server) + "?renderer=webgl")
        _figures_rendered(page)
        assert page.locator("h2").count() >= 1

        # Tables sort: the friction column of the star table, descending on a second click.
        header = page.locator("table.sortable th", has_text="friction").first
        header.click()
        header.click()
        table = header.locator("xpath=ancestor::table")
        first = table.locator("tbody tr").first.locator("td").nth(1).inner_text()
        assert header.get_attribute("aria-sort") == "descending" and first == "1.5"
        assert page.locator("button.replay").first.get_attribute("data-rrd").startswith("replays/")
        _shot(page, tmp_path, "report_page.png")
        assert problems == []


# Nightly: the viewer starts in about 10 s, but then parses the recording's A1 meshes and
# renders them in software WebGL: a minute of a core's time (66-78 CPU-s of Chromium, measured
# 2026-12-20) that no smaller check replaces. The page itself is checked by default above.
@pytest.mark.slow
def test_a_replay_of_the_report_page_loads_its_recording(report, browser, tmp_path):
    problems: list[str] = []
    responses: list[tuple[int, str]] = []
    began = time.perf_counter()
    with _serving(report.parent) as server:
        page = _page(browser, problems, responses)
        page.goto(page_url(server) + "?renderer=webgl")
        _figures_rendered(page)
        recording = page.locator("button.replay").first.get_attribute("data-rrd")
        assert recording.startswith("replays/")
        loaded = _replay_loads(page, server, report.parent, responses, began)
        shot = _shot(page, tmp_path, "report_replay.png")
        print(f"recording loaded {loaded:.0f} s; {shot}")
        assert problems == []


# `bench demo` (no training) at its cheapest: the paper policy, no real clip; the viewer's
# start in software WebGL is most of its minute or two, as for the report page above.
@pytest.mark.slow
def test_the_demo_page_plays_its_recordings(browser, tmp_path, capsys):
    from quadmimic.benchmark.cli import main

    out = tmp_path / "demo"
    assert main(["demo", "--policy", "paper", "--no-real", "-o", str(out), "--json"]) == 0
    capsys.readouterr()
    problems: list[str] = []
    responses: list[tuple[int, str]] = []
    with _serving(out) as server:
        page = _page(browser, problems, responses)
        page.goto(page_url(server) + "?renderer=webgl")
        assert page.locator("button.replay").count() >= 2
        loaded = _replay_loads(page, server, out, responses, time.perf_counter())
        shot = _shot(page, tmp_path, "demo_replay.png")
        print(f"demo recording loaded {loaded:.0f} s; {shot}")
        assert problems == []


def test_from_disk_the_page_renders_and_says_how_to_replay(report, browser):
    problems: list[str] = []
    page = _page(browser, problems)
    page.goto(report.as_uri())
    _figures_rendered(page)
    page.locator("button.replay").first.click()
    note = page.locator(".viewer-slot .note").first
    assert "bench report serve" in note.inner_text()
    assert page.locator("iframe").count() == 0
    assert problems == []
