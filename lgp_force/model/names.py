"""The names a problem's actions can use, checked when the problem is built.

A domain declares its data by name: a forceful action's contact is ``grasp``, ``tool`` or a
key of ``DomainData.patches``; an object's grasp is ``DomainData.grasps[obj]``; frames and
parts are named on the ``Movable``; and every friction coefficient a chain needs is the
table key ``friction.<a>.<b>`` of two *materials* (in either order: a pad and the grasped
surface, a patch and the touched face, a footprint and its support, the vise's jaws and
the clamped surface). A name that is missing would otherwise surface mid-planning, as a
traceback. :func:`check_names` walks what the problem's action schemas can instantiate --
over-approximated from the symbolic objects, not the reachable states, so every skeleton
the search can propose is covered -- and raises ``ProblemError`` with one line naming the
missing key and the keys that exist.

What is checked, per schema mode:

* ``EXERT_WRENCH``: every object the contact role can take is ``grasp`` (the task has a
  grasp; pads on its material), ``tool`` (a tool is declared) or a hand patch (patch
  material on the task's face material);
* ``TOOL_WRENCH``: the domain has a tool; a patch-type tool contact has its friction with
  the face; the tool's grasps (``ToolSpec.grasp`` and ``grasp_options``) with the pads;
* every forceful task: its object is a movable with the task frame, the grasp frame and
  the face part; its footprint on every support it can rest on (where it starts, and every
  surface a ``PLACE_ON`` can put it on) has a friction pair; in a vise (``PLACE_IN_VISE``)
  its grasp with the vise's jaws;
* ``GRASP`` / ``HOLD`` / ``GRASP_AS``: every object the role can take has a grasp
  (``grasps`` or the named option) on a frame and part it has, with the pads' friction.
"""

from __future__ import annotations

from lgp_force.errors import ProblemError
from lgp_force.model.tasks import ContactModel

_FORCEFUL = ("EXERT_WRENCH", "TOOL_WRENCH")


def _role_objects(problem, schema, mode, role: str) -> tuple[str, ...]:
    """The objects role ``role`` of ``mode`` (a template of ``schema``) can take."""
    from skeletons.logic import Var

    term = mode.args[mode.kind.role_index(role)]
    if not isinstance(term, Var):
        return (str(term),)
    param = next(p for p in schema.params if p.name == term.name)
    objects = problem.symbolic_problem.objects
    return tuple(dict.fromkeys(o for t in param.types for o in objects.get(t, ())))


