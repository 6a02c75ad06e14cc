"""Domains as plug-ins, their shared parts, and their names checked when a problem is built
(issue 26, items 1-3).

* the ``lgp_force.domains`` entry points find the shipped domains; the ``Domain`` contract
  is checked on load and a miss names what is missing;
* the hand's patches, pads and gripper come from the robot layer, the table, bases and
  pedestals from the work cell, one problem builder takes the common arguments, the
  errors come from one module, a task's unit is explicit;
* every contact, grasp, frame, part and friction pair a problem's actions can use exists,
  or building it fails with one line naming the missing key and the keys that exist.
"""

from __future__ import annotations

import importlib.metadata as md
import types
from dataclasses import replace
from types import MappingProxyType

import numpy as np
import pytest

import domains.bottle as bottle
import domains.cutting as cutting
import domains.nut as nut
import lgp_force
from lgp_force.errors import DomainError, InputError, ParameterError, ProblemError
from lgp_force.model import robot, workcell
from lgp_force.model.domain import Domain, contract_errors, depth_of, load_domain
from lgp_force.model.names import check_names
from lgp_force.model.tasks import ForcefulTask, WrenchStage
from lgp_force.output import cli

SHIPPED = {"bottle": bottle, "nut": nut, "cutting": cutting}


def _one_line(exc) -> str:
    msg = str(exc)
    assert "\n" not in msg and msg.strip() == msg, msg
    return msg


# ------------------------------------------------------------------ plug-ins


def test_the_shipped_domains_are_entry_points():
    eps = {e.name: e.value for e in md.distribution("lgp-force").entry_points
           if e.group == "lgp_force.domains"}
    assert eps == {"bottle": "domains.bottle", "nut": "domains.nut",
                   "cutting": "domains.cutting"}
    assert set(SHIPPED) <= set(lgp_force.available_domains())
    assert not hasattr(cli, "DOMAINS")  # the fixed tuple is gone
    for name, mod in SHIPPED.items():
        d = load_domain(name)
        assert d is mod and isinstance(d, Domain) and contract_errors(d, name) == []
        assert d.NAME == name and d.problem(d.SETTINGS[0]).domain == name
        assert [p.key for p in d.default_params()] == [p.key for p in mod.scene.default_params()]
    # the depth each setting's strategies need (strategies enumerates to it)
    assert depth_of(nut, "fixturing") == 4 and depth_of(cutting, "vise") == 8
    assert depth_of(bottle, "push-twist") == 2 and depth_of(bottle, "fixturing") == 4


def _fake_entry_points(monkeypatch, **targets):
    eps = [md.EntryPoint(name, value, "lgp_force.domains") for name, value in targets.items()]
    real = md.entry_points

    def entry_points(**kw):
        return eps if kw.get("group") == "lgp_force.domains" else real(**kw)

    monkeypatch.setattr(md, "entry_points", entry_points)


GOOD = types.SimpleNamespace(NAME="good", SETTINGS=("a",), REMOVABLE=(), MAX_DEPTH=2,
                             problem=lambda setting, *, without, overrides, seed, distractors:
                             None, default_params=lambda: None)
NO_DEPTH = types.SimpleNamespace(NAME="nodepth", SETTINGS=("a",), REMOVABLE=(),
                                 problem=GOOD.problem)
BAD_TYPES = types.SimpleNamespace(NAME="other", SETTINGS="a", REMOVABLE=(), MAX_DEPTH={"b": 1},
                                  problem=lambda setting: None, default_params=3)


def test_the_contract_is_checked_on_load(monkeypatch):
    _fake_entry_points(monkeypatch, good="tests.test_domains:GOOD",
                       nodepth="tests.test_domains:NO_DEPTH",
                       bad="tests.test_domains:BAD_TYPES", gone="no_such_package_xyz")
    assert load_domain("good") is GOOD
    msg = _one_line(pytest.raises(DomainError, load_domain, "nodepth").value)
    assert "missing MAX_DEPTH, default_params" in msg and "Domain contract" in msg
    msg = _one_line(pytest.raises(DomainError, load_domain, "bad").value)
    for needle in ("NAME is 'other', not its entry point's name 'bad'",
                   "SETTINGS must be a tuple", "default_params is not callable",
                   "problem() takes no keyword argument without, overrides, seed, distractors"):
        assert needle in msg, msg
    msg = _one_line(pytest.raises(DomainError, load_domain, "gone").value)
    assert "cannot be loaded: ModuleNotFoundError" in msg
    msg = _one_line(pytest.raises(DomainError, load_domain, "kettle").value)
    assert msg == "unknown domain 'kettle'; available: bad, gone, good, nodepth"
    # the command line says the same, in one line, exit 2
    assert cli.main(["params", "nodepth"]) == 2


