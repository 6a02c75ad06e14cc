"""Discrete layer: typed facts and schemas, the bottle domain's skeletons, BFS order, pruning."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from domains.bottle.actions import bottle_domain, bottle_symbolic_problem
from domains.common.actions import (
    COMMON_AXIOMS,
    COMMON_PREDICATES,
    COMMON_SCHEMAS,
    HOLDING,
    IN_VISE,
    ON,
    PICK_FROM_VISE_SCHEMA,
    VISE_CLOSED,
    ObjType,
    common_init,
)
from skeletons import (
    ActionSchema,
    Atom,
    Axiom,
    Domain,
    Fact,
    GroundAction,
    ModeKind,
    Not,
    Param,
    Predicate,
    SkeletonTree,
    SymbolicProblem,
    Var,
    enumerate_skeletons,
    simulate,
)

ROOT = Path(__file__).resolve().parents[1]
ARMS2 = ("left", "right")
SURFACES = ("table", "blue_mat", "red_mat")
CONTACTS = ("grasp", "fingertips", "palm")


def problem(arms=ARMS2, surfaces=SURFACES, vises=("vise",), tools=("pusher",)):
    return bottle_symbolic_problem(arms=arms, surfaces=surfaces, vises=vises, tools=tools)


def tree(max_depth=4, **kw) -> SkeletonTree:
    return SkeletonTree(bottle_domain(), problem(**kw), max_depth=max_depth)


def act(t: SkeletonTree, schema: str, *args: str) -> GroundAction:
    """The ground action of ``t`` with this schema and arguments (KeyError if it does not exist)."""
    for a in t.ground_actions:
        if a.schema_name == schema and a.args == args:
            return a
    raise KeyError(f"{schema}{args}")


def naive_skeletons(t: SkeletonTree) -> list[tuple[GroundAction, ...]]:
    """Independent reference: depth-first over all applicable sequences, same path rules."""
    dom, prob, out = t.domain, t.problem, []

    def rec(state, path_states, prefix):
        closure = dom.closure(state)
        if set(prob.goal) <= closure:
            out.append(prefix)
            return
        if len(prefix) == t.max_depth:
            return
        for a in t.ground_actions:
            if a.applicable(closure):
                nxt = a.apply(state)
                if nxt not in path_states:
                    rec(nxt, path_states | {nxt}, prefix + (a,))

    rec(prob.init, {prob.init}, ())
    index = {a: i for i, a in enumerate(t.ground_actions)}
    return sorted(out, key=lambda s: (len(s), [index[a] for a in s]))


# --------------------------------------------------------------------------- purity


NUMERIC = ("casadi", "pinocchio", "coal", "numpy")


def _fresh_import(code: str) -> subprocess.CompletedProcess:
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PYTHONPATH=path)
    return subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60
    )


def test_discrete_layer_imports_no_numerics():
    # Package __init__ files under domains/ may re-export scene code (numpy, pinocchio); what must
    # stay pure are skeletons/ and the actions modules themselves, so the domains packages are
    # stood in for by bare namespace modules and only the actions modules are executed.
    code = (
        "import importlib, pkgutil, sys, types\n"
        "for pkg in ('domains', 'domains.common', 'domains.bottle'):\n"
        "    m = types.ModuleType(pkg); m.__path__ = [pkg.replace('.', '/')]\n"
        "    sys.modules[pkg] = m\n"
        "import skeletons\n"
        "mods = ['skeletons.' + m.name for m in pkgutil.iter_modules(skeletons.__path__)]\n"
        "assert len(mods) >= 4, mods\n"
        "mods += ['domains.common.actions', 'domains.bottle.actions']\n"
        "for m in mods: importlib.import_module(m)\n"
        "assert sys.modules['domains.bottle.actions'].bottle_domain().name == 'bottle'\n"
        f"bad = sorted(set({NUMERIC!r}) & set(sys.modules))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    r = _fresh_import(code)
    assert r.returncode == 0, r.stdout + r.stderr


# --------------------------------------------------------------------------- values


def test_fact_and_ground_action_values():
    f = ON.fact("bottle", "table")
    assert str(f) == "On(bottle, table)"
    assert f == Fact("On", ("bottle", "table")) and hash(f) == hash(Fact("On", ("bottle", "table")))
    assert sorted([ON.fact("b", "t"), ON.fact("a", "t")])[0].args == ("a", "t")
    assert str(ON(Var("o"), "table")) == "On(?o, table)"
    with pytest.raises(ValueError, match="Var"):
        Atom("On", ("?o", "table"))  # variables are Var, never '?'-strings
    with pytest.raises(ValueError, match="takes 2 arguments"):
        ON("bottle")

    t = tree()
    pt = act(t, "push_twist", "left", "bottle", "grasp", "right")
    assert str(pt) == "push_twist(left, bottle, grasp, right)"
    assert pt.robot == "left" and dict(pt.binding) == {
        "a": "left",
        "o": "bottle",
        "c": "grasp",
        "f": "right",
    }
    (mode,) = pt.modes
    assert mode.kind is ModeKind.EXERT_WRENCH
    assert ModeKind.EXERT_WRENCH.roles == ("arm", "obj", "contact", "fixture")
    assert (mode.arg("arm"), mode.arg("obj"), mode.arg("contact"), mode.arg("fixture")) == (
        "left",
        "bottle",
        "grasp",
        "right",
    )
    with pytest.raises(KeyError, match="tool"):
        mode.arg("tool")
    assert Fact("Fixtured", ("bottle", "right")) in pt.pre
    assert Fact("Carried", ("bottle",)) in pt.pre_not
    assert pt.add == (Fact("CapOpen", ("bottle",)),)

    cv = act(t, "close_vise", "vise", "bottle")
    assert cv.robot is None and cv.modes[0].kind is ModeKind.CLOSE_VISE
    tool = act(t, "push_twist_tool", "left", "pusher", "bottle", "table")
    assert tool.modes_of(ModeKind.TOOL_WRENCH)[0].arg("tool") == "pusher"
    # the pusher is multi-typed: picked as a movable, used as a tool
    assert act(t, "pick", "left", "pusher", "table").modes[0].kind is ModeKind.GRASP


def test_fixtured_axioms_and_negated_derived_precondition():
    t = tree()
    dom = t.domain
    init = t.problem.init
    s0 = dom.closure(init)
    assert Fact("Fixtured", ("bottle", "table")) in s0
    assert not any(f.predicate == "Fixtured" and f.args[1] != "table" for f in s0)
    s1 = act(t, "hold", "right", "bottle", "table").apply(init)
    c1 = dom.closure(s1)
    assert {Fact("Fixtured", ("bottle", "right")), Fact("Fixtured", ("bottle", "table"))} <= c1
    # in the vise: fixtured only once the jaws are closed
    states = simulate(
        dom,
        t.problem,
        [
            act(t, "pick", "left", "bottle", "table"),
            act(t, "place_in_vise", "left", "bottle", "vise"),
            act(t, "close_vise", "vise", "bottle"),
        ],
    )
    assert Fact("Fixtured", ("bottle", "vise")) not in states[2]
    assert Fact("Fixtured", ("bottle", "vise")) in states[3]
    assert Fact("Carried", ("bottle",)) in states[1]
    # an (artificial) state where the bottle is carried yet still on the table: Fixtured holds,
    # but push_twist is refused by the negated derived literal not Carried(bottle)
    odd = init | {HOLDING.fact("left", "bottle")}
    closure = dom.closure(odd)
    pt = act(t, "push_twist", "right", "bottle", "grasp", "table")
    assert Fact("Fixtured", ("bottle", "table")) in closure
    assert not pt.applicable(closure) and pt.unmet(closure) == ("not Carried(bottle)",)


# --------------------------------------------------------------------------- search order


def test_bfs_order_is_by_length_deterministic_and_complete():
    t = tree(max_depth=4)
    first = list(t.iter_skeletons())
    again = list(t.iter_skeletons())
    fresh = enumerate_skeletons(bottle_domain(), problem(), 4)
    assert first == again == fresh
    assert [str(a) for s in first for a in s] == [str(a) for s in fresh for a in s]
    lengths = [len(s) for s in first]
    assert lengths == sorted(lengths) and set(lengths) == {1, 2, 3, 4}
    # the same set as an independent depth-first enumeration, ordered (length, tie order)
    assert first == naive_skeletons(t)
    assert len(set(first)) == len(first)
    for s in first:
        states = simulate(t.domain, t.problem, s)
        assert set(t.problem.goal) <= states[-1]
        assert not any(set(t.problem.goal) <= c for c in states[:-1])  # goal is never expanded
        assert len(set(states)) == len(states)  # no state repeated along a path


def test_two_arm_bottle_skeletons():
    t = tree(max_depth=4)
    sks = list(t.iter_skeletons())
    ones = [s for s in sks if len(s) == 1]
    expected = [
        (act(t, "push_twist", arm, "bottle", c, "table"),) for arm in ARMS2 for c in CONTACTS
    ]
    assert ones == expected and sks[: len(expected)] == expected
    twos = [s for s in sks if len(s) == 2]
    assert (
        act(t, "hold", "right", "bottle", "table"),
        act(t, "push_twist", "left", "bottle", "grasp", "right"),
    ) in twos
    assert (
        act(t, "pick", "left", "pusher", "table"),
        act(t, "push_twist_tool", "left", "pusher", "bottle", "table"),
    ) in twos
    for s in sks:
        for a in s:
            for m in a.modes:
                if m.kind in (ModeKind.EXERT_WRENCH, ModeKind.TOOL_WRENCH):
                    assert m.arg("fixture") != m.arg("arm"), s  # never its own fixture
                if m.kind is ModeKind.TOOL_WRENCH:
                    assert m.arg("tool") == "pusher"
    # no ground action at all pushes against its own arm or uses the bottle as a tool
    for a in t.ground_actions:
        if a.schema_name in ("push_twist", "push_twist_tool"):
            assert a.binding["f"] != a.binding["a"]
        if a.schema_name == "push_twist_tool":
            assert a.binding["t"] != "bottle"


def test_one_arm_relocates_onto_a_mat():
    t = tree(max_depth=3, arms=("left",))
    sks = list(t.iter_skeletons())
    relocate = (
        act(t, "pick", "left", "bottle", "table"),
        act(t, "place", "left", "bottle", "red_mat"),
        act(t, "push_twist", "left", "bottle", "grasp", "red_mat"),
    )
    assert relocate in sks
    assert all(len(s) > 1 or s[0].binding["f"] == "table" for s in sks)
    assert not any(a.schema_name == "hold" for s in sks for a in s[:-1] if a.args[1] == "bottle")


def test_one_arm_no_mats_uses_the_vise():
    t = tree(max_depth=4, arms=("left",), surfaces=("table",))
    sks = list(t.iter_skeletons())
    vise = (
        act(t, "pick", "left", "bottle", "table"),
        act(t, "place_in_vise", "left", "bottle", "vise"),
        act(t, "close_vise", "vise", "bottle"),
        act(t, "push_twist", "left", "bottle", "grasp", "vise"),
    )
    assert vise in sks
    assert not any(a.binding.get("f") in ("blue_mat", "red_mat") for s in sks for a in s)


# --------------------------------------------------------------------------- pruning


def test_labelling_during_iteration_prunes_exactly_the_subtrees():
    reference = list(tree(max_depth=4).iter_skeletons())
    t = tree(max_depth=4)
    labels = []
    got = []
    mid_done = False
    for s in t.iter_skeletons():
        got.append(s)
        if len(got) == 1:
            # the planner's NLP failed: a leaf (prunes nothing else) and two open subtrees
            labels.append((len(got), s))
            t.label_infeasible(s)
            pick_bottle = (act(t, "pick", "left", "bottle", "table"),)
            labels.append((len(got), pick_bottle))
            t.label_infeasible(pick_bottle)
        if not mid_done and len(s) == 3 and s[0] == act(t, "pick", "right", "bottle", "table"):
            mid_done = True
            prefix = s[:2]  # mid-level subtree, labelled while its siblings are queued
            labels.append((len(got), prefix))
            t.label_infeasible(prefix)
    assert len(labels) == 3
    for at, prefix in labels:
        assert not any(s[: len(prefix)] == prefix for s in got[at:]), prefix
    # sound: exactly the extensions yielded after each label are gone, nothing else
    expected = [
        s
        for i, s in enumerate(reference)
        if not any(i >= _pos(reference, got, at) and s[: len(p)] == p for at, p in labels)
    ]
    assert got == expected
    assert t.stats.pruned > 0
    assert t.infeasible_prefixes == frozenset(p for _, p in labels)


def _pos(reference, got, at):
    """Index in ``reference`` of the skeleton yielded just after the ``at``-th of ``got``."""
    return reference.index(got[at - 1]) + 1


def test_prefix_labelled_up_front_removes_every_extension():
    unpruned = list(tree(max_depth=4).iter_skeletons())
    t = tree(max_depth=4)
    prefix = (act(t, "pick", "left", "bottle", "table"),)
    t.label_infeasible(prefix)
    got = list(t.iter_skeletons())
    assert any(s[:1] == prefix for s in unpruned)
    assert got == [s for s in unpruned if s[:1] != prefix]
    assert t.stats.pruned >= 1
    assert t.is_pruned(prefix + (act(t, "place", "left", "bottle", "red_mat"),))
    with pytest.raises(ValueError):
        t.label_infeasible(())
    with pytest.raises(TypeError):
        t.label_infeasible(("pick(left, bottle, table)",))


# --------------------------------------------------------------------------- other schemas


def test_pick_from_vise_clears_the_vise_first():
    veg = "veg"
    dom = Domain(
        name="clear_vise",
        schemas=(*COMMON_SCHEMAS, PICK_FROM_VISE_SCHEMA),
        axioms=COMMON_AXIOMS,
        types=tuple(ObjType),
        predicates=COMMON_PREDICATES,
    )
    init = common_init(arms=("left",), resting={veg: "table"}, vises=()) | {
        IN_VISE.fact("block", "vise"),
        Fact("Free", ("block",)),
        Fact("ViseOpen", ("vise",)),
    }
    prob = SymbolicProblem(
        objects={
            "arm": ("left",),
            "movable": ("block", veg),
            "surface": ("table",),
            "vise": ("vise",),
        },
        init=init,
        goal=(IN_VISE.fact(veg, "vise"), VISE_CLOSED.fact("vise")),
    )
    first = SkeletonTree(dom, prob, max_depth=5).iter_skeletons().__next__()
    assert [str(a) for a in first] == [
        "pick_from_vise(left, block, vise)",
        "place(left, block, table)",
        "pick(left, veg, table)",
        "place_in_vise(left, veg, vise)",
        "close_vise(vise, veg)",
    ]


# --------------------------------------------------------------------------- bad input


def test_bad_input_is_named():
    dom = bottle_domain()
    with pytest.raises(ValueError, match="'shelf'"):
        SymbolicProblem(
            objects={"movable": ("bottle",), "surface": ("table",)},
            init=frozenset(),
            goal=(ON.fact("bottle", "shelf"),),
        )
    bad_type = SymbolicProblem(objects={"gripper": ("left",)}, init=frozenset(), goal=())
    with pytest.raises(ValueError, match="'gripper'"):
        SkeletonTree(dom, bad_type, max_depth=2)
    with pytest.raises(ValueError, match="'gripper'"):
        Domain("d", (ActionSchema("grab", (Param("g", "gripper"),)),), types=("arm",))
    with pytest.raises(ValueError, match=r"\?x"):
        ActionSchema("grab", (Param("a", "arm"),), pre=(ON(Var("a"), Var("x")),))
    with pytest.raises(ValueError, match="'Onn'"):
        Domain(
            "d",
            (ActionSchema("grab", (Param("a", "arm"),), pre=(Atom("Onn", (Var("a"),)),)),),
            predicates=COMMON_PREDICATES,
        )
    with pytest.raises(ValueError, match="'shelf'"):
        bottle_symbolic_problem(
            arms=ARMS2, surfaces=SURFACES, vises=(), tools=(), bottle_on="shelf"
        )
    with pytest.raises(ValueError, match="max_depth"):
        SkeletonTree(dom, problem(), max_depth=-1)
    p, q = Predicate("P", 1), Predicate("Q", 1)
    x = Var("x")
    with pytest.raises(ValueError, match="recursive"):
        Domain("d", (), axioms=(Axiom(p(x), (q(x),)), Axiom(q(x), (p(x),))))
    with pytest.raises(ValueError, match=r"\?y"):
        Axiom(p(x), (q(x), Not(Atom("R", (Var("y"),)))))  # unsafe negation
