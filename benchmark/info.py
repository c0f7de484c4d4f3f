"""``bench info``: versions, available backends, and where data and runs live."""

from __future__ import annotations

import importlib.metadata
import platform
from typing import Any

PACKAGES = (
    "quadmimic",
    "numpy",
    "mujoco",
    "pybullet",
    "gymnasium",
    "stable-baselines3",
    "torch",
    "pandas",
    "matplotlib",
    "rerun-sdk",
    "optuna",
)


def collect() -> dict[str, Any]:
    from quadmimic.assets.robot.urdf import AssetNotFoundError, a1_urdf_path
    from quadmimic.assets.storage import HOME_ENV, data_home
    from quadmimic.envs.backends import backend_import_status

    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    try:
        urdf = str(a1_urdf_path())
    except AssetNotFoundError as exc:
        urdf = f"missing: {exc}"
    home = data_home()
    from quadmimic.assets.motions import real

    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": versions,
        "backends": backend_import_status(),
        "a1_urdf": urdf,
        "data_home": str(home),
        "data_home_from": HOME_ENV + " (default ~/.quadmimic)",
        "motions_dir": str(home / "motions"),
        "runs_dir": str(home / "runs"),
        "real_motions": str(real.real_motions_dir()),
        "real_motions_found": real.available(),
    }


def render(info: dict[str, Any]) -> str:
    lines = [
        f"quadmimic {info['packages']['quadmimic']}  (python {info['python']}, {info['platform']})",
        "",
        "packages:",
    ]
    for name, version in info["packages"].items():
        lines.append(f"  {name:<18} {version or 'not installed'}")
    lines.append("backends:")
    for name, status in info["backends"].items():
        lines.append(f"  {name:<18} {'imports' if status == 'ok' else status}")
    lines += [
        f"A1 URDF:      {info['a1_urdf']}",
        f"data home:    {info['data_home']}   (set by {info['data_home_from']})",
        f"motions:      {info['motions_dir']}",
        f"runs:         {info['runs_dir']}",
        f"real motions: {info['real_motions']}   ("
        f"{'found' if info['real_motions_found'] else 'not found'}; set by QUADMIMIC_REAL_MOTIONS)",
    ]
    return "\n".join(lines)
