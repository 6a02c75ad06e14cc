"""Planning domains (bottle, nut, cutting) and the pick/place/fixturing actions they share.

Each domain package has the same shape: ``scene`` (geometry, masses, materials), ``actions``
(symbolic schemas and the modes each action switches on; pure standard library) and
``problems`` (named settings).
"""
