"""Which shapes must stay apart, and by how much: the collision rules of every NLP.

One function, :func:`add_clearance`, adds to an ``NLPWorkspace`` the geometries and the
distance pairs of ONE configuration of the scene (a keyframe, an approach/retreat pose, or a
waypoint of a motion), so keyframe and motion NLPs apply the same rules
(``docs/plan_format.md``):

* every collision capsule of every link of every arm (link0 ... fingers; the fingers at the
  configuration's gripper opening, see ``RobotModel.capsule_mount``) against every world
  body (table, mats, vise jaws in their current state, pedestals, obstacles), every resting
  or carried object, every other arm, and its own links (every pair ``panda.srdf`` leaves
  enabled), with distance >= ``margin``;
* exempt: an arm's link0/link1 against the pedestal it is bolted to; the hand's shapes
  (``HAND_LINKS``, not link7) against an object the hand carries, and against the *part*
  it grasps or presses (``exempt``: those touch by construction, their geometry is
  imposed by equality constraints and verified by the plan checker); the hand's shapes
  against the rest of a touched object (``touch``) keep distance >= ``touch_margin``
  (touching allowed, no penetration);
* a carried object (its pose depends on the decision variables) against world bodies,
  other arms and other objects, >= ``margin``, except the support it rests on at that
  instant (``resting``) and, for a tool, the part its tip presses (``exempt_parts``).

Pairs of two shapes that cannot move in this NLP are not added (they cannot change).
Units: metres.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.model.robot import BASE_LINKS, HAND_LINKS, self_collision_link_pairs
from lgp_force.nlp.collision import CollisionObject, se3_to_vector, symbolic_pose_vector

#: clearance [m] at keyframes and approach / retreat poses (motions keep
#: ``motion.paths.MOTION_MARGIN``)
COLLISION_MARGIN = 0.01


@dataclass(frozen=True)
class ArmConfig:
    """One arm in one configuration: ``q`` (SX of decision variables, or numeric) and the
    gripper opening [m]."""

    q: object
    opening: float
    moving: bool


@dataclass(frozen=True)
class ClearanceRules:
    """Contacts of one configuration (see the module docstring)."""

    carried: Mapping[str, str] = field(default_factory=dict)  # object -> robot
    touch: frozenset = frozenset()  # (robot, object): hand shapes >= touch_margin
    exempt: frozenset = frozenset()  # (robot, part name): hand shapes vs that part skipped
    resting: frozenset = frozenset()  # (object, world body name): touching its support
    exempt_parts: frozenset = frozenset()  # frozenset({part_a, part_b}) object-object contact
    touching_objects: frozenset = frozenset()  # frozenset({obj_a, obj_b}): >= touch_margin
    closed_vises: frozenset = frozenset()


def _pose_kind(ws, X) -> str:
    """"moving" (the pose depends on the decision variables), "param" (on parameters
    only: a template's start pose, fixed in every solve of it) or "fixed" (numbers)."""
    if isinstance(X, pin.SE3) or not isinstance(X[0], ca.SX) or (
            X[0].is_constant() and X[1].is_constant()):
        return "fixed"
    return "moving" if ws.depends_on_x(ca.vertcat(X[0], ca.vec(X[1]))) else "param"


def _numeric(X) -> pin.SE3:
    if isinstance(X, pin.SE3):
        return X
    return pin.SE3(np.array(ca.DM(X[1])), np.array(ca.DM(X[0])).ravel())


def _frame_poses(ws, kin, robot: str, q, frames: tuple[str, ...]) -> dict[str, ca.SX]:
    """The pose vectors ``vertcat(p, vec(R))`` of ``frames`` of ``robot`` at the SX
    configuration ``q``: one kinematic chain for all of them (``frames_fk``), kept in
    ``ws.cache`` per configuration, so every tag placing the arm at the same q (a keyframe
    and its approach openings) shares its expressions. Measured on the vise cutting
    keyframes: the stacked source poses had 9377 nodes with one FK per frame and tag, 3725
    with this."""
    memo = ws.cache.setdefault("frame_poses", {})
    key = (robot, str(q), frames)
    if key not in memo:
        v = kin.frames_fk(frames)(q)
        memo[key] = {f: v[12 * i:12 * (i + 1)] for i, f in enumerate(frames)}
    return memo[key]


def add_clearance(ws, tag: str, k: int, *, problem, robots, kin, arms: Mapping[str, ArmConfig],
                  objects: Mapping[str, object], rules: ClearanceRules, margin: float,
                  touch_margin: float = 0.0, moving_objects: frozenset = frozenset()) -> None:
    """Add the geometries and distance pairs of one scene configuration named ``tag``.

    ``objects``: object -> pose (``pin.SE3``, or an SX ``(p, R)`` pair possibly depending on
    the decision variables). ``moving_objects``: objects whose pairs are those of a moving
    one even at a numeric pose (a carried object in a numeric check of a motion, where the
    moving arm's ``ArmConfig.q`` is numeric too). Term names: ``k<k>/collision/<a>|<b>``
    (``NLPWorkspace``).
    """
    scene = problem.scene
    pedestal = {r.name: r.pedestal for r in scene.robots}
    world = _world_geometries(ws, scene, rules)
    caps = _arm_geometries(ws, tag, robots, kin, arms)
    parts, moving_obj = _object_geometries(ws, tag, scene, objects, moving_objects)

    # -- the pairs: which slots (world body, arm capsule, object part) and margins depend
    # on the arms' and objects' kinds and the rules, not on the configuration: one layout
    # per kind of configuration (a motion's waypoints share it), kept in ``ws.cache``
    key = (id(rules), tuple((r, cfg.moving) for r, cfg in arms.items()),
           tuple((o, o in moving_obj) for o in parts), tuple(w for w, _ in world), margin,
           touch_margin)
    layouts = ws.cache.setdefault("pair_layouts", {})
    hit = layouts.get(key)
    if hit is None or hit[0] is not rules:
        hit = layouts[key] = (rules, _pair_layout(
            robots, pedestal, arms, world, caps, parts, moving_obj, rules, margin,
            touch_margin))
    slots = {"w": [w for w, _ in world]}
    for r, names in caps.items():
        slots[("c", r)] = [g for g, _ in names]
    for o, names in parts.items():
        slots[("p", o)] = [g for g, _ in names]
    ws.pairs.extend((slots[sa][ia], slots[sb][ib], m, k) for sa, ia, sb, ib, m in hit[1])


def _world_geometries(ws, scene, rules: ClearanceRules) -> list[tuple[str, str]]:
    """The world bodies' geometries (shared by every tag; a vise's jaws named by their
    state): ``[(geometry name, part name)]``."""
    world = []
    for part in scene.world_parts(rules.closed_vises):
        closed = any(part in v.closed_parts for v in scene.vises)
        gname = f"world/{part.name}" + ("@closed" if closed else "")
        if gname not in ws.geometries:
            ws.add_geometry(CollisionObject(gname, part.shape, None, part.X_OP), None)
        world.append((gname, part.name))
    return world


def _arm_geometries(ws, tag: str, robots, kin, arms: Mapping[str, ArmConfig]
                    ) -> dict[str, list[tuple[str, str]]]:
    """Each arm's capsules at configuration ``tag``: symbolic sources on the decision
    variables for a moving arm, numeric poses otherwise. ``{arm: [(geometry, frame)]}``."""
    caps: dict[str, list[tuple[str, str]]] = {}
    for rname, cfg in arms.items():
        rm = robots[rname]
        # a numeric configuration (a motion's numeric check moves the arm through numbers):
        # one numeric forward kinematics, not one CasADi call per frame
        numeric = not cfg.moving or not isinstance(cfg.q, ca.SX)
        if numeric:
            data = rm.model.createData()
            pin.framesForwardKinematics(rm.model, data, np.asarray(ca.DM(cfg.q), float).ravel())
        fk: dict[str, object] = {}
        mounts = [rm.capsule_mount(c, cfg.opening) for c in rm.capsules]
        if cfg.moving and not numeric:
            fk = _frame_poses(ws, kin[rname], rname, cfg.q,
                              tuple(dict.fromkeys(f for f, _ in mounts)))
        names = []
        for c, (frame, X_FC) in zip(rm.capsules, mounts, strict=True):
            gname = f"{tag}/{c.name}"
            if cfg.moving:
                src = f"{tag}/{rname}/{frame}"
                if numeric and frame not in fk:
                    fk[frame] = se3_to_vector(data.oMf[rm.frame_id(frame)])
                ws.add_geometry(CollisionObject(gname, c.coal_geometry(), src, X_FC),
                                fk[frame])
            else:
                X = data.oMf[rm.frame_id(frame)] * X_FC
                ws.add_geometry(CollisionObject(gname, c.coal_geometry(), None, X), None)
            names.append((gname, c.frame))
        caps[rname] = names
    return caps


def _object_geometries(ws, tag: str, scene, objects: Mapping[str, object],
                       moving_objects: frozenset
                       ) -> tuple[dict[str, list[tuple[str, str]]], dict[str, None]]:
    """Each object's parts at configuration ``tag``: ``({object: [(geometry, part)]},
    the objects moving within the NLP, insertion-ordered)``."""
    parts: dict[str, list[tuple[str, str]]] = {}
    moving_obj: dict[str, None] = {}  # insertion-ordered (a set's order is the hash seed's)
    for oname, X in objects.items():
        names = []
        kind = "moving" if oname in moving_objects else _pose_kind(ws, X)
        # a pose of parameters only is a source too (its value is the solve's), but its
        # pairs are those of a fixed body: it does not move within the NLP
        symbolic = kind != "fixed"
        if kind == "moving":
            moving_obj[oname] = None
        if symbolic:
            src = f"{tag}/{oname}"
            pose = symbolic_pose_vector(*X)
        for part in scene.movable(oname).parts:
            gname = f"{tag}/{part.name}"
            if symbolic:
                ws.add_geometry(CollisionObject(gname, part.shape, src, part.X_OP), pose)
            else:
                ws.add_geometry(CollisionObject(gname, part.shape, None,
                                                _numeric(X) * part.X_OP), None)
            names.append((gname, part.name))
        parts[oname] = names
    return parts, moving_obj


def _pair_layout(robots, pedestal, arms, world, caps, parts, moving_obj, rules, margin,
                 touch_margin) -> list[tuple]:
    """The distance pairs of ``add_clearance`` as slots ``(slot_a, i_a, slot_b, i_b,
    margin)``: slot ``"w"`` (the world bodies), ``("c", robot)`` (its capsules),
    ``("p", object)`` (its parts), each indexed in its list (see the module docstring for
    the rules)."""
    out = []
    rnames = list(arms)
    for i, ra in enumerate(rnames):
        if not arms[ra].moving:
            continue
        rm = robots[ra]
        ca_ = ("c", ra)
        for ig, (_, link) in enumerate(caps[ra]):
            for iw, (_, wname) in enumerate(world):
                if link in BASE_LINKS and wname == pedestal.get(ra):
                    continue
                out.append((ca_, ig, "w", iw, margin))
            for oname, plist in parts.items():
                hand = link in HAND_LINKS
                for ip, (_, pname) in enumerate(plist):
                    if rules.carried.get(oname) == ra and hand:
                        continue
                    if (ra, oname) in rules.touch and hand:
                        if (ra, pname) in rules.exempt:
                            continue
                        out.append((ca_, ig, ("p", oname), ip, touch_margin))
                        continue
                    out.append((ca_, ig, ("p", oname), ip, margin))
        index = {c.name: j for j, c in enumerate(rm.capsules)}
        for a, b in self_collision_link_pairs(rm):
            out.append((ca_, index[a.name], ca_, index[b.name], margin))
        for rb in rnames:
            if rb == ra or (arms[rb].moving and rnames.index(rb) < i):
                continue
            for ia in range(len(caps[ra])):
                for ib in range(len(caps[rb])):
                    out.append((ca_, ia, ("c", rb), ib, margin))
    for oname in moving_obj:
        po = ("p", oname)
        for ip, (_, pname) in enumerate(parts[oname]):
            for iw, (_, wname) in enumerate(world):
                if (oname, wname) in rules.resting:
                    continue
                out.append((po, ip, "w", iw, margin))
            for rb in rnames:
                if arms[rb].moving and rules.carried.get(oname) == rb:
                    continue  # its own carrier: the hand is exempt, the arm checked above
                if arms[rb].moving:
                    continue  # moving arms vs this object were added above
                for ib in range(len(caps[rb])):
                    out.append((po, ip, ("c", rb), ib, margin))
            for other, plist in parts.items():
                if other == oname or (other in moving_obj and other < oname):
                    continue
                for iq, (_, qname) in enumerate(plist):
                    if frozenset((pname, qname)) in rules.exempt_parts:
                        continue
                    m = touch_margin if frozenset((oname, other)) in rules.touching_objects \
                        else margin
                    out.append((po, ip, ("p", other), iq, m))
    return out
