"""The NLP workspace, its solver and the collision model.

Owns: named variables, terms and costs and their IPOPT solve (``solver``: ``NLPWorkspace``,
``compile_nlp``, ``CompiledNLP``, the broad phase ``PairScreen``), the Panda's symbolic
kinematics rebuilt from Pinocchio (``kinematics``), the coal distances as one batched
CasADi Callback (``collision``), the collision rules every NLP applies (``clearance``)
and CasADi Functions evaluated into numpy buffers (``buffered``).

May import: ``lgp_force.errors``, ``lgp_force.inputs``, ``lgp_force.model``.
"""
