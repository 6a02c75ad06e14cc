"""An lgp-force domain plug-in: press a button on the side of a box (docs/new_domain.md).

It meets ``lgp_force.model.domain.Domain``: ``NAME``, ``SETTINGS``, ``REMOVABLE``, ``MAX_DEPTH``,
``problem(setting, *, without, overrides, seed, distractors)`` and ``default_params()``;
its ``pyproject.toml`` registers it under the entry-point group ``lgp_force.domains``.
"""

from lgp_button.problems import MAX_DEPTH, NAME, REMOVABLE, SETTINGS, problem
from lgp_button.scene import default_params

__all__ = ["MAX_DEPTH", "NAME", "REMOVABLE", "SETTINGS", "default_params", "problem"]
