"""One simulated trial replayed in meshcat: a self-contained HTML page (no server).

The page is the plan replay's (``lgp_force.output.viz``: the Pandas' visual meshes from
example-robot-data posed by Pinocchio, every body a primitive coloured by its material,
meshcat's bundled viewer and the lowered commands embedded), animated with the
simulation's own states: the arms' joints and fingers and every body's pose as MuJoCo
computed them (``Trial(record=True)``: 50 samples per second), so a slipping grasp, a
turning bottle or the cap's turn show as they happened. The overlay gives the trial's
outcome. meshcat is imported lazily, here only.
"""

from __future__ import annotations

import html
import json
import math
import os
import pathlib

import numpy as np
import pinocchio as pin

#: animation frame rate [1/s]
FPS = 25


def _scene_items(plan: dict, result):
    """meshcat commands and animation of the trial (``viz``'s scene helpers)."""
    import meshcat.geometry as mg
    from meshcat.animation import Animation, AnimationClip
    from meshcat.commands import SetObject, SetProperty, SetTransform
    from meshcat.path import Path

    from lgp_force.output import viz

    arms = viz._arms(plan)
    frames = result.frames
    items: list = []
    anim_nodes: dict = {}

    def P(*segs):
        return Path(("meshcat", "lgp_force") + tuple(segs))

    for r, arm in arms.items():
        per = [arm.links(np.asarray(q[r], float), 2.0 * f[r]) for _, _, q, f in frames]
        for k, g in enumerate(arm.geoms):
            path = P("robots", viz._seg(r), viz._seg(g.name))
            col = viz.HAND_COLOR if ("hand" in g.name or "finger" in g.name) else viz.ARM_COLOR
            items.append(viz._Mesh(path.lower(), g.meshPath, col))
            items.append(SetTransform(viz._mat4(per[0][k]), path).lower())
            anim_nodes[path] = [viz._mat4(p[k]) for p in per]
    Rx = np.eye(4)
    Rx[:3, :3] = pin.rpy.rpyToMatrix(math.pi / 2, 0.0, 0.0)  # y (meshcat) -> z (plan)
    for b in plan["initial"]["bodies"]:
        name = b["name"]
        node = P("bodies", viz._seg(name))
        color, opacity = viz.material_color(b.get("material"))
        mat = mg.MeshPhongMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)
        d = [float(v) for v in b["dims"]]
        if b["shape"] == "box":
            items.append(SetObject(mg.Box(d[:3]), mat, node.append("box")).lower())
        elif b["shape"] == "sphere":
            items.append(SetObject(mg.Sphere(d[0]), mat, node.append("sphere")).lower())
        else:  # cylinder, capsule (drawn as its cylinder)
            items.append(SetObject(mg.Cylinder(d[1], d[0]), mat, node.append("c")).lower())
            items.append(SetTransform(Rx, node.append("c")).lower())
        mats = [np.asarray(fr[1][name]) if name in fr[1] else
                viz._mat4(pin.XYZQUATToSE3(np.asarray(b["X_W"], float))) for fr in frames]
        items.append(SetTransform(mats[0], node).lower())
        if np.abs(np.asarray(mats) - mats[0]).max() > 1e-9:
            anim_nodes[node] = mats
    cam = np.eye(4)
    target = np.array([0.45, 0.0, 0.22])
    cam[:3, 3] = target
    items.append(SetTransform(cam, Path(("Cameras", "default"))).lower())
    d = np.array([1.05, -0.6, 0.7])
    items.append(SetProperty("position", [float(d[0]), float(d[2]), float(-d[1])],
                             Path(("Cameras", "default", "rotated", "<object>"))).lower())
    items.append(SetProperty("visible", False, Path(("Grid",))).lower())
    items.append(SetProperty("visible", False, Path(("Axes",))).lower())
    anim = Animation(default_framerate=FPS)
    keys = [t * FPS for t, *_ in frames]
    for path, mats in anim_nodes.items():
        clip = AnimationClip(fps=FPS)
        for j in viz._keep_keys(mats):
            M = mats[j]
            clip.set_property(keys[j], "position", "vector3", [float(v) for v in M[:3, 3]])
            clip.set_property(keys[j], "quaternion", "quaternion",
                              [float(v) for v in pin.Quaternion(M[:3, :3]).coeffs()])
        anim.clips[path] = clip
    return items, anim


def trial_html(plan: dict, result) -> str:
    """The page that replays ``result`` (a recorded ``TrialResult``) of ``plan``."""
    from lgp_force.output import viz

    if not result.frames:
        raise ValueError("the trial was not recorded (simulate with record=True)")
    items, anim = _scene_items(plan, result)
    duration = float(result.frames[-1][0])
    steps = [[0.0, duration, 0, "trial 0: " + ("succeeded" if result.ok else
                                               str(result.failure))]]
    scene = viz._Scene(items, anim, duration, [], {"loop": True})
    payload = {"commands": viz._html_commands(scene), "steps": steps, "duration": duration}
    blob = json.dumps(payload, separators=(",", ":")).replace("</", "<\\/")
    e = html.escape
    title = (f"lgp-force simulation: {plan.get('domain', '?')} / {plan.get('setting', '?')} "
             f"(seed {plan.get('seed', '?')})")
    fr = ", ".join(f"{k} {v:.3g}" for k, v in sorted(result.friction.items()))
    overlay = (f'<div id="lgp-force-info"><div class="title">{e(title)}</div>'
               f'<ol id="lgp-force-strategy"><li>{e(steps[0][3])}</li></ol>'
               f'<div id="lgp-force-step"></div><div class="legend">friction: {e(fr)}</div>'
               "</div>")
    return f"""<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>{e(title)}</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
            {viz._mainminjs()}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
        </script>
        {overlay}
        <script type="application/json" id="lgp-force-commands">{blob}</script>
        <script>{viz._LOADER_JS}</script>
        <style>{viz._STYLE}</style>
    </body>
</html>
"""


def write_html(plan: dict, result, path: str | os.PathLike) -> pathlib.Path:
    """Write the replay of one recorded trial to ``path`` (one self-contained file)."""
    out = pathlib.Path(path)
    out.write_text(trial_html(plan, result), encoding="utf-8")
    return out
