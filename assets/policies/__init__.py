"""The model zoo: trained policies shipped with the package, named ``zoo:<name>``.

Each policy is a folder here (package data, so a wheel carries it)::

    <name>/policy.onnx    the exported policy (``bench export``), byte for byte
    <name>/policy.json    its spec, as ``bench export`` wrote it
    <name>/card.json      the model card's facts and evaluation figures, written by code
    <name>/MODEL_CARD.md  the card rendered from card.json (never edited by hand)

The folders are read-only data: whatever evaluates a zoo policy works on a copy of its two
policy files in the data directory (:mod:`quadmimic.agents.zoo`), so an installed package is
never written into. Nothing here imports another quadmimic package.
"""

from __future__ import annotations

from pathlib import Path

ZOO_PREFIX = "zoo:"
"""What names a zoo policy wherever a policy file is expected (``bench eval --policy``)."""
CARD_FILE = "card.json"
CARD_MARKDOWN = "MODEL_CARD.md"


class ZooError(ValueError):
    """An unknown zoo name, or a zoo folder with a file missing (the message names it)."""


def zoo_root() -> Path:
    """The folder holding the zoo's policies (inside the installed package)."""
    return Path(__file__).resolve().parent


def zoo_names() -> list[str]:
    """The zoo's policy names, sorted: every sub-folder with a ``policy.onnx``."""
    return sorted(p.parent.name for p in zoo_root().glob("*/policy.onnx"))


def zoo_dir(name: str) -> Path:
    """The folder of zoo policy ``name``; :class:`ZooError` naming the known ones."""
    if name not in zoo_names():
        known = ", ".join(zoo_names()) or "none"
        raise ZooError(f"no zoo policy {name!r} (the zoo has: {known})")
    folder = zoo_root() / name
    for file in ("policy.onnx", "policy.json", CARD_FILE):
        if not (folder / file).is_file():
            raise ZooError(f"{folder / file}: missing from the zoo (reinstall the package)")
    return folder


def zoo_name(spec: str) -> str | None:
    """``NAME`` of a ``zoo:NAME`` spec, else None (a path)."""
    return spec[len(ZOO_PREFIX) :] if spec.startswith(ZOO_PREFIX) else None
