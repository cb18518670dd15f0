"""Property-based fuzzing of the scene loader: random and mutated scene dicts / TOML texts.

The only allowed outcomes of ``parse_scene`` / ``load_scene`` are a valid :class:`Scene` or a :class:`SceneError`
whose message names the file; any other exception is a loader bug.
"""

from __future__ import annotations

import copy
import dataclasses
import datetime
import math
import tomllib

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crowdrise.scene import Scene, SceneError, _packaged, build_scene, load_scene, parse_scene, scene_names

FILE = "fuzz-scene.toml"
SETTINGS = settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    derandomize=True,  # reproducible CI; failures print the falsifying example
)
NAMES = scene_names()
TEXTS = {n: (_packaged() / f"{n}.toml").read_text(encoding="utf-8") for n in NAMES}
BASES = {n: tomllib.loads(t) for n, t in TEXTS.items()}
KNOWN_KEYS = sorted(
    {k for d in BASES.values() for k in d}
    | {k for d in BASES.values() for v in d.values() if isinstance(v, dict) for k in v}
    | {"count", "layout", "spacing", "radius", "kind", "time", "force", "body", "character", "magnitude", "center"}
)

# ------------------------------------------------------------------------------------------- value strategies
_scalars = st.one_of(
    st.booleans(),
    st.integers(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1, 2, 3, 2**31, 2**63, -(2**63), 10**400, -(10**400), 100_001, 10**9]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, -0.0, 1e308, -1e308, 5e-324, 1e-9, 0.5, 1e6]),
    st.text(max_size=12),
    st.sampled_from(["", "grid", "disc", "ring", "push", "blast", "trip", "xpbd", "mujoco", "skel", "chest", "x"]),
    st.datetimes(min_value=datetime.datetime(1, 1, 1), max_value=datetime.datetime(9999, 12, 31)),
    st.dates(),
    st.times(),
)
_keys = st.one_of(st.sampled_from(KNOWN_KEYS), st.text(min_size=1, max_size=8))
toml_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=5), st.dictionaries(_keys, inner, max_size=4)),
    max_leaves=12,
)
dict_values = st.one_of(toml_values, st.none(), st.tuples(st.floats(), st.floats()), st.just(object()))


def _mutate(data, doc, values, depth: int = 0):
    """Applies a few random mutations to a nested dict / list (in place) and returns it."""
    for _ in range(data.draw(st.integers(1, 3))):
        if isinstance(doc, dict):
            keys = list(doc)
            op = data.draw(st.sampled_from(["delete", "add", "replace", "recurse"] if keys else ["add"]))
            if op == "add":
                doc[data.draw(_keys)] = data.draw(values)
                continue
            k = data.draw(st.sampled_from(keys))
            if op == "delete":
                del doc[k]
            elif op == "replace" or not isinstance(doc[k], dict | list) or depth > 3:
                doc[k] = data.draw(values)
            else:
                _mutate(data, doc[k], values, depth + 1)
        elif isinstance(doc, list):
            op = data.draw(st.sampled_from(["delete", "add", "replace", "recurse"] if doc else ["add"]))
            if op == "add":
                doc.insert(data.draw(st.integers(0, len(doc))), data.draw(values))
                continue
            i = data.draw(st.integers(0, len(doc) - 1))
            if op == "delete":
                del doc[i]
            elif op == "replace" or not isinstance(doc[i], dict | list) or depth > 3:
                doc[i] = data.draw(values)
            else:
                _mutate(data, doc[i], values, depth + 1)
    return doc


def _check_parse(doc) -> Scene | None:
    try:
        scene = parse_scene(doc, FILE, "fuzz")
    except SceneError as e:
        assert FILE in str(e), f"SceneError does not name the file: {e}"
        assert "\n" not in str(e).strip() or len(str(e)) < 10_000
        return None
    assert isinstance(scene, Scene)
    return scene


def _check_load(path) -> Scene | None:
    try:
        scene = load_scene(path)
    except SceneError as e:
        assert str(path) in str(e), f"SceneError does not name the file: {e}"
        return None
    assert isinstance(scene, Scene)
    return scene


# ------------------------------------------------------------------------------------------------ parse_scene
@pytest.mark.parametrize("name", NAMES)
def test_packaged_scenes_parse(name):
    assert _check_parse(copy.deepcopy(BASES[name])) is not None


@SETTINGS
@given(data=st.data(), name=st.sampled_from(NAMES))
def test_mutated_dicts(data, name):
    doc = _mutate(data, copy.deepcopy(BASES[name]), dict_values)
    _check_parse(doc)


@SETTINGS
@given(doc=st.one_of(dict_values, st.dictionaries(_keys, dict_values, max_size=6)))
def test_random_documents(doc):
    _check_parse(doc)


