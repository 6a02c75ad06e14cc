"""The MuJoCo model of a plan: the Panda arms from example-robot-data and every body of the
plan JSON, with the task's mechanism and contact patches (``docs/simulation.md``).

Built from the plan JSON alone (``docs/plan_format.md``: the bodies' shapes and poses, the
``scene`` block's objects, vises and pads, the forceful actions' ``task``) and the Panda
URDF (``panda_collision.urdf``: its collision cylinders and spheres, its inertias; MuJoCo
compiles it). Frames: W the world (z up, table top z = 0); an object's body frame is its
frame O (``scene.objects[].parts`` gives each part's pose in O). MuJoCo quaternions are
(w, x, y, z); the plan's poses ``[x, y, z, qx, qy, qz, qw]``.

Contacts (every parameter in ``ContactParams``):

* *Patches* carry the planner's contact models' loads: a finger pad, an object's base on
  its support, a vise jaw's face, a hand patch or a tool's tip is a grid of small spheres
  over its area (``patch_points``), each sphere an explicit MuJoCo contact pair with the
  bodies the plan has it touch, with the plan's friction for that material pair (drawn
  per trial, ``SimModel.set_friction``), on its own spring along the patch normal
  (``bristle``). Under load the springs share the normal force like an elastic pad (rigid
  points leave it to the solver, which put a twisted base's load on its rim), so the
  centre of pressure moves toward the loaded edge (up to the outer ring, at the patch
  radius: the tilt limit), and a twist about the patch normal is resisted by the spheres'
  sliding friction about its centre: the pad's torsional friction, mu N times the points'
  mean radius, 2 r / 3 -- the uniform-pressure disc's (the planner uses c r with c =
  0.6). The spheres stand ``protrude`` proud of the
  shape they belong to, so the shape itself does not touch what the patch presses.
* *Shapes* (the arms' URDF collision shapes, every body of the plan) collide with each
  other with ``incidental_friction``: the contacts the plan does not declare, which the
  trial reports, and the objects' sides on anything they tip against. An arm's own links
  do not collide with each other (the checker handles self-collision), nor its link0 /
  link1 with its pedestal.
* *Mechanisms* (``TaskMechanism`` in the plan's ``task``): a cap is a child body of the
  bottle on a hinge about its axis (dry friction = the twist it resists) and a slide along
  it (a spring preloaded with the least push: the cap goes down ``gate_travel`` and its
  hinge unlocks only when pushed with at least that force); a nut is a child body of the
  beam on a hinge about the bolt; a cut is a sliver of the vegetable under the blade on a
  slide into it (resisting the least press) and a slide along the edge (resisting the
  slice). A rigid tool contact (a spanner's jaw on the hex, a blade in its cut) is a weld
  made when the contact is made.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from lgp_force.model.robot import panda_urdf_path

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
FINGERS = ("panda_leftfinger", "panda_rightfinger")
#: Panda joint torque limits [N m] (the URDF's effort limits)
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: the finger frame's z of the TCP (panda_hand_tcp at 0.1034, the finger joints at 0.0584
#: in panda_hand): the pads' centres
PAD_Z = 0.1034 - 0.0584

# collision bit masks: arms collide with arms (other arms: links of one arm are excluded
# pairwise), world and objects; the world with arms and objects; objects with everything
_ARM, _WORLD, _OBJECT = 1, 2, 4


@dataclass(frozen=True)
class ContactParams:
    """The simulation's contact and joint parameters (SI units).

    ``timestep`` [s]; ``solref`` (time constant [s], damping ratio) and ``solimp`` of every
    contact (MuJoCo's soft constraints: the time constant is two time steps, the stiffest
    stable); ``impratio`` 10 and elliptic cones (MuJoCo's recommendation for grasping:
    friction as stiff as the normal force); ``noslip_iterations`` of MuJoCo's no-slip
    post-pass (static friction without creep); patch spheres of radius ``sphere`` [m]
    standing ``protrude`` [m] proud of their shape (the world's bodies are lowered by as
    much, so objects stand at their planned heights); ``incidental_friction`` for contacts the
    plan does not model; ``arm_armature`` [kg m^2] (reflected rotor inertia of each arm
    joint, which the URDF leaves out) and ``finger_armature`` [kg] (the gripper's drive);
    ``gate_travel`` [m] and ``gate_stiffness`` [N/m] of a gated mechanism's spring;
    ``lock_friction`` [N m]: a gated hinge's dry friction while locked;
    ``mechanism_armature`` (hinge [kg m^2], slide [kg]): added to a mechanism's joints, so
    that their dry friction and limits act as stiffly on a 16 g cap as on the arm (MuJoCo's
    soft constraints yield in proportion to the inverse inertia: without it a locked cap
    crept round under the twist); ``bristle``: each patch sphere's spring (stiffness
    [N/m], damping [N s/m], armature [kg]: the armature makes the sphere's contact as stiff
    as a heavy body's)."""

    timestep: float = 0.002
    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, ...] = (0.99, 0.999, 0.0005, 0.5, 2.0)
    impratio: float = 10.0
    noslip_iterations: int = 10
    sphere: float = 0.001
    protrude: float = 0.0002
    incidental_friction: float = 0.5
    arm_armature: float = 0.1
    finger_armature: float = 0.5
    gate_travel: float = 0.001
    gate_stiffness: float = 1000.0
    lock_friction: float = 50.0
    mechanism_armature: tuple[float, float] = (1e-3, 0.01)
    bristle: tuple[float, float, float] = (2.0e4, 300.0, 1.0)


# ------------------------------------------------------------------------- geometry
def plan_pose(x) -> pin.SE3:
    """A plan pose ``[x, y, z, qx, qy, qz, qw]`` as an SE3."""
    return pin.XYZQUATToSE3(np.asarray(x, float))


