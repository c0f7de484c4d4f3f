"""A checkpoint with a payload planted in any of its files runs no code when loaded.

The payload is a pickle whose ``__reduce__`` creates a marker file: SB3's own loader, a plain
``torch.load`` or ``np.load(allow_pickle=True)`` run it (checked first, so the plants are
live). It is planted in every item of model.zip's ``data``, in each zip member, as an extra
member, in each array of obs_norm.npz, in each field of state.json, in the checkpoint's
metrics copy, and as each whole file. Each case must either be refused with a one-line
:class:`RunError` naming the file, or load safely (an item that is never read); the marker
never appears: under load_checkpoint / load_policy / restore_training in-process, and under
``bench eval RUN`` and ``bench train --resume RUN`` as subprocesses.
"""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import subprocess
import sys
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.save_util import load_from_zip_file

from quadmimic.agents.checkpoint import (
    SB3_SERIALIZED,
    load_checkpoint,
    load_policy,
    restore_training,
)
from quadmimic.agents.run_dir import RunDirectory, RunError
from quadmimic.agents.trainer import train
from tests.agents.checkpoint_helpers import copy_run, tiny_config, training_env

# Two iterations, a checkpoint after each: the payload goes into the latest (iteration 2).
# One clip, so that each command-line case's evaluation is short.
CONFIG = {"iterations": 2, "checkpoint_every": 1, "clips": "trot_2s"}
LATEST = "iter_000002"


