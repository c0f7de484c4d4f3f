"""MkDocs hook: ``reports/examples/`` (the checked-in sample reports, their figures and the
benchmark JSON) as ``examples/`` of the site, so pages link the very files the repository
holds instead of copies that could drift."""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File

REPORTS = Path(__file__).resolve().parents[2] / "reports"


def on_files(files, config):
    for path in sorted((REPORTS / "examples").rglob("*")):
        if path.is_file():
            rel = path.relative_to(REPORTS).as_posix()
            files.append(File(rel, str(REPORTS), config["site_dir"], config["use_directory_urls"]))
    return files