def mj_quat(R: np.ndarray) -> list[float]:
    """MuJoCo's (w, x, y, z) of a rotation matrix."""
    q = pin.Quaternion(np.asarray(R, float))
    return [q.w, q.x, q.y, q.z]


def patch_points(kind: str, dims, *, ends: bool = False) -> np.ndarray:
    """Points (k x 2, metres) spread over a patch in its plane: a disc of radius
    ``dims[0]`` -- the centre, 8 points at r/2, 6 at r: their mean radius is 2 r / 3, the
    uniform-pressure disc's torsion lever, and the outer ring is the disc's edge -- or a
    rectangle ``dims = (length, width)``: a 5 x 3 grid with its corners; ``ends``: only
    its two short ends (3 points across each), where the plan's simply supported beam
    has its base carried (the cone hull's load model, DESIGN 3(c))."""
    if kind == "disc":
        r = float(dims[0])
        pts = [(0.0, 0.0)]
        pts += [(0.5 * r * math.cos(a), 0.5 * r * math.sin(a))
                for a in np.arange(8) * math.pi / 4]
        pts += [(r * math.cos(a), r * math.sin(a)) for a in np.arange(6) * math.pi / 3]
        return np.array(pts)
    L, W = (float(v) for v in dims)
    xs = (-L / 2, L / 2) if ends else np.linspace(-L / 2, L / 2, 5)
    return np.array([(x, y) for x in xs for y in np.linspace(-W / 2, W / 2, 3)])


def _mj_shape(shape: str, dims) -> tuple[int, list[float]]:
    """MuJoCo geom type and size of a plan shape (box full sides, cylinder (r, length))."""
    d = [float(v) for v in dims]
    if shape == "box":
        return mujoco.mjtGeom.mjGEOM_BOX, [d[0] / 2, d[1] / 2, d[2] / 2]
    if shape == "cylinder":
        return mujoco.mjtGeom.mjGEOM_CYLINDER, [d[0], d[1] / 2, 0.0]
    if shape == "capsule":
        return mujoco.mjtGeom.mjGEOM_CAPSULE, [d[0], d[1] / 2, 0.0]
    if shape == "sphere":
        return mujoco.mjtGeom.mjGEOM_SPHERE, [d[0], 0.0, 0.0]
    raise ValueError(f"unknown shape {shape!r}")


def _shape_volume(shape: str, dims) -> float:
    d = [float(v) for v in dims]
    if shape == "box":
        return d[0] * d[1] * d[2]
    if shape in ("cylinder", "capsule"):
        return math.pi * d[0] ** 2 * d[1] + (4 / 3 * math.pi * d[0] ** 3 if shape == "capsule"
                                             else 0.0)
    return 4 / 3 * math.pi * d[0] ** 3


def _point_sd(p: np.ndarray, shape: str, dims) -> float:
    """Signed distance [m] of a point given in the body's frame to a plan shape."""
    d = [float(v) for v in dims]
    if shape == "box":
        q = np.abs(p) - 0.5 * np.asarray(d)
    elif shape == "cylinder":
        q = np.array([math.hypot(p[0], p[1]) - d[0], abs(p[2]) - d[1] / 2])
    elif shape == "capsule":
        z = float(np.clip(p[2], -d[1] / 2, d[1] / 2))
        return float(np.linalg.norm(p - [0.0, 0.0, z]) - d[0])
    else:
        return float(np.linalg.norm(p) - d[0])
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(float(q.max()), 0.0))


# ---------------------------------------------------------------------- the result
@dataclass
class Mechanism:
    """A task part's joints in the compiled model (``TaskMechanism``): per forceful action
    index, the joint that moves (its dof), its axis sign, travel and resistance; a gated
    hinge's slide dof and the position at which it is pressed home."""

    action: int
    body: int
    dof: int
    qpos: int
    travel: float
    resist: float
    driven_by: str
    gate_dof: int | None = None
    gate_qpos: int | None = None
    gate_home: float = 0.0
    unit: str = "rad"
    label: str = ""


@dataclass
class SimModel:
    """The compiled model and the names the trial needs (ids into ``model``)."""

    model: mujoco.MjModel
    params: ContactParams
    robots: list[str]
    arm_qpos: dict[str, np.ndarray]
    arm_dof: dict[str, np.ndarray]
    finger_qpos: dict[str, np.ndarray]
    finger_dof: dict[str, np.ndarray]
    tcp_site: dict[str, int]
    object_body: dict[str, int]  # object -> its root body
    part_body: dict[str, int]  # plan body name -> the MuJoCo body carrying it
    #: vise -> its jaws: (name, qpos, dof, closing axis in W, travel to closed [m])
    vise_jaws: dict[str, list[tuple[str, int, int, np.ndarray, float]]]
    mechanisms: dict[int, Mechanism]
    welds: dict[int, int]  # action index -> equality id (rigid tool contact)
    pairs: list[tuple[str, str]]  # per explicit contact pair: its material pair
    geom_owner: list[str]  # per geom: robot / object / world name
    geom_label: list[str]  # per geom: a readable name (robot/link, object part, patch)
    patch_geom: np.ndarray  # per geom: True for patch spheres

    def set_friction(self, friction: dict[str, float], default: float) -> None:
        """Every explicit pair's sliding friction from ``friction`` (key ``"a.b"`` in either
        order; pairs not in it get ``default``)."""
        for i, (a, b) in enumerate(self.pairs):
            mu = friction.get(f"{a}.{b}", friction.get(f"{b}.{a}", default))
            self.model.pair_friction[i, 0:2] = mu