class Payload:
    """Unpickling this creates ``marker`` (harmless, and visible)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "a"))


def _pickled(marker: Path) -> bytes:
    return pickle.dumps(Payload(marker))


def _serialized_item(marker: Path) -> dict:
    """A ``data`` item as SB3 writes a cloudpickled object."""
    encoded = base64.b64encode(_pickled(marker)).decode()
    return {":type:": "<class 'object'>", ":serialized:": encoded}


def _torch_file(marker: Path) -> bytes:
    buffer = io.BytesIO()
    torch.save({"weight": Payload(marker)}, buffer)
    return buffer.getvalue()


def _rewrite_zip(path: Path, replace: dict[str, bytes], add: dict[str, bytes] | None = None):
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    members.update(replace)
    members.update(add or {})
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def _data_keys(run: Path) -> list[str]:
    with zipfile.ZipFile(run / "checkpoints" / LATEST / "model.zip") as archive:
        return list(json.loads(archive.read("data")))


def _cases(run: Path) -> dict[str, tuple]:
    """name → (plant(checkpoint_dir, marker), expected: "refused" | "safe" | None)."""
    cases: dict[str, tuple] = {}

    def data_item(key):
        def plant(c, marker):
            with zipfile.ZipFile(c / "model.zip") as archive:
                data = json.loads(archive.read("data"))
            data[key] = _serialized_item(marker)
            _rewrite_zip(c / "model.zip", {"data": json.dumps(data).encode()})

        return plant

    for key in [*_data_keys(run), "payload"]:
        expected = "safe" if key in SB3_SERIALIZED else "refused"
        cases[f"data[{key}]"] = (data_item(key), expected)
    cases["data=pickle"] = (
        lambda c, m: _rewrite_zip(c / "model.zip", {"data": _pickled(m)}),
        "refused",
    )
    for member, expected in [
        ("policy.pth", "refused"),
        ("policy.optimizer.pth", "refused"),
        ("pytorch_variables.pth", "safe"),  # SB3 writes it; never read
        ("_stable_baselines3_version", "safe"),
        ("system_info.txt", "safe"),
    ]:

        def plant(c, m, member=member):
            _rewrite_zip(c / "model.zip", {member: _torch_file(m)})

        cases[f"member[{member}]=torch.save"] = (plant, expected)

        def plant_raw(c, m, member=member):
            _rewrite_zip(c / "model.zip", {member: _pickled(m)})

        cases[f"member[{member}]=pickle"] = (plant_raw, expected)
    cases["member[+payload.pkl]"] = (
        lambda c, m: _rewrite_zip(c / "model.zip", {}, {"payload.pkl": _pickled(m)}),
        "refused",
    )
    cases["model.zip=pickle"] = (lambda c, m: (c / "model.zip").write_bytes(_pickled(m)), "refused")
    cases["model.zip=torch.save"] = (
        lambda c, m: (c / "model.zip").write_bytes(_torch_file(m)),
        "refused",
    )

    for key in ("mean", "var", "count"):

        def plant_npz(c, m, key=key):
            with np.load(c / "obs_norm.npz") as data:
                arrays = {k: data[k] for k in data.files}
            arrays[key] = np.array([Payload(m)], dtype=object)
            buffer = io.BytesIO()
            np.savez(buffer, **arrays)
            (c / "obs_norm.npz").write_bytes(buffer.getvalue())

        cases[f"obs_norm[{key}]=object array"] = (plant_npz, "refused")
    cases["obs_norm.npz=pickle"] = (
        lambda c, m: (c / "obs_norm.npz").write_bytes(_pickled(m)),
        "refused",
    )

    state_keys = json.loads((run / "checkpoints" / LATEST / "state.json").read_text())
    for key in [*state_keys, "payload"]:
        for form in ("serialized", "base64"):

            def plant_state(c, m, key=key, form=form):
                state = json.loads((c / "state.json").read_text())
                encoded = base64.b64encode(_pickled(m)).decode()
                state[key] = _serialized_item(m) if form == "serialized" else encoded
                (c / "state.json").write_text(json.dumps(state))

            cases[f"state[{key}]={form}"] = (plant_state, "safe" if key == "payload" else "refused")
    cases["state.json=pickle"] = (
        lambda c, m: (c / "state.json").write_bytes(_pickled(m)),
        "refused",
    )
    cases["metrics.csv=pickle"] = (
        lambda c, m: (c / "metrics.csv").write_bytes(_pickled(m)),
        "refused",
    )
    cases["config.json=pickle"] = (
        lambda c, m: (c.parents[1] / "config.json").write_bytes(_pickled(m)),
        "refused",
    )
    return cases


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    run = tmp_path_factory.mktemp("payload_base") / "run"
    train(tiny_config(**CONFIG), run, progress=False)
    return run


def test_the_payloads_are_live(base, tmp_path):
    """The planted files do run the payload under a loader that unpickles."""
    cases = _cases(base)
    live = []
    for name, load in [
        ("data[policy_class]", lambda c: load_from_zip_file(c / "model.zip")),
        ("member[policy.pth]=torch.save", lambda c: _torch_load_unsafe(c / "model.zip")),
        (
            "obs_norm[mean]=object array",
            lambda c: np.load(c / "obs_norm.npz", allow_pickle=True)["mean"],
        ),
        (
            "state[torch_rng]=base64",
            lambda c: pickle.loads(base64.b64decode(_state(c)["torch_rng"])),
        ),
    ]:
        run = copy_run(base, tmp_path / name.replace("/", "_"))
        marker = tmp_path / f"{len(live)}.marker"
        cases[name][0](run / "checkpoints" / LATEST, marker)
        load(run / "checkpoints" / LATEST)
        live.append(marker.exists())
    assert live == [True] * 4


def _torch_load_unsafe(path: Path):
    with zipfile.ZipFile(path) as archive:
        return torch.load(io.BytesIO(archive.read("policy.pth")), weights_only=False)


def _state(checkpoint: Path) -> dict:
    return json.loads((checkpoint / "state.json").read_text())


def test_no_planted_payload_runs_in_process(base, tmp_path, capsys):
    config = tiny_config(**CONFIG)
    venv, sampler, batched = training_env(config)
    obs = np.zeros((3, venv.observation_space.shape[0]), dtype=np.float32)
    outcomes, problems = Counter(), []
    try:
        for i, (name, (plant, expected)) in enumerate(_cases(base).items()):
            run = copy_run(base, tmp_path / f"case{i}")
            marker = tmp_path / f"case{i}.marker"
            plant(run / "checkpoints" / LATEST, marker)
            try:
                checkpoint = load_checkpoint(RunDirectory(run))
                assert load_policy(checkpoint)(obs).shape == (3, 12)
                restore_training(checkpoint, venv, sampler, batched, config)
                outcome = "safe"
            except RunError as exc:
                outcome, message = "refused", str(exc)
                if "\n" in message or str(run) not in message:
                    problems.append(f"{name}: error not one line naming the file: {message}")
            except Exception as exc:
                outcome = "traceback"
                problems.append(f"{name}: {type(exc).__name__}: {exc}")
            outcomes[outcome] += 1
            if marker.exists():
                problems.append(f"{name}: the payload ran")
            if expected is not None and outcome != expected:
                problems.append(f"{name}: {outcome}, expected {expected}")
    finally:
        venv.close()
    with capsys.disabled():
        total = sum(outcomes.values())
        print(
            f"\npayload cases in-process: {total} tried, {dict(outcomes)}, {len(problems)} problems"
        )
    assert not problems, "\n".join(problems)
    assert outcomes["refused"] >= 30 and outcomes["safe"] >= 10


# The command-line cases: a payload in each file, refused or never read (each ~10 s here).
# Every case runs in-process above; under the CLI two run by default (one refused, one never
# read: both outcomes of each command) and the other four nightly (two CLI processes each).
_NIGHTLY = pytest.mark.slow
CLI_CASES = [
    "data[policy_class]",  # an item SB3 writes serialised: never decoded
    "data[verbose]",  # a serialised item where SB3 writes plain JSON: refused
    pytest.param("member[policy.pth]=torch.save", marks=_NIGHTLY),
    pytest.param("member[+payload.pkl]", marks=_NIGHTLY),
    pytest.param("obs_norm[mean]=object array", marks=_NIGHTLY),
    pytest.param("state[torch_rng]=base64", marks=_NIGHTLY),
]


def _bench(*args: str) -> list[str]:
    return [sys.executable, "-m", "quadmimic.benchmark.cli", *args]


@pytest.mark.parametrize("case", CLI_CASES)
def test_no_planted_payload_runs_under_the_cli(base, tmp_path, case):
    plant, expected = _cases(base)[case]
    runs = {cmd: copy_run(base, tmp_path / cmd) for cmd in ("eval", "resume")}
    markers = {cmd: tmp_path / f"{cmd}.marker" for cmd in runs}
    for cmd, run in runs.items():
        plant(run / "checkpoints" / LATEST, markers[cmd])
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = {
        "eval": subprocess.Popen(
            _bench("eval", str(runs["eval"])),
            env=env,
            stderr=subprocess.PIPE,
            text=True,
            stdout=subprocess.DEVNULL,
        ),
        "resume": subprocess.Popen(
            _bench("train", "--resume", str(runs["resume"])),
            env=env,
            stderr=subprocess.PIPE,
            text=True,
            stdout=subprocess.DEVNULL,
        ),
    }
    for cmd, proc in procs.items():
        err = proc.communicate(timeout=300)[1]
        assert "Traceback" not in err, f"{cmd}: {err}"
        assert not markers[cmd].exists(), f"{cmd}: the payload ran"
        errors = [line for line in err.splitlines() if line.startswith("bench: error:")]
        if cmd == "eval":
            if expected == "refused":
                assert proc.returncode == 2 and len(errors) == 1 and LATEST in errors[0], err
            else:
                assert proc.returncode == 0, err
        else:  # a refused latest checkpoint is set aside; the run resumes from iteration 1
            assert proc.returncode == 0, err
            warned = [line for line in err.splitlines() if line.startswith("warning:")]
            assert len(warned) == (1 if expected == "refused" else 0), err
            status = json.loads((runs["resume"] / "status.json").read_text())
            assert status["state"] == "finished"


def test_truncated_or_flipped_files_are_refused_in_one_line(base, tmp_path, capsys):
    """Every file of a checkpoint cut short or with a byte flipped: loaded or a RunError."""
    rng = np.random.default_rng(0)
    outcomes, problems = Counter(), []
    files = ("model.zip", "obs_norm.npz", "state.json", "metrics.csv")
    for name in files:
        size = (base / "checkpoints" / LATEST / name).stat().st_size
        damages = [("cut", n) for n in (0, 1, size // 10, size // 2, size - 1)]
        damages += [("flip", int(n)) for n in rng.integers(0, size, 3)]
        for kind, at in damages:
            run = copy_run(base, tmp_path / f"{name}-{kind}-{at}")
            path = run / "checkpoints" / LATEST / name
            data = bytearray(path.read_bytes())
            if kind == "cut":
                data = data[:at]
            else:
                data[at] ^= 0xFF
            path.write_bytes(bytes(data))
            try:
                checkpoint = load_checkpoint(RunDirectory(run))
                load_policy(checkpoint)
                outcomes["loaded"] += 1
            except RunError as exc:
                outcomes["refused"] += 1
                if "\n" in str(exc) or str(path.parent) not in str(exc):
                    problems.append(f"{name} {kind} {at}: {exc}")
            except Exception as exc:
                outcomes["traceback"] += 1
                problems.append(f"{name} {kind} {at}: {type(exc).__name__}: {exc}")
    with capsys.disabled():
        print(f"\ndamaged-file cases: {sum(outcomes.values())} tried, {dict(outcomes)}")
    assert not problems, "\n".join(problems)
