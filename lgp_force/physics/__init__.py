"""The physics of contacts and chains, and the statics relaxation.

Owns: wrench algebra and the contact models' maths (``mechanics``, ``frames``), the
forceful chain -- contact models behind one interface, the walker, the fixture from the
object's state, the friction factory (``chain``) --, the chance-constrained friction
(``robust``), and the relaxation that proves a skeleton infeasible with a conic
certificate (``relaxation``, ``conic``, ``placement``).

May import: ``lgp_force.errors``, ``lgp_force.inputs``, ``lgp_force.model``,
``lgp_force.nlp``.
"""
