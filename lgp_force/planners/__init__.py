"""How a plan is found: the LGP planner and the sampling baseline.

Owns: the LGP planner -- skeleton search, statics relaxation calls, keyframe templates
and their solves, band verification, plan extraction -- and the long-lived ``Planner``
(``lgp``), and the sampling baseline on the same skeletons, physics and checker
(``sampling``).

May import: every package below it (``model``, ``check``, ``nlp``, ``physics``,
``translate``, ``motion``), ``skeletons``.
"""