# ---------------------------------------------------------------------- the build
def _robot_spec(params: ContactParams) -> mujoco.MjSpec:
    """The Panda of ``panda_collision.urdf`` (visual meshes stripped) with armatures, a
    TCP site and a pad on each finger (``_add_pads`` adds the spheres later)."""
    text = open(panda_urdf_path()).read()
    text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    spec = mujoco.MjSpec.from_string(text)
    for j in ARM_JOINTS:
        spec.joint(j).armature = params.arm_armature
    for j in FINGER_JOINTS:
        spec.joint(j).armature = params.finger_armature
    spec.body("panda_hand_tcp").add_site(name="tcp", pos=[0, 0, 0])
    for g in spec.geoms:
        g.contype, g.conaffinity = _ARM, _ARM | _WORLD | _OBJECT
        g.friction = [params.incidental_friction, 0.0, 0.0]
        g.condim = 3
    return spec


def _geom(body, name: str, shape: str, dims, X: pin.SE3, *, contype: int, conaffinity: int,
          params: ContactParams, rgba=None, mass: float | None = None):
    gtype, size = _mj_shape(shape, dims)
    kw = {"name": name, "type": gtype, "size": size, "pos": X.translation.tolist(),
          "quat": mj_quat(X.rotation), "contype": contype, "conaffinity": conaffinity,
          "friction": [params.incidental_friction, 0.0, 0.0], "condim": 3,
          "solref": list(params.solref), "solimp": list(params.solimp)}
    if mass is not None:
        kw["mass"] = mass
    if rgba is not None:
        kw["rgba"] = rgba
    return body.add_geom(**kw)


