"""The ``real`` dataset: every real motion file of the shared data, imported onto the A1.

Where the files are: ``$QUADMIMIC_REAL_MOTIONS`` (the folder holding ``dog_keypoints/`` and
``laikago_clips/``), else ``shared/motions`` beside the checkout (the folder that holds this
repository). The files are public data that nobody on this project wrote, kept outside the
repository under their own licences; without them ``real`` cannot be built, and every command
that needs it says so in one line (:class:`RealMotionsMissing`).

:data:`SOURCES` lists the files: the dog captures (CC BY-NC 4.0, AI4Animation) and the
Laikago clips (Apache-2.0, motion_imitation). The two short dog captures and all four Laikago
clips are single gait cycles (the Laikago ones say ``"LoopMode": "Wrap"``; the dog pace and
trot are the cycles those were retargeted from) and are repeated to :data:`LOOP_SECONDS` with
their cycle offsets; the long dog sessions play once. The four first sessions play whole
(9-18 s), as they did before the set grew; the five added later (``dog_walk01``,
``dog_walk02``, ``dog_walk04``, ``dog_run01``, ``dog_run02``) start at the trim points
upstream gives them in ``dog_clips_info.txt`` (the frames before are the dog being set up),
which :attr:`RealSource.trim` records.

``build_real()`` writes ``motions_dir()/real/<name>.npz`` and a ``manifest.json`` with each
clip's provenance: source file (path, sha256, format, licence), importer version, loop,
frames the reach limit, the floor clearance, the settle and the leg separation (of swing
feet, and of stance locks) adjusted, and the clip's sha256. A manifest that matches the sources,
the importer version and every clip's hash makes a build a no-op.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from quadmimic.assets.motions.clip import MOTION_TYPES, save_clip
from quadmimic.assets.motions.datasets import MANIFEST, MANIFEST_FORMAT, DatasetError
from quadmimic.assets.storage import file_lock, motions_dir, write_atomic

REAL_DATASET = "real"
REAL_MOTIONS_ENV = "QUADMIMIC_REAL_MOTIONS"
LOOP_SECONDS = 10.0
"""Looping clips are repeated to this length: a 10 s evaluation episode, the paper's clips."""
_DOG = ("dog_keypoints/LICENSE.txt", "CC BY-NC 4.0 (AI4Animation dog motion capture)")
_LAIKAGO = ("laikago_clips/LICENSE.txt", "Apache-2.0 (erwincoumans/motion_imitation)")


class RealMotionsMissing(DatasetError):
    """The real motion files are not where :func:`real_motions_dir` looks."""


@dataclass(frozen=True)
class RealSource:
    """One real motion file of the ``real`` dataset."""

    file: str
    """Path inside the real-motions folder."""
    name: str
    """The clip's name (unique in the dataset)."""
    motion_type: str
    """Its motion type (``imported`` where it mixes gaits)."""
    fmt: str
    """Its importer format."""
    loop: bool
    """Repeat it to :data:`LOOP_SECONDS` (a single gait cycle)."""
    licence: tuple[str, str]
    """(licence file inside the folder, licence name)."""
    trim: str | None = None
    """``auto``: keep the frames between the trim points of ``dog_clips_info.txt``; None:
    the whole file."""

    def __post_init__(self) -> None:
        if self.motion_type not in MOTION_TYPES:
            raise DatasetError(f"RealSource {self.name}: unknown motion type {self.motion_type!r}")


def _dog(name: str, motion_type: str, loop: bool, trim: str | None = None) -> RealSource:
    return RealSource(
        f"dog_keypoints/{name}_joint_pos.txt", name, motion_type, "dog-keypoints", loop, _DOG, trim
    )


def _laikago(stem: str, name: str, motion_type: str) -> RealSource:
    return RealSource(
        f"laikago_clips/{stem}.txt", name, motion_type, "motion-imitation", True, _LAIKAGO
    )