class _Checker:
    """One problem's names: each ``need_*`` raises ``ProblemError`` on the first miss."""

    def __init__(self, problem):
        self.problem = problem
        self.params = problem.scene.params
        self.data = problem.data
        self.movables = {m.name: m for m in problem.scene.movables}

    # ------------------------------------------------------------------ primitives
    def friction(self, a: str, b: str, why: str) -> None:
        keys = (f"friction.{a}.{b}", f"friction.{b}.{a}")
        if not any(k in self.params for k in keys):
            have = [k for k in self.params.keys() if k.startswith("friction.")]
            raise ProblemError(f"no friction coefficient {keys[0]} (or {keys[1]}) for {why}; "
                               f"the domain's parameters have {', '.join(have) or 'none'}")

    def movable(self, name: str, why: str):
        if name not in self.movables:
            raise ProblemError(f"{why} names the object {name!r}, which is not a movable of "
                               f"the scene; movables: {', '.join(self.movables) or 'none'}")
        return self.movables[name]

    def frame(self, obj, frame: str, why: str) -> None:
        if frame not in obj.frames:
            raise ProblemError(f"{why} uses the frame {frame!r} of {obj.name!r}, which it does "
                               f"not have; its frames: {', '.join(obj.frames)}")

    def part(self, obj, part: str, why: str) -> None:
        parts = [p.name for p in obj.parts]
        if part and part not in parts:
            raise ProblemError(f"{why} touches the part {part!r}, which {obj.name!r} does not "
                               f"have; its parts: {', '.join(parts)}")

    def grasp(self, spec, why: str) -> None:
        obj = self.movable(spec.obj, why)
        self.frame(obj, spec.frame, why)
        self.part(obj, spec.part, why)
        self.friction(self.data.gripper.pad_material, spec.material,
                      f"the pads on the {spec.material} of {spec.obj!r} ({why})")

    # --------------------------------------------------------------------- checks
    def task(self, schema_name: str, task) -> None:
        why = f"the task of {schema_name}"
        obj = self.movable(task.obj, why)
        self.frame(obj, task.frame, why)
        self.part(obj, task.face_part, why)
        for support in self.supports(task.obj):
            mat = self.problem.scene.support_material(support)
            self.friction(obj.base_material, mat,
                          f"the {obj.base_material} footprint of {task.obj!r} on {support!r} "
                          f"({schema_name} fixtured by its support)")
        if self.in_vise(task.obj):
            spec = self.grasps_of(task.obj, f"{task.obj!r} in a vise ({schema_name})")
            for vise in self.problem.scene.vises:
                self.friction(vise.jaw_material, spec.material,
                              f"the jaws of {vise.name!r} on {task.obj!r} ({schema_name})")

    def contact(self, schema_name: str, task, contact: str) -> None:
        data = self.data
        why = f"contact {contact!r} of {schema_name}"
        if contact == "grasp":
            if task.grasp is None:
                raise ProblemError(f"{why}: the task on {task.obj!r} declares no grasp "
                                   "(ForcefulTask.grasp); contacts it can take: tool, "
                                   f"{', '.join(data.patches) or 'no hand patch'}")
            self.grasp(task.grasp, why)
        elif contact == "tool":
            self.tool(schema_name, task)
        elif contact in data.patches:
            patch = data.patches[contact]
            self.friction(patch.material, task.face_material,
                          f"the {contact} ({patch.material}) on the {task.face_material} face "
                          f"of {task.obj!r} ({schema_name})")
        else:
            raise ProblemError(f"{why} is no contact of the domain: not 'grasp', 'tool' nor a "
                               f"hand patch; hand patches (DomainData.patches): "
                               f"{', '.join(data.patches) or 'none'}")

    def tool(self, schema_name: str, task) -> None:
        tool = self.data.tool
        if tool is None:
            raise ProblemError(f"{schema_name} acts through a tool, but the domain declares "
                               "none (DomainData.tool)")
        tobj = self.movable(tool.name, f"the tool of {schema_name}")
        for part in tool.contact_parts:
            self.part(tobj, part, f"the tool {tool.name!r}")
        if (task.tool_contact or tool.contact) != ContactModel.RIGID:
            self.friction(tool.material, task.face_material,
                          f"the {tool.name}'s {tool.material} on the {task.face_material} face "
                          f"of {task.obj!r} ({schema_name})")
        self.grasp(tool.grasp, f"the grasp on the tool {tool.name!r}")
        for name, spec in self.data.grasp_options.get(tool.name, {}).items():
            self.grasp(spec, f"the {name} grasp on the tool {tool.name!r}")

    def grasps_of(self, obj: str, why: str):
        if obj not in self.data.grasps:
            raise ProblemError(f"{why}: no grasp of {obj!r} (DomainData.grasps); grasps: "
                               f"{', '.join(self.data.grasps) or 'none'}")
        return self.data.grasps[obj]

    # ------------------------------------------------------- what schemas can reach
    def supports(self, obj: str) -> tuple[str, ...]:
        """Where ``obj`` can rest: its start, and every surface a PLACE_ON can put it on."""
        out = [self.movables[obj].support]
        for schema, mode in self.modes("PLACE_ON"):
            if obj in _role_objects(self.problem, schema, mode, "obj"):
                out += _role_objects(self.problem, schema, mode, "surface")
        vises = {v.name for v in self.problem.scene.vises}
        return tuple(s for s in dict.fromkeys(out) if s not in vises)

    def in_vise(self, obj: str) -> bool:
        """``obj`` can be clamped in a vise: it starts in one, or a PLACE_IN_VISE puts it."""
        vises = {v.name for v in self.problem.scene.vises}
        if not vises:
            return False
        return self.movables[obj].support in vises or any(
            obj in _role_objects(self.problem, s, m, "obj") for s, m in self.modes("PLACE_IN_VISE"))

    def modes(self, kind: str):
        for schema in self.problem.symbolic_domain.schemas:
            for mode in schema.modes:
                if mode.kind.name == kind:
                    yield schema, mode


def check_names(problem) -> None:
    """Every name the problem's action schemas can use exists (module docstring), else
    ``ProblemError`` with one line naming the missing key and the keys that exist."""
    c = _Checker(problem)
    data = problem.data
    for schema in problem.symbolic_domain.schemas:
        for mode in schema.modes:
            kind = mode.kind.name
            if kind in _FORCEFUL:
                objects = _role_objects(problem, schema, mode, "obj")
                if not objects:
                    continue  # nothing to act on in this problem
                task = data.task_for(schema.name)
                c.task(schema.name, task)
                if kind == "TOOL_WRENCH":
                    if _role_objects(problem, schema, mode, "tool"):
                        c.tool(schema.name, task)
                else:
                    for contact in _role_objects(problem, schema, mode, "contact"):
                        c.contact(schema.name, task, contact)
            elif kind in ("GRASP", "HOLD", "GRASP_AS"):
                for obj in _role_objects(problem, schema, mode, "obj"):
                    why = f"{schema.name}({obj})"
                    if kind == "GRASP_AS":
                        options = data.grasp_options.get(obj, {})
                        for g in _role_objects(problem, schema, mode, "grasp"):
                            if g not in options:
                                raise ProblemError(
                                    f"{why}: {obj!r} has no grasp option {g!r} "
                                    f"(DomainData.grasp_options); options: "
                                    f"{', '.join(options) or 'none'}")
                            c.grasp(options[g], f"the {g} grasp of {why}")
                    else:
                        c.grasp(c.grasps_of(obj, why), why)


__all__ = ["check_names"]