# ------------------------------------------------------------------------------------------------ load_scene
@SETTINGS
@given(data=st.data(), name=st.sampled_from(NAMES))
def test_mutated_toml_files(data, name, tmp_path_factory):
    doc = _mutate(data, copy.deepcopy(BASES[name]), toml_values)
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):  # e.g. a list of mixed tables and scalars that TOML cannot write
        return
    path = tmp_path_factory.mktemp("fuzz") / "scene.toml"
    path.write_text(text, encoding="utf-8")
    _check_load(path)


_garbage_lines = st.one_of(
    st.text(max_size=30),
    st.sampled_from(
        [
            "[characters",
            "[[events]]",
            "[physics]\n[physics]",
            "x = ",
            "= 1",
            "count = 1" + "0" * 5000,  # more digits than Python's int-from-string limit
            "duration = 1e999",
            "seed = -1",
            "a = [" * 200,
            'name = "\\uD800"',
            "time = 1979-05-27T07:32:00Z",
            "\x00",
            "count = 0x7fffffffffffffffff",
        ]
    ),
)


@SETTINGS
@given(data=st.data(), name=st.sampled_from(NAMES))
def test_mutated_toml_text(data, name, tmp_path_factory):
    lines = TEXTS[name].splitlines()
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["delete", "insert", "replace_value", "truncate"]))
        i = data.draw(st.integers(0, max(0, len(lines) - 1)))
        if op == "delete" and lines:
            del lines[i]
        elif op == "insert":
            lines.insert(i, data.draw(_garbage_lines))
        elif op == "replace_value" and lines and "=" in lines[i]:
            key = lines[i].split("=", 1)[0]
            value = data.draw(toml_values)
            try:
                rendered = tomli_w.dumps({"v": value}).split("=", 1)[1].strip() if not isinstance(value, dict) else ""
            except (TypeError, ValueError):
                rendered = data.draw(st.text(max_size=10))
            lines[i] = f"{key}= {rendered}"
        elif op == "truncate":
            lines = lines[:i]
    path = tmp_path_factory.mktemp("fuzz") / "scene.toml"
    path.write_text("\n".join(lines), encoding="utf-8")
    _check_load(path)


@SETTINGS
@given(blob=st.binary(max_size=200))
def test_random_bytes(blob, tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "garbage.toml"
    path.write_bytes(blob)
    _check_load(path)


@pytest.mark.parametrize(
    "text",
    [
        "count = 1" + "0" * 5000,
        "[characters]\ncount = 1" + "0" * 5000,
        "a = " + "[" * 5000 + "]" * 5000,
        "duration = 1" + "0" * 400,
        "[[events]]\nkind = 'push'\ntime = 1" + "0" * 400,
        "[characters]\nheight = [1" + "0" * 400 + ", 2]",
        "[[events]]\nkind = 'push'\ntime = 1.0\nforce = [1" + "0" * 400 + ", 0, 0]",
        "[[events]]\nkind = 'blast'\ntime = 1.0\ncenter = [0, 0, 1" + "0" * 400 + "]",
    ],
)
def test_known_nasty_texts(text, tmp_path):
    path = tmp_path / "nasty.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SceneError, match=r"nasty\.toml"):
        load_scene(path)


def test_directory_and_missing_paths(tmp_path):
    d = tmp_path / "dir.toml"
    d.mkdir()
    for p in (d, tmp_path / "missing.toml"):
        with pytest.raises(SceneError) as e:
            load_scene(p)
        assert str(p) in str(e.value)


# ------------------------------------------------------------------------------------------------ build_scene
def _valid_variations():
    plaza, variety = copy.deepcopy(BASES["plaza"]), copy.deepcopy(BASES["variety"])
    a = copy.deepcopy(plaza)
    a["characters"].update(layout="ring", height=[0.5, 2.5], mass=[10.0, 250.0], fallen_fraction=1.0)
    a["physics"].update(substeps=2, iterations=1, friction=3.0)
    b = copy.deepcopy(variety)
    b["characters"].update(layout="grid", spacing=0.3, girth=1.8, strength=[0.3, 3.0], drop_height=10.0)
    b["seed"] = 2**63 - 1
    c = copy.deepcopy(plaza)
    del c["events"], c["output"], c["physics"]
    c["characters"] = {"layout": "disc", "min_distance": 100.0, "count": 2}
    c["events"] = [
        {"kind": "trip", "time": 0.0, "force": [300.0, 0.0], "character": 1, "body": "foot_r"},
        {"kind": "push", "time": c["duration"], "force": [0, 0, -1e6], "body": "head"},
    ]
    return [a, b, c]


@pytest.mark.parametrize("doc", _valid_variations(), ids=["ring-extremes", "grid-extremes", "disc-sparse"])
def test_valid_variations_build(doc):
    scene = parse_scene(doc, FILE, "fuzz")
    model = build_scene(scene, device="cpu", characters=2)
    assert model.character_count == 2


def test_parse_accepts_every_field_default():
    """Sanity for the fuzz base: every dataclass default round-trips through parse_scene."""
    scene = parse_scene({}, FILE, "fuzz")
    assert dataclasses.asdict(scene.physics) and scene.name == "fuzz"
