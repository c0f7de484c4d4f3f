"""``bench report --html``: the markdown report as one HTML folder, replays playable in place.

The page is rendered from ``report.md`` itself (markdown-it-py, CommonMark with tables), so
its sections, figures, tables and verdicts are those of the markdown by construction. Then:

- every table sorts by a click on its header (inline script, works from ``file://``);
- each section gets the per-clip results of its runs' final evaluations (``runs: …`` of its
  header), and each recording the per-clip table of its own evaluation; both sort;
- each Rerun recording (``.rrd`` link, or ``$QUADMIMIC_HOME/…`` path of a report written
  outside the data directory) is copied into ``replays/`` (a hard link when it can be) with
  a button that opens it in Rerun's web viewer, inside the page;
- the viewer (``viewer/``, from the installed rerun-sdk: :mod:`quadmimic.reports.viewer_assets`).

The folder opens from disk with no server for everything but the replays: browsers refuse a
``file://`` page's ``fetch`` of the viewer's wasm and of the ``.rrd`` (measured with
Chromium), so a replay needs the folder served over HTTP, by ``bench report serve`` or any
static server. The page says so in place of the viewer when opened from disk.
"""

from __future__ import annotations

import html
import os
import re
import shutil
from importlib import resources
from pathlib import Path

import pandas as pd
from markdown_it import MarkdownIt
from markdown_it.token import Token

from quadmimic.assets.storage import data_home, runs_dir, write_atomic
from quadmimic.reports.viewer_assets import copy_viewer

REPLAYS = "replays"
VIEWER = "viewer"
HOME_PREFIX = "$QUADMIMIC_HOME/"
# The header line of each section lists its run directories: "…; runs: a1b2…, c3d4…".
RUNS_LINE = re.compile(r"; runs: ([\w.,\- ]+)$")
PER_CLIP_COLUMNS = (
    *("clip", "motion_type", "survived", "tracked", "end_time_s", "duration_s"),
    *("com_error_mean", "orientation_error_mean", "feet_error_mean", "reward_mean"),
)


def _static(name: str) -> str:
    return resources.files("quadmimic.reports").joinpath("html_static", name).read_text()


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def per_clip_table(csv_path: Path) -> str:
    """A sortable HTML table of an evaluation's per-clip CSV."""
    df = pd.read_csv(csv_path)
    df = df[[c for c in PER_CLIP_COLUMNS if c in df.columns]]
    return df.to_html(index=False, classes="sortable per-clip", border=0, float_format="%.3f")


