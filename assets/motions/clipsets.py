"""Clip sets by name: the one grammar every command, config and report uses to name clips.

A clip set is

- a built-in set: ``trot``, ``stand``, ``stand_trot`` (made from the robot model, no build;
  10 s clips), or one of them with a length: ``stand_trot_2s`` (clips of 2 s, for the tiny
  runs of tests and CLI smoke checks: their evaluations cost a fifth);
- a dataset name (:data:`~quadmimic.assets.motions.datasets.DATASETS`, or ``real``: the real
  motion files, :mod:`~quadmimic.assets.motions.real`; built on first use);
- a directory of ``.npz`` clips (in its manifest's order, if it has one) or one clip file;
- ``SET:sel1,sel2``: the clips of ``SET`` whose motion type or name is listed, in ``SET``'s
  order (``validation:star``, ``paper:jump``, ``smoke:trot_000``);
- ``real_train`` / ``real_heldout``: the fixed split of ``real``
  (:data:`~quadmimic.assets.motions.real.TRAIN_SPLIT`, its reason in the docstring);
- ``A+B``: the clips of ``A``, then those of ``B`` (names must stay unique);
- ``SET*N``: ``SET`` with every clip weighing ``N`` (an integer, 1 to 1000) in the clip
  samplers: drawn as if it were ``N`` clips (``real_train*3+nightly`` gives the 11 real clips
  three times the draws of a generated clip). ``+`` binds loosest, then ``*``, then ``:``.

Commands that act on one clip (``bench motions show``) name it by :func:`resolve_clip`: a
clip file, or ``DATASET/CLIP`` with ``CLIP`` a file stem or clip name of a built dataset.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from quadmimic.assets.motions.builtin import stand_clip, trot_clip
from quadmimic.assets.motions.clip import ClipFormatError, MotionClip, load_clip

# Small sets that need no dataset build: the trot benchmark and tests use them.
BUILTIN_SETS: dict[str, Callable[..., list[MotionClip]]] = {
    "trot": lambda seconds=10.0: [trot_clip(duration=seconds)],
    "stand": lambda seconds=10.0: [stand_clip(duration=seconds)],
    "stand_trot": lambda seconds=10.0: [stand_clip(duration=seconds), trot_clip(duration=seconds)],
}
"""Built-in sets by name: each takes the clips' length in seconds (10 by default)."""


BUILTIN_SECONDS = (0.5, 60.0)
"""The lengths a built-in set takes after ``_`` (``trot_2s``): at least a few control steps,
at most what a generated clip spans."""


def builtin_set(spec: str) -> list[MotionClip] | None:
    """The clips of built-in set ``spec`` (``stand_trot``, ``trot_2s``, ...); None if ``spec``
    names no built-in set."""
    if spec in BUILTIN_SETS:
        return BUILTIN_SETS[spec]()
    base, sep, length = spec.rpartition("_")
    if not sep or base not in BUILTIN_SETS or not length.endswith("s"):
        return None
    try:
        seconds = float(length[:-1])
    except ValueError:
        return None
    low, high = BUILTIN_SECONDS
    if not low <= seconds <= high:
        raise ValueError(f"clip set {spec!r}: a built-in set's length is {low} to {high} s")
    return BUILTIN_SETS[base](seconds)


MAX_WEIGHT = 1000
"""The largest ``SET*N``: AMS deals a clip of weight N as N cards of its deck."""


def load_clip_set(spec: str, build: bool = True) -> list[MotionClip]:
    """The clips of clip set ``spec`` (see the module docstring), in order.

    A dataset that is not built yet is built first, unless ``build`` is False (then
    :class:`~quadmimic.assets.motions.datasets.DatasetError`).
    """
    if "+" in spec and not Path(spec).exists():
        parts = spec.split("+")
        if any(not p.strip() for p in parts):
            raise ValueError(f"clip set {spec!r}: an empty part around '+'")
        return require_unique_names(spec, [c for p in parts for c in load_clip_set(p, build)])
    if "*" in spec and not Path(spec).exists():
        base, _, factor = spec.rpartition("*")
        if not factor.strip().isdigit() or not 1 <= int(factor) <= MAX_WEIGHT:
            raise ValueError(
                f"clip set {spec!r}: the weight after '*' must be an integer in [1, {MAX_WEIGHT}]"
            )
        weight = int(factor)
        return [
            replace(
                c, info={**c.info, "sampling_weight": weight * c.info.get("sampling_weight", 1)}
            )
            for c in load_clip_set(base, build)
        ]
    from quadmimic.assets.motions import real

    if spec in real.SPLITS:
        by_name = {c.name: c for c in load_clip_set(real.REAL_DATASET, build)}
        return [by_name[name] for name in real.SPLITS[spec]]
    base, sep, selector = spec.partition(":")
    if sep and not Path(spec).exists():
        clips = load_clip_set(base, build)
        wanted = [s.strip() for s in selector.split(",") if s.strip()]
        chosen = [c for c in clips if c.motion_type in wanted or c.name in wanted]
        if not chosen:
            types = sorted({c.motion_type for c in clips})
            raise ValueError(f"no clip of {base!r} matches {selector!r} (types: {types})")
        return chosen
    builtin = builtin_set(spec)
    if builtin is not None:
        return builtin
    from quadmimic.assets.motions import datasets

    return require_unique_names(
        spec, [load_clip(path) for path in datasets.clip_files(spec, build)]
    )


def require_unique_names(spec: str, clips: list[MotionClip]) -> list[MotionClip]:
    """``clips``, unless two share a name: results, samplers and recordings are keyed by it,
    so one clip's numbers would overwrite the other's."""
    seen: dict[str, str] = {}
    for clip in clips:
        if clip.name in seen:
            raise ClipFormatError(
                f"clip set {spec!r}: two clips are named {clip.name!r} "
                f"({seen[clip.name]} and {clip.source}); clip names must be unique"
            )
        seen[clip.name] = clip.source
    return clips


def resolve_clip(spec: str) -> MotionClip:
    """A clip file path, or ``DATASET/CLIPNAME`` of a built dataset (by clip name or stem)."""
    path = Path(spec).expanduser()
    if path.is_file():
        return load_clip(path)
    dataset, sep, clip_name = spec.partition("/")
    if sep:
        from quadmimic.assets.motions import datasets

        if dataset in datasets.DATASETS or dataset == "real":
            files = datasets.clip_files(dataset, build=False)
            for file in files:
                if file.stem == clip_name:
                    return load_clip(file)
            for file in files:
                clip = load_clip(file)
                if clip.name == clip_name:
                    return clip
            raise ClipFormatError(f"dataset {dataset!r} has no clip named {clip_name!r}")
    raise ClipFormatError(f"{spec}: no such clip file (and not DATASET/CLIPNAME)")
