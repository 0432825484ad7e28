"""Deployment: the files a board gets, the robot file, keygen, and mpremote's absence."""

import json
import os
import shutil
import stat
import sys
from pathlib import Path

import pytest

from vtt import firmware
from vtt.backends.robot import RobotFileError, keygen, load_robot, read_key
from vtt.errors import BackendError, MissingDependencyError

ROBOT_FILE = """\
format: vtt-robot/1
robot_id: 7
key_file: robot.key
modules:
  "24:0a:c4:00:00:01": {member: m03, l_min: 0.62}
  "24:0a:c4:00:00:02": {member: m13}
"""


@pytest.fixture
def robot_file(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text(ROBOT_FILE)
    keygen(tmp_path / "robot.key")
    return path


def test_keygen_writes_a_private_random_key_and_refuses_to_overwrite(tmp_path):
    a, b = keygen(tmp_path / "a.key"), keygen(tmp_path / "b.key")
    assert len(read_key(a)) == 32 and read_key(a) != read_key(b)
    assert stat.S_IMODE(os.stat(a).st_mode) == 0o600
    with pytest.raises(RobotFileError, match="exists"):
        keygen(a)


def test_member_files_carry_its_settings_and_key_and_the_master_gets_no_key(robot_file, tmp_path):
    robot = load_robot(robot_file)
    member = tmp_path / "member"
    member.mkdir()
    names = [p.name for p in firmware.device_files(robot, "member", robot.modules[0].mac, member)]
    assert names == ["vttmod", "vttfw", "main.py", "vtt.json", "vtt.key"]
    settings = json.loads((member / "vtt.json").read_text())
    assert settings["member"] == "m03" and settings["robot_id"] == 7
    assert settings["module"]["l_min"] == 0.62
    assert bytes.fromhex((member / "vtt.key").read_text()) == robot.read_key()
    assert (member / "vttfw" / "member.py").is_file()
    assert (member / "vttmod" / "module.py").is_file()
    master = tmp_path / "master"
    master.mkdir()
    firmware.device_files(robot, "master", None, master)
    assert not (master / "vtt.key").exists()
    assert json.loads((master / "vtt.json").read_text()) == {"role": "master", "robot_id": 7}


def test_unknown_mac_and_bad_robot_files_are_refused_naming_the_entry(robot_file, tmp_path):
    robot = load_robot(robot_file)
    with pytest.raises(BackendError, match="24:0a:c4:00:00:09 is not in the robot file"):
        firmware.settings_for(robot, "member", bytes.fromhex("240ac4000009"))
    bad = tmp_path / "bad.yaml"
    for text, message in [
        (ROBOT_FILE.replace("m13", "m03"), "member repeated"),
        (ROBOT_FILE.replace('"24:0a:c4:00:00:02"', '"24:0a:c4:00:02"'), "bad MAC address"),
        (ROBOT_FILE.replace("l_min: 0.62", "l_min: -1"), "l_min"),
        (ROBOT_FILE + "colour: red\n", "unknown keys"),
    ]:
        bad.write_text(text)
        with pytest.raises(RobotFileError, match=message):
            load_robot(bad)


def test_deploy_without_mpremote_says_how_to_install_it(robot_file, monkeypatch):
    monkeypatch.setenv("PATH", "")
    message = r"mpremote not found: pip install vtt-robot\[hw\]"
    with pytest.raises(MissingDependencyError, match=message):
        firmware.deploy(robot_file, "/dev/ttyUSB0", "member", mac="24:0a:c4:00:00:01")


FAKE_MPREMOTE = """\
import shutil, sys
from pathlib import Path
args = sys.argv[1:]
open({log!r}, "a").write(" ".join(args) + "\\n")
if "exec" in args:
    print({answer!r})
elif args[2:5] == ["fs", "cp", "-r"] or args[2:4] == ["fs", "cp"]:
    source = Path(args[-2])
    target = Path({board!r}) / source.name
    if source.is_dir():
        shutil.copytree(source, target)
    else:
        shutil.copy(source, target)
"""


@pytest.fixture
def fake_board(tmp_path, monkeypatch):
    """An mpremote on PATH whose board answers ``answer`` and keeps what is copied to it."""

    def make(answer):
        log, board = tmp_path / "calls.txt", tmp_path / "board"
        board.mkdir()
        tool = tmp_path / "bin" / "mpremote"
        tool.parent.mkdir()
        script = FAKE_MPREMOTE.format(log=str(log), answer=answer, board=str(board))
        tool.write_text(f"#!{sys.executable}\n{script}")
        tool.chmod(0o755)
        monkeypatch.setenv("PATH", str(tool.parent))
        return log, board

    return make


def test_deploy_copies_every_file_with_mpremote_then_resets(robot_file, fake_board):
    log, board = fake_board("1.27.0 6")
    copied = firmware.deploy(robot_file, "/dev/ttyUSB3", "member", mac="24:0a:c4:00:00:02")
    assert copied == ["vttmod", "vttfw", "main.py", "vtt.json", "vtt.key"]
    calls = log.read_text().splitlines()
    assert calls[0].startswith("connect /dev/ttyUSB3 exec ")
    assert calls[1:3] == [f"connect /dev/ttyUSB3 fs rm -r :{p}" for p in ("vttmod", "vttfw")]
    copies = [c for c in calls if " fs cp " in c]
    assert len(copies) == 5 and copies[0].endswith("vttmod :")
    assert Path(copies[3].split()[-2]).name == "vtt.json"
    assert calls[-1] == "connect /dev/ttyUSB3 reset"
    assert json.loads((board / "vtt.json").read_text())["member"] == "m13"


def _mpy_headers(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes()[:4] for p in folder.rglob("*.mpy")}


@pytest.mark.parametrize("answer", ["1.27.0 6", "1.24.1 6", "1.29.0 6"])
def test_deploy_sends_bytecode_of_the_version_the_board_loads(robot_file, fake_board, answer):
    _log, board = fake_board(answer)
    firmware.deploy(robot_file, "/dev/ttyUSB3", "member", mac="24:0a:c4:00:00:01")
    sources = {
        p.relative_to(firmware.SOURCE).with_suffix(".mpy").as_posix()
        for package in firmware.PACKAGES
        for p in (firmware.SOURCE / package).glob("*.py")
    }
    headers = _mpy_headers(board)
    assert set(headers) == sources
    assert [p.name for p in board.rglob("*.py")] == ["main.py"]  # run as source at boot
    # byte 0 'M', byte 1 the .mpy major version (MicroPython docs, "MicroPython .mpy files"),
    # byte 2 zero: bytecode only, no native code whose minor version must match
    assert {h[:3] for h in headers.values()} == {b"M\x06\x00"}


@pytest.mark.parametrize(
    "answer, message",
    [
        ("1.23.0 6", "needs 1.24.1 or newer"),
        ("1.25.0 5", "loads version 5"),  # a board whose loader is not the compiler's
    ],
)
def test_deploy_refuses_a_board_that_cannot_run_the_bytecode(
    robot_file, fake_board, answer, message
):
    log, board = fake_board(answer)
    with pytest.raises(BackendError, match=message):
        firmware.deploy(robot_file, "/dev/ttyUSB3", "member", mac="24:0a:c4:00:00:01")
    assert not any(" fs cp " in c for c in log.read_text().splitlines())


def test_deploy_source_copies_py_and_asks_no_version(robot_file, fake_board):
    log, board = fake_board("not asked")
    firmware.deploy(
        robot_file, "/dev/ttyUSB3", "member", mac="24:0a:c4:00:00:01", precompiled=False
    )
    assert (board / "vttmod" / "module.py").is_file() and not _mpy_headers(board)
    assert not any(" exec " in c for c in log.read_text().splitlines())


def test_a_board_without_micropython_is_named(robot_file, fake_board):
    fake_board("rst:0x1 (POWERON_RESET),boot:0x13")
    with pytest.raises(BackendError, match="is MicroPython flashed"):
        firmware.deploy(robot_file, "/dev/ttyUSB3", "member", mac="24:0a:c4:00:00:01")


def test_cli_deploy_compiles_by_default_and_copies_source_with_the_flag(
    robot_file, fake_board, capsys
):
    from vtt.cli import main

    _log, board = fake_board("1.27.0 6")
    args = ["firmware", "deploy", str(robot_file), "/dev/ttyUSB3", "--mac", "24:0a:c4:00:00:01"]
    assert main(args) == 0 and _mpy_headers(board)
    out = capsys.readouterr().out
    assert "compiled to .mpy by MicroPython v1." in out and "copied 5 files" in out
    for entry in board.iterdir():
        shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    assert main([*args, "--source"]) == 0
    assert not _mpy_headers(board) and (board / "vttfw" / "member.py").is_file()
