"""Playback (``lgp_force.output.viz``): the self-contained HTML, what it draws, the live viewer.

The browser test renders the HTML in headless Chromium (Debian's ``chromium``; ``.ci/run``
installs it): it is skipped with that reason when Chromium is missing, and fails instead
when ``CI`` is set. Its screenshots go to ``$LGP_FORCE_SCREENSHOT_DIR`` when set (else a
pytest temporary folder; both printed with ``-s``). No meshcat server process outlives this
module (checked at the end).
"""

from __future__ import annotations

import base64
import gzip
import json
import math
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import pinocchio as pin
import pytest

from lgp_force.output import viz

try:  # tests/ is a package
    from tests._sample_plan import ON_BODY, ON_CAP, OPEN, as_plan1, jaw_poses, sample_plan
except ImportError:  # pragma: no cover - tests/ run as loose files
    from _sample_plan import ON_BODY, ON_CAP, OPEN, as_plan1, jaw_poses, sample_plan

#: meshcat 0.3.2 imports pyzmq's deprecated ioloop module.
pytestmark = pytest.mark.filterwarnings("ignore:zmq.eventloop.ioloop is deprecated")

CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--no-first-run",
]


# --------------------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plan_json() -> dict:
    """A solved bottle plan (fixturing setting, seed 0) as its JSON dict."""
    from domains import bottle
    from lgp_force import solve

    plan = solve(bottle.problem(setting="fixturing"), seed=0)
    assert plan.solved, plan.reason
    return plan.to_json()


@pytest.fixture(scope="module")
def html_file(plan_json, tmp_path_factory):
    """(path, seconds it took to write) of the plan's HTML."""
    path = tmp_path_factory.mktemp("viz") / "replay.html"
    t0 = time.perf_counter()
    viz.write_html(plan_json, path)
    return path, time.perf_counter() - t0


def _meshcat_servers() -> list[int]:
    """PIDs of meshcat server processes started by this test process."""
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ")
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except OSError:
            continue
        if b"meshcat.servers.zmqserver" in cmd and ppid == os.getpid():
            pids.append(int(d))
    return pids


@pytest.fixture(scope="module", autouse=True)
def no_server_left_behind():
    """No meshcat server started here may outlive the tests (kill it and fail if one does)."""
    before = set(_meshcat_servers())
    yield
    left = [p for p in _meshcat_servers() if p not in before]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"meshcat server processes left running: {left}"


def _commands(html_text: str) -> dict:
    m = re.search(r'<script type="application/json" id="lgp-force-commands">(.*?)</script>',
                  html_text, re.S)
    assert m, "the page has no embedded command list"
    return json.loads(m.group(1).replace("<\\/", "</"))


def _decode(entry: dict) -> dict | None:
    import umsgpack

    if "clone" in entry:
        return None
    raw = base64.b64decode(entry["data"])
    return umsgpack.unpackb(gzip.decompress(raw) if entry.get("gzip") else raw)


# --------------------------------------------------------------------------------------
# the HTML file
# --------------------------------------------------------------------------------------


