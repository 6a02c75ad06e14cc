"""Scene parameters: dotted keys, units, overrides, clear errors naming key and value."""

import pytest

import domains.bottle as bottle
from domains.bottle.scene import default_params
from lgp_force.model.params import ParameterError, parse_overrides


def test_override_changes_scene():
    p = bottle.problem("fixturing", overrides={"friction.bottle.table": 0.3,
                                               "mass.bottle": 0.5})
    assert p.scene.params["friction.bottle.table"] == 0.3
    assert p.scene.movable("bottle").mass == 0.5
    assert p.scene.params.friction("table", "bottle").nominal == 0.3


@pytest.mark.parametrize("key,value,needle", [
    ("mass.bottle", -1.0, "mass.bottle=-1.0"),
    ("friction.bottle.table", 3.5, "friction.bottle.table=3.5"),
    ("friction.pad.cap", "abc", "friction.pad.cap='abc'"),
    ("no.such.key", 1.0, "no.such.key"),
])
def test_bad_values_name_key_and_value(key, value, needle):
    with pytest.raises(ParameterError, match=needle.replace(".", r"\.").replace("(", r"\(")):
        bottle.problem("fixturing", overrides={key: value})


def test_bad_problem_inputs():
    with pytest.raises(ValueError, match="nowhere"):
        bottle.problem("nowhere")
    with pytest.raises(ValueError, match="third_arm"):
        bottle.problem("fixturing", without=("third_arm",))
    with pytest.raises(ParameterError, match="KEY=VALUE"):
        parse_overrides(["friction.bottle.table"])


def test_every_param_has_a_unit_and_is_in_range():
    for p in default_params():
        assert p.unit and p.lo <= p.value <= p.hi, p


def test_same_seed_same_pose_other_seed_other_pose():
    a = bottle.problem("fixturing", seed=1).scene.movable("bottle").X_W_init
    b = bottle.problem("fixturing", seed=1).scene.movable("bottle").X_W_init
    c = bottle.problem("fixturing", seed=2).scene.movable("bottle").X_W_init
    assert a.isApprox(b) and not a.isApprox(c)
