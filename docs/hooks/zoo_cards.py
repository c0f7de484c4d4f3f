"""MkDocs hook: each zoo policy's ``MODEL_CARD.md`` (``assets/policies/NAME/``) as the page
``zoo/NAME.md`` of the site: the card the package ships, not a copy that could drift."""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File

POLICIES = Path(__file__).resolve().parents[2] / "assets" / "policies"


def on_files(files, config):
    for card in sorted(POLICIES.glob("*/MODEL_CARD.md")):
        name = card.parent.name
        files.append(File.generated(config, f"zoo/{name}.md", abs_src_path=str(card)))
    return files
