"""The HTML report carries the markdown's sections, figures, tables and verdicts, sortable
per-clip tables and one in-page replay per recording; ``bench report serve`` serves it."""

from __future__ import annotations

import re
import threading
import urllib.request
from pathlib import Path

import pytest

from quadmimic.benchmark.cli import main
from quadmimic.reports.html import REPLAYS, VIEWER, build_html
from quadmimic.reports.report import build_report
from quadmimic.reports.serve import make_server, page_url
from quadmimic.reports.viewer_assets import FILES, STAMP, folder_size, rerun_version


@pytest.fixture
def home(smoke_home, monkeypatch):
    monkeypatch.setenv("QUADMIMIC_HOME", str(smoke_home))
    return smoke_home


def _text(fragment: str) -> str:
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", "", fragment)).strip()


def test_html_has_the_markdowns_sections_figures_verdicts_and_replays(home):
    markdown = build_report(["friction_sweep"], out_dir=home / "reports")
    page = build_html(markdown, viewer=False).read_text()
    text = markdown.read_text()
    headings = re.findall(r"^## (.+)$", text, re.M)
    assert [_text(h) for h in re.findall(r"<h2[^>]*>(.*?)</h2>", page)] == [
        h.replace("`", "") for h in headings
    ]
    for figure in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert f'<img src="{figure}"' in page
    for verdict in re.findall(r"\*\*(paper|here):\*\* (.+)$", text, re.M):
        assert _text(verdict[1].replace("`", ""))[:80] in _text(page)
    # Every markdown table, plus per-clip ones: all sortable.
    tables = re.findall(r"<table[^>]*>", page)
    assert len(tables) > text.count("|---|") and all("sortable" in t for t in tables)
    assert "random_mixed_000" in page and "com_error_mean" in page  # per-clip columns
    replays = re.findall(r'data-rrd="([^"]+)"', page)
    assert len(replays) == 6  # two variants × three frictions, as the markdown links
    for replay in replays:
        assert replay.startswith(f"{REPLAYS}/") and (markdown.parent / replay).stat().st_size
        assert f'href="{replay}"' in page


def test_a_report_outside_the_data_directory_still_gets_its_replays(home, tmp_path):
    markdown = build_report(["friction_sweep"], out_dir=tmp_path / "elsewhere")
    assert "`$QUADMIMIC_HOME/runs/" in markdown.read_text()  # no relative link from there
    page = build_html(markdown, viewer=False).read_text()
    replays = re.findall(r'data-rrd="([^"]+)"', page)
    assert len(replays) == 6 and all((markdown.parent / r).is_file() for r in replays)


def test_viewer_is_copied_from_the_installed_sdk_and_served_with_the_wasm_type(
    home, tmp_path, capsys
):
    assert main(["report", "friction_sweep", "-o", str(tmp_path / "report"), "--html"]) == 0
    assert f"html: {tmp_path / 'report' / 'report.html'}" in capsys.readouterr().out
    markdown = tmp_path / "report" / "report.md"
    viewer = markdown.parent / VIEWER
    assert (viewer / STAMP).read_text().strip() == rerun_version()
    assert (viewer / "re_viewer_bg.wasm").read_bytes()[:4] == b"\0asm"
    # Too large for the repository (reports/examples carries no viewer): measured ~49 MB.
    assert folder_size(viewer) > 25e6
    server = make_server(markdown.parent, 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        with urllib.request.urlopen(page_url(server)) as response:
            assert b'class="replay"' in response.read()
        base = page_url(server).rsplit("/", 1)[0]
        wasm = urllib.request.Request(f"{base}/{VIEWER}/re_viewer_bg.wasm", method="HEAD")
        with urllib.request.urlopen(wasm) as response:
            assert response.headers["Content-Type"] == "application/wasm"
        assert set(FILES) <= {p.name for p in viewer.iterdir()}
    finally:
        server.shutdown()
        server.server_close()


def test_serve_without_a_report_is_one_line(tmp_path, capsys):
    assert main(["report", "serve", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench: error:") and "bench report --html" in err
    assert len(err.splitlines()) == 1
    assert main(["report", "serve", str(tmp_path), "--port", "70000"]) == 2
    assert main(["report", "serve", "a", "b"]) == 2


def test_sort_script_and_style_are_inline(home, tmp_path):
    # file:// pages may not load scripts as modules or fetch files: everything but the
    # replay must live in the page itself.
    markdown = build_report(["friction_sweep"], out_dir=tmp_path / "report")
    page = build_html(markdown, viewer=False).read_text()
    assert "makeSortable" in page and "<style>" in page
    assert not re.search(r"<script[^>]+src=", page)
    assert Path(markdown.parent / "report.html").exists()
