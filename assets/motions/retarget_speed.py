"""Joint-speed limiting of a retargeted clip: where a source foot leaves the A1's reach.

A dog's leg is longer than the A1's. Where a source foot is out of reach (hips raised over
planted feet, a paw thrown far forward) the bounded IK can only hold the leg at a joint bound
(the calf straight at -0.5 rad, or folded at -2.1) and, once the target comes back, it jumps
to the reachable solution in one frame: 0.5 rad at 60 Hz is 30 rad/s, over the motors' 28.6.
The target itself moves smoothly; the jump is the IK's switch between the bound and the free
solution (or between the folded and the straight branch). No per-frame rule removes that
without knowing the next frames, so the trajectory is repaired as a whole:

every frame-to-frame step of a leg's joints over ``max_speed / fps`` is replaced, with the
frames around it, by a smoothstep blend (3 s^2 - 2 s^3) of the leg's pose from the last good
frame before the window to the first good one after it; the window widens one frame on each
side until the blend's peak speed (1.5 x the mean) is within the limit. The leg passes through
poses between the two, continuously, and the rest of the clip is untouched. Frames whose
joints changed are counted: the import prints that number and stores it in the clip's info.
"""

from __future__ import annotations

import numpy as np

MAX_WINDOW_S = 1.0
"""s: the widest repair; a step this slow to absorb is not a glitch, and is left to the
quality check to report."""


def _blend(q: np.ndarray, start: int, stop: int) -> np.ndarray:
    """Frames ``start+1 .. stop-1`` of ``q`` (T, 3) replaced by a smoothstep from frame
    ``start`` to frame ``stop``."""
    s = np.linspace(0.0, 1.0, stop - start + 1)[1:-1, None]
    return q[start] + (q[stop] - q[start]) * (s * s * (3.0 - 2.0 * s))


def limit_joint_speed(joints: np.ndarray, fps: float, max_speed: float) -> tuple[np.ndarray, int]:
    """``joints`` (T, 12) with every leg step over ``max_speed`` (rad/s) blended away (module
    docstring); and how many frames changed (of any leg)."""
    out = joints.copy()
    frames = len(out)
    step_max = max_speed / fps
    widest = max(1, round(MAX_WINDOW_S * fps))
    changed = np.zeros(frames, dtype=bool)
    for leg in range(4):
        cols = slice(3 * leg, 3 * leg + 3)
        q = out[:, cols]
        for _ in range(frames):  # each pass repairs one window; few are needed
            steps = np.abs(np.diff(q, axis=0)).max(axis=1)
            bad = np.flatnonzero(steps > step_max + 1e-12)
            if len(bad) == 0:
                break
            first = int(bad[0])  # the step between frames first and first + 1
            for half in range(1, widest + 1):
                start, stop = max(0, first - half), min(frames - 1, first + 1 + half)
                peak = 1.5 * np.abs(q[stop] - q[start]).max() / (stop - start)
                if peak <= step_max or (start == 0 and stop == frames - 1):
                    break
            else:
                break  # not a glitch: leave it to the quality check
            q[start + 1 : stop] = _blend(q, start, stop)
            changed[start + 1 : stop] = True
        out[:, cols] = q
    return out, int(changed.sum())
