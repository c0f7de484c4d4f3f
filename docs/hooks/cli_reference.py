"""MkDocs hook: the page ``cli.md``, generated from ``bench``'s parsers at build time."""

from __future__ import annotations

from mkdocs.structure.files import File


def on_files(files, config):
    from quadmimic.benchmark.cli_reference import markdown

    files.append(File.generated(config, "cli.md", content=markdown()))
    return files