def test_html_is_self_contained_and_holds_the_animation(plan_json, html_file):
    path, seconds = html_file
    text = path.read_text(encoding="utf-8")
    size_mb = path.stat().st_size / 1e6
    print(f"\nHTML: {path} {size_mb:.2f} MB written in {seconds:.2f} s")
    assert seconds < 10.0
    assert size_mb < 15.0
    # nothing loaded from the network: no external scripts, styles, frames or images
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.I)
    assert not re.search(r"<(link|iframe|img)\b", text, re.I)
    assert not re.search(r"""\b(src|href)\s*=\s*["']?(https?:)?//""", text, re.I)
    assert "new MeshCat.Viewer" in text  # meshcat's bundled viewer is inline
    payload = _commands(text)
    cmds = [_decode(e) for e in payload["commands"]]
    kinds = [c["type"] for c in cmds if c]
    assert kinds.count("set_animation") == 1 and kinds[-1] == "set_animation"
    anim = cmds[-1]
    assert anim["options"]["play"] is True  # autoplay
    tracks = {a["path"]: a["clip"] for a in anim["animations"]}
    robots = [r["name"] for r in plan_json["scene"]["robots"]]
    for r in robots:  # every link of every arm is animated
        links = [p for p in tracks if p.startswith(f"/meshcat/lgp_force/robots/{r}/")]
        assert len(links) == 11, (r, links)
    durations = {max(k["time"] for t in c["tracks"] for k in t["keys"]) / c["fps"]
                 for c in tracks.values()}
    assert max(durations) - min(durations) < 1e-3  # all clips end together (clean loop)
    assert max(durations) == pytest.approx(payload["duration"], abs=1e-3)
    # the arms' meshes are embedded (a .dae inline), each file once; others are clones
    meshes = [c for c in cmds if c and c["type"] == "set_object"
              and c["object"]["geometries"][0].get("type") == "_meshfile"]
    assert meshes and all(m["object"]["geometries"][0]["format"] == "dae" for m in meshes)
    assert all("<COLLADA" in m["object"]["geometries"][0]["data"] for m in meshes)
    clones = [e["clone"] for e in payload["commands"] if "clone" in e]
    assert len(meshes) + len(clones) == 11 * len(robots)
    # every body of the plan is drawn
    bodies = {b["name"] for a in plan_json["actions"] for b in a["keyframe"]["bodies"]}
    root = "/meshcat/lgp_force/bodies/"
    drawn = {c["path"].split("/")[4] for c in cmds
             if c and c["type"] == "set_object" and c["path"].startswith(root)}
    assert {b.replace("/", ":") for b in bodies} <= drawn
    # force arrows at the forceful keyframes, hidden outside their pause
    forceful = [i for i, a in enumerate(plan_json["actions"])
                if a["keyframe"].get("task_wrench_W") is not None]
    assert forceful
    for i in forceful:
        vis = tracks[f"/meshcat/lgp_force/forces/k{i}"]["tracks"][0]
        assert vis["name"] == ".visible"
        assert [k["value"] for k in vis["keys"]] == [False, True, False, False]


def test_load_plan_json_round_trip(plan_json, tmp_path):
    p = tmp_path / "plan.json"
    text = json.dumps(plan_json, default=lambda o: o.tolist())  # as Plan.dump writes it
    p.write_text(text)
    assert viz.load_plan_json(p) == json.loads(text)
    for fmt in ("lgp-force/plan@2", "lgp-force/plan@1"):  # plan@1 files still play
        sample = sample_plan("hold") if fmt.endswith("@2") else as_plan1(sample_plan("hold"))
        assert sample["format"] == fmt
        p.write_text(json.dumps(sample))
        assert viz.load_plan_json(p)["format"] == fmt
    assert viz.PLAN_FORMAT in viz.PLAN_FORMATS
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "other@2", "scene": {}, "actions": []}))
    with pytest.raises(ValueError, match="format"):
        viz.load_plan_json(bad)
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not a JSON"):
        viz.load_plan_json(bad)
    failed = {"format": viz.PLAN_FORMAT, "status": "infeasible", "reason": "table friction",
              "strategy": [], "tried": []}
    bad.write_text(json.dumps(failed))
    with pytest.raises(ValueError, match="infeasible: table friction; there is nothing"):
        viz.load_plan_json(bad)


def test_plan_object_with_to_json_is_accepted(plan_json):
    class Plan:
        def to_json(self):
            return plan_json

    assert "lgp-force-commands" in viz.plan_html(Plan(), loop=False)


def test_meshcat_is_imported_lazily():
    code = ("import sys, lgp_force.output.viz; "
            "assert 'meshcat' not in sys.modules, 'meshcat imported'")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=os.path.dirname(__file__) + "/..")


# --------------------------------------------------------------------------------------
# what is drawn (sample plans with known content)
# --------------------------------------------------------------------------------------


def _timeline(plan: dict, speed: float = 1.0):
    arms = viz._arms(plan)
    return viz._Builder(plan, arms, speed).build(), arms


def _as(fmt: str, plan: dict) -> dict:
    return as_plan1(plan) if fmt == "plan@1" else plan


def _body_pose(keyframe: dict, name: str) -> pin.SE3:
    X = next(b["X_W"] for b in keyframe["bodies"] if b["name"] == name)
    return pin.XYZQUATToSE3(np.array(X))


