"""Every file and argument a user can get wrong fails with one line ``vtt: error: ...``
naming the file and the entry, under 200 characters, exit status 2, no traceback, no
hang, no silent acceptance; a bug inside vtt says it is one, with status 3.

One test per class of bad input, each over the truss file (YAML and JSON), the robot
file and the results files: text that is not UTF-8, huge integers, deep nesting, YAML
alias bombs, numbers at the end of the float range, duplicate keys."""

import json
import math

import pytest
import yaml

from vtt.backends.robot import RobotFileError, load_robot
from vtt.cli import info as info_command
from vtt.cli import main
from vtt.errors import VttError, shorten
from vtt.experiments.common import load_calibration
from vtt.experiments.running import load_results
from vtt.files import MAX_DEPTH, MAX_INTEGER_DIGITS, load_file
from vtt.truss.io import truss_to_dict
from vtt.truss.library import configuration

TRUSS = truss_to_dict(configuration("tetrahedron"))
ROBOT = {
    "format": "vtt-robot/1",
    "robot_id": 1,
    "modules": {"24:0a:c4:00:00:01": {"member": "m01"}, "24:0a:c4:00:00:02": {"member": "m02"}},
}


def one_error_line(capsys, *argv, status=2):
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == status, err
    assert err.count("\n") == 1 and err.startswith("vtt: error: "), err
    assert len(err.rstrip("\n")) < 200 and "Traceback" not in err
    return err


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def truss_files(tmp_path, text_yaml, text_json=None):
    """The same bad content as a .yaml and (when given) a .json truss file."""
    paths = [write(tmp_path, "bad.yaml", text_yaml)]
    if text_json is not None:
        paths.append(write(tmp_path, "bad.json", text_json))
    return paths


def bad_truss_yaml(node_text):
    """The tetrahedron's file with node n3 replaced by ``node_text`` (one YAML line)."""
    data = json.loads(json.dumps(TRUSS))
    data["nodes"]["n3"] = "@N3@"
    return yaml.safe_dump(data).replace("'@N3@'", node_text)


# Text that is not UTF-8.


def test_files_that_are_not_utf8_are_refused_naming_the_file_and_byte(capsys, tmp_path):
    latin1 = yaml.safe_dump(TRUSS).replace("tetrahedron", "t\xe9tra\xefdre").encode("latin-1")
    for path in truss_files(tmp_path, latin1, json.dumps(TRUSS).encode("utf-16")):
        err = one_error_line(capsys, "info", str(path))
        assert path.name in err and "not UTF-8" in err and "byte 0x" in err
    robot = write(tmp_path, "robot.yaml", yaml.safe_dump(ROBOT).encode() + b"\xff\n")
    with pytest.raises(RobotFileError, match=r"robot.yaml is not UTF-8 text \(byte 0xff"):
        load_robot(robot)
    (tmp_path / "results.json").write_bytes(b'{"meta": {}, "trials": []}\x80')
    with pytest.raises(VttError, match=r"results.json is not UTF-8"):
        load_results(tmp_path)
    calibration = write(tmp_path, "calibration.json", b"\xc3\x28")
    with pytest.raises(VttError, match="calibration .* is not UTF-8"):
        load_calibration(calibration)


# Integers of hundreds or thousands of digits.


@pytest.mark.parametrize("digits", [MAX_INTEGER_DIGITS + 1, 400, 5000, 100_000])
def test_integers_of_many_digits_are_refused_before_they_are_converted(capsys, tmp_path, digits):
    big = "9" * digits
    yaml_text = bad_truss_yaml(f"{{position: [{big}, 0, 1]}}")
    json_text = json.dumps(TRUSS).replace('"mass": 0.4', f'"mass": {big}', 1)
    for path in truss_files(tmp_path, yaml_text, json_text):
        err = one_error_line(capsys, "info", str(path))
        assert path.name in err and f"an integer of {digits} digits" in err
    robot = dict(ROBOT, robot_id="@ID@")
    path = write(tmp_path, "robot.yaml", yaml.safe_dump(robot).replace("'@ID@'", big))
    with pytest.raises(RobotFileError, match=f"integer of {digits} digits"):
        load_robot(path)


