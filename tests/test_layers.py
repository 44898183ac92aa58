"""The house as its layer diagram (docs/engines.md, "Layers"): every module of the kit belongs to
one layer, imports only from its own layer or below, and no import circle exists, counting the
imports inside functions (the lazy ones) too.  A new module must be given its layer here.

    0 foundation  postprocess.* (imports nothing of the kit), shpbkit.errors, validation, kinds, criterion,
                  native (the compiled libraries' cache and build)
    1 core        parameters, tables, cases, calibration, the model, packings as data, stability, fingerprint
    2 engines     the contract, registry, launcher, child, messages, recording, result writing,
                  and each engine's folder (yade_scripts/, liggghts_inputs/)
    3 batch       sweep planning and resume, executors
    4 studies     reproduction, resolution, cross-check, calibration runs, benchmarks, sensitivity
    5 cli         the command line
"""
import ast
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FOLDERS = ("shpbkit", "postprocess", "yade_scripts", "liggghts_inputs")

LAYERS = [
    ("foundation", ("postprocess", "postprocess.*", "shpbkit.errors", "shpbkit.validation", "shpbkit.kinds",
                    "shpbkit.criterion", "shpbkit.native")),
    ("core", ("shpbkit", "shpbkit.params", "shpbkit.table", "shpbkit.cases", "shpbkit.calibration", "shpbkit.model",
              "shpbkit.packing", "shpbkit.stability", "shpbkit.fingerprint")),
    ("engines", ("shpbkit.engines", "shpbkit.engines.*", "shpbkit.recording", "shpbkit.results", "yade_scripts",
                 "yade_scripts.*", "liggghts_inputs", "liggghts_inputs.*")),
    ("batch", ("shpbkit.sweep", "shpbkit.executors")),
    ("studies", ("shpbkit.reproduce", "shpbkit.resolution", "shpbkit.crosscheck", "shpbkit.calibrate",
                 "shpbkit.bench", "shpbkit.sensitivity")),
    ("cli", ("shpbkit.cli", "shpbkit.__main__")),
]


def layer_of(mod):
    best = None
    for k, (_, pats) in enumerate(LAYERS):
        for p in pats:
            if mod == p or (p.endswith(".*") and mod.startswith(p[:-1])):
                exact = not p.endswith(".*")
                if best is None or exact:
                    best = k
    return best


def modules(root=ROOT):
    out = {}
    for top in FOLDERS:
        for d, _, names in os.walk(os.path.join(root, top)):
            for n in names:
                if n.endswith(".py"):
                    rel = os.path.relpath(os.path.join(d, n), root)[:-3].replace(os.sep, ".")
                    out[rel[:-len(".__init__")] if rel.endswith(".__init__") else rel] = os.path.join(d, n)
    return out


def imports(mods):
    """{module: {kit modules it imports}}: every import statement, at any depth (inside functions
    too), relative ones resolved; ``from pkg import sub`` counts as importing pkg.sub."""
    graph = {}
    for m, path in mods.items():
        tree = ast.parse(open(path, encoding="utf-8").read(), filename=path)
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name in mods}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = m.split(".")
                    keep = len(base) - node.level + (1 if path.endswith("__init__.py") else 0)
                    tgt = ".".join(base[:keep] + ([node.module] if node.module else []))
                else:
                    tgt = node.module
                subs = [f"{tgt}.{a.name}" for a in node.names if f"{tgt}.{a.name}" in mods]
                if len(subs) == len(node.names):
                    deps |= set(subs)
                elif tgt in mods:
                    deps |= {tgt, *subs}
        deps.discard(m)
        graph[m] = deps
    return graph


def cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_checker_sees_lazy_relative_and_package_imports(tmp_path):
    """Would the checks below pass vacuously?  A toy tree with a lazy circle and an upward import."""
    for d in ("shpbkit", "postprocess"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "__init__.py").write_text("")
    (tmp_path / "shpbkit" / "model.py").write_text("def f():\n    from . import sweep\n")
    (tmp_path / "shpbkit" / "sweep.py").write_text("from shpbkit.model import f\n")
    (tmp_path / "postprocess" / "a.py").write_text("def g():\n    from shpbkit import params\n")
    (tmp_path / "shpbkit" / "params.py").write_text("")
    g = imports(modules(str(tmp_path)))
    assert g["shpbkit.model"] == {"shpbkit.sweep"} and g["postprocess.a"] == {"shpbkit.params"}
    assert cycles(g) == [["shpbkit.model", "shpbkit.sweep"]]
    assert layer_of("postprocess.a") < layer_of("shpbkit.params")


def test_every_module_has_a_layer():
    assert [m for m in modules() if layer_of(m) is None] == []


def test_no_import_goes_up_a_layer():
    g = imports(modules())
    up = sorted(f"{m} ({LAYERS[layer_of(m)][0]}) imports {d} ({LAYERS[layer_of(d)][0]})"
                for m, deps in g.items() for d in deps if layer_of(d) > layer_of(m))
    assert up == []


def test_no_import_circle():
    assert cycles(imports(modules())) == []
