"""The package's layout: subpackages that read as the pipeline, imports that point one way.

Run as a script (``python tests/test_layout.py``) it prints the subpackages, what each may
import and the longest functions, and exits 1 on an upward import, a circle or a private
name imported across subpackages; as a test it asserts the same.

The units (each subpackage's docstring says what it owns and may import):

    errors, inputs  the input contract's leaf modules (every unit may import them)
    model           what a problem is and what a solve returns
    check           the independent check (model only: never the planner's code)
    sim             execution in a physics simulator (model and check only)
    nlp             the NLP workspace, solver and collision model
    physics         contacts, chains, the statics relaxation
    translate       skeleton -> terms
    motion          motions and timing
    planners        the LGP planner and the sampling baseline
    output          command line, replay, benchmark sweeps
    (root)          ``lgp_force/__init__`` and ``__main__``: the public facade (its names
                    imported on first use: the command line may call it)

plus the top-level ``skeletons`` package (the discrete search, importing nothing of
``lgp_force``) and the domains (data, importing ``lgp_force.model``).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "lgp_force"

LEAVES = {"errors", "inputs"}
#: unit -> the units it may import (besides itself and the leaves)
ALLOWED = {
    "errors": set(),
    "inputs": {"errors"},
    "model": set(),
    "check": {"model"},
    "sim": {"model", "check"},
    "nlp": {"model"},
    "physics": {"model", "nlp"},
    "translate": {"model", "nlp", "physics"},
    "motion": {"model", "check", "nlp", "physics"},
    "planners": {"model", "check", "nlp", "physics", "translate", "motion"},
    # the command line plans through the public facade (``lgp_force.solve``)
    "output": {"model", "check", "sim", "nlp", "physics", "translate", "motion", "planners",
               "(root)"},
    "(root)": {"model", "check", "sim", "nlp", "physics", "translate", "motion", "planners",
               "output"},
}
#: a function longer than this [lines] states in its docstring why it is one unit
LONG = 80
#: how a long function's docstring says why it is one unit
LONG_REASON = "One unit:"


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def unit_of(module: str) -> str:
    """``lgp_force.nlp.solver`` -> ``nlp``; ``lgp_force.errors`` -> ``errors``."""
    parts = module.split(".")
    if parts[0] != "lgp_force":
        return parts[0]
    if len(parts) == 1 or parts[1] == "__main__":
        return "(root)"
    return parts[1]


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(path: Path, module: str) -> list[tuple[str, list[str], int]]:
    """Every ``lgp_force`` import of a module (top-level and inside functions): (target
    module, names imported from it, line)."""
    out = []
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("lgp_force"):
                    out.append((a.name, [], node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = module.split(".")
                base = base if is_pkg else base[:-1]
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("lgp_force"):
                out.append((target, [a.name for a in node.names], node.lineno))
    return out


def resolve(target: str, names: list[str], known: dict) -> list[str]:
    """The modules an import statement reaches: ``from lgp_force.nlp import solver`` is the
    module ``lgp_force.nlp.solver``."""
    subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in known]
    # the package itself only for the names that are not its submodules
    rest = [n for n in names if f"{target}.{n}" not in known]
    return subs + ([target] if rest or not names else [])


def violations() -> list[str]:
    known = modules()
    out = []
    graph: dict[str, set[str]] = {m: set() for m in known}
    for mod, path in known.items():
        unit = unit_of(mod)
        for target, names, line in imports(path, mod):
            for t in resolve(target, names, known):
                tu = unit_of(t)
                graph[mod].add(t) if t in graph else None
                if tu != unit and tu not in LEAVES | ALLOWED.get(unit, set()):
                    out.append(f"{path.relative_to(ROOT)}:{line}: {unit} imports {t} ({tu}): "
                               f"not allowed ({unit} may import "
                               f"{', '.join(sorted(ALLOWED.get(unit, set()))) or 'nothing'})")
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if private and unit_of(target) != unit:
                out.append(f"{path.relative_to(ROOT)}:{line}: imports the private "
                           f"{', '.join(private)} of {target} across subpackages")
    out += [f"import circle: {' -> '.join(c)}" for c in cycles(graph)]
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, comps = {}, {}, [], set(), []
    counter = [0]
    sys.setrecursionlimit(10_000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp) + [sorted(comp)[0]])

    for v in graph:
        if v not in index:
            visit(v)
    return comps


def functions() -> list[tuple[int, str, str, bool]]:
    """Every function and method of the package: (lines, module, qualified name, whether
    its docstring says why it is one unit)."""
    out = []
    for mod, path in modules().items():
        tree = ast.parse(path.read_text())

        def walk(node, prefix, mod=mod):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                    doc = ast.get_docstring(child) or ""
                    out.append((child.end_lineno - child.lineno + 1, mod,
                                prefix + child.name, LONG_REASON in doc))
                    walk(child, prefix + child.name + ".")
                elif isinstance(child, ast.ClassDef):
                    walk(child, prefix + child.name + ".")

        walk(tree, "")
    return sorted(out, reverse=True)


def report() -> str:
    lines = ["units and what each may import (besides itself and errors, inputs):"]
    for unit, allowed in ALLOWED.items():
        lines.append(f"  {unit:10s} -> {', '.join(sorted(allowed)) or '-'}")
    lines.append("the five longest functions:")
    for n, mod, name, reason in functions()[:5]:
        lines.append(f"  {n:4d} lines  {mod}.{name}" + ("  (its docstring says why)"
                                                        if reason else ""))
    return "\n".join(lines)


def test_imports_point_one_way_without_circles_or_private_reach_ins():
    assert not violations(), "\n".join(violations())


def test_every_subpackage_says_what_it_owns_and_may_import():
    for pkg in sorted(p for p in PACKAGE.iterdir() if (p / "__init__.py").exists()):
        doc = ast.get_docstring(ast.parse((pkg / "__init__.py").read_text())) or ""
        assert "Owns:" in doc and "May import:" in doc, pkg.name
        assert pkg.name in ALLOWED, f"{pkg.name}: a subpackage the layout does not know"


def test_skeletons_and_domains_stay_below_the_solver():
    """The discrete layer imports nothing of lgp_force; a domain only its model."""
    for path in (ROOT / "skeletons").rglob("*.py"):
        for target, _, line in imports(path, module_name(path)):
            raise AssertionError(f"{path}:{line} imports {target}")
    for path in (ROOT / "domains").rglob("*.py"):
        for target, _, line in imports(path, module_name(path)):
            assert unit_of(target) in {"model", "errors", "inputs"}, f"{path}:{line} {target}"


def test_long_functions_say_why_they_are_one_unit():
    """No function over about 80 lines without a reason in its docstring."""
    long = [f"{mod}.{name} ({n} lines)" for n, mod, name, reason in functions()
            if n > LONG and not reason]
    assert not long, "functions over 80 lines with no reason stated: " + ", ".join(long)


if __name__ == "__main__":
    print(report())
    bad = violations()
    print("\n".join(bad) if bad else "no upward import, circle or private reach-in")
    sys.exit(1 if bad else 0)
