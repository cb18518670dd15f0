"""Scene files: every packaged scene validates, builds and steps; bad input gives one SceneError naming the key."""

import dataclasses

import pytest

from crowdrise.scene import SceneError, build_scene, load_scene, scene_names
from crowdrise.simulator import CrowdSimulator

BASE = """
name = "t"
duration = 2.0
[characters]
count = 4
layout = "grid"
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_packaged_scenes_listed():
    assert {"plaza", "stadium", "variety"} <= set(scene_names())


@pytest.mark.parametrize("name", scene_names())
def test_packaged_scene_loads(name):
    s = load_scene(name)
    assert s.name == name
    assert s.description
    assert s.characters.count >= 1
    assert s.physics.substeps % 2 == 0
    assert all(e.time <= s.duration for e in s.events)


@pytest.mark.parametrize("name", scene_names())
def test_packaged_scene_runs_long_enough_to_see_the_rise(name):
    """The rise is on everywhere, and each scene lasts past its last perturbation long enough for the knocked-down
    to come to rest (~3 s), make a rise attempt (~4-5 s) and hold it for the 2 s stood-up check."""
    s = load_scene(name)
    assert s.characters.rise
    last = max((e.time for e in s.events), default=0.0)
    assert s.duration >= last + 10.0


def test_rise_is_on_by_default(tmp_path):
    import crowdrise as cr

    assert load_scene(write(tmp_path, BASE)).characters.rise
    assert cr.CrowdBuilder().rise


@pytest.mark.parametrize("name", scene_names())
def test_packaged_scene_builds_and_steps(name):
    s = load_scene(name)
    model = build_scene(s, device="cpu", characters=4)
    assert model.character_count == 4
    sim = CrowdSimulator(model)
    for _ in range(3):
        sim.step_frame()
    assert sum(sim.phase_counts().values()) == 4


def test_load_by_path_and_fallen_fraction(tmp_path):
    p = write(tmp_path, BASE + "fallen_fraction = 0.5\nheight = [1.5, 1.9]\n")
    s = load_scene(p)
    assert s.name == "t" and s.characters.height == (1.5, 1.9)
    model = build_scene(s, device="cpu", seed=3)
    assert sum(int(x) == 2 for x in model.initial_phase) == 2  # two of four dropped (FALLING)
    assert all(1.5 <= m.height <= 1.9 for m in model.morphologies)


def test_defaults_match_configs(tmp_path):
    s = load_scene(write(tmp_path, BASE))
    from crowdrise.config import PhysicsConfig

    assert s.physics == PhysicsConfig()
    assert dataclasses.is_dataclass(s.output) and s.output.usd
    assert s.output.preview_size == (1280, 720) and s.output.preview_fps == 10.0


def test_preview_keys(tmp_path):
    text = BASE + "[output]\npreview_fps = 20.0\npreview_size = [960, 540]\ngif_scale = 3\n"
    out = load_scene(write(tmp_path, text)).output
    assert (out.preview_fps, out.preview_size, out.gif_scale) == (20.0, (960, 540), 3)


@pytest.mark.parametrize(
    "extra, key",
    [
        ("colour = 3\n", "characters.colour"),
        ("[physics]\nfoo = 1\n", "physics.foo"),
        ("[physics]\nsubsteps = 7\n", "physics.substeps"),
        ("[physics]\nfps = 500\n", "physics.fps"),
        ('[physics]\nsolver = "bullet"\n', "physics.solver"),
        ("[physics]\nfriction = 0.1\n", "physics.friction"),
        ('[physics]\niterations = "4"\n', "physics.iterations"),
        ('[[events]]\nkind = "push"\ntime = 5.0\n', "events[0].time"),
        ('[[events]]\nkind = "push"\ntime = 0.5\nbody = "tail"\n', "events[0].body"),
        ('[[events]]\nkind = "push"\ntime = 0.5\nduration = -1.0\n', "events[0].duration"),
        ('[[events]]\nkind = "kick"\ntime = 0.5\n', "events[0].kind"),
        ('[[events]]\nkind = "push"\ntime = 0.5\ncharacter = 9\n', "events[0].character"),
        ('[[events]]\nkind = "trip"\ntime = 0.5\nbody = "chest"\n', "events[0].body"),
        ('[output]\nusd_layout = "flat"\n', "output.usd_layout"),
        ("[output]\npreview_fps = 0.0\n", "output.preview_fps"),
        ("[output]\npreview_size = [1280]\n", "output.preview_size"),
        ("[output]\npreview_size = [1280.0, 720.0]\n", "output.preview_size"),
        ("[output]\npreview_size = [100000, 720]\n", "output.preview_size"),
        ("[output]\ngif_scale = 0\n", "output.gif_scale"),
    ],
)
def test_bad_values_name_the_key(tmp_path, extra, key):
    with pytest.raises(SceneError) as e:
        load_scene(write(tmp_path, BASE + extra))
    msg = str(e.value)
    assert key in msg and "s.toml" in msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    "chars, key",
    [
        ("count = -3", "characters.count"),
        ("count = 0", "characters.count"),
        ("height = [0.2, 1.8]", "characters.height"),
        ("height = [1.9, 1.6]", "characters.height"),
        ("mass = 400", "characters.mass"),
        ('layout = "spiral"', "characters.layout"),
        ("fallen_fraction = 1.5", "characters.fallen_fraction"),
        ("rise = false\ncrouched_fraction = 0.5", "characters.crouched_fraction"),  # needs the rise
        ("rise = true\ncrouched_fraction = 0.7\nfallen_fraction = 0.5", "characters.crouched_fraction"),
        ('rise = "yes"', "characters.rise"),
    ],
)
def test_bad_characters(tmp_path, chars, key):
    text = f'name = "t"\nduration = 2.0\n[characters]\n{chars}\n'
    with pytest.raises(SceneError, match=key.replace(".", r"\.")):
        load_scene(write(tmp_path, text))


def test_negative_duration_and_unknown_top_key(tmp_path):
    with pytest.raises(SceneError, match="duration = -1"):
        load_scene(write(tmp_path, "duration = -1.0\n"))
    with pytest.raises(SceneError, match="durration"):
        load_scene(write(tmp_path, "durration = 1.0\n"))


def test_malformed_toml(tmp_path):
    with pytest.raises(SceneError, match="invalid TOML"):
        load_scene(write(tmp_path, "[characters\ncount = 3\n"))


def test_missing_scene():
    with pytest.raises(SceneError, match="packaged scenes"):
        load_scene("no_such_scene")


def test_build_overrides(tmp_path):
    s = load_scene(write(tmp_path, BASE))
    with pytest.raises(SceneError, match="solver"):
        build_scene(s, device="cpu", solver="bullet")


def test_style_table_reaches_the_model(tmp_path):
    """A scene's [style] table becomes the per-character style array the rise controller reads."""
    path = tmp_path / "styled.toml"
    path.write_text(
        'name = "styled"\nduration = 1.0\n[characters]\ncount = 2\n[style]\nrise_speed = 0.5\ntired = 0.3\n'
    )
    scene = load_scene(path)
    assert scene.style.rise_speed == 0.5 and scene.style.tired == 0.3
    model = build_scene(scene, device="cpu")
    style = model.style.numpy()
    assert style.shape == (2, 10)
    assert (style[:, 0] == 0.5).all() and abs(style[0, 9] - 0.3) < 1e-6
    path.write_text('name = "styled"\nduration = 1.0\n[style]\nrise_speed = 9.0\n')
    with pytest.raises(SceneError, match=r"style\.rise_speed"):
        load_scene(path)


