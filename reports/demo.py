"""``bench demo``: a zoo policy played on a few clips, with nothing to train or build first.

The clips: the 40 s star trace and one random-mixed clip of ``validation`` (clips no policy
trained on), and one real clip (:data:`REAL_CLIP`) when the real motion files are present.
They are written into ``OUT/clips/`` one by one (:func:`write_clips`): a generated clip is
made from its dataset's spec entry (the same bytes a build writes, without building the 48
clips), a real one is imported from its source file unless ``real`` is already built.
Then the policy (a copy of the zoo's files in ``OUT``) is evaluated on them as
``bench eval --policy`` evaluates, one clip at a time, each recorded:
``OUT/eval/demo-<clip>.csv``, the Rerun recordings ``OUT/recordings/demo-<clip>/<clip>.rrd``,
and ``OUT/report.html`` (from ``report.md``),
whose replays play in place once served by ``bench report serve OUT``.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from quadmimic.agents.onnx_policy import evaluate_exported
from quadmimic.agents.run_dir import RunDirectory
from quadmimic.agents.zoo import working_copy
from quadmimic.assets.motions import datasets, real
from quadmimic.assets.motions.clip import MotionClip, load_clip, save_clip
from quadmimic.assets.policies import zoo_dir
from quadmimic.assets.storage import data_home, write_atomic
from quadmimic.reports.html import build_html
from quadmimic.reports.model_card import read_card, summary_line
from quadmimic.reports.rerun_rollout import write_recordings

GENERATED_CLIPS = (("validation", "star_000"), ("validation", "random_mixed_000"))
"""(dataset, clip) of the generated clips the demo plays."""
REAL_CLIP = "dog_pace"
"""The real clip it plays: a dog's pace, which the generalist was trained on (and survives,
without tracking it: its card's real table)."""
TAG = "demo"


@dataclass(frozen=True)
class DemoResult:
    folder: Path
    page: Path
    recordings: list[Path]
    per_clip: pd.DataFrame
    real_note: str | None
    """Why no real clip was played (None: one was)."""
    seconds: float


def generated_clip(dataset: str, name: str) -> MotionClip:
    """Clip ``name`` of generated dataset ``dataset``, made from its spec entry alone."""
    spec = datasets.get_spec(dataset)
    for entry in spec.entries():
        if entry[0] == f"{name}.npz":
            return datasets.generate(spec, entry)
    raise ValueError(f"dataset {dataset!r} has no clip {name!r}")


def real_clip(name: str) -> MotionClip:
    """Real clip ``name``: from the built ``real`` dataset, else imported from its source
    file with the dataset's own settings (:mod:`quadmimic.assets.motions.real`)."""
    if real.real_status() == "built":
        return load_clip(real.real_dir() / f"{name}.npz")
    root = real.require_sources()
    source = next((s for s in real.SOURCES if s.name == name), None)
    if source is None:
        raise ValueError(f"no real clip {name!r}")
    return real.import_source(root, source)


def write_clips(folder: Path, include_real: bool = True) -> tuple[list[Path], str | None]:
    """The demo's clips, each as ``folder/<clip>/<clip>.npz`` (a clip set of one: a batch
    would step every env until its longest clip ends); their files and why the real clip is
    missing (None: it is there)."""
    shutil.rmtree(folder, ignore_errors=True)  # only this demo's clips
    clips = [generated_clip(dataset, name) for dataset, name in GENERATED_CLIPS]
    note = None
    if not include_real:
        note = "left out (--no-real)"
    elif not real.available():
        note = (
            f"no real motion files in {real.real_motions_dir()} (set {real.REAL_MOTIONS_ENV} "
            "to the folder holding dog_keypoints/ and laikago_clips/)"
        )
    else:
        clips.append(real_clip(REAL_CLIP))
    return [save_clip(clip, folder / clip.name / f"{clip.name}.npz") for clip in clips], note


def run_demo(name: str = "tracking", out: Path | str | None = None, include_real: bool = True):
    """Play zoo policy ``name`` on the demo clips into ``out`` (default ``DATA/demo/NAME``);
    a :class:`DemoResult`."""
    began = time.perf_counter()
    source = zoo_dir(name)
    out = Path(out) if out else data_home() / "demo" / name
    policy = working_copy(source, out)
    files, note = write_clips(out / "clips", include_real)
    for old in (out / "recordings").glob(f"{TAG}-*"):
        shutil.rmtree(old)  # only this demo's clips
    rows, recordings = [], []
    for file in files:
        tag = f"{TAG}-{file.stem}"
        _, result = evaluate_exported(policy, clips=str(file.parent), record=[file.stem], tag=tag)
        rows.append(result.per_clip)
        recordings += write_recordings(RunDirectory(out), result.rollouts)
    per_clip = pd.concat(rows, ignore_index=True)
    markdown = write_atomic(
        out / "report.md", _page(name, read_card(source), per_clip, recordings, note)
    )
    page = build_html(markdown)
    return DemoResult(out, page, recordings, per_clip, note, time.perf_counter() - began)


def _page(name: str, card: dict, per_clip: pd.DataFrame, recordings: list[Path], note) -> str:
    lines = [
        f"# quadmimic demo: `zoo:{name}`",
        "",
        f"The zoo policy `{name}` ({card['policy']['recipe']} recipe, "
        f"{card['policy']['env_steps']:,} env steps) played on the clips below: its model "
        f"card says it {summary_line(card)}",
        "",
        "| clip | motion type | survived | tracked | ended at (s) | of (s) | CoM error (m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for _, row in per_clip.iterrows():
        lines.append(
            f"| {row['clip']} | {row['motion_type']} | {'yes' if row['survived'] else 'no'} | "
            f"{'yes' if row['tracked'] else 'no'} | {row['end_time_s']:.2f} | "
            f"{row['duration_s']:.1f} | {row['com_error_mean']:.3f} |"
        )
    lines += ["", "## Replays", ""]
    lines += [
        f"- [{path.stem}]({path.relative_to(path.parents[2]).as_posix()}): the robot "
        "(orange) over its reference (blue)"
        for path in recordings
    ]
    if note:
        lines += ["", f"No real clip: {note}."]
    return "\n".join(lines) + "\n"
