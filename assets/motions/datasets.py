"""Named motion datasets: specs, cached deterministic builds, their files, and Table I.

``build_dataset(name)`` writes ``motions_dir()/<name>/<type>_<i>.npz`` and a ``manifest.json``
(spec, seed, generator version, per-file sha256). Clip ``i`` of type ``k`` is drawn from
``SeedSequence(seed, spawn_key=(index of k in MOTION_TYPES, i))``, so every clip depends on
the seed alone (not on build order), a rebuild gives byte-identical files, and a build that
was killed halfway is finished by regenerating only what is missing or unreadable. A build
whose manifest matches the spec, generator version and file hashes is a no-op.

Datasets (all 60 Hz):

- ``paper``: Table I, 701 clips of 15 types, 10 s each.
- ``validation``: 47 random-mixed clips of 30 s and one 40 s star trace, from another seed
  (the paper's held-out long clips; never used in training).
- ``nightly``: 19 clips of 10 s, every type at least once (the CI training benchmark).
- ``smoke``: 5 clips of 4 s, for tests.

``real`` (:mod:`quadmimic.assets.motions.real`) is not generated: it imports the real motion
files of the shared data, and is named by clip sets and ``bench motions`` like these.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import zipfile
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadmimic.assets.motions.clip import (
    FPS_RANGE,
    MAX_META_BYTES,
    MOTION_TYPES,
    ClipFormatError,
    MotionClip,
    load_clip,
    save_clip,
)
from quadmimic.assets.motions.generator import GENERATED_TYPES, GENERATOR_VERSION, generate_clip
from quadmimic.assets.storage import file_lock, motions_dir, write_atomic
from quadmimic.assets.stored import DamagedFileError, parse_json, read_json, safe_name
from quadmimic.assets.validation import require_finite_range

MANIFEST = "manifest.json"
PENDING = "build.json"  # present while a build is in progress (or was killed)
MANIFEST_FORMAT = "quadmimic-motion-dataset"
MANIFEST_VERSION = 1

# Table I of the paper: motion type, its name in the table, number of clips.
TABLE_ONE: tuple[tuple[str, str, int], ...] = (
    ("stand", "Stand", 1),
    ("step", "Step", 1),
    ("pace", "Pace", 200),
    ("trot", "Trot", 50),
    ("gallop", "Gallop", 1),
    ("jump", "Jump", 200),
    ("turn_left", "Turn Left", 51),
    ("turn_right", "Turn Right", 51),
    ("sit", "Sit", 1),
    ("lie", "Lie", 1),
    ("turn_left_in_place", "Turn Left In-Place", 25),
    ("turn_right_in_place", "Turn Right In-Place", 25),
    ("triangle", "Triangle Trace", 1),
    ("star", "Star Trace", 1),
    ("random_mixed", "Random Mixed", 92),
)
TYPE_TITLES = {key: title for key, title, _ in TABLE_ONE} | {"imported": "Imported"}


class DatasetError(ValueError):
    """An unknown dataset name, a dataset that is not built, or a bad spec."""


@dataclass(frozen=True)
class ClipGroup:
    """Clips of one motion type in a dataset."""

    motion_type: str
    """A generated type (:data:`~quadmimic.assets.motions.generator.GENERATED_TYPES`)."""
    count: int
    """How many clips of it."""
    duration: float = 10.0
    """Seconds per clip: the paper's clips are 10 s."""

    def __post_init__(self) -> None:
        if self.motion_type not in GENERATED_TYPES:
            raise DatasetError(
                f"ClipGroup: no generator for {self.motion_type!r} "
                f"(known: {', '.join(GENERATED_TYPES)})"
            )
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1:
            raise DatasetError(f"ClipGroup {self.motion_type}: count must be an int >= 1")
        if not isinstance(self.duration, (int, float)) or not 0 < self.duration <= 600:
            raise DatasetError(f"ClipGroup {self.motion_type}: duration must be in (0, 600] s")


