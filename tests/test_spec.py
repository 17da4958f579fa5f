"""Scenario specs: validation messages, overrides, the catalogue."""

import pytest

from vsreplay.errors import SpecError
from vsreplay.synth import spec as specmod
from vsreplay.synth.scenarios import list_scenarios, load_scenario

BASE = {
    "name": "t",
    "target": {"kind": "book"},
    "trajectory": {"kind": "geodesic", "initial": {"t_m": [0, 0, -0.5]},
                   "desired": {"t_m": [0, 0, -0.4]}},
}

REQUIRED_SCENARIOS = {"book-clean", "book-clutter-shadows", "leaf-clutter-shadows",
                      "occlusion-sweep", "perspective-strong", "fast-motion",
                      "tetrahedron-table1", "tetrahedron-table2", "stereo-square"}


def _with(path, value):
    data = specmod.apply_overrides(BASE, [(path.split("."), value)])
    return specmod.parse_spec(data, "x.toml")


@pytest.mark.parametrize("path, value, message", [
    ("camera.focal", 500, r"x.toml: field 'camera.focal': unknown key \(found 500\)"),
    ("camera.width", "wide", r"field 'camera.width': Input should be a valid integer"),
    ("camera.width", 8, r"field 'camera.width': Input should be greater than or equal to 16"),
    ("frames", 0, r"field 'frames': Input should be greater than or equal to 1"),
    ("target.width_m", -0.1, r"field 'target.width_m': Input should be greater than 0"),
    ("clutter.contrast", 1.5, r"field 'clutter.contrast': Input should be less than or equal"),
    ("target.kind", "hexagon", r"field 'target': Input tag 'hexagon' found using 'kind'"),
    ("trajectory.initial.t_m", [0, 0],
     r"field 'trajectory.initial.t_m': too few values: item 2 is missing"),
    ("lighting.lights", [{"kind": "spot"}], r"a spot light needs position_m"),
    ("casters", [{"light": 3}], r"casters\[0\].light = 3: only 1 light\(s\)"),
    ("name", "bad name", r"field 'name': String should match pattern"),
    ("camera.gains", [[0.5, 1, 1, 1], [0.2, 1, 1, 1]],
     r"field 'camera.gains': Value error, keyframe times s must be strictly increasing"),
    ("camera.gains", [[0.0, 0.0, 1, 1]], r"field 'camera.gains.0.1': Input should be greater "
                                         r"than 0"),
    ("camera.gains", [[0.0, 1, 1]], r"field 'camera.gains.0': "),
    ("clutter.support_color", [0.9, 0.9, 0.9],
     r"support_color applies to a plain support only \(support_texture = 'plain'\), got "
     r"support_texture = 'wood'"),
    ("target.backing", {"size_m": [0.1, 0.1], "texture": "wood"},
     r"field 'target.backing.texture': Input should be 'stripes'"),
])
def test_bad_values_name_the_file_and_field(path, value, message):
    with pytest.raises(SpecError, match=message):
        _with(path, value)


def test_missing_key_and_occluder_rules():
    data = dict(BASE)
    del data["target"]
    with pytest.raises(SpecError, match=r"field 'target': missing required key"):
        specmod.parse_spec(data, "x.toml")
    with pytest.raises(SpecError, match=r"mode 'coverage' needs at least one keyframe"):
        _with("occluders", [{"mode": "coverage"}])
    with pytest.raises(SpecError, match=r"keyframe times s must be increasing"):
        _with("occluders", [{"mode": "path", "path": [[0.5, 0, 0, 0], [0.2, 0, 0, 0]]}])
    with pytest.raises(SpecError, match=r"give either thetau_deg or look_at_m, not both"):
        _with("trajectory.initial", {"t_m": [0, 0, -1], "thetau_deg": [0, 0, 0],
                                     "look_at_m": [0, 0, 0]})


def test_defaults_are_resolved_and_spec_is_frozen():
    s = specmod.parse_spec(BASE)
    r = s.resolved()
    assert r["camera"] == {"width": 640, "height": 480, "fx": 600.0, "fy": 600.0, "cx": None,
                           "cy": None, "color": "rgb", "noise_std": 0.0, "blur_samples": 1,
                           "exposure_s": 0.0, "gains": []}
    assert specmod.parse_spec(r) == s  # resolving is idempotent
    with pytest.raises(Exception, match="frozen"):
        s.camera.width = 10


def test_overrides_parse_toml_values_and_index_lists():
    assert specmod.parse_override("camera.fx=512.5") == (["camera", "fx"], 512.5)
    assert specmod.parse_override("clutter.support_texture=cloth") == (
        ["clutter", "support_texture"], "cloth")
    assert specmod.parse_override("x=[1, 2]") == (["x"], [1, 2])
    data = {"lighting": {"lights": [{"intensity": 1.0}, {"intensity": 2.0}]}}
    out = specmod.apply_overrides(data, [(["lighting", "lights", "1", "intensity"], 5.0)])
    assert out["lighting"]["lights"][1]["intensity"] == 5.0
    assert data["lighting"]["lights"][1]["intensity"] == 2.0  # input untouched
    with pytest.raises(SpecError, match=r"'7' is not an index of a list of 2"):
        specmod.apply_overrides(data, [(["lighting", "lights", "7", "intensity"], 5.0)])
    with pytest.raises(SpecError, match=r"expected KEY.PATH=VALUE"):
        specmod.parse_override("novalue")


def test_bad_toml_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("name = \n")
    with pytest.raises(SpecError, match=r"broken.toml: not valid TOML"):
        specmod.load_spec(p)
    with pytest.raises(SpecError, match=r"nothere.toml: cannot read spec"):
        specmod.load_spec(tmp_path / "nothere.toml")


def test_catalogue_has_the_required_scenarios_and_all_validate():
    names = {n for n, _, _ in list_scenarios()}
    assert REQUIRED_SCENARIOS <= names
    for name in names:
        spec, path = load_scenario(name)
        assert spec.name == name == path.stem
        assert spec.description


def test_cervera_tables_are_encoded_as_errata_item_7_says():
    t1, _ = load_scenario("tetrahedron-table1")
    assert t1.trajectory.initial.t_m == (0.0, 0.0, -0.5)
    assert t1.trajectory.desired.t_m == (-0.225, 0.249, -0.408)
    assert t1.trajectory.desired.thetau_deg == (7.0, 37.0, -70.0)
    t2, _ = load_scenario("tetrahedron-table2")
    assert t2.trajectory.desired.t_m == (-0.304, 0.251, -0.366)
    assert t2.trajectory.desired.thetau_deg == (-6.0, 26.0, -50.0)
    st, _ = load_scenario("stereo-square")
    assert (st.camera.fx, st.camera.fy, st.camera.width, st.camera.height) == (300, 450, 200, 200)
    assert st.stereo.baseline_m == 0.118 and st.target.side_m == 0.11
