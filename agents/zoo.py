"""``zoo:<name>`` wherever a policy file is expected: a working copy in the data directory.

An evaluation writes its tables and rollouts beside the policy it evaluates
(:mod:`quadmimic.agents.onnx_policy`); a zoo policy lives inside the installed package,
which must stay as shipped (and may not be writable). So ``zoo:NAME`` resolves to
``$QUADMIMIC_HOME/zoo/NAME/policy.onnx``: the zoo's ``policy.onnx`` and ``policy.json``
copied there, again whenever the copy's bytes differ from the zoo's (a newer package).
"""

from __future__ import annotations

from pathlib import Path

from quadmimic.agents.policy_spec import POLICY_FILE, SPEC_FILE
from quadmimic.assets.policies import zoo_dir, zoo_name
from quadmimic.assets.storage import data_home, write_atomic

POLICY_FILES = (POLICY_FILE, SPEC_FILE)


def working_copy(source: Path, target: Path) -> Path:
    """``source``'s policy files copied into ``target`` (left alone where already equal);
    the copy's ``policy.onnx``."""
    for name in POLICY_FILES:
        data = (source / name).read_bytes()
        path = target / name
        if not path.is_file() or path.read_bytes() != data:
            write_atomic(path, data)
    return target / POLICY_FILE


def resolve_policy(spec: str | Path) -> Path:
    """A policy file path as given, or the working copy of ``zoo:NAME``."""
    name = zoo_name(str(spec))
    if name is None:
        return Path(spec)
    return working_copy(zoo_dir(name), data_home() / "zoo" / name)
