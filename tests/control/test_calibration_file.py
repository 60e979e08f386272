"""Issue 12, F7: a calibration file is checked as a schema and refused with the key's name."""

from __future__ import annotations

import pytest

from gelloforce.app.cli import main
from gelloforce.control.calibration import GelloCalibration

GOOD = GelloCalibration().to_toml()


def _replace(line_start: str, new_line: str) -> str:
    lines = GOOD.splitlines()
    index = next(i for i, line in enumerate(lines) if line.startswith(line_start))
    lines[index] = new_line
    return "\n".join(lines) + "\n"


def _text_with_joints(value: str) -> str:
    text = GOOD.replace("[joints]\n", "")
    start = text.index("ids = ")
    end = text.index("[gripper]")
    return text[:start] + f"joints = {value}\n\n" + text[end:]


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (_text_with_joints("5"), "joints"),
        (_replace("signs", "signs = [[1], [1], [1], [1], [1], [1], [1]]"), "joints.signs[0]"),
        (_replace("signs", "signs = [1, 1, 0, 1, 1, 1, 1]"), "joints.signs[2]"),
        (_replace("signs", "signs = [1, 1, 1]"), "joints.signs"),
        (_replace("offsets_rad", "offsets_rad = [nan, 0, 0, 0, 0, 0, 0]"), "joints.offsets_rad[0]"),
        (_replace("offsets_rad", "offsets_rad = [0, inf, 0, 0, 0, 0, 0]"), "joints.offsets_rad[1]"),
        (_replace("offsets_rad", "offsets_rad = [0, 0, 0, 0, 0, 0, 1e9]"), "joints.offsets_rad[6]"),
        (_replace("offsets_rad", 'offsets_rad = [0, 0, "0", 0, 0, 0, 0]'), "joints.offsets_rad[2]"),
        (_replace("closed_rad", "closed_rad = nan"), "gripper.closed_rad"),
        (_replace("open_rad", "open_rad = -inf"), "gripper.open_rad"),
        (_replace("id =", "id = 3"), "gripper.id"),
        (_replace("id =", "id = true"), "gripper.id"),
        (_replace("ids", "ids = [1, 2, 3, 4, 5, 6, 300]"), "joints.ids[6]"),
        (_replace("ids", "ids = [1, 1, 3, 4, 5, 6, 7]"), "joints.ids"),
        (_replace("signs", "sign = [1, 1, 1, 1, 1, 1, 1]"), "joints.sign"),
        (_replace("notes", "notes = 5"), "notes"),
    ],
)
def test_f7_calibration_schema_names_the_key(tmp_path, text: str, key: str) -> None:
    path = tmp_path / "gello.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as caught:
        GelloCalibration.load(path)
    message = str(caught.value)
    assert str(path) in message and key in message, message
    assert "\n" not in message


def test_f7_a_directory_as_calibration_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(ValueError, match="cannot be read"):
        GelloCalibration.load(tmp_path)


def test_f7_good_file_and_cli_refusal_without_traceback(tmp_path, capsys) -> None:
    path = tmp_path / "gello.toml"
    path.write_text(GOOD)
    assert GelloCalibration.load(path) == GelloCalibration()
    bad = tmp_path / "bad.toml"
    bad.write_text(_replace("closed_rad", "closed_rad = nan"))
    code = main(
        ["control", "--leader-port", "/dev/null", "--calibration", str(bad), "--robot", "x"]
        + ["--data-dir", str(tmp_path / "data")]
    )
    err = capsys.readouterr().err
    assert code == 2 and "gripper.closed_rad" in err and "Traceback" not in err
