"""The bounded YAML reader: every hostile file is one `file:line: field: message`, fast, never a traceback."""

import time

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.config import ConfigError, MissionSpec, load_yaml_model
from dronevla_cli.yaml_load import MAX_BYTES, YamlError, read_yaml

runner = CliRunner()


def _bomb(levels: int = 9, width: int = 9) -> str:
    lines = ["name: bomb", "a0: &a0 [" + ",".join(["x"] * width) + "]"]
    lines += [f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * width) + "]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


# (file bytes, the line and field of the one problem, words of its message)
BAD = {
    "self alias": (b"name: x\nphases: &a [*a]\n", ":2: (yaml):", "inside the node it names"),
    "alias bomb": (_bomb().encode(), ":", "alias bomb"),
    "many aliases": (("name: x\nv: &v 1\nl: [" + ",".join(["*v"] * 100) + "]\n").encode(), ":3: (yaml):",
                     "more than 64 aliases"),
    "5000 deep": (b"name: x\nspeeds: " + b"[" * 5000 + b"]" * 5000 + b"\n", ":2: (yaml):", "nested deeper"),
    "random bytes": (bytes(range(256)) * 4, ":2: (file):", "not UTF-8"),
    "latin-1": ("name: café\n".encode("latin-1"), ":1: (file):", "not UTF-8"),
    "5000 digits": (b"name: x\nmax_mission_s: " + b"7" * 5000 + b"\n", ":2: max_mission_s:", "too large"),
    "inf": (b"name: x\ntimeouts_s:\n  land: .inf\n", ":3: timeouts_s.land:", "not a finite number"),
    "nan": (b"name: x\nspeeds: {cruise_m_s: .nan}\n", ":2: speeds.cruise_m_s:", "not a finite number"),
    "1e999": (b"name: x\nsafety: {clearance_m: 1e999}\n", ":2: safety.clearance_m:", "finite number"),
    "1.0e+999": (b"name: x\nsafety: {clearance_m: 1.0e+999}\n", ":2: safety.clearance_m:",
                 "not a finite number"),
    "quoted inf": (b'name: x\nsafety: {clearance_m: "inf"}\n', ":2: safety.clearance_m:", "finite number"),
    "quoted nan": (b'name: x\nmax_mission_s: "NaN"\n', ":2: max_mission_s:", "finite number"),
    "duplicate key": (b"name: x\nspeeds:\n  cruise_m_s: 1\n  cruise_m_s: 2\n", ":4: cruise_m_s:",
                      "duplicate key (first on line 3)"),
    "list as key": (b"name: x\n? [a]\n: 1\n", ":2: (yaml):", "plain value"),
    "too big": (b"name: x\ndescription: " + b"a" * (MAX_BYTES + 1) + b"\n", ":1: (file):", "larger than"),
    "a list": (b"- 1\n- 2\n", ":1: (top level):", "mapping"),
    "bad syntax": (b"name: x\nspeeds: {cruise_m_s: 1\n", ":", "not valid YAML"),
    "undefined alias": (b"name: *nope\n", ":1: (yaml):", "not valid YAML"),
    "control character": (b"name: x\nspeeds: \x08\n", ":2: (yaml):", "control character"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD))
def test_hostile_mission_files_are_one_clear_line(tmp_path, case):
    raw, where, words = BAD[case]
    f = tmp_path / "m.yaml"
    f.write_bytes(raw)
    t = time.perf_counter()
    r = runner.invoke(app, ["missions", "validate", str(f)])
    assert time.perf_counter() - t < 3.0
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit)
    assert f"{f}{where}" in r.stderr and words in r.stderr, r.stderr


def test_the_bomb_is_refused_before_it_expands(tmp_path):
    f = tmp_path / "bomb.yaml"
    f.write_text(_bomb(levels=4, width=60))  # 60**4 = 13 M values once expanded; only 180 aliases
    with pytest.raises(YamlError):
        read_yaml(f)


def test_merge_keys_and_few_aliases_still_work(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("name: x\nbase: &b {cruise_m_s: 0.5}\n")
    assert read_yaml(f).data == {"name": "x", "base": {"cruise_m_s": 0.5}}
    f.write_text("name: x\n_s: &s {cruise_m_s: 0.5, climb_m_s: 0.4}\nspeeds:\n  <<: *s\n  climb_m_s: 0.3\n")
    assert read_yaml(f).data["speeds"] == {"cruise_m_s": 0.5, "climb_m_s": 0.3}
    f.write_text("name: x\nspeeds: {cruise_m_s: 0.5}\nmax_mission_s: 120\n")
    m = load_yaml_model(f, MissionSpec)
    assert m.speeds.cruise_m_s == 0.5 and m.max_mission_s == 120


def test_every_problem_reported_with_its_line(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("name: x\nspeeds:\n  cruise_m_s: -1\ntimeouts_s:\n  land: 0\n")
    with pytest.raises(ConfigError) as exc:
        load_yaml_model(f, MissionSpec)
    assert exc.value.problems == [f"{f}:3: speeds.cruise_m_s: Input should be greater than 0",
                                  f"{f}:5: timeouts_s.land: Input should be greater than 0"]  # fmt: skip


@pytest.mark.parametrize("what", ["folder", "missing"])
def test_not_a_file(tmp_path, what):
    f = tmp_path if what == "folder" else tmp_path / "nope.yaml"
    r = runner.invoke(app, ["missions", "validate", str(f)])
    assert r.exit_code == 2 and ("is a folder" in r.stderr or "file not found" in r.stderr)


def test_an_endless_file_is_read_only_to_the_limit():
    r = runner.invoke(app, ["missions", "validate", "/dev/zero"])
    assert r.exit_code == 2 and "larger than" in r.stderr
