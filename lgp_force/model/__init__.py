"""What a problem is and what a solve returns: the data of the pipeline, no solver code.

Owns: the scene (parts, movables, surfaces, vises: ``scene``, ``geometry``), the physical
parameters with units and friction distributions (``params``), the domain data types
(``tasks``), the Panda (``robot``: its Pinocchio model, collision capsules and hand) and
the shared workcell (``workcell``, ``clutter``), the ``Problem`` and its builder
(``problem``), the names a problem's actions use (``names``), the domain plug-in contract
(``domain``), and the result types: ``Plan`` / ``Status`` and the plan JSON format
(``plan``, ``plan_schema``).

May import: ``lgp_force.errors``, ``lgp_force.inputs`` and ``skeletons`` (nothing of the
solver: no casadi; Pinocchio for the robot model only).
"""