class _Builder:
    """One build of a plan's model (``build_model``)."""

    def __init__(self, plan: dict, params: ContactParams):
        self.plan, self.params = plan, params
        self.spec = mujoco.MjSpec()
        opt = self.spec.option
        opt.timestep = params.timestep
        opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        opt.impratio = params.impratio
        opt.noslip_iterations = params.noslip_iterations
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        self.spec.compiler.autolimits = True
        scene = plan["scene"]
        self.objects = {o["name"]: o for o in scene.get("objects", [])}
        self.vises = scene.get("vises", [])
        self.gripper = scene.get("gripper", {})
        self.bodies0 = {b["name"]: b for b in plan["initial"]["bodies"]}
        self.frames = [plan["initial"]] + [a["keyframe"] for a in plan["actions"]]
        self.pair_specs: list[tuple[str, str]] = []  # (patch sphere, target body)
        self.patch_geom_names: set[str] = set()
        self.geom_meta: dict[str, tuple[str, str]] = {}  # geom name -> (owner, label)
        self.mech_specs: dict[int, dict] = {}
        self.weld_specs: dict[int, tuple[str, str]] = {}

    # ---------------------------------------------------------------- world, objects
    def world(self):
        wb = self.spec.worldbody
        jaws = {j for v in self.vises for j in v["jaws"]}
        for b in self.plan["initial"]["bodies"]:
            if b["object"] is not None or b["name"] in jaws:
                continue
            # lowered by the patches' protrusion: an object's base patch on it puts the
            # object where the plan has it
            X = plan_pose(b["X_W"])
            X = pin.SE3(X.rotation, X.translation - [0.0, 0.0, self.params.protrude])
            g = _geom(wb, f"world:{b['name']}", b["shape"], b["dims"], X,
                      contype=_WORLD, conaffinity=_ARM | _OBJECT, params=self.params,
                      rgba=[0.7, 0.7, 0.7, 1])
            self.geom_meta[g.name] = (b["name"], b["name"])
        for v in self.vises:
            self._vise(v)

    def _vise(self, v: dict):
        """Each jaw a body on a slide along its closing direction (from its open pose to
        its pose at a keyframe with the vise closed), force-controlled by the trial."""
        closed = self._closed_jaws(v)
        centre = np.mean([plan_pose(self.bodies0[j]["X_W"]).translation for j in v["jaws"]],
                         axis=0)
        for j in v["jaws"]:
            X0 = plan_pose(self.bodies0[j]["X_W"])
            Xc = closed.get(j, X0)
            axis = centre - X0.translation  # toward the centre
            axis = axis / np.linalg.norm(axis)
            travel = float(np.dot(Xc.translation - X0.translation, axis))
            body = self.spec.worldbody.add_body(name=f"jaw:{j}", pos=X0.translation.tolist(),
                                                quat=mj_quat(X0.rotation))
            body.add_joint(name=f"jaw:{j}", type=mujoco.mjtJoint.mjJNT_SLIDE,
                           axis=(X0.rotation.T @ axis).tolist(), range=[-0.001, 0.1],
                           limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                           damping=50.0, armature=1.0)
            b = self.bodies0[j]
            g = _geom(body, f"world:{j}", b["shape"], b["dims"], pin.SE3.Identity(),
                      contype=_WORLD, conaffinity=_ARM | _OBJECT, params=self.params,
                      mass=0.5, rgba=[0.4, 0.4, 0.5, 1])
            self.geom_meta[g.name] = (j, j)
            self.jaw_info.setdefault(v["name"], []).append((j, axis, travel))
            # the inner face: a rectangular patch facing the centre
            self._jaw_patch(body, j, b, X0, axis, v)

    def _closed_jaws(self, v: dict) -> dict[str, pin.SE3]:
        out = {}
        for fr in self.frames[1:]:
            for b in fr["bodies"]:
                if b["name"] in v["jaws"]:
                    X = plan_pose(b["X_W"])
                    X0 = plan_pose(self.bodies0[b["name"]]["X_W"])
                    if np.linalg.norm(X.translation - X0.translation) > 1e-6:
                        out[b["name"]] = X
        return out

    def _jaw_patch(self, body, name, b, X0: pin.SE3, axis_W, v):
        n_B = X0.rotation.T @ axis_W  # face normal (toward the centre) in the jaw's frame
        half = 0.5 * np.asarray(b["dims"], float)
        i = int(np.argmax(np.abs(n_B)))
        others = [k for k in range(3) if k != i]
        pts = patch_points("rect", (2 * half[others[0]] * 0.9, 2 * half[others[1]] * 0.9))
        centres = []
        for u, w in pts:
            c = np.zeros(3)
            c[others[0]], c[others[1]] = u, w
            c[i] = np.sign(n_B[i]) * (half[i] + self.params.protrude - self.params.sphere)
            centres.append(c)
        n = np.zeros(3)
        n[i] = np.sign(n_B[i])
        self._patch(body, f"jaw:{name}", name, v["material"], centres, targets=self._clamped(v),
                    normal=n)

    def _clamped(self, v: dict) -> list[str]:
        """Parts of the objects between the vise's jaws at a keyframe where it is closed."""
        closed = self._closed_jaws(v)
        if not closed:
            return []
        c = np.mean([X.translation for X in closed.values()], axis=0)
        out = []
        for fr in self.frames[1:]:
            for b in fr["bodies"]:
                if b["object"] is not None and b["name"] not in out:
                    X = plan_pose(b["X_W"])
                    if _point_sd(X.actInv(c), b["shape"], b["dims"]) < 0.002:
                        out.append(b["name"])
        return out

    def objects_(self):
        for name, o in self.objects.items():
            self._object(name, o)

    def _object_pose(self, o: dict, bodies: dict) -> pin.SE3:
        part, X_OP = next(iter(o["parts"].items()))
        return plan_pose(bodies[part]["X_W"]) * plan_pose(X_OP).inverse()

    def _object(self, name: str, o: dict):
        X_WO = self._object_pose(o, self.bodies0)
        body = self.spec.worldbody.add_body(name=f"obj:{name}", pos=X_WO.translation.tolist(),
                                            quat=mj_quat(X_WO.rotation))
        body.add_freejoint(name=f"obj:{name}")
        parts = {p: (self.bodies0[p], plan_pose(X)) for p, X in o["parts"].items()}
        vol = {p: _shape_volume(b["shape"], b["dims"]) for p, (b, _) in parts.items()}
        total = sum(vol.values())
        mech_parts = self._mechanism_parts(name)
        m_total, com = float(o["mass"]), np.asarray(o["com_O"], float)
        m_rest, mom = m_total, m_total * com
        for p, (b, X_OP) in parts.items():
            if p in mech_parts:
                m_p = m_total * vol[p] / total
                m_rest -= m_p
                mom = mom - m_p * X_OP.translation
                self._mechanism_body(body, name, p, b, X_OP, m_p, mech_parts[p])
                continue
            g = _geom(body, f"part:{p}", b["shape"], b["dims"], X_OP, contype=_OBJECT,
                      conaffinity=_ARM | _WORLD | _OBJECT, params=self.params, mass=0.0,
                      rgba=[0.8, 0.5, 0.2, 1])
            self.geom_meta[g.name] = (name, p)
            self.part_body_name[p] = body.name
        body.mass = m_rest
        body.ipos = (mom / m_rest).tolist()
        ext = np.max([np.abs(X.translation) + 0.5 * max(b["dims"]) for b, X in parts.values()],
                     axis=0)
        body.inertia = (m_rest / 3.0 * np.array([ext[1] ** 2 + ext[2] ** 2,
                                                 ext[0] ** 2 + ext[2] ** 2,
                                                 ext[0] ** 2 + ext[1] ** 2])).tolist()
        body.explicitinertial = True
        self.object_body_name[name] = body.name
        # the base: a patch on the footprint, pressing what the object stands on
        pts = self._base_points(o)
        z = -self.params.protrude + self.params.sphere
        self._patch(body, f"base:{name}", name, o["material"],
                    [np.array([u, v, z]) for u, v in pts], targets=self._supports(name, o),
                    normal=(0.0, 0.0, -1.0))
        for ai, mech in self.mech_specs.items():
            if mech["object"] == name and mech["part"] is None and mech["host"] == ai:
                self._cut_body(body, name, ai, mech)

    def _base_points(self, o: dict) -> np.ndarray:
        """The footprint's patch points (in O's x-y plane) that lie on the object's
        bottom: within 1 mm of one of its parts (a footprint drawn larger than the part,
        the spanner's, keeps only its points under the spanner). A rectangular base stands
        on its two short ends, as the plan's simply supported beam (its cone hull's
        corners carry the load), when both ends lie under it (else its whole grid); a
        uniformly carried 0.40 m beam would hold a couple with about half the lever
        (measured: the light weight's fixture then slipped)."""
        parts = [(self.bodies0[p], plan_pose(X)) for p, X in o["parts"].items()]

        def on_bottom(pts):
            return np.array([pt for pt in pts if min(
                _point_sd(X.actInv(np.array([pt[0], pt[1], 0.0])), b["shape"], b["dims"])
                for b, X in parts) < 1e-3]).reshape(-1, 2)

        fp = o["footprint"]
        ends = on_bottom(patch_points(fp["kind"], fp["dims"], ends=True))
        if fp["kind"] == "rect" and len(ends) and np.ptp(ends[:, 0]) > 0:  # both ends
            return ends
        full = on_bottom(patch_points(fp["kind"], fp["dims"]))
        return full if len(full) else patch_points(fp["kind"], fp["dims"])

    def _supports(self, name: str, o: dict) -> list[str]:
        """Bodies an object's base stands on at some state of the plan where it is not
        carried (within 2 mm of its footprint points): a knife's edge on the vegetable it
        cuts is no support."""
        out = []
        pts = self._base_points(o)
        for fr in self.frames:
            if name in set((fr.get("carried") or {}).values()):
                continue
            bodies = {b["name"]: b for b in fr["bodies"]}
            X_WO = self._object_pose(o, bodies)
            for b in fr["bodies"]:
                if b["object"] == name or b["name"] in out:
                    continue
                Xb = plan_pose(b["X_W"])
                d = min(_point_sd(Xb.actInv(X_WO.act(np.array([u, v, 0.0]))), b["shape"],
                                  b["dims"]) for u, v in pts)
                if d < 0.002:
                    out.append(b["name"])
        return out

    # ---------------------------------------------------------------- mechanisms
    def scan_mechanisms(self):
        """The forceful actions' mechanisms (``task``), with the task frame in the object's
        frame at their keyframe."""
        for ai, a in enumerate(self.plan["actions"]):
            task = a.get("task")
            kf = a["keyframe"]
            if not task or kf.get("task_frame_W") is None:
                continue
            obj = next((o for o in self.objects if any(
                p == task.get("part") for p in self.objects[o]["parts"])), None)
            if obj is None:  # a cut: the object the tool's contact (not the hand) touches
                obj = next(c["object"] for c in kf["contact_geometry"] if c["robot"] ==
                           a["robot"] and c["kind"] != "grasp")
            if task.get("follows"):
                prev = next(i for i in range(ai - 1, -1, -1)
                            if self.plan["actions"][i]["name"] == task["follows"])
                self.mech_specs[ai] = {**task, "object": obj, "host": prev,
                                       "X_OF": self.mech_specs[prev]["X_OF"]}
                continue
            bodies = {b["name"]: b for b in kf["bodies"]}
            X_WO = self._object_pose(self.objects[obj], bodies)
            X_OF = X_WO.inverse() * plan_pose(kf["task_frame_W"])
            self.mech_specs[ai] = {**task, "object": obj, "host": ai, "X_OF": X_OF}

    def _mechanism_parts(self, name: str) -> dict[str, list[int]]:
        out: dict[str, list[int]] = {}
        for ai, m in self.mech_specs.items():
            if m["object"] == name and m["part"] is not None:
                out.setdefault(m["part"], []).append(ai)
        return out

    def _mechanism_body(self, parent, obj, part, b, X_OP: pin.SE3, mass, actions):
        """A task part (cap, nut) as a child body: a hinge about the task axis, and a gated
        mechanism's spring slide."""
        body = parent.add_body(name=f"part:{part}", pos=X_OP.translation.tolist(),
                               quat=mj_quat(X_OP.rotation))
        m = self.mech_specs[actions[0]]
        X_PF = X_OP.inverse() * m["X_OF"]
        axis_P = X_PF.rotation @ np.asarray(m["axis_F"], float)
        if m.get("gate"):
            gate_P = X_PF.rotation @ np.asarray(m["gate"]["axis_F"], float)
            F, k = float(m["gate"]["force"]), self.params.gate_stiffness
            body.add_joint(name=f"gate:{part}", type=mujoco.mjtJoint.mjJNT_SLIDE,
                           axis=gate_P.tolist(), range=[0.0, self.params.gate_travel],
                           limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                           stiffness=k, springref=-F / k, damping=5.0,
                           armature=self.params.mechanism_armature[1],
                           solref_limit=list(self.params.solref),
                           solimp_limit=list(self.params.solimp))
        body.add_joint(name=f"hinge:{part}", type=mujoco.mjtJoint.mjJNT_HINGE,
                       axis=axis_P.tolist(), pos=X_PF.translation.tolist(),
                       frictionloss=float(m["resist"]), damping=0.01,
                       armature=self.params.mechanism_armature[0],
                       solref_friction=list(self.params.solref))
        ext = 0.5 * max(float(v) for v in b["dims"])
        body.mass, body.ipos = mass, [0.0, 0.0, 0.0]
        body.inertia = [mass * ext ** 2 / 2.0] * 3
        body.explicitinertial = True
        g = _geom(body, f"part:{part}", b["shape"], b["dims"], pin.SE3.Identity(),
                  contype=_OBJECT, conaffinity=_ARM | _WORLD | _OBJECT, params=self.params,
                  mass=0.0, rgba=[0.9, 0.3, 0.3, 1])
        self.geom_meta[g.name] = (obj, part)
        self.part_body_name[part] = body.name
        for ai in actions:
            self.mech_bodies[ai] = (body.name, f"hinge:{part}",
                                    f"gate:{part}" if m.get("gate") else None)

    def _cut_body(self, parent, obj, ai, m):
        """A cut: a sliver of the object at the task frame under the blade, on a slide into
        the object (the press) and one along the edge (the slice, ``follows``)."""
        X_OF = m["X_OF"]
        body = parent.add_body(name=f"cut:{ai}", pos=X_OF.translation.tolist(),
                               quat=mj_quat(X_OF.rotation))
        # the sink's range: up to twice the cut's depth into the object, and freely back
        # out of it (a blade drawn up out of its cut does not lift the vegetable)
        body.add_joint(name=f"cut:{ai}:sink", type=mujoco.mjtJoint.mjJNT_SLIDE,
                       axis=list(m["axis_F"]), range=[-0.05, 2.0 * float(m["travel"])],
                       limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                       frictionloss=float(m["resist"]),
                       armature=self.params.mechanism_armature[1],
                       solref_limit=list(self.params.solref),
                       solref_friction=list(self.params.solref))
        for bi, mm in self.mech_specs.items():
            if mm.get("host") == ai and bi != ai:
                body.add_joint(name=f"cut:{bi}:draw", type=mujoco.mjtJoint.mjJNT_SLIDE,
                               axis=list(mm["axis_F"]),
                               range=[-0.01, 2.0 * float(mm["travel"])],
                               limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                               frictionloss=float(mm["resist"]),
                               armature=self.params.mechanism_armature[1],
                               solref_limit=list(self.params.solref),
                               solref_friction=list(self.params.solref))
                self.mech_bodies[bi] = (body.name, f"cut:{bi}:draw", None)
        body.mass, body.ipos, body.inertia = 0.005, [0.0, 0.0, 0.0], [1e-7, 1e-7, 1e-7]
        body.explicitinertial = True
        g = body.add_geom(name=f"cut:{ai}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[0.03, 0.008, 0.001], pos=[0, 0, self.params.protrude - 0.001],
                          contype=0, conaffinity=0, rgba=[0.2, 0.8, 0.2, 1], mass=0.0)
        self.geom_meta[g.name] = (obj, f"{obj} (cut)")
        self.mech_bodies[ai] = (body.name, f"cut:{ai}:sink", None)
        self.cut_geoms[ai] = g.name
        self.geom_material[g.name] = self.objects[obj]["material"]

    # ---------------------------------------------------------------- robots
    def robots(self):
        for r in self.plan["scene"]["robots"]:
            rob = _robot_spec(self.params)
            X = plan_pose(r["X_W_base"])
            fr = self.spec.worldbody.add_frame(pos=X.translation.tolist(),
                                               quat=mj_quat(X.rotation))
            self.spec.attach(rob, prefix=f"{r['name']}/", frame=fr)
            for bd in self.spec.bodies:
                if bd.name.startswith(f"{r['name']}/"):
                    for g in bd.geoms:
                        if not g.name:
                            g.name = f"{bd.name}#{len(self.geom_meta)}"
                        self.geom_meta[g.name] = (r["name"], bd.name)
            links = [b.name for b in self.spec.bodies if b.name.startswith(f"{r['name']}/")]
            for i, a in enumerate(links):
                for b in links[i + 1:]:
                    self.spec.add_exclude(bodyname1=a, bodyname2=b)
            ped = r.get("pedestal")
            if ped:
                for link in ("panda_link0", "panda_link1"):
                    self.pedestal_excludes.append((f"{r['name']}/{link}", ped))
            self._pads(r["name"])
            self._hand_patches(r["name"])

    def _pads(self, robot: str):
        """Each finger's pad: a disc of the gripper's pad radius on the finger's inner face
        (its URDF cylinder's surface toward the other finger), centred at the TCP's height."""
        r = float(self.gripper.get("pad_radius", 0.008))
        mat = self.gripper.get("pad_material", "pad")
        targets = self._grasped_parts(robot)
        for finger, s in zip(FINGERS, (1.0, -1.0), strict=True):
            body = self.spec.body(f"{robot}/{finger}")
            y = s * (self.params.sphere - self.params.protrude)
            centres = [np.array([u, y, PAD_Z + v]) for u, v in patch_points("disc", (r,))]
            self._patch(body, f"pad:{robot}/{finger}", robot, mat, centres, targets=targets,
                        normal=(0.0, -s, 0.0))

    def _grasped_parts(self, robot: str) -> list[str]:
        out = []
        for fr in self.frames[1:]:
            for c in fr.get("contact_geometry") or []:
                if c["robot"] == robot and c["kind"] == "grasp" and c["part"] not in out:
                    out.append(c["part"])
        return out

    def _hand_patches(self, robot: str):
        """A hand patch the plan presses with (palm, fingertips): a disc on the hand at its
        pose relative to the TCP at that keyframe, the chain link's radius and materials."""
        fk = _PandaFK()
        for a in self.plan["actions"]:
            kf = a["keyframe"]
            for c in kf.get("contact_geometry") or []:
                if c["robot"] != robot or c["kind"] != "patch" or c.get("by") != "hand":
                    continue
                link = _exertion_patch(kf)
                if link is None:
                    continue
                X_WT = fk.tcp(self.plan, robot, kf["q"][robot])
                X_TH = X_WT.inverse() * plan_pose(c["X_W"])
                X_hand_T = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1034]))
                X_hand_H = X_hand_T * X_TH
                r = float(link["params"]["r"])
                mat = _other(link["params"].get("pair"), self._material(c["part"]))
                centres = [X_hand_H.act(np.array([u, v, self.params.protrude -
                                                  self.params.sphere]))
                           for u, v in patch_points("disc", (r,))]
                self._patch(self.spec.body(f"{robot}/panda_hand"), f"hand:{robot}:{a['name']}",
                            robot, mat, centres, targets=[c["part"]],
                            normal=X_hand_H.rotation[:, 2])

    def _material(self, body_name: str) -> str:
        b = self.bodies0.get(body_name)
        return b["material"] if b else ""

    # ---------------------------------------------------------------- tools
    def tool_contacts(self):
        """A tool's patch (the pusher's tip) as a disc on the tool at its pose at the
        keyframe; a rigid tool contact (the spanner's jaw) or a blade in its cut as a weld
        (``welds``)."""
        for ai, a in enumerate(self.plan["actions"]):
            kf = a["keyframe"]
            bodies = {b["name"]: b for b in kf["bodies"]}
            for c in kf.get("contact_geometry") or []:
                if c["robot"] != a["robot"] or c["kind"] not in ("patch", "rigid"):
                    continue
                by = c.get("by")
                cut = ai in self.mech_specs and self.mech_specs[ai]["part"] is None
                if c["kind"] == "rigid":
                    if not cut:  # (a blade in its cut is welded to the cut: ``build``)
                        self.weld_specs[ai] = (bodies[by[0]]["object"], c["part"])
                    continue
                if by == "hand" or by not in bodies:
                    continue
                tool = bodies[by]["object"]
                X_WO = self._object_pose(self.objects[tool], bodies)
                X_OC = X_WO.inverse() * plan_pose(c["X_W"])
                link = _exertion_patch(kf)
                r = float(link["params"]["r"]) if link else 0.005
                mat = bodies[by]["material"]
                if cut:  # a blade pressing a cut: its own box presses the sliver
                    self.blade_pairs.append((by, ai, mat))
                    continue
                centres = [X_OC.act(np.array([u, v, self.params.protrude -
                                              self.params.sphere]))
                           for u, v in patch_points("disc", (r,))]
                self.tool_patches.append((tool, f"tip:{tool}:{a['name']}", mat, centres,
                                          c["part"], X_OC.rotation[:, 2]))

    # ---------------------------------------------------------------- patches
    def _patch(self, body, name: str, owner: str, material: str, centres, *, targets,
               normal):
        """A patch's spheres at ``centres`` (in ``body``'s frame), each on its own spring
        along the patch's outward ``normal`` (``ContactParams.bristle``): the pad's
        elasticity decides how the normal force is shared, as in a real pad -- with rigid
        points MuJoCo shares it as friction likes best (a twisted disc put its whole load
        on its rim: mu N r in torsion, not the uniform pad's 2 mu N r / 3)."""
        k, damp, arm = self.params.bristle
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        for i in range(len(centres)):
            self.geom_material[f"{name}#{i}"] = material
        for i, c in enumerate(centres):
            host = body
            pos = np.asarray(c, float).tolist()
            if k > 0:
                host = body.add_body(name=f"bristle:{name}#{i}", pos=pos)
                host.add_joint(name=f"bristle:{name}#{i}", type=mujoco.mjtJoint.mjJNT_SLIDE,
                               axis=n.tolist(), stiffness=k, damping=damp, armature=arm)
                host.mass, host.ipos, host.inertia = 1e-4, [0, 0, 0], [1e-9] * 3
                host.explicitinertial = True
                pos = [0.0, 0.0, 0.0]
            g = host.add_geom(name=f"{name}#{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                              size=[self.params.sphere, 0, 0], pos=pos,
                              contype=0, conaffinity=0, mass=0.0, rgba=[0.1, 0.1, 0.1, 1],
                              group=3)
            self.patch_geom_names.add(g.name)
            self.geom_meta[g.name] = (owner, name)
            for t in targets:
                self.pair_specs.append((g.name, t))

    def pairs(self):
        for gname, target in self.pair_specs:
            tg = self._target_geom(target)
            if tg is None:
                continue
            self.spec.add_pair(geomname1=gname, geomname2=tg, condim=3,
                               friction=[1.0, 1.0, 0.0, 0.0, 0.0], solref=list(self.params.solref),
                               solimp=list(self.params.solimp))
        for tool, name, mat, centres, part, normal in self.tool_patches:
            body = self.spec.body(self.object_body_name[tool])
            self._patch(body, name, tool, mat, centres, targets=[], normal=normal)
            for i in range(len(centres)):
                self.spec.add_pair(geomname1=f"{name}#{i}", geomname2=self._target_geom(part),
                                   condim=3, friction=[1.0, 1.0, 0, 0, 0],
                                   solref=list(self.params.solref),
                                   solimp=list(self.params.solimp))
        for blade, ai, _mat in self.blade_pairs:
            self.spec.add_pair(geomname1=f"part:{blade}", geomname2=self.cut_geoms[ai],
                               condim=3, friction=[1.0, 1.0, 0, 0, 0],
                               solref=list(self.params.solref), solimp=list(self.params.solimp))
            host = self.mech_specs[ai]["object"]
            self.blade_excludes.append((self.part_body_name[blade], self.object_body_name[host]))

    def _target_geom(self, body_name: str) -> str | None:
        for prefix in ("part:", "world:"):
            if f"{prefix}{body_name}" in self.geom_meta:
                return f"{prefix}{body_name}"
        return None

    def build(self) -> SimModel:
        self.geom_material: dict[str, str] = {}  # geom name -> material (explicit pairs)
        self.jaw_info: dict[str, list] = {}
        self.part_body_name: dict[str, str] = {}
        self.object_body_name: dict[str, str] = {}
        self.mech_bodies: dict[int, tuple] = {}
        self.cut_geoms: dict[int, str] = {}
        self.pedestal_excludes: list[tuple[str, str]] = []
        self.tool_patches: list = []
        self.blade_pairs: list = []
        self.blade_excludes: list = []
        self.scan_mechanisms()
        self.world()
        self.tool_contacts()
        self.objects_()
        self.robots()
        self.pairs()
        for link, _pedestal in self.pedestal_excludes:
            self.spec.add_exclude(bodyname1=link, bodyname2="world")
        for a, b in self.blade_excludes:
            self.spec.add_exclude(bodyname1=a, bodyname2=b)
        for ai, (tool, part) in self.weld_specs.items():
            # the jaw engages the part through the weld, not its zero-clearance shapes
            self.spec.add_exclude(bodyname1=self.object_body_name[tool],
                                  bodyname2=self.part_body_name[part])
            self.spec.add_equality(name=f"weld:{ai}", type=mujoco.mjtEq.mjEQ_WELD,
                                   name1=self.object_body_name[tool],
                                   name2=self.part_body_name[part],
                                   objtype=mujoco.mjtObj.mjOBJ_BODY, active=0,
                                   solref=list(self.params.solref))
        for ai in self.cut_geoms:
            # the blade in its cut once the press is done: connected at the sliver's centre,
            # which it drags along the cut -- a point, not a weld: a blade a few mm into a
            # soft vegetable does not hold the vegetable's orientation
            blade = next(b for b, i, _ in self.blade_pairs if i == ai)
            self.spec.add_equality(name=f"weld:cut:{ai}", type=mujoco.mjtEq.mjEQ_CONNECT,
                                   name1=self.part_body_name[blade], name2=f"cut:{ai}",
                                   objtype=mujoco.mjtObj.mjOBJ_BODY, active=0,
                                   solref=list(self.params.solref))
        model = self.spec.compile()
        return self._index(model)

    def _index(self, m: mujoco.MjModel) -> SimModel:
        robots = [r["name"] for r in self.plan["scene"]["robots"]]

        def jq(name):
            return m.joint(name).qposadr[0], m.joint(name).dofadr[0]

        arm_q = {r: np.array([jq(f"{r}/{j}")[0] for j in ARM_JOINTS]) for r in robots}
        arm_v = {r: np.array([jq(f"{r}/{j}")[1] for j in ARM_JOINTS]) for r in robots}
        fq = {r: np.array([jq(f"{r}/{j}")[0] for j in FINGER_JOINTS]) for r in robots}
        fv = {r: np.array([jq(f"{r}/{j}")[1] for j in FINGER_JOINTS]) for r in robots}
        rb = {r: {i for i in range(m.nbody) if m.body(i).name.startswith(f"{r}/")}
              for r in robots}
        owner: dict[int, str] = {0: "world"}
        for r in robots:
            for i in rb[r]:
                owner[i] = r
        obj_body = {o: m.body(n).id for o, n in self.object_body_name.items()}
        for o in obj_body:
            for i in range(m.nbody):
                bi = i
                while bi != 0 and bi not in (obj_body[o],):
                    bi = m.body_parentid[bi]
                if bi == obj_body[o]:
                    owner[i] = o
        for jaws in self.jaw_info.values():
            for j, _, _ in jaws:
                owner[m.body(f"jaw:{j}").id] = j
        part_body = {p: m.body(n).id for p, n in self.part_body_name.items()}
        mechs = {}
        for ai, (bname, jname, gname) in self.mech_bodies.items():
            spec = self.mech_specs[ai]
            jt = m.joint(jname)
            mech = Mechanism(ai, m.body(bname).id, jt.dofadr[0], jt.qposadr[0],
                             float(spec["travel"]), float(spec["resist"]),
                             spec.get("driven_by", "keyframe"),
                             unit="rad" if spec["joint"] == "hinge" else "m",
                             label=spec.get("part") or f"the cut in the {spec['object']}")
            if gname is not None:
                g = m.joint(gname)
                mech.gate_dof, mech.gate_qpos = g.dofadr[0], g.qposadr[0]
                mech.gate_home = self.params.gate_travel
            mechs[ai] = mech
        welds = {ai: m.equality(f"weld:{ai}").id for ai in self.weld_specs}
        welds.update({-1 - ai: m.equality(f"weld:cut:{ai}").id for ai in self.cut_geoms})
        jaws = {v: [(j, m.joint(f"jaw:{j}").qposadr[0], m.joint(f"jaw:{j}").dofadr[0], axis,
                     travel) for j, axis, travel in js] for v, js in self.jaw_info.items()}
        geom_owner, geom_label = [], []
        for i in range(m.ngeom):
            name = m.geom(i).name
            o, lbl = self.geom_meta.get(name, (owner.get(int(m.geom_bodyid[i]), "world"),
                                               m.body(int(m.geom_bodyid[i])).name))
            geom_owner.append(o)
            geom_label.append(lbl)
        patch = np.array([m.geom(i).name in self.patch_geom_names for i in range(m.ngeom)])
        # each compiled pair's materials, from its geoms (the compiler orders the pairs)
        pair_mats = []
        for i in range(m.npair):
            names = [m.geom(int(g)).name for g in (m.pair_geom1[i], m.pair_geom2[i])]
            pair_mats.append(tuple(self.geom_material.get(n) or self._material(
                n.split(":", 1)[1] if ":" in n else n) for n in names))
        return SimModel(m, self.params, robots, arm_q, arm_v, fq, fv,
                        {r: m.site(f"{r}/tcp").id for r in robots}, obj_body, part_body,
                        jaws, mechs, welds, pair_mats, geom_owner, geom_label, patch)