def test_integers_as_long_as_a_count_needs_still_load(tmp_path):
    path = write(tmp_path, "ok.json", json.dumps({"a": 10**29, "b": -(10**29)}))
    assert load_file(path, VttError) == {"a": 10**29, "b": -(10**29)}


# Deep nesting.


@pytest.mark.parametrize("depth", [MAX_DEPTH + 1, 1000, 20_000])
def test_deep_nesting_is_refused_without_recursing(capsys, tmp_path, depth):
    yaml_text = bad_truss_yaml("{position: " + "[" * depth + "1" + "]" * depth + "}")
    json_text = json.dumps(TRUSS).replace('"mass": 0.4', '"mass": ' + "[" * depth + "]" * depth)
    block = "nodes:\n" + "".join(" " * i + "k:\n" for i in range(1, depth + 1))
    for path in truss_files(tmp_path, yaml_text, json_text) + [write(tmp_path, "b.yaml", block)]:
        err = one_error_line(capsys, "info", str(path))
        assert path.name in err and f"nesting deeper than {MAX_DEPTH} levels" in err


# YAML alias bombs.


def alias_bomb(levels, width=10):
    lines = ["bomb0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    for level in range(1, levels + 1):
        refs = ", ".join([f"*a{level - 1}"] * width)
        lines.append(f"bomb{level}: &a{level} [{refs}]")
    return "\n".join(lines)


@pytest.mark.parametrize("levels", [5, 9, 30])
def test_yaml_alias_bombs_are_refused_before_expanding(capsys, tmp_path, levels):
    for where in ("position", "mass", "support"):
        text = alias_bomb(levels) + "\n" + bad_truss_yaml(f"{{{where}: *a{levels}}}")
        path = write(tmp_path, f"bomb_{where}.yaml", text)
        err = one_error_line(capsys, "info", str(path))
        assert path.name in err and ("aliases expand" in err or "unknown key" in err), err
    robot = write(tmp_path, "robot.yaml", alias_bomb(levels) + "\n" + yaml.safe_dump(ROBOT))
    with pytest.raises(RobotFileError, match="aliases expand|unknown keys"):
        load_robot(robot)


def test_a_small_alias_still_loads(tmp_path):
    text = "base: &b {x: 1}\nn: {<<: *b, y: 2}\nm: *b\n"
    path = write(tmp_path, "ok.yaml", text)
    assert load_file(path, VttError) == {"base": {"x": 1}, "n": {"x": 1, "y": 2}, "m": {"x": 1}}


# Numbers at the end of the float range.


@pytest.mark.parametrize("value", ["1e308", "-1e308", "1.7e308", "1e400", "-1e10"])
def test_numbers_at_the_end_of_the_float_range_are_refused_naming_the_entry(
    capsys, tmp_path, value
):
    edits = {
        "position": f"{{position: [{value}, 0.0, 1.0]}}",
        "mass": f"{{position: [0.6, 0.3, 1.0], mass: {value}}}",
    }
    for field, node in edits.items():
        path = write(tmp_path, f"far_{field}.yaml", bad_truss_yaml(node))
        err = one_error_line(capsys, "info", str(path))
        assert "node 'n3'" in err and field in err, err
    data = json.loads(json.dumps(TRUSS))
    data["members"]["m03"]["length"] = [0.5, float(value)]
    data["loads"] = {"n3": [0.0, 0.0, float(value)]}
    for key in ("members", "loads"):
        edited = dict(TRUSS, **{key: data[key]})
        text = json.dumps(edited).replace("Infinity", "1e400")  # what a file can say
        err = one_error_line(capsys, "info", str(write(tmp_path, f"{key}.json", text)))
        assert "m03" in err or "n3" in err or "beyond the float range" in err, err


# Duplicate keys.


def test_duplicate_names_are_refused_in_yaml_and_json(capsys, tmp_path):
    yaml_text = yaml.safe_dump(TRUSS)
    node_line = next(line for line in yaml_text.splitlines() if line.startswith("  n3:"))
    yaml_dup = yaml_text.replace(node_line, node_line + "\n" + node_line.replace("n3", "n2"))
    json_text = json.dumps(TRUSS, indent=1)
    json_dup = json_text.replace('"m03": {', '"m01": {"nodes": ["n0", "n3"]}, "m03": {', 1)
    for path, key in zip(truss_files(tmp_path, yaml_dup, json_dup), ("n2", "m01"), strict=True):
        err = one_error_line(capsys, "info", str(path))
        assert f"duplicate key '{key}'" in err and path.name in err
    text = (
        "format: vtt-robot/1\nrobot_id: 1\nmodules:\n"
        '  "24:0a:c4:00:00:01": {member: m01}\n'
        '  "24:0a:c4:00:00:02": {member: m02}\n'
        '  "24:0a:c4:00:00:01": {member: m03}\n'
    )
    with pytest.raises(RobotFileError, match=r"duplicate key '24:0a:c4:00:00:01' on line \d+"):
        load_robot(write(tmp_path, "robot.yaml", text))
    spelled_twice = dict(ROBOT, modules={**ROBOT["modules"], "24-0A-C4-00-00-01": {"member": "x"}})
    with pytest.raises(RobotFileError, match="MAC repeated"):
        load_robot(write(tmp_path, "robot2.yaml", yaml.safe_dump(spelled_twice)))


# Long values are shortened in every message.


def test_long_values_are_shortened_in_messages(capsys, tmp_path):
    long_name = "n" * 5000
    text = bad_truss_yaml("{position: [0.6, 0.3, 1.0]}").replace("- n3", f"- {long_name}")
    err = one_error_line(capsys, "info", str(write(tmp_path, "long.yaml", text)))
    assert "unknown node 'nnnn" in err and "..." in err
    assert len(shorten(list(range(10**6)))) <= 60 and len(shorten(10**5000)) <= 60


# The command line.


def test_info_json_has_no_infinity_and_unbounded_limits_are_null(capsys):
    assert main(["info", "tetrahedron", "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out, parse_constant=lambda name: pytest.fail(f"{name} in the JSON"))
    limits = [m["force_limits"] for m in data["members"].values()]
    assert any(None in pair for pair in limits) or all(
        math.isfinite(v) for pair in limits for v in pair
    )


def test_an_unexpected_error_is_one_line_saying_it_is_a_bug_with_its_own_status(
    capsys, monkeypatch
):
    def broken(truss):
        raise ZeroDivisionError("x" * 1000)

    monkeypatch.setattr(info_command, "print_info", broken)
    err = one_error_line(capsys, "info", "tetrahedron", status=3)
    assert "internal error" in err and "ZeroDivisionError" in err


def test_keygen_force_over_a_world_readable_file_leaves_a_private_key(capsys, tmp_path):
    path = tmp_path / "robot.key"
    path.write_text("00" * 32)
    path.chmod(0o644)
    assert main(["firmware", "keygen", str(path), "--force"]) == 0
    assert path.stat().st_mode & 0o077 == 0 and path.read_text() != "00" * 32 + "\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.key"]


@pytest.mark.parametrize(
    "lengths",
    ['{"m03": null}', '{"m03": "1.2"}', '{"m03": [1.2]}', '{"m03": true}', '{"m03": -1}',
     "m03=abc", "m03=inf", "m03=1e999", "m03=1.2,m03=1.3", '{"m03": 1.2, "m03": 1.3}',
     "m03", "[1, 2]", '{"m99": 1.0}'],
)  # fmt: skip
def test_fk_refuses_bad_lengths_in_one_line(capsys, lengths):
    err = one_error_line(capsys, "fk", "tetrahedron", "--lengths", lengths)
    assert "m03" in err or "m99" in err or "lengths" in err


def test_fk_takes_every_length_of_a_large_truss_inline_in_both_forms(capsys):
    truss = configuration("double_tetrahedron")
    from vtt.truss.kinematics import lengths_from_positions

    lengths = dict(zip(truss.member_names, lengths_from_positions(truss).tolist(), strict=True))
    for spec in (json.dumps(lengths), ",".join(f"{k}={v:.16f}" for k, v in lengths.items())):
        assert len(spec) > 255  # longer than a file name may be
        assert main(["fk", "double_tetrahedron", "--lengths", spec, "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["residual"] < 1e-6


@pytest.mark.parametrize(
    "argv",
    [["--seed", "-1", "--perturb", "0.1"], ["--perturb", "inf"], ["--perturb", "nan"],
     ["--perturb", "-0.1"], ["--seed", "1e3"]],
)  # fmt: skip
def test_fk_refuses_bad_seed_and_perturbation_in_one_line(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(["fk", "tetrahedron", *argv])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "--seed" in err or "--perturb" in err


# Results: nothing lost, nothing mixed, arguments checked before the work.


@pytest.fixture
def no_trials(monkeypatch):
    """Fail the test if any trial runs."""
    from vtt.experiments import running

    def refuse(*args, **kwargs):
        raise AssertionError("a trial ran before the arguments were checked")

    monkeypatch.setattr(running, "run_trials", refuse)


def test_reproduce_refuses_bad_arguments_before_any_trial(capsys, tmp_path, no_trials):
    for argv in (["--seed", "-1"], ["--jobs", "0"]):
        with pytest.raises(SystemExit) as exc:
            main(["reproduce", "--quick", "--out", str(tmp_path / "new"), *argv])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and err.count("\n") == 1 and argv[0] in err
    a_file = write(tmp_path, "taken", "not a directory")
    err = one_error_line(capsys, "reproduce", "--quick", "--out", str(a_file))
    assert "is a file" in err
    earlier = tmp_path / "earlier"
    (earlier / "runs").mkdir(parents=True)
    (earlier / "results.json").write_text("{}")
    err = one_error_line(capsys, "reproduce", "--quick", "--out", str(earlier))
    assert "holds an earlier run" in err and "--force" in err


def test_reproduce_force_replaces_only_the_earlier_runs_files(tmp_path, monkeypatch):
    from vtt.errors import SimulationError
    from vtt.experiments import actuator
    from vtt.experiments.running import reproduce

    def diverge(*args, **kwargs):  # every trial fails at once: a fast run
        raise SimulationError("diverged")

    monkeypatch.setattr(actuator, "run_bench", diverge)
    (tmp_path / "runs" / "stale").mkdir(parents=True)
    (tmp_path / "runs" / "stale" / "old.npz").write_text("old")
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "old.png").write_text("old")
    (tmp_path / "results.json").write_text('{"meta": {}, "trials": []}')
    (tmp_path / "notes.txt").write_text("mine")
    reproduce(tmp_path, quick=True, controllers=("paper",), jobs=1,
              experiments=["spiral_zipper"], force=True)  # fmt: skip
    assert not (tmp_path / "runs" / "stale").exists()
    assert not (tmp_path / "figures" / "old.png").exists()
    assert (tmp_path / "notes.txt").read_text() == "mine"
    results = json.loads((tmp_path / "results.json").read_text())
    assert {t["spec"]["experiment"] for t in results["trials"]} == {"spiral_zipper"}


@pytest.mark.parametrize(
    "argv",
    [["--settle", "inf"], ["--settle", "-1"], ["--settle", "1e9"], ["--width", "0"],
     ["--height", "100000"], ["--width", "12.5"]],
)  # fmt: skip
def test_sim_snapshot_refuses_unbounded_or_nonsense_sizes_and_times(capsys, tmp_path, argv):
    with pytest.raises(SystemExit) as exc:
        main(["sim", "snapshot", "tetrahedron", "-o", str(tmp_path / "x.png"), *argv])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and argv[0] in err
    assert not (tmp_path / "x.png").exists()


def test_files_describing_far_too_many_nodes_or_modules_are_refused_at_once(capsys, tmp_path):
    from vtt.truss.io import MAX_NODES

    nodes = {f"n{i}": {"position": [float(i), 0.0, 0.0]} for i in range(MAX_NODES + 1)}
    text = json.dumps({"format": "vtt-truss/1", "nodes": nodes, "members": {}})
    err = one_error_line(capsys, "info", str(write(tmp_path, "huge.json", text)))
    assert f"{MAX_NODES + 1} nodes; a truss file has at most {MAX_NODES}" in err
    macs = {f"24:0a:c4:00:{i >> 8:02x}:{i & 255:02x}": {"member": f"m{i}"} for i in range(5000)}
    robot = write(tmp_path, "robot.yaml", yaml.safe_dump(dict(ROBOT, modules=macs)))
    with pytest.raises(RobotFileError, match="5000 modules; a master serves 1..20"):
        load_robot(robot)
