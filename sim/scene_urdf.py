"""Load example-robot-data's Panda URDF into an MjSpec with its STL collision meshes.

MuJoCo cannot read the URDF's COLLADA (.dae) visuals and does not resolve ``package://``
URIs, so the text is rewritten before parsing: visuals dropped (collision meshes are
rendered instead), mesh URIs made absolute, and static links kept as bodies
(``fusestatic="false"``) so the hand and TCP frames exist for cameras and sites.
"""

from __future__ import annotations

import re

import mujoco

from gelloforce.control.dynamics import (
    PACKAGE_DIR_RELATIVE,
    example_robot_data_dir,
    panda_urdf_path,
)

_PACKAGE_PREFIX = "package://example-robot-data/" + PACKAGE_DIR_RELATIVE + "/"
_ROBOT_TAG = re.compile(r"<robot\b[^>]*>")
_VISUAL = re.compile(r"<visual>.*?</visual>", flags=re.S)
_COMPILER = (
    '<mujoco><compiler fusestatic="false" discardvisual="false" strippath="false"/></mujoco>'
)


def panda_urdf_text_for_mujoco() -> str:
    """The URDF, rewritten so MuJoCo can compile it on its own."""
    text = panda_urdf_path().read_text()
    package_dir = (example_robot_data_dir() / PACKAGE_DIR_RELATIVE).as_posix() + "/"
    text = _VISUAL.sub("", text).replace(_PACKAGE_PREFIX, package_dir)
    if "package://" in text:
        raise RuntimeError("the Panda URDF references a package this loader cannot resolve")
    match = _ROBOT_TAG.search(text)
    if match is None:
        raise RuntimeError(f"{panda_urdf_path()} has no <robot> element")
    return text[: match.end()] + _COMPILER + text[match.end() :]


def load_panda_urdf_spec() -> mujoco.MjSpec:
    """MjSpec of the bare arm + hand (world = robot base, no actuators)."""
    return mujoco.MjSpec.from_string(panda_urdf_text_for_mujoco())
