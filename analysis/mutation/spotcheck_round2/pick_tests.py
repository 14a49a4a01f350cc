"""Test files that can see a module: every tests/*.py that imports it, or imports a module
that imports it (one level of indirection), from the tree given."""
import ast, pathlib, sys, json

def modname(root, p):
    rel = p.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)

def imports(root, p, known):
    out = set()
    try:
        tree = ast.parse(p.read_text())
    except SyntaxError:
        return out
    pkg = modname(root, p).rsplit(".", 1)[0] if p.name != "__init__.py" else modname(root, p)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                out.add(a.name)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            out.add(base)
            for a in node.names:
                out.add(f"{base}.{a.name}")
    res = set()
    for m in out:
        # a module import also counts its parents packages' __init__ only if known
        if m in known:
            res.add(m)
    return res

def graph(root):
    root = pathlib.Path(root)
    files = {modname(root, p): p for p in (root / "ftismc_drake").rglob("*.py")}
    known = set(files)
    deps = {m: imports(root, p, known) for m, p in files.items()}
    tests = {p.name: imports(root, p, known) for p in sorted((root / "tests").glob("test_*.py"))}
    # helpers/conftest imports count for every test file
    extra = set()
    for name in ("helpers.py", "conftest.py"):
        if (root / "tests" / name).exists():
            extra |= imports(root, root / "tests" / name, known)
    return deps, tests, extra

def select(root, module):
    deps, tests, extra = graph(root)
    importers = {m for m, d in deps.items() if module in d}
    direct = [t for t, d in tests.items() if module in d]
    indirect = [t for t, d in tests.items() if t not in direct and (d & importers)]
    return direct, indirect

if __name__ == "__main__":
    root, module = sys.argv[1], sys.argv[2]
    print(json.dumps(select(root, module)))
