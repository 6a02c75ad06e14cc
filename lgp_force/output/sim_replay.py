"""One simulated trial replayed in meshcat: a self-contained HTML page (no server).

The page is the plan replay's (``lgp_force.output.viz``: its scene writer -- the Pandas'
visual meshes posed by Pinocchio, every body's primitives coloured by material, the
camera -- and its page), animated with the simulation's own states instead of the plan's
timeline: the arms' joints and fingers and every body's pose as MuJoCo computed them
(``Trial(record=True)``: 50 samples per second), so a slipping grasp, a turning bottle or
the cap's turn show as they happened. The overlay gives the trial's outcome. meshcat is
imported lazily (by the scene writer).
"""

from __future__ import annotations

import html
import os
import pathlib

import numpy as np
import pinocchio as pin

from lgp_force.output import viz


def _timeline(result, builder) -> viz._Timeline:
    """The trial's recorded frames ``(t, {body: 4x4}, {robot: q}, {robot: half
    opening})`` as a viewer timeline over the plan's bodies (``builder.shapes``); a body
    the trial did not record stays at its initial pose."""
    names = list(builder.shapes)
    tl = viz._Timeline(q={r: [] for r in result.frames[0][2]}, X={b: [] for b in names},
                       opening={r: [] for r in result.frames[0][3]})
    for t, bodies, q, half in result.frames:
        tl.emit(float(t), {r: np.asarray(v, float) for r, v in q.items()},
                {b: pin.SE3(np.asarray(bodies[b], float)) if b in bodies else
                 builder.initial.X[b] for b in names},
                {r: 2.0 * float(v) for r, v in half.items()})
    tl.steps.append((0.0, tl.duration, 0, "trial 0: " + ("succeeded" if result.ok else
                                                          str(result.failure))))
    return tl


def trial_html(plan: dict, result) -> str:
    """The page that replays ``result`` (a recorded ``TrialResult``) of ``plan``."""
    if not result.frames:
        raise ValueError("the trial was not recorded (simulate with record=True)")
    scene = viz._SceneWriter(plan, 1.0, timeline=lambda b: _timeline(result, b)).scene(True)
    payload = {"commands": viz._html_commands(scene), "steps": [list(s) for s in scene.steps],
               "duration": scene.duration}
    e = html.escape
    title = (f"lgp-force simulation: {plan.get('domain', '?')} / {plan.get('setting', '?')} "
             f"(seed {plan.get('seed', '?')})")
    fr = ", ".join(f"{k} {v:.3g}" for k, v in sorted(result.friction.items()))
    overlay = (f'<div id="lgp-force-info"><div class="title">{e(title)}</div>'
               f'<ol id="lgp-force-strategy"><li>{e(scene.steps[0][3])}</li></ol>'
               f'<div id="lgp-force-step"></div><div class="legend">friction: {e(fr)}</div>'
               "</div>")
    return viz._page_html(title, overlay, payload)


def write_html(plan: dict, result, path: str | os.PathLike) -> pathlib.Path:
    """Write the replay of one recorded trial to ``path`` (one self-contained file)."""
    out = pathlib.Path(path)
    out.write_text(trial_html(plan, result), encoding="utf-8")
    return out
