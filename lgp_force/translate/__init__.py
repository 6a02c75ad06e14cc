"""Translating a skeleton into terms: the only place that knows how a mode becomes
constraints.

Owns: the keyframe NLP of a skeleton (``translator``: one keyframe per action, walking the
skeleton; ``records``: what the walk keeps -- its state, each keyframe's step and record),
and one builder per mode family: ``grasp`` (pick, hold), ``place`` (on a surface, in the
vise), ``fixture`` (the vise's jaws), ``forceful`` (the forceful actions: contact geometry
and both chains through ``lgp_force.physics.chain``), ``approach`` (the approach and
retreat poses).

May import: ``lgp_force.errors``, ``lgp_force.inputs``, ``lgp_force.model``,
``lgp_force.nlp``, ``lgp_force.physics``, ``skeletons``.
"""
