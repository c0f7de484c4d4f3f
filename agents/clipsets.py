"""Clip sets by name: built-in sets, F2 datasets, or clip files / directories on disk."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from quadmimic.envs.motion.builtin import stand_clip, trot_clip
from quadmimic.envs.motion.clip import MotionClip
from quadmimic.envs.motion.library import MotionLibrary

# Small sets that need no dataset build: the trot benchmark and tests use them.
BUILTIN_SETS: dict[str, Callable[[], list[MotionClip]]] = {
    "trot": lambda: [trot_clip()],
    "stand": lambda: [stand_clip()],
    "stand_trot": lambda: [stand_clip(), trot_clip()],
}


def load_clips(spec: str) -> MotionLibrary:
    """The clip set ``spec``: a built-in set, a dataset name (built on first use), a directory
    of ``.npz`` clips or one clip file; ``SET:sel1,sel2`` keeps the clips whose motion type or
    name is listed, in the set's order (``validation:star``, ``paper:jump``)."""
    base, sep, selector = spec.partition(":")
    if sep and not Path(spec).exists():
        library = load_clips(base)
        wanted = [s.strip() for s in selector.split(",") if s.strip()]
        chosen = [c for c in library.clips if c.motion_type in wanted or c.name in wanted]
        if not chosen:
            raise ValueError(
                f"no clip of {base!r} matches {selector!r} "
                f"(types: {sorted(set(library.motion_types))})"
            )
        return MotionLibrary(chosen, robot=library.robot)
    if spec in BUILTIN_SETS:
        return MotionLibrary(BUILTIN_SETS[spec]())
    from quadmimic.envs.motion import datasets

    return datasets.load_dataset(spec)


def describe(spec: str) -> str:
    if spec in BUILTIN_SETS:
        return f"built-in set {spec!r}"
    return f"clips {spec!r}" if Path(spec).exists() else f"dataset {spec!r}"
