"""``crowdrise tune`` end to end on the CPU (a tiny search), its checkpoint/resume, and parameter files."""

from __future__ import annotations

import pytest

import crowdrise as cr
from crowdrise.cli import main
from crowdrise.rise_params import RiseParamSet, load_rise_params
from crowdrise.tune import TuneConfig, tune

TINY = TuneConfig(
    params=("lift_rate", "push_hand_out"),
    features=("girth",),
    population=4,
    trials=4,
    generations=2,
    seconds=2.0,
    device="cpu",
)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "p.toml"
    lines = []
    result = tune(TINY, str(out), log=lines.append)
    return out, result, lines


def test_a_tiny_search_runs_end_to_end_and_writes_a_file_that_loads(tuned):
    out, result, lines = tuned
    assert [line.split()[1] for line in lines if line.startswith("tune.gen")] == ["0", "1"]
    assert any(line.startswith("tune.final") for line in lines)
    loaded = RiseParamSet.from_toml(out)
    assert loaded.base.changed() == result.base.changed()
    assert loaded.slopes == result.slopes
    prov = loaded.provenance
    for key in ("commit", "device", "date", "generations", "trial_seeds", "score"):
        assert key in prov, key
    # only the searched parameters move, within their ranges
    assert set(loaded.base.changed()) <= set(TINY.params)
    assert set(loaded.slopes) <= set(TINY.params)
    thick = loaded.for_morphology(cr.Morphology(girth_scale=1.25))
    spec = {s.name: s for s in cr.RISE_PARAMETERS}["lift_rate"]
    assert spec.lo <= thick["lift_rate"] <= spec.hi
    # a builder takes the file, per body
    builder = cr.CrowdBuilder(rise_params=loaded)
    builder.add_character(cr.Morphology(girth_scale=0.85))
    builder.add_character(cr.Morphology(girth_scale=1.25), position=(3.0, 0.0))
    rows = builder.finalize(device="cpu").rise_params.numpy()
    assert rows.shape[0] == 2


def test_a_search_resumed_from_its_checkpoint_gives_the_same_result(tuned, tmp_path):
    out, _result, _ = tuned
    first = tmp_path / "half.toml"
    import dataclasses

    tune(dataclasses.replace(TINY, generations=1), str(first), log=lambda s: None)
    resumed = tmp_path / "resumed.toml"
    # the checkpoint of the 1-generation search, continued to 2 generations
    (tmp_path / "resumed.toml.ckpt").write_bytes((tmp_path / "half.toml.ckpt").read_bytes())
    tune(TINY, str(resumed), resume=True, log=lambda s: None)
    a, b = RiseParamSet.from_toml(out), RiseParamSet.from_toml(resumed)
    assert a.base.changed() == b.base.changed() and a.slopes == b.slopes


def test_parameter_files_with_unknown_names_or_out_of_range_values_fail_clearly(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[rise_params]\nroll_speed = 1.0\n")
    with pytest.raises(ValueError, match=r"bad.toml.*unknown rise parameter 'roll_speed'"):
        RiseParamSet.from_toml(bad)
    bad.write_text("[rise_params]\nlift_rate = 9.0\n")
    with pytest.raises(ValueError, match=r"bad.toml.*lift_rate = 9.0: outside its range"):
        RiseParamSet.from_toml(bad)
    bad.write_text("[slopes.lift_rate]\nwingspan = 0.1\n")
    with pytest.raises(ValueError, match="unknown feature 'wingspan'"):
        RiseParamSet.from_toml(bad)
    bad.write_text("[rise_parms]\n")
    with pytest.raises(ValueError, match="unknown table"):
        RiseParamSet.from_toml(bad)


def test_the_tuned_defaults_load_by_default_and_the_untuned_stay_selectable():
    default = load_rise_params()
    assert isinstance(default, RiseParamSet)
    builder = cr.CrowdBuilder()
    assert builder.rise_params.base.changed() == default.base.changed()
    assert load_rise_params("untuned").base.changed() == {}
    assert cr.CrowdBuilder(rise_params="untuned").rise_params.base.changed() == {}


def test_cli_tune_rejects_unknown_parameters(capsys):
    assert main(["tune", "--out", "x.toml", "--params", "nope", "--device", "cpu"]) == 2
    assert "unknown rise parameter 'nope'" in capsys.readouterr().err


def test_a_sets_rows_for_many_bodies_match_its_per_body_parameters():
    """``RiseParamSet.rows`` (what the builder uses) is ``for_morphology`` per body, to the bit."""
    import numpy as np

    s = load_rise_params()
    rng = np.random.default_rng(1)
    bodies = [
        cr.Morphology(
            height=rng.uniform(1.4, 2.1), girth_scale=rng.uniform(0.85, 1.25), arm_scale=rng.uniform(0.95, 1.05)
        )
        for _ in range(50)
    ]
    rows = s.rows(bodies)
    for body, row in zip(bodies, rows, strict=True):
        np.testing.assert_array_equal(row, s.for_morphology(body).row())