class _Page:
    """One rendering: the replays copied so far and the HTML fragments placed after tokens."""

    def __init__(self, markdown_path: Path, out: Path):
        self.source = markdown_path.parent
        self.out = out
        self.replays: dict[Path, str] = {}
        self.blocks = 0

    def replay(self, path: Path) -> str:
        """The copy of recording ``path`` in the folder (relative URL)."""
        path = path.resolve()
        if path not in self.replays:
            parts = path.parts
            # RUN/recordings/TAG/CLIP.rrd -> RUN-TAG-CLIP.rrd: unique and readable.
            name = "-".join(parts[-4:-3] + parts[-2:]) if len(parts) >= 4 else path.name
            target = self.out / REPLAYS / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.unlink(missing_ok=True)
            try:
                os.link(path, target)
            except OSError:  # another file system, or links not allowed
                shutil.copyfile(path, target)
            self.replays[path] = f"{REPLAYS}/{name}"
        return self.replays[path]

    def replay_block(self, path: Path) -> str:
        url = self.replay(path)
        self.blocks += 1
        # By id, not position: the browser moves a block (the table, the viewer) out of the
        # paragraph a loose list item wraps its text in.
        slot = f"replay-{self.blocks}"
        block = (
            f' <button type="button" class="replay" data-rrd="{html.escape(url)}" '
            f'data-slot="{slot}">▶ replay here</button>'
        )
        evaluation = path.parent.parent.parent / "eval" / f"{path.parent.name}.csv"
        if evaluation.exists():
            block += (
                "<details><summary>per-clip results of this evaluation</summary>"
                f"{per_clip_table(evaluation)}</details>"
            )
        return block + f'<div class="viewer-slot" id="{slot}"></div>'

    def recording_of(self, token: Token) -> Path | None:
        """The existing recording a link or a ``$QUADMIMIC_HOME/…`` code span points at."""
        if token.type == "link_open":
            href = str(token.attrGet("href") or "")
            path = self.source / href
        elif token.type == "code_inline" and token.content.startswith(HOME_PREFIX):
            href = token.content
            path = Path(data_home()) / href[len(HOME_PREFIX) :]
        else:
            return None
        # A recording planted as a link would put whatever it points at into the served
        # folder (hard-linked or copied there): not a replay.
        recording = href.endswith(".rrd") and path.is_file() and not path.is_symlink()
        return path if recording else None

    def inline(self, children: list[Token]) -> list[Token]:
        out: list[Token] = []
        pending: Path | None = None
        for token in children:
            recording = self.recording_of(token)
            if token.type == "code_inline" and recording is not None:
                link = Token("html_inline", "", 0)
                link.content = (
                    f'<a href="{html.escape(self.replay(recording))}">'
                    f"<code>{html.escape(token.content)}</code></a>" + self.replay_block(recording)
                )
                out.append(link)
                continue
            if recording is not None:
                token.attrSet("href", self.replay(recording))
                pending = recording
            out.append(token)
            if token.type == "link_close" and pending is not None:
                block = Token("html_inline", "", 0)
                block.content = self.replay_block(pending)
                out.append(block)
                pending = None
        return out

    def runs_tables(self, text: str) -> str:
        match = RUNS_LINE.search(text)
        if not match:
            return ""
        parts = []
        for key in (k.strip() for k in match.group(1).split(",")):
            final = runs_dir() / key / "eval" / "final.csv"
            if key and final.exists():
                parts.append(f"<h4>run <code>{html.escape(key)}</code></h4>{per_clip_table(final)}")
        if not parts:
            return ""
        return (
            '<details class="runs"><summary>per-clip results: final evaluation of each run on '
            f"its training clips</summary>{''.join(parts)}</details>"
        )


def render(markdown_path: Path | str, out: Path | str | None = None) -> str:
    """The HTML page of ``markdown_path`` (recordings copied into ``out``'s ``replays/``)."""
    markdown_path = Path(markdown_path)
    out = Path(out) if out else markdown_path.parent
    text = markdown_path.read_text()
    page = _Page(markdown_path, out)
    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse(text)
    toc = []
    for i, token in enumerate(tokens):
        if token.type == "table_open":
            token.attrSet("class", "sortable")
        elif token.type == "heading_open" and token.tag == "h2":
            title = tokens[i + 1].content
            token.attrSet("id", _slug(title))
            toc.append((title.replace("`", ""), _slug(title)))
        elif token.type == "inline" and token.children:
            token.children = page.inline(token.children)
            extra = page.runs_tables(token.content)
            if extra:
                token.children.append(Token("html_inline", "", 0, content=extra))
    body = md.renderer.render(tokens, md.options, {})
    title = next((t.content for t in tokens if t.type == "inline"), "quadmimic report")
    nav = "".join(f'<li><a href="#{slug}">{html.escape(t)}</a></li>' for t, slug in toc)
    return (
        '<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title>"
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<style>{_static('report.css')}</style></head><body>"
        f'<nav><ul>{nav}</ul></nav><main data-viewer="{VIEWER}/index.html">{body}</main>'
        f"<script>{_static('report.js')}</script></body></html>\n"
    )


def build_html(markdown_path: Path | str, viewer: bool = True) -> Path:
    """Write ``report.html`` beside ``markdown_path`` with its ``replays/`` and (``viewer``)
    Rerun's web viewer in ``viewer/``; returns the HTML path."""
    markdown_path = Path(markdown_path)
    out = markdown_path.parent
    page = render(markdown_path, out)
    if viewer and 'class="replay"' in page:
        copy_viewer(out / VIEWER)
    return write_atomic(out / "report.html", page)
