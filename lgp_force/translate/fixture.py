"""The vise modes: close_vise (CLOSE_VISE) and open_vise (OPEN_VISE).

The jaws close on (open off) the object in the vise: while closed they touch it (the
object rests on them as on a support, for the clearance rules) and it is clamped (its
fixture, ``chain.FixtureState.vise``); open jaws stand ``vise.open_width`` apart. A vise
has no decision variables: its grasp frame and jaw force are the scene's.
"""

from __future__ import annotations

from lgp_force.translate.records import Step
from skeletons import ModeKind


def vise_mode(tr, step: Step, mode) -> None:
    """The vise of ``mode`` closed on, or opened off, its object (``tr``: the translator)."""
    w = step.walk
    vise = tr.problem.scene.vise(mode.arg("vise"))
    st = w.objects[mode.arg("obj")]
    jaws = frozenset(part.name for part in vise.closed_parts)
    if mode.kind is ModeKind.CLOSE_VISE:
        w.closed.add(vise.name)
        st.rests_on = st.rests_on | jaws
        st.in_vise = vise.name
        step.rec.contacts.append((vise.name, mode.arg("obj")))
    else:
        w.closed.discard(vise.name)
        st.rests_on = st.rests_on - jaws
        st.in_vise = None