@dataclass(frozen=True)
class DatasetSpec:
    """A named, seeded list of clip groups (one group per motion type)."""

    name: str
    """The dataset's name and directory under ``motions/``."""
    groups: tuple[ClipGroup, ...]
    """Its clips, one group per motion type, in file order."""
    seed: int
    """The seed every clip's random stream is spawned from: one seed, one dataset."""
    fps: float = 60.0
    """Frame rate of every clip."""
    description: str = ""
    """One line for ``bench motions list``."""

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[a-z][a-z0-9_-]*", self.name):
            raise DatasetError(f"DatasetSpec: bad name {self.name!r} (lower-case, digits, _-)")
        object.__setattr__(self, "groups", tuple(self.groups))
        if not self.groups:
            raise DatasetError(f"DatasetSpec {self.name}: no clip groups")
        types = [g.motion_type for g in self.groups]
        if len(set(types)) != len(types):
            raise DatasetError(f"DatasetSpec {self.name}: a motion type appears twice")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise DatasetError(f"DatasetSpec {self.name}: seed must be an int >= 0")
        require_finite_range(
            f"DatasetSpec {self.name}: fps", self.fps, *FPS_RANGE, "Hz", error=DatasetError
        )

    @property
    def counts(self) -> dict[str, int]:
        return {g.motion_type: g.count for g in self.groups}

    @property
    def num_clips(self) -> int:
        return sum(g.count for g in self.groups)

    def entries(self) -> list[tuple[str, str, float, tuple[int, int]]]:
        """(file name, motion type, duration, spawn key) of every clip, in order."""
        return [
            (
                f"{g.motion_type}_{i:03d}.npz",
                g.motion_type,
                float(g.duration),
                (MOTION_TYPES.index(g.motion_type), i),
            )
            for g in self.groups
            for i in range(g.count)
        ]

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "seed": self.seed,
            "fps": float(self.fps),
            "groups": [[g.motion_type, g.count, float(g.duration)] for g in self.groups],
        }


def _nightly() -> tuple[ClipGroup, ...]:
    extra = {"pace": 2, "trot": 2, "jump": 2, "random_mixed": 2}
    return tuple(ClipGroup(key, extra.get(key, 1)) for key, _, _ in TABLE_ONE)


def _tenth() -> tuple[ClipGroup, ...]:
    # Table I at one tenth, every type kept: the paper's imbalance (20 pace and 20 jump
    # clips beside single sit, lie and gallop clips) is what AMS is claimed to handle.
    return tuple(ClipGroup(key, max(1, round(count / 10))) for key, _, count in TABLE_ONE)


DATASETS: dict[str, DatasetSpec] = {
    spec.name: spec
    for spec in (
        DatasetSpec(
            "paper",
            tuple(ClipGroup(key, count) for key, _, count in TABLE_ONE),
            seed=701,
            description="Table I: 701 clips, 15 types, 10 s at 60 Hz",
        ),
        DatasetSpec(
            "validation",
            (ClipGroup("random_mixed", 47, 30.0), ClipGroup("star", 1, 40.0)),
            seed=47047,
            description="held out: 47 random-mixed clips of 30 s and a 40 s star trace",
        ),
        DatasetSpec("nightly", _nightly(), seed=2024, description="19 clips of 10 s, every type"),
        DatasetSpec(
            "findings",
            _tenth(),
            seed=7010,
            description="Table I at one tenth: 75 clips of 10 s, every type, the same imbalance",
        ),
        DatasetSpec(
            "smoke",
            tuple(
                ClipGroup(key, 1, 4.0)
                for key in ("trot", "jump", "turn_left_in_place", "sit", "random_mixed")
            ),
            seed=5,
            description="5 clips of 4 s for tests",
        ),
    )
}


def get_spec(name: str) -> DatasetSpec:
    try:
        return DATASETS[name]
    except KeyError:
        raise DatasetError(f"unknown dataset {name!r} (known: {', '.join(DATASETS)})") from None


def dataset_dir(name: str) -> Path:
    """Where dataset ``name`` lives (``motions_dir()/<name>``), built or not."""
    return motions_dir() / get_spec(name).name


def clip_rng(spec: DatasetSpec, spawn_key: tuple[int, int]) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=spawn_key))


def generate(spec: DatasetSpec, entry: tuple[str, str, float, tuple[int, int]]) -> MotionClip:
    """The clip of one manifest entry (deterministic)."""
    file, motion_type, duration, key = entry
    return generate_clip(
        motion_type, clip_rng(spec, key), duration=duration, fps=spec.fps, name=file[:-4]
    )


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _read_json(path: Path) -> dict | None:
    """A build's own JSON file, None when missing or damaged (the build redoes it)."""
    try:
        return read_json(path)
    except (OSError, DamagedFileError):
        return None