def _step(tl, prefix: str) -> tuple[float, float]:
    """[start, end] of the overlay steps whose label starts with ``prefix`` (contiguous)."""
    spans = [(a, b) for a, b, i, s in tl.steps if s.startswith(prefix)]
    assert spans, f"no step {prefix!r} in {[s for *_, s in tl.steps]}"
    return spans[0][0], spans[-1][1]


def _at(tl, t: float) -> int:
    """Index of the sample at time ``t`` (there must be one)."""
    j = int(np.argmin(np.abs(np.asarray(tl.t) - t)))
    assert abs(tl.t[j] - t) < 1e-9, (t, tl.t[j])
    return j


def _same(A: pin.SE3, B: pin.SE3, tol: float = 1e-6) -> bool:
    return float(np.linalg.norm(pin.log6(A.actInv(B)).vector)) < tol


@pytest.mark.parametrize("fmt", ["plan@2", "plan@1"])
def test_held_bottle_moves_with_the_hand(fmt):
    plan = _as(fmt, sample_plan("relocate"))
    tl, arms = _timeline(plan)
    X_pick = _body_pose(plan["actions"][0]["keyframe"], "bottle/body")
    t0, t1 = _step(tl, "moving to k1")
    idx = [j for j, t in enumerate(tl.t) if t0 <= t <= t1]
    rel = [arms["right"].ee(tl.q["right"][j]).actInv(tl.X["bottle/body"][j]) for j in idx]
    for X in rel:  # constant in the hand (to the sample's IK tolerance)
        assert np.linalg.norm(pin.log6(rel[0].actInv(X)).vector) < 1e-5
    lift = max(tl.X["bottle/body"][j].translation[2] for j in idx)
    assert lift > X_pick.translation[2] + 0.1  # and carried through the air
    end = tl.X["bottle/body"][idx[-1]]
    X_place = _body_pose(plan["actions"][1]["keyframe"], "bottle/body")
    assert np.linalg.norm(end.translation - X_place.translation) < 1e-3
    # before the pick it stays put
    before = [j for j, t in enumerate(tl.t) if t < t0]
    for j in before:
        assert np.allclose(tl.X["bottle/body"][j].translation, X_pick.translation)


def test_carried_objects_come_from_the_plan():
    """plan@2: what a motion carries is its ``carried`` object, never inferred."""
    plan = sample_plan("relocate")
    for m in plan["motions"]:
        m["carried"] = None
    for a in plan["actions"]:
        a["keyframe"]["carried"] = {}
    tl, _ = _timeline(plan)
    X_pick = _body_pose(plan["actions"][0]["keyframe"], "bottle/body")
    X_place = _body_pose(plan["actions"][1]["keyframe"], "bottle/body")
    t0, t1 = _step(tl, "moving to k1")
    for j, t in enumerate(tl.t):  # stays at k0's pose while the hand moves away
        if t <= t1:
            assert _same(tl.X["bottle/body"][j], X_pick)
    p0, p1 = _step(tl, "k1: place")  # and moves to k1's pose during its pause
    assert _same(tl.X["bottle/body"][_at(tl, p0 + viz.GRIP_S)], X_place)


@pytest.mark.parametrize("speed", [1.0, 2.0])
def test_motions_play_at_their_own_times(speed):
    """plan@2: every waypoint at its time, linear in joint space in between; one motion
    after the other."""
    plan = sample_plan("relocate")
    tl, _ = _timeline(plan, speed)
    moving = [s for s in tl.steps if s[3].startswith(("moving to", "final motion"))]
    assert len(moving) == len(plan["motions"])
    ts = np.asarray(tl.t)
    for (t0, t1, _, label), m in zip(moving, plan["motions"], strict=True):
        assert label.endswith(f"({m['robot']} {m['phase']})")
        assert t1 - t0 == pytest.approx(m["duration_s"] / speed)
        Q, W, T = np.asarray(tl.q[m["robot"]]), np.asarray(m["q"]), np.asarray(m["t"])
        assert np.allclose(Q[_at(tl, t1)], W[-1])
        if m["after_action"] == len(plan["actions"]) - 1:
            continue  # the final retreat also unwinds the twist's wrist turn
        for tj, qj in zip(T, W, strict=True):
            assert np.allclose(Q[_at(tl, t0 + tj / speed)], qj)
        inside = np.nonzero((ts > t0) & (ts < t1))[0]
        assert len(inside) >= len(W) - 2
        for j in inside:
            tau = (ts[j] - t0) * speed
            k = min(int(np.searchsorted(T, tau, side="right")) - 1, len(T) - 2)
            u = (tau - T[k]) / (T[k + 1] - T[k])
            assert np.allclose(Q[j], (1 - u) * W[k] + u * W[k + 1])
    # the pauses keep their nominal length
    p0, p1 = _step(tl, "k0: pick")
    assert p1 - p0 == pytest.approx(viz.PAUSE_S / speed)


