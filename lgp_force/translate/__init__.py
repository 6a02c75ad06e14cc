"""Translating a skeleton into terms: the only place that knows how a mode becomes
constraints.

Owns: the keyframe NLP of a skeleton (``translator``: one keyframe per action, approach
and retreat poses, the forceful chains through ``lgp_force.physics.chain``).

May import: ``lgp_force.errors``, ``lgp_force.inputs``, ``lgp_force.model``,
``lgp_force.nlp``, ``lgp_force.physics``, ``skeletons``.
"""
