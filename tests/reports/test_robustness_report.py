"""The robustness section from stored-result stand-ins: the grid's shares, the heat maps and
the friction slice."""

from __future__ import annotations

import pandas as pd

from quadmimic.experiments.catalog import EXPERIMENTS
from quadmimic.experiments.cells import EvalJob
from quadmimic.reports.robustness import friction_slice, grid_frame, robustness_summary


class _Cell:
    """A stored cell: per job, a per-clip table whose shares are given."""

    def __init__(self, shares: dict[tuple, tuple[list[bool], list[bool]]]):
        self.shares = shares
        self._jobs = [
            EvalJob("star", "smoke", mu, backend, 1.0, 0, push, lat)
            for backend, mu, push, lat in shares
        ]

    def jobs(self, evaluation):
        return self._jobs if evaluation == "star" else []

    def evaluation(self, job):
        survived, tracked = self.shares[(job.backend, job.friction, job.push, job.latency_ms)]
        return pd.DataFrame({"survived": survived, "tracked": tracked})


class _Section:
    def __init__(self, cells: dict[str, list[_Cell]]):
        self.cells_by_variant, self.lines, self.figures = cells, [], []
        self.experiment = EXPERIMENTS["robustness"]
        self.labels = {v.name: v.label for v in self.experiment.variants}

    def variants(self):
        return self.cells_by_variant

    def figure(self, path, caption):
        self.figures.append((path, caption))


def _section() -> _Section:
    points = [
        (b, mu, p, lat)
        for b in ("mujoco", "pybullet")
        for mu in (0.3, 1.5)
        for p in (0.0, 1.0)
        for lat in (0.0, 20.0)
    ]
    # ours: survives everything but pushes at μ 0.3; tracks only undisturbed at μ 1.5.
    ours = {
        pt: (
            [not (pt[1] == 0.3 and pt[2] > 0)] * 2,
            [pt[1] == 1.5 and pt[2] == 0 and pt[3] == 0, False],
        )
        for pt in points
    }
    seed0 = {pt: ([True, True], [True, False]) for pt in points}
    seed1 = {pt: ([True, False], [True, True]) for pt in points}
    return _Section({"ours": [_Cell(ours)], "randomized": [_Cell(seed0), _Cell(seed1)]})


def test_grid_shares_are_per_point_means_over_clips_and_seeds():
    frame = grid_frame(_section())
    assert len(frame) == 2 * 16
    ours = frame[frame["variant"] == "ours"].set_index(
        ["backend", "friction", "push", "latency_ms"]
    )
    assert ours.loc[("mujoco", 0.3, 1.0, 0.0), "survived"] == 0.0
    assert ours.loc[("mujoco", 1.5, 0.0, 0.0), "tracked"] == 0.5
    randomized = frame[frame["variant"] == "randomized"]
    assert (randomized["survived"] == 0.75).all() and (randomized["tracked"] == 0.75).all()


def test_the_friction_slice_is_the_undisturbed_row():
    lines = friction_slice(grid_frame(_section()), {})
    rows = [line for line in lines if line.startswith("| ours")]
    assert rows == [
        "| ours | mujoco | 100 % / 0 % | 100 % / 50 % |",
        "| ours | pybullet | 100 % / 0 % | 100 % / 50 % |",
    ]


def test_the_summary_writes_both_heat_maps_and_says_the_grid_means(tmp_path):
    section = _section()
    here = robustness_summary(section, tmp_path)
    assert [p.name for p, _ in section.figures] == [
        "robustness_tracked.png",
        "robustness_survived.png",
    ]
    assert all(p.stat().st_size > 10_000 for p, _ in section.figures)
    # ours on mujoco, 8 points: the 2 pushed at μ 0.3 fail (75 %); one point tracks half
    # its clips (0.5 / 8 = 6 %).
    assert "ours on mujoco: survived 75 %, tracked 6 %" in here
    assert here.startswith("mean over the grid's 8 points")
    assert "randomized on pybullet: survived 75 %, tracked 75 %" in here
    assert any("friction finding" in line for line in section.lines)


def test_no_stored_grid_says_so(tmp_path):
    assert robustness_summary(_Section({}), tmp_path) == "no grid evaluation stored yet"
