"""Signal helpers of the retargeting pipeline: zero-phase low-pass, covers, resampling."""

from __future__ import annotations

import math

import numpy as np


def gaussian_lowpass(x: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase low-pass along axis 0: a Gaussian kernel with its -3 dB point at cutoff.

    A Gaussian of std sigma has gain exp(-2 pi^2 sigma^2 f^2), so sigma = sqrt(ln 2) /
    (2 pi f_c). Ends are padded by odd reflection (2 x_0 - x), which keeps linear trends,
    so a clip that starts moving does not get pulled back toward rest.
    """
    sigma = math.sqrt(math.log(2.0)) / (2.0 * math.pi * cutoff_hz) * fps  # frames
    radius = math.ceil(4.0 * sigma)
    if radius < 1 or len(x) < 2:
        return x.copy()
    taps = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    return _convolve(x, taps / taps.sum(), radius)


def _convolve(x: np.ndarray, taps: np.ndarray, radius: int) -> np.ndarray:
    pad = min(radius, len(x) - 1)
    head = 2.0 * x[:1] - x[pad:0:-1]
    tail = 2.0 * x[-1:] - x[-2 : -pad - 2 : -1]
    padded = np.concatenate([head, x, tail])
    if pad < radius:  # clips shorter than the kernel: hold the reflected ends
        extra = radius - pad
        padded = np.concatenate(
            [np.repeat(padded[:1], extra, 0), padded, np.repeat(padded[-1:], extra, 0)]
        )
    windows = np.lib.stride_tricks.sliding_window_view(padded, len(taps), axis=0)
    return windows @ taps


def dilate(x: np.ndarray, radius: int) -> np.ndarray:
    """Running maximum over +-radius frames along axis 0."""
    padded = np.concatenate([np.repeat(x[:1], radius, 0), x, np.repeat(x[-1:], radius, 0)])
    return np.lib.stride_tricks.sliding_window_view(padded, 2 * radius + 1, axis=0).max(-1)


def cover(deficit: np.ndarray, fps: float, seconds: float = 0.1) -> np.ndarray:
    """A smooth curve >= ``deficit`` everywhere: a running max, then a normalised Gaussian.

    The Gaussian's support is no wider than the running max, so every average it takes is of
    values at least as large as the centre sample: the lift never undershoots.
    """
    radius = max(1, round(seconds * fps))
    sigma = radius / 3.0
    taps = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    return _convolve(dilate(np.maximum(deficit, 0.0), radius), taps / taps.sum(), radius)


def smooth_max(x: np.ndarray, floor: np.ndarray, width: float = 0.01) -> np.ndarray:
    """max(x, floor) with a rounded corner of ``width`` (softplus), >= both arguments."""
    return floor + width * np.logaddexp(0.0, (x - floor) / width)


def resample(x: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    if abs(fps_in - fps_out) < 1e-9:
        return x.copy()
    duration = (len(x) - 1) / fps_in
    frames = np.arange(math.floor(duration * fps_out + 1e-9) + 1) * (fps_in / fps_out)
    low = np.minimum(np.floor(frames).astype(int), len(x) - 2)
    alpha = (frames - low).reshape(-1, *([1] * (x.ndim - 1)))
    return x[low] + (x[low + 1] - x[low]) * alpha


def resample_times(x: np.ndarray, times: np.ndarray, fps_out: float) -> np.ndarray:
    """Samples ``x`` (T, ...) taken at increasing ``times`` (T,), linearly at ``fps_out`` from
    ``times[0]``: frames with unequal durations onto the clip's uniform rate."""
    grid = times[0] + np.arange(math.floor((times[-1] - times[0]) * fps_out + 1e-9) + 1) / fps_out
    high = np.clip(np.searchsorted(times, grid, side="right"), 1, len(times) - 1)
    low = high - 1
    alpha = ((grid - times[low]) / (times[high] - times[low])).reshape(-1, *([1] * (x.ndim - 1)))
    return x[low] + (x[high] - x[low]) * alpha