SOURCES: tuple[RealSource, ...] = (
    _dog("dog_pace", "pace", loop=True),
    _dog("dog_trot", "trot", loop=True),
    _dog("dog_walk00", "imported", loop=False),
    _dog("dog_walk03", "imported", loop=False),
    _dog("dog_run00", "imported", loop=False),
    _dog("dog_turn00", "imported", loop=False),
    _dog("dog_walk01", "imported", loop=False, trim="auto"),
    _dog("dog_walk02", "imported", loop=False, trim="auto"),
    _dog("dog_walk04", "imported", loop=False, trim="auto"),
    _dog("dog_run01", "imported", loop=False, trim="auto"),
    _dog("dog_run02", "imported", loop=False, trim="auto"),
    _laikago("dog_pace", "laikago_pace", "pace"),
    _laikago("dog_trot", "laikago_trot", "trot"),
    _laikago("dog_spin", "laikago_spin", "turn_left_in_place"),  # +1.74 rad per cycle
    _laikago("hopturn", "laikago_hopturn", "imported"),
)


TRAIN_SPLIT: tuple[str, ...] = (
    "dog_pace",
    "dog_walk00",
    "dog_walk01",
    "dog_walk03",
    "dog_walk04",
    "dog_run00",
    "dog_run01",
    "dog_turn00",
    "laikago_pace",
    "laikago_spin",
    "laikago_hopturn",
)
"""The 11 real clips a generalist trains on (clip set ``real_train``)."""
HELDOUT_SPLIT: tuple[str, ...] = ("dog_trot", "dog_walk02", "dog_run02", "laikago_trot")
"""The 4 real clips it never sees (``real_heldout``), fixed before any run. One of each kind
the training split also has, so the split measures transfer to new captures of known
behaviours, not to unseen behaviours: a dog gait cycle (its trot; the pace trains), a long
walking session and a run of the same capture source (the other walks and runs train), and a
Laikago clip (its trot; pace, spin and hop-turn train). Trot is held out twice on purpose:
the generated clips teach trotting, so the dog's and the Laikago's trot test whether that
carries over to real trots."""
SPLITS = {"real_train": TRAIN_SPLIT, "real_heldout": HELDOUT_SPLIT}


def real_motions_dir() -> Path:
    """``$QUADMIMIC_REAL_MOTIONS``, else ``shared/motions`` beside the checkout."""
    configured = os.environ.get(REAL_MOTIONS_ENV)
    if configured:
        return Path(configured).expanduser()
    return Path(__file__).resolve().parents[3] / "shared" / "motions"


def require_sources() -> Path:
    """The real-motions folder, with every source file in it; else :class:`RealMotionsMissing`."""
    root = real_motions_dir()
    where = f"{REAL_MOTIONS_ENV}={root}" if os.environ.get(REAL_MOTIONS_ENV) else f"{root}"
    missing = [s.file for s in SOURCES if not (root / s.file).is_file()]
    if missing:
        raise RealMotionsMissing(
            f"dataset {REAL_DATASET!r} needs the real motion files, not found in {where} "
            f"(first missing: {missing[0]}); set {REAL_MOTIONS_ENV} to the folder holding "
            "dog_keypoints/ and laikago_clips/"
        )
    return root


def available() -> bool:
    """Whether ``real`` can be built here (its source files are present)."""
    try:
        require_sources()
    except RealMotionsMissing:
        return False
    return True


def real_dir() -> Path:
    return motions_dir() / REAL_DATASET


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _identity(root: Path) -> dict:
    from quadmimic.assets.motions.importers import IMPORTER_VERSION

    return {
        "importer_version": IMPORTER_VERSION,
        "loop_seconds": LOOP_SECONDS,
        "sources": [
            {**asdict(s), "licence": list(s.licence), "sha256": _sha256(root / s.file)}
            for s in SOURCES
        ],
    }


