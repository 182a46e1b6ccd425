"""The house stays designed (docs/design.md, "Layers"): the project's import graph, imports inside
functions included, has no cycle; each wing imports only wings below it (but a few named exceptions);
an import inside a function is there only to defer an optional heavy dependency; no module outgrows
one concept."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The wings from the bottom up: a module imports its own wing and the ones below it.
LAYERS = ("jdsmc.common", "jdsmc.plants", "jdsmc.laws", "jdsmc.sim", "jdsmc.config", "jdsmc.analysis", "jdsmc.output", "tuning", "jdsmc.cli")
#: Packages that are another name of a wing's modules (the contract's ``jdsmc.vehicles.missile``).
ALIASES = {"jdsmc.vehicles": "jdsmc.plants"}
#: Imports that run back up a layer, each with its reason (at most three).
UPWARD: dict[tuple[str, str], str] = {}
#: Where a project import may sit inside a function: the CLI's command modules, which load the library a
#: command needs when it runs (``jdsmc simulate`` never imports the tuner). Anywhere else an import inside a
#: function defers only an optional or heavy third-party package (matplotlib, scipy, control).
DEFERRED_IN = ("jdsmc.cli",)


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in ("jdsmc", "tuning"):
        for f in (ROOT / pkg).rglob("*.py"):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = f
    return mods


def _imports(mods: dict[str, Path]):
    """``(module, target, line, inside_a_function)`` for every project import."""
    out = []
    for m, f in mods.items():
        base = m.split(".") if f.name == "__init__.py" else m.split(".")[:-1]

        def visit(node, infunc, m=m, base=base):
            for ch in ast.iter_child_nodes(node):
                inside = infunc or isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                if isinstance(ch, ast.Import):
                    targets = [a.name for a in ch.names]
                elif isinstance(ch, ast.ImportFrom):
                    b = ch.module or ""
                    if ch.level:
                        b = ".".join(base[: len(base) - ch.level + 1] + ([b] if b else []))
                    subs = [f"{b}.{a.name}" for a in ch.names]
                    targets = subs if all(s in mods for s in subs) else [b]
                else:
                    visit(ch, inside)
                    continue
                for t in targets:
                    while t and t not in mods:
                        t = t.rpartition(".")[0]
                    if t and t != m:
                        out.append((m, t, ch.lineno, inside))

        visit(ast.parse(f.read_text(encoding="utf-8")), False)
    return out


def _layer(m: str) -> int:
    for alias, wing in ALIASES.items():
        if m == alias or m.startswith(alias + "."):
            m = wing
    best = -1
    for i, w in enumerate(LAYERS):
        if m == w or m.startswith(w + "."):
            best = i if best < 0 or len(w) > len(LAYERS[best]) else best
    return best


def _cycles(nodes, edges):
    """Strongly connected sets of more than one module (Tarjan), a package's face counted as one of its modules."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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
                comps.append(sorted(comp))

    for v in nodes:
        if v not in index:
            visit(v)
    return comps


def test_the_import_graph_has_no_cycle_counting_imports_inside_functions():
    mods = _modules()
    edges: dict[str, set] = {}
    for m, t, _, _ in _imports(mods):
        if m.startswith("jdsmc.cli") or t.startswith("jdsmc.cli"):
            continue  # the CLI sits on top and loads its command modules by name
        if mods[t].name == "__init__.py" and m.startswith(t + "."):
            continue  # a module reaching its own package's face: the face re-exports it, which is no cycle by itself
        edges.setdefault(m, set()).add(t)
    assert _cycles(sorted(mods), edges) == []


def test_the_cycle_check_sees_a_cycle_made_of_imports_inside_functions():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(["a", "b", "c", "d"], edges) == [["a", "b", "c"]]


def test_every_wing_imports_only_the_wings_below_it():
    up = sorted({(m, t) for m, t, _, _ in _imports(_modules()) if _layer(t) > _layer(m) >= 0 and not t.startswith(m + ".")})
    unexplained = [e for e in up if e not in UPWARD]
    assert unexplained == [] and len(UPWARD) <= 3, unexplained


def test_imports_inside_functions_only_defer_what_is_optional_or_heavy():
    inside = [f"{m} -> {t} (line {ln})" for m, t, ln, fn in _imports(_modules()) if fn and not m.startswith(DEFERRED_IN)]
    assert inside == []


def test_the_layers_name_every_module():
    assert [m for m in _modules() if _layer(m) < 0 and m not in ("jdsmc", "jdsmc._xla_guard", "jdsmc._startup", "jdsmc.scenarios")] == []


def _scenario_params(tree) -> list[tuple[str, int]]:
    """``(function, line)`` of every function with a parameter that is a scenario (named ``scn`` or
    ``scenario``, or annotated ``Scenario``)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            for p in (*a.posonlyargs, *a.args, *a.kwonlyargs):
                if p.arg in ("scn", "scenario") or (p.annotation is not None and "Scenario" in ast.unparse(p.annotation)):
                    out.append((node.name, node.lineno))
                    break
    return out


def test_the_wings_below_the_scenarios_never_take_one():
    """docs/design.md ("Architecture"): the vehicles, the laws, the simulation core and what they stand
    on take what they use (a plant, a law, an experiment's arrays), never a scenario."""
    below = LAYERS[: LAYERS.index("jdsmc.config")]
    found = [f"{m}.{fn} (line {ln})" for m, f in _modules().items() if _layer(m) >= 0 and LAYERS[_layer(m)] in below
             for fn, ln in _scenario_params(ast.parse(f.read_text()))]
    assert found == []
    assert _scenario_params(ast.parse("def f(law, scn): pass\ndef g(x: 'Scenario'): pass\ndef h(plant): pass")) == [("f", 1), ("g", 2)]


def test_the_tuners_descent_takes_its_problem_not_the_scenario():
    """docs/design.md ("Architecture"): below :func:`tuning.tune`, the steps, the restarts and the
    objective's evaluations take a :class:`tuning.objective.Problem` (the law, the arrays, the cost,
    ``[tuning]``); only the conversions take the scenario."""
    conversions = {"tuning.objective": {"objective", "problem", "design_scenario"}}
    mods = _modules()
    found = [f"{m}.{fn} (line {ln})" for m in ("tuning.objective", "tuning.restarts", "tuning.step")
             for fn, ln in _scenario_params(ast.parse(mods[m].read_text())) if fn not in conversions.get(m, ())]
    assert found == []
