"""URDF numbers are finite and physical where the URDF is read (a NaN trunk mass used to
pass ``bench motions check`` as "com z nan-nan … ok")."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from quadmimic.assets.robot.model import load_robot
from quadmimic.assets.robot.urdf import URDFError, a1_urdf_path, parse_urdf
from quadmimic.assets.validation import ConfigError


def _edited(tmp_path: Path, pattern: str, replacement: str) -> Path:
    text = a1_urdf_path().read_text()
    edited, count = re.subn(pattern, replacement, text, count=1, flags=re.S)
    assert count == 1, pattern
    path = tmp_path / "a1.urdf"
    path.write_text(edited)
    return path


TRUNK_MASS = r'(<link name="trunk">.*?<mass value=")[^"]*(")'


@pytest.mark.parametrize(
    ("pattern", "value", "text"),
    [
        (TRUNK_MASS, "nan", r"link 'trunk' mass \(kg\) must be finite and in \[0, 1000\]"),
        (TRUNK_MASS, "-1", r"link 'trunk' mass \(kg\) must be finite"),
        (TRUNK_MASS, "1e9", r"link 'trunk' mass \(kg\) must be finite"),
        (TRUNK_MASS, "heavy", r"link 'trunk' mass: value='heavy' is not a number"),
        (r'(<inertia ixx=")[^"]*(")', "inf", r"inertia ixx must be finite"),
        (r'(<limit effort=")[^"]*(")', "nan", r"limit effort \(N·m\) must be finite"),
        (r'(lower=")[^"]*(")', "-1e9", r"limit lower \(rad\) must be finite"),
        (r'(<joint name="FR_hip_joint".*?<origin rpy="0 0 0" xyz=")[^"]*(")', "nan 0 0", "xyz"),
        (
            r'(<collision>\s*<origin[^>]*>\s*<geometry>\s*<sphere radius=")[^"]*(")',
            "0",
            r"sphere radius \(m\) must be finite",
        ),
    ],
)
def test_unphysical_urdf_values_are_refused(tmp_path, pattern, value, text):
    path = _edited(tmp_path, pattern, rf"\g<1>{value}\g<2>")
    with pytest.raises(URDFError, match=text) as info:
        parse_urdf(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, ConfigError)  # the one user-error type
    with pytest.raises(URDFError):
        load_robot(str(path))


def test_the_shipped_urdf_passes():
    robot = load_robot()
    assert 10.0 < robot.total_mass < 15.0