def test_plan3_plays_the_executed_trajectories_in_real_time(plan_json):
    """plan@3 (the solved two-arm bottle plan): the replay's clock is the plan's, stopped
    only for the keyframes' pauses: at animation time START_HOLD + t + the pauses of the
    actions before t, every arm is at its trajectory's sample of plan time t (the replay is
    linear between its keys); the two arms move at once where the plan runs them at once."""
    tl, _ = _timeline(plan_json)
    ts = np.asarray(tl.t)
    pauses = [(a, b) for a, b, i, label in tl.steps if re.match(r"k\d+: ", label)]
    actions = plan_json["actions"]
    assert len(pauses) == len(actions)

    def anim(pt):  # plan time -> animation time
        return viz.START_HOLD_S + pt + sum(b - a for (a, b), act in zip(pauses, actions,
                                                                        strict=True)
                                           if act["t_s"] < pt - 1e-9)

    checked = 0
    for m in plan_json["motions"]:
        if m["after_action"] >= 0 and "twist" in actions[m["after_action"]]["name"]:
            continue  # the replay's own wrist twist unwinds along the motion after it
        Q = np.asarray(tl.q[m["robot"]])
        dt = m["traj"]["dt"]
        for j in range(0, len(m["traj"]["q"]), 5):
            pt = m["t0_s"] + j * dt
            if any(abs(pt - a["t_s"]) < 1e-9 for a in actions):
                continue  # at an action's time: its pause (a wrist twist is replay-only)
            tau = anim(pt)
            k = int(np.clip(np.searchsorted(ts, tau) - 1, 0, len(ts) - 2))
            u = (tau - ts[k]) / (ts[k + 1] - ts[k])
            q = (1 - u) * Q[k] + u * Q[k + 1]
            assert np.allclose(q, m["traj"]["q"][j], atol=2e-3), (m["robot"], pt)
            checked += 1
    assert checked > 20
    # two motions of different arms overlapping on the plan's clock move together
    left = [m for m in plan_json["motions"] if m["robot"] == "left"]
    right = [m for m in plan_json["motions"] if m["robot"] == "right"]
    both = [(a, b) for a in left for b in right
            if a["t0_s"] < b["t0_s"] + b["duration_s"] and b["t0_s"] < a["t0_s"] +
            a["duration_s"]]
    assert both
    a, b = both[0]
    lo, hi = anim(max(a["t0_s"], b["t0_s"])), anim(min(a["t0_s"] + a["duration_s"],
                                                       b["t0_s"] + b["duration_s"]))
    inside = np.nonzero((ts > lo) & (ts < hi))[0]
    assert len(inside) > 2
    for r in ("left", "right"):
        Q = np.asarray(tl.q[r])[inside]
        assert np.ptp(Q, axis=0).max() > 0.05, r


def test_plan1_motions_keep_the_eased_timing():
    plan = as_plan1(sample_plan("relocate"))
    tl, _ = _timeline(plan)
    moving = [s for s in tl.steps if s[3].startswith(("moving to", "final motion"))]
    assert len(moving) == len(plan["motions"])
    for (t0, t1, _, _), m in zip(moving, plan["motions"], strict=True):
        L = np.abs(np.diff(np.asarray(m["q"]), axis=0)).max(axis=1).sum()
        assert t1 - t0 == pytest.approx(max(viz.MIN_SEGMENT_S, L / viz.JOINT_SPEED))
    assert set(np.round(tl.opening["right"], 9)) == {viz.MAX_OPENING_M}  # grippers open


