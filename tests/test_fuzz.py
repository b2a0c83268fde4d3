"""Fuzzing every input a user gives: mission, world and config files, prompts and log bytes. Whatever
hypothesis makes, a command ends with one of its documented exit codes and never a traceback (nor the
"internal error" line, exit 4, that the command guard prints for an exception nothing else caught).

    python -m pytest tests/test_fuzz.py -q                                 # the suite: ~40 cases each
    DRONEVLA_FUZZ_EXAMPLES=2000 python -m pytest tests/test_fuzz.py -q    # 5 x 2000 = 10,000 cases

Nothing flies here: `missions validate`, `intent` (the world's layout, as `run` would draw it, then the
MuJoCo model compiled from it) and `replay` run on what was generated.
"""

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from dronevla_cli.cli import EXIT_INTERNAL, app
from dronevla_cli.record.recorder import McapRecorder
from dronevla_cli.resources import default_config_path, shipped_mission, shipped_world

EXAMPLES = int(os.environ.get("DRONEVLA_FUZZ_EXAMPLES", "40"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 40, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])  # fmt: skip
runner = CliRunner()
MISSION = yaml.safe_load(shipped_mission("fetch_and_handover").read_text())
WORLD = yaml.safe_load(shipped_world("lab").read_text())
PLATFORM = yaml.safe_load(default_config_path().read_text())

# Values a careless or hostile file holds: wrong types, edge numbers, huge and non-finite ones.
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0, -1, 1e-9, 1e9, 0.5, 2.9, 500.0]),
    st.text(max_size=12), st.sampled_from(["inf", "nan", ".inf", "-.inf", "1e999", "", "~", "yes"]),
)  # fmt: skip
values = st.recursive(scalars, lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
    st.text(max_size=6), kids, max_size=3), max_leaves=8)  # fmt: skip


def _paths(doc, prefix=()):
    """Every key path in a YAML document, lists included."""
    yield prefix
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else []
    for k, v in items:
        yield from _paths(v, (*prefix, k))


def _mutated(base: dict, draw) -> str:
    """`base` with a few values replaced (or keys added), as YAML text; sometimes with raw text damage."""
    import copy

    doc = copy.deepcopy(base)
    paths = list(_paths(doc))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(paths))
        value = draw(values)
        if not path:
            continue
        node = doc
        try:
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            pass  # an earlier change removed that path
    try:
        text = yaml.safe_dump(doc, allow_unicode=True)
    except (yaml.YAMLError, ValueError, RecursionError):
        text = "name: x\n"
    if draw(st.booleans()) and draw(st.integers(0, 4)) == 0:
        cut = draw(st.integers(0, len(text)))
        text = text[:cut] + draw(st.text(max_size=20)) + text[cut:]
    return text


def _check(r, allowed: set[int]) -> None:
    assert r.exit_code != EXIT_INTERNAL, r.output
    assert r.exit_code in allowed, (r.exit_code, r.output)
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in r.output


def _compile_world(world_path: Path, config_path: Path | None) -> None:
    """A world that passed the checks must also build and compile in MuJoCo (NaN there was a segfault)."""
    import mujoco

    from dronevla_cli.config import load_platform, load_world
    from dronevla_cli.intent_cli import seeded_layout
    from dronevla_cli.sim.mjcf import build_scene_xml

    platform, pfile = load_platform(config_path)
    world = load_world(platform, pfile, world_path)
    mujoco.MjModel.from_xml_string(build_scene_xml(platform, world, seeded_layout(world, 0)))


@FUZZ
@given(st.data())
def test_fuzz_mission_files(data):
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "m.yaml"
        f.write_text(_mutated(MISSION, data.draw), encoding="utf-8", errors="surrogatepass")
        _check(runner.invoke(app, ["missions", "validate", str(f)]), {0, 2})