def test_a_domain_registered_twice_is_refused(monkeypatch):
    eps = [md.EntryPoint("twin", "tests.test_domains:GOOD", "lgp_force.domains"),
           md.EntryPoint("twin", "domains.bottle", "lgp_force.domains")]
    monkeypatch.setattr(md, "entry_points", lambda **kw: eps)
    assert "registered twice" in _one_line(pytest.raises(DomainError, load_domain, "twin").value)
    monkeypatch.setattr(md, "entry_points", lambda **kw: [])
    msg = _one_line(pytest.raises(DomainError, load_domain, "bottle").value)
    assert "no domains are registered" in msg and "pip install -e ." in msg


# ------------------------------------------------------------------ shared parts


def test_hand_data_comes_from_the_robot_layer():
    P = bottle.scene.default_params()
    patches = robot.hand_patches(P)
    palm, tips = patches["palm"], patches["fingertips"]
    # the hand's face 0.0234 m behind the TCP (panda_collision.urdf), the closed fingertips'
    # spheres 0.015 m ahead of it
    assert np.allclose(palm.X_TH.translation, [0, 0, -0.0234]) and palm.material == "palm"
    assert palm.opening == robot.MAX_OPENING_M and palm.radius == P["radius.palm"]
    assert np.allclose(tips.X_TH.translation, [0, 0, 0.015]) and tips.opening == 0.0
    assert tips.material == "fingertip" and tips.radius == P["radius.fingertips"]
    assert abs(robot.PALM_FACE - robot.PALM_DEPTH) < 1e-4
    for mod in SHIPPED.values():
        p = mod.problem(mod.SETTINGS[0])
        g = p.data.gripper
        assert g == robot.gripper(p.scene.params) and g.pad_material == robot.PAD_MATERIAL
    assert bottle.problem("push-twist").data.patches == patches


def test_the_work_cell_is_shared():
    for mod in SHIPPED.values():
        s = mod.problem(mod.SETTINGS[0]).scene
        assert s.table == workcell.table()
        assert [(r.name, r.pedestal) for r in s.robots] == [("left", "pedestal_left"),
                                                             ("right", "pedestal_right")][
            :len(s.robots)]
        for r in s.robots:
            assert np.allclose(r.X_W_base.translation[:2], workcell.ROBOT_BASES[r.name])
        peds = [p for p in s.static_parts if p.name.startswith("pedestal_")]
        assert peds == list(workcell.pedestals(tuple(r.name for r in s.robots)))


def test_errors_come_from_one_module():
    import domains.common.clutter as clutter

    assert bottle.ProblemError is nut.ProblemError is cutting.ProblemError is ProblemError
    assert clutter.ProblemError is ProblemError and cli.InputError is InputError
    assert lgp_force.InputError is InputError
    for kind in (ParameterError, ProblemError, DomainError, lgp_force.check.PlanFormatError):
        assert issubclass(kind, InputError) and issubclass(kind, ValueError)


def test_one_builder_takes_the_common_arguments():
    # a string is a comma-separated list, as on the command line (it was read letter by
    # letter: "unknown element to remove 's'")
    p = bottle.problem("fixturing", without="second_arm")
    assert p.without == ("second_arm",) and [r.name for r in p.scene.robots] == ["left"]
    assert bottle.problem(without="second_arm, mats").without == ("second_arm", "mats")
    for mod, args, needle in (
            (bottle, dict(without=3), "without=3 must be names"),
            (bottle, dict(without=("second_arm", 2)), "2 is not a name"),
            (nut, dict(without="weights,wings"), "unknown element to remove 'wings'"),
            (nut, dict(seed=-1), "seed=-1 must be a non-negative integer"),
            (cutting, dict(seed=1.5), "seed=1.5 must be a non-negative integer"),
            (cutting, dict(seed=True), "seed=True must be a non-negative integer"),
            (bottle, dict(distractors=-2), "distractors=-2 must be a non-negative integer"),
            (bottle, dict(overrides=["mass.bottle"]), "overrides=['mass.bottle'] must be a "
                                                      "mapping"),
            (bottle, dict(overrides={"mass.bottle": None}), "overrides['mass.bottle']=None"),
            (nut, dict(overrides={"mass.unicorn": 1}), "unknown parameter 'mass.unicorn'"),
            (nut, dict(setting="cutting"), "unknown setting 'cutting'")):
        exc = pytest.raises(InputError, mod.problem, **args).value
        assert needle in _one_line(exc), (args, str(exc))
    # the random start pose is the seed's: numpy's default_rng(seed), one draw per key
    rng = np.random.default_rng(5)
    pose = [rng.uniform(*r) for r in bottle.scene.RANDOM_POSE_RANGES.values()]
    P = bottle.problem("fixturing", seed=5).scene.params
    assert [P[k] for k in bottle.scene.RANDOM_POSE_RANGES] == pose