def test_grippers_open_and_close_during_the_keyframe_pauses():
    plan = sample_plan("relocate")
    tl, arms = _timeline(plan)
    o = np.asarray(tl.opening["right"])
    ts = np.asarray(tl.t)

    def opening(t):
        return o[_at(tl, t)]

    g = viz.GRIP_S
    pick, place, twist = _step(tl, "k0: pick"), _step(tl, "k1: place"), _step(tl, "k2: push_twist")
    assert np.all(o[ts <= pick[0]] == OPEN)  # open on the way to the bottle
    assert opening(pick[0]) == OPEN and opening(pick[0] + g) == pytest.approx(ON_BODY)
    assert OPEN > opening(pick[0] + g / 2) > ON_BODY  # closing on it
    assert np.allclose(o[(ts >= pick[0] + g) & (ts <= place[1] - g)], ON_BODY)  # carried
    assert opening(place[1]) == pytest.approx(OPEN)  # released before the retreat
    assert opening(twist[0] + g) == pytest.approx(ON_CAP)
    assert opening(twist[1]) == pytest.approx(OPEN)  # the final retreat's opening
    assert np.all(np.asarray(tl.opening["left"]) == OPEN)
    # the finger meshes: each at opening / 2 along the hand's y axis (finger joints 1, 2)
    arm = arms["right"]
    names = [g.name for g in arm.geoms]
    for width in (0.0, ON_CAP, OPEN):
        links = arm.links(arm.rob.q_home, width)
        H = links[names.index("panda_hand_0")]
        left = H.actInv(links[names.index("panda_leftfinger_0")]).translation
        right = H.actInv(links[names.index("panda_rightfinger_0")]).translation
        assert left[1] == pytest.approx(width / 2) and right[1] == pytest.approx(-width / 2)
        assert left[2] == pytest.approx(0.0584) and right[2] == pytest.approx(0.0584)


def test_vise_jaws_close_during_the_keyframe_pause():
    plan = sample_plan("vise")
    tl, _ = _timeline(plan)
    t0, t1 = _step(tl, "k0: close_vise")
    for name in ("vise/jaw_a", "vise/jaw_b"):
        X = tl.X[name]
        X_open, X_closed = jaw_poses(True)[name], jaw_poses(False)[name]
        for j, t in enumerate(tl.t):
            if t <= t0:
                assert _same(X[j], X_open)
            elif t >= t0 + viz.GRIP_S:
                assert _same(X[j], X_closed)  # closed from then on, the motions included
        y = X[_at(tl, t0 + viz.GRIP_S / 2)].translation[1]
        assert min(X_open.translation[1], X_closed.translation[1]) < y < \
            max(X_open.translation[1], X_closed.translation[1])


@pytest.mark.parametrize("fmt", ["plan@2", "plan@1"])
def test_cap_turns_with_the_hand_during_the_twist(fmt):
    plan = _as(fmt, sample_plan("hold"))
    tl, arms = _timeline(plan)
    t0, t1 = _step(tl, "k1: push_twist")
    j0 = tl.t.index(t0)
    j1 = max(j for j, t in enumerate(tl.t) if t <= t1)
    R0, R1 = tl.X["bottle/cap"][j0].rotation, tl.X["bottle/cap"][j1].rotation
    w = pin.log3(R0.T @ R1)
    # +z task torque -> the cap turns +90 degrees about its (vertical) axis
    assert w[2] == pytest.approx(viz.TWIST_ANGLE, abs=1e-6) and abs(w[0]) + abs(w[1]) < 1e-6
    # the hand turns with it, about the same axis, and stays centred on the cap
    E0, E1 = arms["right"].ee(tl.q["right"][j0]), arms["right"].ee(tl.q["right"][j1])
    assert pin.log3(E1.rotation @ E0.rotation.T)[2] == pytest.approx(viz.TWIST_ANGLE, abs=1e-3)
    assert np.linalg.norm(E1.translation - E0.translation) < 1e-6
    # the bottle body (held by the other arm) does not turn
    assert np.allclose(tl.X["bottle/body"][j0].homogeneous, tl.X["bottle/body"][j1].homogeneous)