@FUZZ
@given(st.data())
def test_fuzz_world_files(data):
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "w.yaml"
        f.write_text(_mutated(WORLD, data.draw), encoding="utf-8", errors="surrogatepass")
        r = runner.invoke(app, ["intent", "bring me the red cup", "--world", str(f), "--json", "--yes"])
        _check(r, {0, 1, 2})
        if r.exit_code in (0, 1):
            _compile_world(f, None)


@FUZZ
@given(st.data())
def test_fuzz_config_files(data):
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "platform.yaml"
        f.write_text(_mutated(PLATFORM, data.draw), encoding="utf-8", errors="surrogatepass")
        (Path(tmp) / "worlds").mkdir()
        (Path(tmp) / "worlds" / "lab.yaml").write_text(shipped_world("lab").read_text())
        r = runner.invoke(app, ["intent", "bring me the red cup", "--config", str(f), "--json", "--yes"])
        _check(r, {0, 1, 2})
        if r.exit_code in (0, 1):
            _compile_world(Path(tmp) / "worlds" / "lab.yaml", f)


WORDS = ["bring", "me", "the", "red", "cup", "don't", "not", "and", "then", "survey", "table", "put", "on",
         "dropzone", "anything", "but", "left", "one", "next", "to", "apple", "first", ",", "please",
         "?"]  # fmt: skip
prompts = st.one_of(st.text(max_size=40), st.lists(st.sampled_from(WORDS), max_size=10).map(" ".join))


@FUZZ
@given(prompts)
def test_fuzz_prompts(prompt):
    # Prompts the rule grammar cannot read go to the semantic matcher, when installed: real, slower.
    if prompt.startswith("-"):
        prompt = " " + prompt  # else the CLI takes it for an option, which is click's own clean error
    r = runner.invoke(app, ["intent", prompt, "--json", "--yes"])
    _check(r, {0, 1, 2})
    if r.exit_code == 0:
        assert json.loads(r.stdout)["queue"]


def _seed_log(path: Path) -> bytes:
    rgb = np.zeros((24, 32, 3), np.uint8)
    with McapRecorder(path, {"prompt": "bring me the red cup", "seed": 0}) as rec:
        rec.log("/mission/state", {"to": "takeoff", "event": "start"}, 0.0)
        rec.log("/vehicle/telemetry", {"p_world": [0.0, 0.0, 1.0], "leg": None, "state": "takeoff"}, 0.1)
        rec.log("/planning/path", {"leg": "to_home", "waypoints": [[0, 0, 1], [1, 1, 1]]}, 0.1)
        rec.log_image("/camera/rgb", rgb, 0.2)
        rec.log("/mission/summary", {"outcome": "aborted", "reason": "x", "success": False}, 0.3)
    return path.read_bytes()


_LOG = _seed_log(Path(tempfile.mkdtemp()) / "seed.mcap")


@FUZZ
@given(st.data())
def test_fuzz_log_bytes(data):
    raw = bytearray(_LOG)
    for _ in range(data.draw(st.integers(1, 4))):
        kind = data.draw(st.sampled_from(["flip", "cut", "insert", "junk_json"]))
        at = data.draw(st.integers(0, len(raw)))
        if kind == "flip" and at < len(raw):
            raw[at] ^= data.draw(st.integers(1, 255))
        elif kind == "cut":
            raw = raw[:at]
        elif kind == "insert":
            raw[at:at] = data.draw(st.binary(max_size=16))
        else:  # a JSON payload swapped for another value of the same length or not: still a tagged log
            i = raw.find(b'{"to"')
            if i >= 0:
                junk = json.dumps(data.draw(values), default=str).encode()
                raw[i : i + 34] = junk
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "x.mcap"
        f.write_bytes(bytes(raw))
        args = ["replay", str(f), "--json"]
        if data.draw(st.booleans()):
            args += ["--plot", str(Path(tmp) / "p.png")] if data.draw(st.booleans()) else [
                "--video", str(Path(tmp) / "v.mp4")]  # fmt: skip
        _check(runner.invoke(app, args), {0, 2})

