"""Exports a Diagram's system graph (Graphviz dot, and SVG where the `dot`
program is installed), normalized so that it is the same for every run
and both Drake versions."""

from pathlib import Path
import re
import shutil
import subprocess


def system_graph(diagram, max_depth=1):
    """The Graphviz text of a diagram with stable node ids (renumbered in
    order of appearance) and sorted edges."""
    dot = diagram.GetGraphvizString(max_depth=max_depth)
    ids = {}

    def rename(match):
        number = ids.setdefault(match.group(2), str(len(ids)))
        return match.group(1) + number

    dot = re.sub(r"(digraph _|cluster|\bs)(\d+)", rename, dot)
    lines = dot.splitlines()
    edges = sorted(line for line in lines if "->" in line)
    first = next((i for i, line in enumerate(lines) if "->" in line),
                 len(lines))
    rest = [line for line in lines[first:] if "->" not in line]
    return "\n".join(lines[:first] + edges + rest) + "\n"


def write_graph(diagram, out_dir, name):
    """Writes NAME.dot (always) and NAME.svg (if Graphviz is installed)
    into out_dir; returns the paths written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dot_path = out_dir / f"{name}.dot"
    dot_path.write_text(system_graph(diagram))
    written = [dot_path]
    if shutil.which("dot"):
        svg_path = out_dir / f"{name}.svg"
        subprocess.run(["dot", "-Tsvg", str(dot_path), "-o", str(svg_path)],
                       check=True)
        written.append(svg_path)
    return written
