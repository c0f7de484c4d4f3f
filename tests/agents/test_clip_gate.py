"""Training refuses clips that fail the quality check, unless asked; evaluation refuses a
normalising run whose observation statistics are gone.

Both used to give wrong numbers with exit status 0: a policy trained on a clip that
``bench motions check`` fails, and ``bench eval`` of an unnormalised policy.
"""

from __future__ import annotations

import dataclasses

import pytest

from quadmimic.agents import trainer
from quadmimic.agents.checkpoint import CheckpointError, load_checkpoint, load_policy
from quadmimic.agents.eval_run import evaluate_run
from quadmimic.agents.run_dir import RunDirectory
from quadmimic.assets.motions.builtin import stand_clip
from quadmimic.assets.motions.clip import MotionClip, save_clip
from quadmimic.assets.motions.quality import ClipQualityError
from quadmimic.assets.validation import ConfigError
from quadmimic.benchmark.cli import main
from tests.agents.checkpoint_helpers import tiny_config


@pytest.fixture()
def sunk_clips(tmp_path):
    """A directory with one good clip and one whose trunk is 5 cm into the ground."""
    folder = tmp_path / "clips"
    folder.mkdir()
    good = stand_clip(duration=1.0)
    root = good.root_pos.copy()
    root[:, 2] -= 0.05
    fields = {f.name: getattr(good, f.name) for f in dataclasses.fields(good)}
    sunk = MotionClip(**{**fields, "name": "sunk", "root_pos": root})
    save_clip(good, folder / "a_stand.npz")
    save_clip(sunk, folder / "b_sunk.npz")
    return folder


class _Reached(Exception):
    """Raised in place of building the env: the gate let the clips through."""


def test_training_refuses_a_failing_clip_and_writes_nothing(sunk_clips, tmp_path):
    run = tmp_path / "run"
    with pytest.raises(ClipQualityError) as info:
        trainer.train(tiny_config(clips=str(sunk_clips)), run, progress=False)
    message = str(info.value)
    assert "clip 'sunk' fails the quality check" in message
    assert "ground penetration" in message
    assert "--allow-failing-clips" in message
    assert isinstance(info.value, ConfigError)
    assert not run.exists()


def test_allow_failing_clips_lets_them_through(sunk_clips, tmp_path, monkeypatch):
    def reached(*_args, **_kwargs):
        raise _Reached

    monkeypatch.setattr(trainer, "build_training_env", reached)
    with pytest.raises(_Reached):
        trainer.train(
            tiny_config(clips=str(sunk_clips)),
            tmp_path / "run",
            progress=False,
            allow_failing_clips=True,
        )


def test_bench_train_refuses_in_one_line_and_has_the_flag(
    sunk_clips, tmp_path, capsys, monkeypatch
):
    run = tmp_path / "run"
    code = main(["train", "--clips", str(sunk_clips), "--run-dir", str(run)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "'sunk'" in err and "--allow-failing-clips" in err

    seen = {}

    def fake_train(config, path, **kwargs):
        seen.update(kwargs)
        raise _Reached

    monkeypatch.setattr(trainer, "train", fake_train)
    with pytest.raises(_Reached):
        main(["train", "--clips", str(sunk_clips), "--run-dir", str(run), "--allow-failing-clips"])
    assert seen["allow_failing_clips"] is True


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    run = tmp_path_factory.mktemp("obs_norm") / "run"
    config = tiny_config(clips="trot_2s", iterations=2, checkpoint_every=2)
    trainer.train(config, run, progress=False, final_evaluation=False)
    return RunDirectory(run)


def test_eval_without_obs_norm_is_refused(trained):
    checkpoint = load_checkpoint(trained)
    assert checkpoint.config.ppo.normalize_observations
    # A checkpoint object without its statistics (as a caller might build one) is refused.
    with pytest.raises(CheckpointError, match=r"obs_norm\.npz is missing"):
        load_policy(dataclasses.replace(checkpoint, obs_norm=None))
    (checkpoint.path / "obs_norm.npz").unlink()
    with pytest.raises(CheckpointError, match=r"obs_norm\.npz is missing; this run normalises"):
        evaluate_run(trained)