def _clip_entries(manifest: dict) -> list[dict]:
    """A manifest's clip entries that are objects (a damaged one fails the hash check)."""
    listed = manifest.get("clips", [])
    return [c for c in listed if isinstance(c, dict)] if isinstance(listed, list) else []


def _write_json(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(data, indent=1, sort_keys=True) + "\n")


def _identity(spec: DatasetSpec) -> dict:
    return {"spec": spec.to_json(), "generator_version": GENERATOR_VERSION}


def _manifest_ok(root: Path, spec: DatasetSpec, verify: bool = True) -> bool:
    """The manifest matches the spec and generator, and (verify) every file its hash."""
    manifest = _read_json(root / MANIFEST)
    if manifest is None or {k: manifest.get(k) for k in ("spec", "generator_version")} != (
        _identity(spec)
    ):
        return False
    files = [entry[0] for entry in spec.entries()]
    listed = _clip_entries(manifest)
    if [c.get("file") for c in listed] != files:
        return False
    if not verify:
        return all((root / f).is_file() for f in files)
    return all(
        (root / c["file"]).is_file() and _sha256(root / c["file"]) == c.get("sha256")
        for c in listed
    )


def _usable(path: Path, name: str, motion_type: str) -> bool:
    try:
        clip = load_clip(path)
    except ClipFormatError:
        return False
    return clip.name == name and clip.motion_type == motion_type


def build_dataset(
    name: str, force: bool = False, progress: Callable[[int, int], None] | None = None
) -> Path:
    """Build dataset ``name`` (cached: a no-op when already built); returns its directory.

    ``force`` regenerates every clip. A build that was interrupted is finished: clips already
    written by a build of the same spec and generator are kept if they load, the rest are
    generated. ``progress(done, total)`` is called after each clip.
    """
    spec = get_spec(name)
    root = dataset_dir(name)
    if not force and _manifest_ok(root, spec):
        # Built: nothing to write, so no lock either (a read-only data directory serves it).
        # The manifest is replaced atomically, and lists only files a build finished.
        return root
    # One builder per dataset directory at a time (others wait, then find it built).
    with file_lock(root / ".lock"):
        if not force and _manifest_ok(root, spec):
            return root
        pending = _read_json(root / PENDING)
        resumable = not force and pending == _identity(spec)
        # Files a finished build of this very spec listed, still with their hashes, are kept.
        manifest = _read_json(root / MANIFEST) if not force else None
        entries = spec.entries()
        wanted = {entry[0] for entry in entries}
        good = set()
        if manifest is not None and {k: manifest.get(k) for k in _identity(spec)} == _identity(
            spec
        ):
            good = {
                c["file"]
                for c in _clip_entries(manifest)
                if c.get("file") in wanted
                and (root / c["file"]).is_file()
                and _sha256(root / c["file"]) == c.get("sha256")
            }
        for path in root.iterdir():  # stale clips of another spec, half-written temp files
            if (path.suffix == ".npz" and path.name not in wanted) or ".tmp" in path.name:
                path.unlink()
        (root / MANIFEST).unlink(missing_ok=True)
        _write_json(root / PENDING, _identity(spec))
        for done, entry in enumerate(entries, start=1):
            path = root / entry[0]
            keep = entry[0] in good or (
                resumable and path.is_file() and _usable(path, entry[0][:-4], entry[1])
            )
            if not keep:
                save_clip(generate(spec, entry), path)
            if progress is not None:
                progress(done, len(entries))
        clips = [
            {
                "file": file,
                "motion_type": kind,
                "duration": duration,
                "sha256": _sha256(root / file),
            }
            for file, kind, duration, _ in entries
        ]
        manifest = {
            "format": MANIFEST_FORMAT,
            "version": MANIFEST_VERSION,
            **_identity(spec),
            "counts": spec.counts,
            "num_clips": spec.num_clips,
            "clips": clips,
        }
        _write_json(root / MANIFEST, manifest)
        (root / PENDING).unlink()
    return root


def dataset_status(name: str, verify: bool = False) -> str:
    """``built``, ``partial`` (an interrupted build), ``stale`` (other spec or generator,
    or a file gone; with ``verify``, also a file whose hash changed) or ``missing``."""
    spec = get_spec(name)
    root = motions_dir() / spec.name
    if _manifest_ok(root, spec, verify=verify):
        return "built"
    if (root / PENDING).exists():
        return "partial"
    return "stale" if (root / MANIFEST).exists() else "missing"