def test_the_twist_is_the_replays_own_and_stays():
    """plan@2 bodies are at their solved poses; the replay turns the cap and keeps it
    turned, and the wrist unwinds along the retreat."""
    plan = sample_plan("vise")
    caps = {tuple(b["X_W"]) for a in plan["actions"] for b in a["keyframe"]["bodies"]
            if b["name"] == "bottle/cap"}
    assert len(caps) == 1  # no turn baked into the plan
    X_cap = pin.XYZQUATToSE3(np.array(caps.pop()))
    tl, _ = _timeline(plan)
    _, t1 = _step(tl, "k1: push_twist")
    retreat = _step(tl, "final motion")
    assert retreat[0] == pytest.approx(t1)
    for j, t in enumerate(tl.t):
        if t >= t1:
            w = pin.log3(X_cap.rotation.T @ tl.X["bottle/cap"][j].rotation)
            assert abs(w[2]) == pytest.approx(viz.TWIST_ANGLE, abs=1e-6)
            assert np.allclose(tl.X["bottle/cap"][j].translation, X_cap.translation)
    last = plan["motions"][-1]
    assert np.allclose(tl.q["left"][_at(tl, retreat[1])], last["q"][-1])


def test_arrows_scaled_and_coloured_by_the_limiting_margin():
    plan = sample_plan("hold")
    tl, arms = _timeline(plan)
    arrows = {a.kind: a for a in tl.arrows if a.key == "k1"}
    assert set(arrows) == {"task", "hand:right", "hand:left"}
    # task arrow: the keyframe's limiting term (left's grasp, 0.12); right's chain: 0.31
    assert arrows["task"].color == viz.margin_color(0.12)
    assert arrows["hand:right"].color == viz.margin_color(0.31)
    assert arrows["hand:left"].color == viz.margin_color(0.12)
    # the hand's arrow ends at its TCP; 20 N -> 20 cm
    E = arms["right"].ee(np.array(plan["actions"][1]["keyframe"]["q"]["right"]))
    f = arrows["hand:right"].force
    tip = arrows["hand:right"].tail + viz._arrow_length(f) * f / np.linalg.norm(f)
    assert np.allclose(tip, E.translation)
    assert viz._arrow_length(f) == pytest.approx(0.20)
    assert not any(a.key == "k0" for a in tl.arrows)  # hold: no force, no arrow
    t0, t1 = tl.shown["k1"]
    assert t1 - t0 == pytest.approx(viz.FORCEFUL_PAUSE_S + viz.TWIST_S)


@pytest.mark.parametrize("fmt", ["plan@2", "plan@1"])
def test_speed_scales_the_timeline(fmt):
    plan = _as(fmt, sample_plan("hold"))
    slow, _ = _timeline(plan, 1.0)
    fast, _ = _timeline(plan, 2.0)
    assert fast.duration == pytest.approx(slow.duration / 2.0)
    assert np.allclose(np.asarray(fast.t) * 2.0, slow.t)


def test_sample_plan2_html_animates_fingers_and_jaws():
    text = viz.plan_html(sample_plan("vise"), loop=False)
    cmds = [_decode(e) for e in _commands(text)["commands"]]
    tracks = {a["path"]: a["clip"] for a in cmds[-1]["animations"]}
    root = "/meshcat/lgp_force/"
    assert root + "bodies/vise:jaw_a" in tracks and root + "bodies/vise:jaw_b" in tracks
    assert root + "robots/left/panda_leftfinger_0" in tracks


def test_colours():
    green, yellow, red = viz.margin_color(0.5), viz.margin_color(0.25), viz.margin_color(0.0)
    assert green == viz.margin_color(0.9) == 0x2DB946
    assert red == viz.margin_color(-0.3) == 0xE12D28
    assert yellow == 0xF0C828
    assert viz.margin_color(None) == viz.NO_TERM_COLOR
    assert viz.material_color("rubber_blue")[0] == viz.material_color("blue_mat")[0]
    assert viz.material_color("glass")[1] < 1.0  # see-through bottle
    assert viz.material_color("unobtainium") == viz.material_color("unobtainium")


