"""A hand-built ``lgp-force/plan@3`` whose one keyframe carries a beam chain with known
numbers (shared by ``tests/test_check_models.py`` and ``tests/test_montecarlo.py``).

A beam 0.4 m x 0.08 m x 0.02 m (weight 4.7 N at its centre) lies on the table, its
footprint centred at P = (0.5, 0, 0) in the world (x along the beam, z up). A weight of
25.5 N presses on its top at x = 0.1 m from the centre (a ``support`` link, frame z down
into the beam) and a spanner twists it by ``tau`` about the world z axis (a ``rigid``
link). The table holds it (a ``cone_hull`` link, frame at P world-aligned). About P the
loads on the beam are (0, 0, -30.2 N, 0, +2.55 N m, tau): the weight's torque (0.1, 0, 0.02)
x (0, 0, -25.5) = (0, 2.55, 0) N m, the beam's own weight acts through P's vertical. The
table therefore supplies ``w = (0, 0, 30.2, 0, -2.55, -tau)``, and the simply supported
beam gives ``R_0 = 30.2/2 - 2.55/0.4 = 8.725 N`` (x = -0.2 end), ``R_L = 21.475 N``, i.e.
corner normal forces (4.3625, 4.3625, 10.7375, 10.7375) N.

One Panda ("right", at (0, -0.3, 0) on its pedestal) stands at a home configuration clear
of everything in both states; there are no motions, so only the chain can fail. The
keyframe lists the beam (``beam/body``) and the weight (``weight/body``, a steel cylinder
of radius 0.035 m standing where its support link is) as bodies: a support link names
bodies whose surfaces meet at its frame.
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin

Q_HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
G = 9.81
L, W = 0.4, 0.08  # [m] footprint length and width
P_FOOT = np.array([0.5, 0.0, 0.0])  # footprint centre (world)
BEAM_WEIGHT, LOAD = 4.7, 25.5  # [N]
CORNERS = [[-L / 2, -W / 2], [-L / 2, W / 2], [L / 2, -W / 2], [L / 2, W / 2]]
N_HAND = [4.3625, 4.3625, 10.7375, 10.7375]  # [N] the corner forces worked out above
DOWN = np.diag([1.0, -1.0, -1.0])


def pose(xyz, R=None) -> list[float]:
    R = np.eye(3) if R is None else R
    return [float(v) for v in pin.SE3ToXYZQUAT(pin.SE3(R, np.asarray(xyz, float)))]


def _box(name, dims, xyz, material) -> dict:
    return {"name": name, "object": None, "shape": "box", "dims": list(dims), "X_W": pose(xyz),
            "material": material}


def table_wrench(x_load: float = 0.1, tau: float = 0.0) -> np.ndarray:
    """What the table must supply to the beam, about P in world axes (the cone-hull link's
    frame): minus the weight's, the twist's and the beam's own wrench about P."""
    r = np.array([x_load, 0.0, 0.02])
    f = np.array([0.0, 0.0, -LOAD])
    ext = np.r_[f + [0.0, 0.0, -BEAM_WEIGHT], np.cross(r, f) + [0.0, 0.0, tau]]
    return -ext


def beam_corner_forces(w: np.ndarray) -> list[float]:
    """Simply supported beam: R_0 = f_z/2 + tau_y/L at x = -L/2, R_L = f_z/2 - tau_y/L."""
    R0, RL = w[2] / 2 + w[4] / L, w[2] / 2 - w[4] / L
    return [R0 / 2, R0 / 2, RL / 2, RL / 2]


def beam_chain(x_load: float = 0.1, tau: float = 0.0, mu: float = 0.5) -> dict:
    """The fixturing chain of the beam (links: cone hull, the weight's support, the twist)."""
    w = table_wrench(x_load, tau)
    hull = {"model": "cone_hull", "between": ["table", "beam"], "X_W": pose(P_FOOT),
            "w": w.tolist(),
            "params": {"mu": mu, "pair": ["beam", "table"], "corners": CORNERS,
                       "normal_forces": beam_corner_forces(w), "generators": 8,
                       "load_model": "simply_supported_beam", "length": L, "width": W}}
    weight = {"model": "support", "between": ["weight", "beam"],
              "X_W": pose(P_FOOT + [x_load, 0.0, 0.02], DOWN), "w": [0, 0, LOAD, 0, 0, 0],
              "params": {}}
    twist = {"model": "rigid", "between": ["spanner", "beam"],
             "X_W": pose(P_FOOT + [0.0, 0.0, 0.02]), "w": [0, 0, 0, 0, 0, tau],
             "params": {"pair": ["steel", "beam"]}}
    return {"name": "fixturing", "links": [hull, weight, twist],
            "bodies": [{"name": "beam", "mass": BEAM_WEIGHT / G,
                        "com_W": (P_FOOT + [0.0, 0.0, 0.01]).tolist()}]}


WEIGHT_R, WEIGHT_H = 0.035, 0.086  # [m] the weight's cylinder (2.6 kg of steel)


def beam_plan(chains: list[dict] | None = None, friction: dict | None = None) -> dict:
    """A solved plan@3 with one action ``press`` whose keyframe lists ``chains``."""
    bodies = [_box("table", (0.7, 1.2, 0.04), (0.55, 0.0, -0.02), "wood"),
              _box("pedestal_right", (0.24, 0.24, 0.70), (0.0, -0.30, -0.35), "steel")]
    chains = chains if chains is not None else [beam_chain()]
    on_beam = [{**_box("beam/body", (L, W, 0.02), P_FOOT + [0.0, 0.0, 0.01], "wood"),
                "object": "beam"}]
    for ln in (ln for ch in chains for ln in ch["links"] if ln["between"][0] == "weight"):
        on_beam.append({"name": "weight/body", "object": "weight", "shape": "cylinder",
                        "dims": [WEIGHT_R, WEIGHT_H], "material": "steel",
                        "X_W": pose(np.asarray(ln["X_W"][:3]) + [0.0, 0.0, WEIGHT_H / 2])})
        break
    kf = {"q": {"right": list(Q_HOME)}, "gripper_opening": {"right": 0.08},
          "bodies": copy.deepcopy(bodies) + on_beam, "contacts": [], "contact_geometry": [],
          "chains": copy.deepcopy(chains),
          "carried": {}, "ee_wrench_W": {}, "joint_torques": {}, "terms": []}
    plan = {
        "format": "lgp-force/plan@3", "status": "solved", "reason": "", "domain": "test",
        "setting": "test", "seed": 0, "strategy": ["press"],
        "scene": {"robots": [{"name": "right", "model": "panda",
                              "X_W_base": pose((0.0, -0.30, 0.0)),
                              "ee_frame": "panda_hand_tcp", "pedestal": "pedestal_right"}]},
        "initial": {"q": {"right": list(Q_HOME)}, "gripper_opening": {"right": 0.08},
                    "bodies": copy.deepcopy(bodies) + copy.deepcopy(on_beam)},
        "actions": [{"name": "press", "args": ["weight", "beam"], "robot": None,
                     "contact": None, "fixture": "table", "forces": {}, "keyframe": kf,
                     "t_s": 0.0}],
        "motions": [], "execution_time_s": 0.0,
    }
    if friction is not None:
        plan["friction"] = friction
    return plan
