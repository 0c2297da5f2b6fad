"""The package's import graph, read from the source: no package imports
one above it in the layer order of docs/architecture.md, and no module
imports itself back through others (no circles)."""

import ast
from pathlib import Path
import unittest

CELL = Path(__file__).resolve().parents[2] / "cell"
# Lowest first; a package may import only those of a lower rank.
RANKS = {"core": 0, "robot": 1, "human": 2, "perception": 3, "control": 4,
         "task": 5, "logs": 6, "assembly": 7, "experiments": 8,
         "realtime": 8, "cli": 9}


def module_name(path):
    parts = path.relative_to(CELL.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path):
    """The cell modules a source file imports, anywhere in it."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and \
                node.module.startswith("cell"):
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names
                         if a.name.startswith("cell"))
    return found


class TestImportGraph(unittest.TestCase):
    def setUp(self):
        self.modules = {module_name(p): p for p in CELL.rglob("*.py")}
        self.graph = {name: {m for m in imports(path) if m in self.modules
                             and m != name}
                      for name, path in self.modules.items()}

    def test_every_package_has_a_rank(self):
        packages = {name.split(".")[1] for name in self.modules
                    if name.count(".") >= 1}
        self.assertEqual(packages, set(RANKS))

    def test_no_import_from_a_higher_layer(self):
        upward = []
        for name, targets in self.graph.items():
            if name == "cell":
                continue
            rank = RANKS[name.split(".")[1]]
            for target in targets:
                if target != "cell" and \
                        RANKS[target.split(".")[1]] > rank:
                    upward.append(f"{name} -> {target}")
        self.assertEqual(upward, [])
        # The graph has edges to check: every layer above core imports.
        self.assertGreater(sum(map(len, self.graph.values())), 100)

    def test_no_circles(self):
        state = {}

        def visit(name, path):
            state[name] = "open"
            for target in sorted(self.graph[name]):
                if state.get(target) == "open":
                    self.fail(" -> ".join(path + [name, target]))
                if target not in state:
                    visit(target, path + [name])
            state[name] = "done"
        for name in sorted(self.graph):
            if name not in state:
                visit(name, [])

    def test_no_module_over_600_lines(self):
        long = {name: len(path.read_text().splitlines())
                for name, path in self.modules.items()
                if len(path.read_text().splitlines()) > 600}
        self.assertEqual(long, {})


if __name__ == "__main__":
    unittest.main()