def _is_dataset_name(name_or_path: str) -> bool:
    # A bare known name means the dataset (use ./paper for a directory called paper).
    return name_or_path in DATASETS and os.sep not in name_or_path


def clip_files(name_or_path: str, build: bool = True) -> list[Path]:
    """The clip files of a dataset name (built first if ``build``), a directory, or a file.

    ``real`` is the dataset of real motion files (:mod:`quadmimic.assets.motions.real`)."""
    if name_or_path == "real":
        from quadmimic.assets.motions import real

        return real.clip_files(build)
    if _is_dataset_name(name_or_path):
        spec = get_spec(name_or_path)
        root = motions_dir() / spec.name
        if build:
            build_dataset(spec.name)
        elif not _manifest_ok(root, spec, verify=False):
            raise DatasetError(
                f"dataset {spec.name!r} is not built (run: bench motions build {spec.name})"
            )
        return [root / entry[0] for entry in spec.entries()]
    path = Path(name_or_path).expanduser()
    if path.is_file():
        return [path]
    if path.is_dir():
        if (path / MANIFEST).exists():
            # A manifest says which files are the set: a damaged one is refused rather than
            # silently replaced by every *.npz beside it.
            try:
                manifest = read_json(
                    path / MANIFEST,
                    "dataset manifest",
                    remedy="restore it, or remove it to use every *.npz of the directory",
                )
            except DamagedFileError as exc:
                raise DatasetError(str(exc)) from None
            clips = manifest.get("clips")
            if not isinstance(clips, list) or not clips:
                raise DatasetError(
                    f"{path / MANIFEST}: 'clips' must be a non-empty list of {{\"file\": ...}} "
                    "entries; restore it, or remove it to use every *.npz of the directory"
                )
            return [_manifest_file(path, entry) for entry in clips]
        files = sorted(path.glob("*.npz"))
        if not files:
            raise ClipFormatError(f"{path}: no .npz clip files in this directory")
        return files
    raise DatasetError(
        f"{name_or_path!r} is neither a dataset (known: {', '.join(DATASETS)}) "
        "nor an existing clip file or directory"
    )


def _manifest_file(root: Path, entry: object) -> Path:
    """The clip file a directory manifest entry names: a file inside ``root``, never beside it.

    A manifest is data from wherever the directory came from: ``../../x.npz`` or an absolute
    path would read a file the user never pointed at.
    """
    file = entry.get("file") if isinstance(entry, dict) else None
    if not isinstance(file, str) or not file:
        raise DatasetError(f"{root / MANIFEST}: clip entry {entry!r:.80} has no 'file' name")
    try:
        safe_name(file, "clip file", root / MANIFEST)
    except DamagedFileError as exc:
        raise DatasetError(
            f"{exc}; a manifest may only name files inside its directory ({root})"
        ) from None
    resolved = (root / file).resolve()
    if not resolved.is_relative_to(root.resolve()):
        raise DatasetError(
            f"{root / MANIFEST}: clip file {file!r} resolves outside {root} ({resolved}); "
            "a manifest may only name files inside its directory"
        )
    return root / file


def _motion_type(path: Path) -> str:
    """A clip's motion type from its metadata alone (no arrays read)."""
    try:
        with zipfile.ZipFile(path) as archive:
            member = archive.getinfo("meta.npy")
            if member.file_size > MAX_META_BYTES + 1024:  # + the .npy header
                raise ValueError(f"'meta' is {member.file_size} bytes")
            raw = np.lib.format.read_array(io.BytesIO(archive.read(member)), allow_pickle=False)
        meta = parse_json(raw.tobytes(), f"{path}: 'meta'")
        return str(meta["motion_type"])
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, DamagedFileError) as exc:
        raise ClipFormatError(f"{path}: not a quadmimic clip file ({exc})") from exc


def table_one(name_or_path: str = "paper", build: bool = True):
    """Table I recounted from the clips on disk: a DataFrame with ``Motion Type`` and
    ``Number of Clips`` in the paper's order, then any other types, then ``Total``."""
    import pandas as pd

    counts = Counter(_motion_type(p) for p in clip_files(name_or_path, build))
    order = [key for key, _, _ in TABLE_ONE]
    order += sorted(set(counts) - set(order))  # e.g. imported clips in a directory
    rows = [(TYPE_TITLES.get(k, k), counts.get(k, 0)) for k in order]
    rows.append(("Total", sum(counts.values())))
    return pd.DataFrame(rows, columns=["Motion Type", "Number of Clips"])