def test_units_are_explicit():
    stage = WrenchStage("s", (1.0, 0, 0, 0, 0, 0))
    with pytest.raises(TypeError):
        ForcefulTask("o", "f", stage, 0.01, "m", None, "o/p", "push")  # no unit
    with pytest.raises(ValueError, match="required_unit must be 'N', not 'N m'"):
        ForcefulTask("o", "f", stage, 0.01, "m", None, "o/p", "push", "N m")
    with pytest.raises(ValueError, match="mixes a force and a torque"):
        ForcefulTask("o", "f", WrenchStage("s", (1.0, 0, 0, 0, 0, 0.2)), 0.01, "m", None, "o/p",
                     "push", "N")
    assert bottle.problem().data.task.required_unit == "N m"
    assert nut.problem().data.task.required_unit == "N m"
    assert {t.required_unit for t in cutting.problem().data.tasks.values()} == {"N"}


# ------------------------------------------------------------------ names


def test_every_shipped_problem_has_its_names():
    n = 0
    for mod in SHIPPED.values():
        for setting in mod.SETTINGS:
            for without in [()] + [(r,) for r in mod.REMOVABLE]:
                if setting == "push-twist" and without == ("mats",):
                    continue
                check_names(mod.problem(setting, without=without))  # also done when built
                n += 1
    assert n == 24


def _patched(p, **data):
    return replace(p, data=replace(p.data, **data))


def test_a_missing_name_fails_in_one_line_naming_it_and_the_keys_that_exist():
    p = bottle.problem("push-twist")
    tips = replace(p.data.patches["fingertips"], material="fingertip_rubber")
    bad = _patched(p, patches=MappingProxyType({**p.data.patches, "fingertips": tips}))
    msg = _one_line(pytest.raises(ProblemError, check_names, bad).value)
    assert "no friction coefficient friction.fingertip_rubber.cap" in msg
    assert "friction.fingertip.cap" in msg and "friction.palm.cap" in msg  # what exists
    # a contact object the data does not declare
    bad = _patched(p, patches=MappingProxyType({"palm": p.data.patches["palm"]}))
    msg = _one_line(pytest.raises(ProblemError, check_names, bad).value)
    assert "contact 'fingertips' of push_twist is no contact of the domain" in msg
    assert "hand patches (DomainData.patches): palm" in msg
    # an object a hold or pick can take without a grasp
    n = nut.problem()
    grasps = {k: v for k, v in n.data.grasps.items() if k != "weight_medium"}
    msg = _one_line(pytest.raises(ProblemError, check_names,
                                  _patched(n, grasps=MappingProxyType(grasps))).value)
    assert "no grasp of 'weight_medium'" in msg and "weight_light" in msg
    # a frame the task names that its object lacks
    c = cutting.problem("board")
    task = replace(c.data.tasks["slice"], frame="top_face")
    bad = _patched(c, tasks=MappingProxyType({**c.data.tasks, "slice": task}))
    msg = _one_line(pytest.raises(ProblemError, check_names, bad).value)
    assert "frame 'top_face'" in msg and "its frames: base, grip, top" in msg
    # solve checks the names of a problem built by hand, before planning
    with pytest.raises(ProblemError, match="frame 'top_face'"):
        lgp_force.solve(bad)


# ------------------------------------------------------------------ the example's shipping


def test_the_tutorials_example_is_shipped_and_installed_by_ci():
    """docs/new_domain.md walks through examples/button; its package registers the entry
    point the tutorial shows, and .ci/run installs it before the README's test command (so
    its tests, collected from examples/, run in CI)."""
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    meta = tomllib.loads((root / "examples/button/pyproject.toml").read_text())
    assert meta["project"]["entry-points"]["lgp_force.domains"] == {"button": "lgp_button"}
    assert "lgp-force" not in " ".join(meta["project"]["dependencies"])
    doc = (root / "docs/new_domain.md").read_text()
    assert 'button = "lgp_button"' in doc and "examples/button" in doc
    run = (root / ".ci/run").read_text().splitlines()
    readme_cmd = 'pip install -q -e ".[test]" && ruff check . && python -m pytest -q'
    assert readme_cmd in run
    assert run.index("pip install -q -e examples/button") < run.index(readme_cmd)
    top = tomllib.loads((root / "pyproject.toml").read_text())
    assert "examples" in top["tool"]["pytest"]["ini_options"]["testpaths"]
