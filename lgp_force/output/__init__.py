"""Output: the command line, the meshcat replays and the benchmark sweeps.

Owns: ``lgp-force`` (``cli``; ``lgp-force simulate``: ``simulate_command``), the plan's
replay and its self-contained HTML (``viz``), one simulated trial replayed as a
self-contained HTML page (``sim_replay``), and benchmark cases as Dask tasks with their
published tables (``sweep``).

May import: anything of ``lgp_force``.
"""
