"""Output: the command line, the meshcat replay and the benchmark sweeps.

Owns: ``lgp-force`` (``cli``), the plan's replay and its self-contained HTML (``viz``),
and benchmark cases as Dask tasks with their published tables (``sweep``).

May import: anything of ``lgp_force``.
"""