def test_rise_scene_spawns_crouched_characters_in_phase_1():
    """``crouched_fraction`` spawns that share of the crowd crouched, hands down, in the rise's phase 1."""
    import crowdrise as cr

    scene = load_scene("rise")
    model = build_scene(scene, device="cpu", characters=4)
    assert model.rise_enabled
    assert (model.state().phase.numpy() == cr.RisePhase.CRAWLING).all()


def test_a_scene_names_its_rise_parameters(tmp_path):
    """``characters.rise_params``: the shipped tuned set by default, the table's defaults with "untuned", or a
    parameter file next to the scene; a bad file fails at load, naming the scene file and the key."""
    import numpy as np

    import crowdrise as cr

    base = '[characters]\ncount = 2\nrise_params = {}\n'
    (tmp_path / "p.toml").write_text("[rise_params]\nlift_rate = 1.0\n")
    for value, lift in (('"untuned"', 0.8), ('"p.toml"', 1.0)):
        f = tmp_path / "s.toml"
        f.write_text(base.format(value))
        model = build_scene(load_scene(f), device="cpu")
        assert np.allclose(model.rise_params.numpy()[:, cr.RiseParam.LIFT_RATE], lift)
    assert load_scene(tmp_path / "s.toml").characters.rise_params == str(tmp_path / "p.toml")
    (tmp_path / "bad.toml").write_text("[rise_params]\nlift_rate = 9.0\n")
    (tmp_path / "s.toml").write_text(base.format('"bad.toml"'))
    with pytest.raises(SceneError, match=r"s.toml: characters.rise_params = .*lift_rate = 9.0"):
        load_scene(tmp_path / "s.toml")