def _manifest(root: Path) -> dict | None:
    try:
        data = json.loads((root / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _built(out: Path, identity: dict) -> bool:
    manifest = _manifest(out)
    if manifest is None or manifest.get("identity") != identity:
        return False
    clips = manifest.get("clips", [])
    return len(clips) == len(SOURCES) and all(
        (out / c["file"]).is_file() and _sha256(out / c["file"]) == c["sha256"] for c in clips
    )


def real_status() -> str:
    """``built``, ``stale`` (other sources or importer), ``missing`` or ``no sources``."""
    if not available():
        return "no sources"
    if _built(real_dir(), _identity(require_sources())):
        return "built"
    return "stale" if (real_dir() / MANIFEST).exists() else "missing"


def build_real(force: bool = False) -> Path:
    """Import every source onto the A1 into ``motions_dir()/real`` (cached); its directory.

    A clip a build of the same sources and importer already wrote (its hash as listed) is
    kept, so a killed or damaged build redoes only what is missing; ``force`` redoes all."""
    root = require_sources()
    identity = _identity(root)
    out = real_dir()
    out.mkdir(parents=True, exist_ok=True)
    with file_lock(out / ".lock"):
        if not force and _built(out, identity):
            return out
        # Clips a build of the same sources and importer wrote, with their hashes, are kept.
        previous = _manifest(out) if not force else None
        kept = {}
        if previous is not None and previous.get("identity") == identity:
            kept = {
                c["file"]: c
                for c in previous.get("clips", [])
                if (out / c["file"]).is_file() and _sha256(out / c["file"]) == c["sha256"]
            }
        (out / MANIFEST).unlink(missing_ok=True)
        entries = []
        for source in SOURCES:
            file = f"{source.name}.npz"
            entries.append(kept.get(file) or _import(root, out / file, source, identity))
        manifest = {
            "format": MANIFEST_FORMAT,
            "version": 1,
            "name": REAL_DATASET,
            "source_dir": str(root),
            "identity": identity,
            "num_clips": len(entries),
            "clips": entries,
        }
        write_atomic(out / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return out


def import_source(root: Path, source: RealSource):
    """``source`` (its file under ``root``) imported onto the A1 with the dataset's settings:
    its type, name, trim and looped length; the ``MotionClip``."""
    from quadmimic.assets.motions.importers import import_motion

    return import_motion(
        root / source.file,
        source.fmt,
        motion_type=source.motion_type,
        name=source.name,
        duration=LOOP_SECONDS if source.loop else None,
        trim=source.trim,
    )


def _import(root: Path, path: Path, source: RealSource, identity: dict) -> dict:
    """Import one source into ``path``; its manifest entry."""
    clip = import_source(root, source)
    save_clip(clip, path)
    return {
        "file": path.name,
        "name": clip.name,
        "motion_type": clip.motion_type,
        "duration": clip.duration,
        "frames": clip.num_frames,
        "sha256": _sha256(path),
        "source": {
            "file": source.file,
            "sha256": _sha256(root / source.file),
            "format": source.fmt,
            "licence": source.licence[1],
            "licence_file": source.licence[0],
        },
        "importer_version": identity["importer_version"],
        "loop": clip.info.get("loop"),
        "reach_adjusted_frames": clip.info.get("reach_adjusted_frames", 0),
        "clearance_adjusted_frames": clip.info.get("clearance_adjusted_frames", 0),
        "settle_adjusted_frames": clip.info.get("settle_adjusted_frames", 0),
        "separation_adjusted_frames": clip.info.get("separation_adjusted_frames", 0),
        "lock_separation_adjusted_frames": clip.info.get("lock_separation_adjusted_frames", 0),
        "source_frames": clip.info.get("source_frames"),
    }


def clip_files(build: bool = True) -> list[Path]:
    """The clip files of ``real`` in :data:`SOURCES` order (built first if ``build``)."""
    if build:
        out = build_real()
    else:
        require_sources()  # no files: say that, not "not built"
        out = real_dir()
        if real_status() != "built":
            raise DatasetError(
                f"dataset {REAL_DATASET!r} is not built (run: bench motions build {REAL_DATASET})"
            )
    return [out / f"{s.name}.npz" for s in SOURCES]
