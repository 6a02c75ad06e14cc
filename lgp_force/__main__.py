"""``python -m lgp_force``: the command line (``lgp_force.output.cli``)."""

from lgp_force.output.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