def _exertion_patch(kf: dict) -> dict | None:
    for ch in kf.get("chains") or []:
        if ch["name"] == "exertion":
            for ln in ch["links"]:
                if ln["model"] == "patch":
                    return ln
    return None


def _other(pair, material: str) -> str:
    if not pair:
        return material
    return pair[0] if pair[1] == material else pair[1]


class _PandaFK:
    """The TCP pose of a plan's robot at a configuration (Pinocchio on the URDF)."""

    def __init__(self):
        self.model = pin.buildModelFromUrdf(panda_urdf_path())
        self.data = self.model.createData()
        self.fid = self.model.getFrameId("panda_hand_tcp")

    def tcp(self, plan: dict, robot: str, q7) -> pin.SE3:
        spec = next(r for r in plan["scene"]["robots"] if r["name"] == robot)
        q = pin.neutral(self.model)
        q[:7] = np.asarray(q7, float)
        pin.framesForwardKinematics(self.model, self.data, q)
        return plan_pose(spec["X_W_base"]) * self.data.oMf[self.fid]


def build_model(plan: dict, params: ContactParams | None = None) -> SimModel:
    """The MuJoCo model of ``plan`` (module docstring)."""
    b = _Builder(plan, params or ContactParams())
    sm = b.build()
    return sm
