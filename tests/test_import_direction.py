"""Imports run one way: assets <- envs <- agents <- experiments <- reports <- benchmark.

A module may import its own package and the packages to its left, nothing to its right;
imports inside functions count as much as those at the top of a module. The check reads
every module's syntax tree (nothing is imported), so it also covers modules whose optional
dependencies are missing here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Left to right: a package may import only itself and the packages before it.
LAYERS = ("assets", "envs", "agents", "experiments", "reports", "benchmark")
# Third-party imports a layer must not make at all (envs is simulator + task only; agents
# writes data, the Rerun writers live in reports).
FORBIDDEN = {"envs": ("stable_baselines3", "torch"), "agents": ("rerun",), "assets": ("torch",)}
# The device path runs the task on torch tensors where the warp physics is: these modules may
# import torch. Nothing else in envs imports them at module level, so the CPU path never
# loads torch (test_the_device_modules_load_only_on_request).
DEVICE_MODULES = {
    "envs/device_env.py": ("torch",),
    "envs/device_randomizer.py": ("torch",),
    "envs/backends/warp_backend.py": ("torch",),
}


def modules() -> list[Path]:
    return sorted(p for layer in LAYERS for p in (ROOT / layer).rglob("*.py"))


def imported_names(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in ``path``, at any depth."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's own package
                package = path.relative_to(ROOT).parent.parts
                base = package[: len(package) - node.level + 1]
                name = ".".join(("quadmimic", *base, *([node.module] if node.module else [])))
            else:
                name = node.module or ""
            out.append((node.lineno, name))
            # ``from quadmimic import assets`` imports the subpackage ``assets``.
            if name == "quadmimic":
                out += [(node.lineno, f"quadmimic.{alias.name}") for alias in node.names]
    return out


def violations(path: Path) -> list[str]:
    layer = path.relative_to(ROOT).parts[0]
    rank = LAYERS.index(layer)
    allowed = DEVICE_MODULES.get(path.relative_to(ROOT).as_posix(), ())
    out = []
    for line, name in imported_names(path):
        parts = name.split(".")
        where = f"{path.relative_to(ROOT)}:{line}"
        if parts[0] == "quadmimic" and len(parts) > 1 and parts[1] in LAYERS:
            if LAYERS.index(parts[1]) > rank:
                out.append(f"{where}: {layer} imports {name} ({parts[1]} is above {layer})")
        elif parts[0] in FORBIDDEN.get(layer, ()) and parts[0] not in allowed:
            out.append(f"{where}: {layer} imports {name}")
    return out


def test_every_layer_is_found():
    found = {p.relative_to(ROOT).parts[0] for p in modules()}
    assert found == set(LAYERS)


@pytest.mark.parametrize("layer", LAYERS)
def test_imports_run_one_way(layer):
    wrong = [v for p in modules() if p.relative_to(ROOT).parts[0] == layer for v in violations(p)]
    assert not wrong, "imports against the layer order:\n" + "\n".join(wrong)


def test_the_device_modules_load_only_on_request():
    """No envs module outside the device modules imports them at module level (a function
    may: the backend registry does, for backend="warp")."""
    names = {"quadmimic." + m.removesuffix(".py").replace("/", ".") for m in DEVICE_MODULES}
    wrong = []
    for path in (ROOT / "envs").rglob("*.py"):
        if path.relative_to(ROOT).as_posix() in DEVICE_MODULES:
            continue
        for node in ast.parse(path.read_text()).body:  # module level only
            if isinstance(node, ast.ImportFrom) and node.module in names:
                wrong.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.module}")
            if isinstance(node, ast.Import):
                wrong += [f"{path}:{node.lineno}" for a in node.names if a.name in names]
    assert not wrong, "\n".join(wrong)
    assert "quadmimic.envs.device_env" in names
