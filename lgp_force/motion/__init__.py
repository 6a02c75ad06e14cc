"""Motions and timing: from keyframes to what the robot runs.

Owns: numeric IK (``ik``), the motion NLP and its settled checks (``paths``), the
rest-to-rest timing of a polyline (``timing``), the executed trajectory of one motion --
a C2 B-spline timed by TOPP-RA (``trajectory``) -- and the schedule that runs both arms
at once and checks the executed plan (``schedule``).

May import: ``lgp_force.errors``, ``lgp_force.inputs``, ``lgp_force.model``,
``lgp_force.check``, ``lgp_force.nlp``, ``lgp_force.physics``.
"""
