"""The package modules a DVC stage's command imports, from the import graph (ast), and the ones
its `deps` in dvc.yaml do not cover.

A stage's command is `python stages/X.py ...`; the script imports `stages/_run.py`, which calls
the `uniclothdiff` verb X. Of `uniclothdiff/cli.py` only what that verb runs counts: the
module-level imports, `main`, `build_parser`, `_write_timing`, the verb's `cmd_*` function and
the module functions they call (not the other verbs' `cmd_*`, which `build_parser` only names).
Every other module counts whole: each import statement in it, also one inside a function, and the
`__init__.py` of every package on the way. A model kind's module is imported on use
(`registry.kind_module`): a train verb `train_K` loads kind K's module only, any other verb that calls
kind_module may load every kind's (registry.KINDS).
"""
from __future__ import annotations

import ast
import re
import shlex
from pathlib import Path

PACKAGE = "uniclothdiff"
CLI_ALWAYS = ("main", "build_parser", "_write_timing")


def _module_path(root: Path, name: str) -> Path | None:
    base = root.joinpath(*name.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _module_name(root: Path, path: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports(root: Path, path: Path, nodes) -> set[str]:
    """Absolute names of the package modules the import statements among nodes load."""
    name = _module_name(root, path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == PACKAGE}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != PACKAGE:
                continue
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names if _module_path(root, f"{mod}.{a.name}")}
    return {m for m in out if _module_path(root, m)}


def _with_parents(names: set[str]) -> set[str]:
    return {".".join(n.split(".")[:k]) for n in names for k in range(1, n.count(".") + 2)}


def _cli_imports(root: Path, verb: str) -> set[str]:
    """Package modules that cli.py's verb VERB imports (module level, and the functions it runs)."""
    path = _module_path(root, f"{PACKAGE}.cli")
    tree = ast.parse(path.read_text())
    funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    verb_func = f"cmd_{verb.replace('-', '_')}"
    if verb_func not in funcs and verb.startswith("train_"):
        verb_func = "cmd_train"  # one function trains every kind (the verb's kind is in its defaults)
    todo, seen = [*CLI_ALWAYS, verb_func], set()
    while todo:
        f = todo.pop()
        if f in seen or f not in funcs:
            continue
        seen.add(f)
        todo += [n.id for n in ast.walk(funcs[f]) if isinstance(n, ast.Name) and n.id in funcs
                 and not (n.id.startswith("cmd_") and n.id != verb_func)]  # build_parser names every verb
    nodes = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    nodes += [n for f in seen for n in ast.walk(funcs[f])]
    return _imports(root, path, nodes) | {f"{PACKAGE}.cli"}


def _calls_kind_module(tree) -> bool:
    return any(isinstance(n, ast.Call) and getattr(n.func, "id", getattr(n.func, "attr", None)) == "kind_module"
               for n in ast.walk(tree))


def _kind_modules(verb: str) -> set[str]:
    """The kind modules kind_module may load in `uniclothdiff VERB`."""
    from uniclothdiff.registry import KINDS

    mine = [k for k in KINDS.values() if verb == f"train_{k.name}"]
    return {k.module_name for k in (mine or KINDS.values())}


def package_modules(root: Path, verb: str) -> set[Path]:
    """Files (relative to root) of every package module that `uniclothdiff VERB` imports."""
    todo, seen = list(_with_parents(_cli_imports(root, verb))), set()
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        if m == f"{PACKAGE}.cli":
            continue  # counted by the verb only
        path = _module_path(root, m)
        tree = ast.parse(path.read_text())
        todo += list(_with_parents(_imports(root, path, ast.walk(tree))))
        if _calls_kind_module(tree):
            todo += list(_with_parents(_kind_modules(verb)))
    return {_module_path(root, m).relative_to(root) for m in seen}


def stage_files(root: Path, cmd: str) -> tuple[str, set[Path]]:
    """(verb, files) of a stage command `python stages/X.py ...`: the script, the local modules it
    imports (stages/_run.py) and every package module of its verb."""
    argv = shlex.split(cmd)
    script = next(a for a in argv if a.startswith("stages/") and a.endswith(".py"))
    text = (root / script).read_text()
    verb = re.search(r'run\("([\w\-]+)"\)', text).group(1)
    local = {Path("stages") / f"{n}.py" for n in _local_imports(text) if (root / "stages" / f"{n}.py").is_file()}
    return verb, {Path(script), *local, *package_modules(root, verb)}


def _local_imports(text: str) -> set[str]:
    names = set()
    for n in ast.walk(ast.parse(text)):
        if isinstance(n, ast.ImportFrom) and n.module and not n.level:
            names.add(n.module)
        elif isinstance(n, ast.Import):
            names |= {a.name for a in n.names}
    return names


def _covered(path: Path, deps: list[str]) -> bool:
    return any(path == Path(d) or Path(d) in path.parents for d in deps)


def uncovered(root: Path, stages: dict[str, tuple[str, list[str]]]) -> dict[str, list[str]]:
    """{stage: code files it imports that none of its deps covers} over {stage: (cmd, deps)}."""
    out = {}
    for name, (cmd, deps) in stages.items():
        _, files = stage_files(root, cmd)
        missing = sorted(str(f) for f in files if not _covered(f, deps))
        if missing:
            out[name] = missing
    return out


def unused(root: Path, stages: dict[str, tuple[str, list[str]]]) -> dict[str, list[str]]:
    """{stage: code deps (under stages/ or the package) that cover no file the stage imports}."""
    out = {}
    for name, (cmd, deps) in stages.items():
        _, files = stage_files(root, cmd)
        code = [d for d in deps if d.split("/")[0] in ("stages", PACKAGE)]
        stale = [d for d in code if not any(_covered(f, [d]) for f in files)]
        if stale:
            out[name] = stale
    return out


def code_deps(root: Path, cmd: str) -> list[str]:
    """The code deps a stage command should list: its files, a package folder in place of its files where it
    imports every module of that folder (and of the folders below it). What dvc.yaml's deps should say."""
    _, files = stage_files(root, cmd)
    files = {Path(f) for f in files}

    def whole(folder: Path) -> bool:
        return all(p.relative_to(root) in files for p in (root / folder).rglob("*.py"))

    out = set()
    for f in files:
        top = f
        for parent in f.parents:
            if parent.parts[:1] != (PACKAGE,) or parent == Path(PACKAGE) or not whole(parent):
                break
            top = parent
        out.add(top)
    return sorted(str(p) for p in out)