# --------------------------------------------------------------------------------------
# live viewer
# --------------------------------------------------------------------------------------


def test_replay_into_a_given_viewer_and_close_it(plan_json):
    import meshcat

    vis = meshcat.Visualizer()
    proc = vis.window.server_proc
    try:
        duration = viz.replay(plan_json, viewer=vis)
        assert duration > 1.0
        scene = vis.static_html()  # the server holds the scene and its animation
        assert len(scene) > 1_000_000
    finally:
        viz.close_viewer(vis)
    assert proc.poll() is not None


def test_replay_without_viewer_ends_its_server(plan_json, capsys):
    duration = viz.replay(plan_json, connect_timeout=0.5)
    out = capsys.readouterr().out
    assert "http://127.0.0.1:" in out and "no browser connected" in out
    assert duration > 1.0
    assert _meshcat_servers() == []


# --------------------------------------------------------------------------------------
# browser
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        exe = shutil.which(name)
        if exe:
            return exe
    reason = "Chromium is not installed (Debian: apt-get install chromium)"
    if os.environ.get("CI"):
        pytest.fail(f"{reason}, and CI is set: .ci/run must install it")
    pytest.skip(reason)


def _screenshot(exe: str, url: str, png: str, budget_ms: int) -> str:
    """Render ``url`` in headless Chromium for ``budget_ms`` of virtual time; returns the DOM."""
    with tempfile.TemporaryDirectory() as profile:
        cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
               f"--virtual-time-budget={budget_ms}", "--window-size=800,600",
               "--dump-dom", f"--screenshot={png}", url]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)
        try:
            out, err = proc.communicate(timeout=240)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            pytest.fail(f"chromium did not finish rendering {url}")
    assert os.path.exists(png), err.decode(errors="replace")[-2000:]
    return out.decode(errors="replace")


def _pixels(png: str) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(png).convert("RGB"), dtype=int)


def test_html_plays_in_headless_chromium(chromium, html_file, tmp_path_factory):
    path, _ = html_file
    keep = os.environ.get("LGP_FORCE_SCREENSHOT_DIR")  # e.g. to keep them as CI artefacts
    out = pathlib.Path(keep) if keep else tmp_path_factory.mktemp("screens")
    out.mkdir(parents=True, exist_ok=True)
    # the empty viewer: the same page with no command
    text = path.read_text(encoding="utf-8")
    empty = re.sub(r'(id="lgp-force-commands">).*?(</script>)',
                   lambda m: m.group(1) + '{"commands":[],"steps":[],"duration":0}' + m.group(2),
                   text, count=1, flags=re.S)
    empty_path = out / "empty.html"
    empty_path.write_text(empty, encoding="utf-8")
    shots = {}
    for name, url, budget in (("empty", empty_path.as_uri() + "?overlay=0", 1500),
                              ("t3s", path.as_uri() + "?overlay=0", 3000),
                              ("t6s", path.as_uri() + "?overlay=0", 6000)):
        png = str(out / f"{name}.png")
        dom = _screenshot(chromium, url, png, budget)
        shots[name] = _pixels(png)
        if name != "empty":
            assert 'data-lgp-force="loaded"' in dom, "the page did not finish loading its scene"
    print(f"\nscreenshots: {out}/t3s.png {out}/t6s.png (empty viewer: {out}/empty.png)")
    e, a, b = shots["empty"], shots["t3s"], shots["t6s"]
    assert e.shape == a.shape == b.shape

    def differ(x, y):
        return float(np.mean(np.abs(x - y).sum(axis=2) > 48))

    drawn_a, drawn_b, moved = differ(a, e), differ(b, e), differ(a, b)
    print(f"drawn: {drawn_a:.1%} / {drawn_b:.1%} of the view; changed between shots: {moved:.1%}")
    assert drawn_a > 0.2 and drawn_b > 0.2  # the scene covers a good part of the view
    assert moved > 0.003  # and the picture changes (the arms move)
    assert not math.isnan(moved)
