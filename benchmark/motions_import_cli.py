"""``bench motions import`` and ``bench motions show``.

bench motions import FILE [--format dog-keypoints|motion-imitation|deepmimic]
                     [--robot laikago] [--type TYPE] [--name NAME] [--trim auto|START:END]
                     [--cycles N | --duration SECONDS] [--cycle-offset file|none|position|heading]
                     -o OUT.npz
    Retarget a real motion file onto the A1, run the quality checks and print them. Without
    --format the format is detected from the content. --cycles / --duration repeat a looping
    clip with its cycle offsets (quadmimic.assets.motions.loops). The clip is always written;
    a clip that fails a check exits with status 1 (listed, never dropped).
bench motions show CLIP -o FILE.rrd [--no-meshes]
    A Rerun recording of a clip: CLIP is a clip file (.npz) or DATASET/CLIPNAME
    (:func:`quadmimic.assets.motions.clipsets.resolve_clip`).
"""

from __future__ import annotations

import argparse
import sys
import time

from quadmimic.assets.motions.clip import MOTION_TYPES, ClipFormatError

USER_ERRORS: tuple[type[BaseException], ...] = (ClipFormatError,)


def _parse_trim(text: str) -> str | tuple[int, int | None]:
    if text == "auto":
        return text
    start, sep, end = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return int(start or 0), (int(end) if end else None)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--trim takes 'auto' or START:END source frames (END may be empty), got {text!r}"
        ) from None


def _import(args: argparse.Namespace) -> int:
    from quadmimic.assets.motions.clip import save_clip
    from quadmimic.assets.motions.importers import import_motion
    from quadmimic.assets.motions.quality import check_clip, quality_table

    start = time.perf_counter()
    clip = import_motion(
        args.file,
        args.format,
        robot=args.robot,
        motion_type=args.type,
        name=args.name,
        trim=args.trim,
        cycles=args.cycles,
        duration=args.duration,
        cycle_offset=args.cycle_offset,
    )
    result = check_clip(clip)
    out = save_clip(clip, args.output)
    print(quality_table([result]))
    print(import_summary(clip))
    print(
        f"wrote {out} ({clip.num_frames} frames, {clip.duration:.2f} s at {clip.fps:g} Hz, "
        f"{time.perf_counter() - start:.1f} s)"
    )
    if not result.passed:
        print(
            f"bench motions import: {clip.name} fails the quality checks (written anyway, "
            f"for inspection): {'; '.join(result.failures)}",
            file=sys.stderr,
        )
        return 1
    return 0


def import_summary(clip) -> str:
    """One line: the source format, its loop, how many frames the reach limit adjusted, and
    how many the floor, settle and leg-separation fixes changed (where any did)."""
    info = clip.info
    loop = info.get("loop") or {}
    looped = (
        f"{loop['cycles']} cycles of {loop['cycle_seconds']:.2f} s "
        f"(seam residual {loop['seam_residual_m'] * 1000:.0f} mm)"
        if "cycle_seconds" in loop
        else "one cycle of a looping clip (--duration or --cycles repeat it)"
        if loop.get("mode") == "wrap"
        else "not looped"
    )
    reach = info.get("reach_adjusted_frames", 0)
    changed = ", ".join(
        f"{info[key]} {what}"
        for key, what in (
            ("clearance_adjusted_frames", "lifted clear of the floor"),
            ("settle_adjusted_frames", "held poses made to settle clear"),
            ("separation_adjusted_frames", "with a swing foot moved around another leg"),
            ("lock_separation_adjusted_frames", "with planted feet moved apart"),
        )
        if info.get(key)
    )
    return (
        f"{clip.name}: {info.get('source_format', '?')} {info.get('source_file', '')}, "
        f"{looped}; {reach} of {clip.num_frames} frames adjusted to stay within reach"
        + (f"; frames {changed}" if changed else "")
    )


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"--cycles takes an integer >= 1, got {text!r}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value <= 3600.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"--duration takes seconds in (0, 3600], got {text!r}")
    return value


def _show(args: argparse.Namespace) -> int:
    from quadmimic.assets.motions.clipsets import resolve_clip
    from quadmimic.reports.rerun_motion import write_motion_recording

    clip = resolve_clip(args.clip)
    start = time.perf_counter()
    out = write_motion_recording(clip, args.output, meshes=not args.no_meshes)
    size = out.stat().st_size / 1e6
    print(
        f"wrote {out} ({clip.name}: {clip.num_frames} frames, {size:.1f} MB, "
        f"{time.perf_counter() - start:.1f} s); open it with: rerun {out}"
    )
    return 0


def register(motions_sub: argparse._SubParsersAction) -> None:
    """Add ``import`` and ``show`` to the ``bench motions`` subcommands."""
    from quadmimic.assets.motions.importers import CYCLE_OFFSETS, FORMATS, ROBOTS

    imp = motions_sub.add_parser(
        "import", help="retarget a real motion file onto the A1 and check its quality"
    )
    imp.add_argument("file", help="the motion file")
    imp.add_argument(
        "--format", default=None, choices=FORMATS, help="the file's format (default: detected)"
    )
    imp.add_argument("--robot", choices=ROBOTS, default=None, help="source robot of Laikago clips")
    imp.add_argument("--type", default="imported", choices=MOTION_TYPES, help="motion type")
    imp.add_argument("--name", default=None, help="clip name (default: from the file name)")
    imp.add_argument(
        "--trim",
        type=_parse_trim,
        default=None,
        metavar="auto|START:END",
        help="keep source frames START:END; 'auto': dog_clips_info.txt's trim points",
    )
    repeat = imp.add_mutually_exclusive_group()
    repeat.add_argument(
        "--cycles", type=_positive_int, default=None, help="repeat a looping clip N times"
    )
    repeat.add_argument(
        "--duration",
        type=_seconds,
        default=None,
        metavar="SECONDS",
        help="repeat a looping clip to this length (cut there)",
    )
    imp.add_argument(
        "--cycle-offset",
        choices=CYCLE_OFFSETS,
        default="file",
        help="what carries a repeat forward: the file's offsets (dog captures: position), "
        "none, position, or position and heading",
    )
    imp.add_argument("-o", "--output", required=True, metavar="OUT.npz", help="clip file")
    imp.set_defaults(func=_import)

    show = motions_sub.add_parser("show", help="write a Rerun recording (.rrd) of a clip")
    show.add_argument("clip", metavar="CLIP", help="a clip file (.npz) or DATASET/CLIPNAME")
    show.add_argument("-o", "--output", required=True, metavar="FILE.rrd")
    show.add_argument(
        "--no-meshes", action="store_true", help="legs as lines, no A1 meshes (a smaller file)"
    )
    show.set_defaults(func=_show)
