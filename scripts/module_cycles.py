#!/usr/bin/env python3
"""Module dependency cycles inside each crate of the workspace.

Usage: module_cycles.py [ROOT]        (ROOT: the workspace, default: this script's parent's parent)

A crate's modules are the files and folders directly under its src/ (lib.rs and main.rs aside);
module A depends on module B when A's code (its tests and comments left out) names `crate::B`
(`use crate::B::…`, `crate::B::f()`). Inside a folder module (src/X/ with mod.rs), its files are
checked the same way among themselves, by `super::B` and `crate::X::B`. Prints JSON:
  {"crates": {"crates/sim": {"modules": [...], "edges": [[a, b], ...], "cycles": [[a, b, ..., a], ...]}},
   "cycles": N}
and exits 1 when any crate has a cycle. Python's standard library only.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

CRATE_REF = re.compile(r"\bcrate::([a-z_][a-z0-9_]*)")
USE_GROUP = re.compile(r"\buse\s+crate::\{([^;]*)\}", re.S)


def code_of(text: str) -> str:
    """The file without its test module (from `#[cfg(test)]` on) and without comments."""
    cut = text.find("#[cfg(test)]")
    if cut >= 0:
        text = text[:cut]
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line.split("//", 1)[0] for line in text.splitlines())


def modules(src: Path) -> dict[str, list[Path]]:
    """Top-level module name → its source files."""
    out: dict[str, list[Path]] = {}
    for p in sorted(src.iterdir()):
        if p.is_file() and p.suffix == ".rs" and p.stem not in ("lib", "main"):
            out[p.stem] = [p]
        elif p.is_dir() and p.name != "bin" and any(p.rglob("*.rs")):
            out[p.name] = sorted(p.rglob("*.rs"))
    return out


def refs_of(code: str, single: re.Pattern[str], group: re.Pattern[str]) -> set[str]:
    """The module names `code` reaches through `single` paths (`crate::B`) and `group` imports
    (`use crate::{B, C::d}`)."""
    refs = set(single.findall(code))
    for g in group.findall(code):
        for item in g.split(","):
            head = item.strip().split("::")[0].strip()
            if head:
                refs.add(head)
    return refs


def edges_among(
    mods: dict[str, list[Path]], single: re.Pattern[str], group: re.Pattern[str]
) -> set[tuple[str, str]]:
    """(A, B) for each module A whose code names module B by `single` or `group`."""
    edges = set()
    for name, files in mods.items():
        for f in files:
            for r in refs_of(code_of(f.read_text()), single, group):
                if r in mods and r != name:
                    edges.add((name, r))
    return edges


def cycles_of(nodes: list[str], edges: set[tuple[str, str]]) -> list[list[str]]:
    """One cycle through each strongly connected component with more than one module."""
    graph = {n: sorted(b for a, b in edges if a == n) for n in nodes}
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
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

    for n in nodes:
        if n not in index:
            strong(n)
    out = []
    for comp in comps:
        # A shortest cycle from the component's first module, by breadth-first search.
        start = comp[0]
        prev = {start: None}
        queue = [start]
        found = None
        while queue and found is None:
            v = queue.pop(0)
            for w in graph[v]:
                if w == start:
                    found = v
                    break
                if w in comp and w not in prev:
                    prev[w] = v
                    queue.append(w)
        path = [start]
        v = found
        while v is not None and v != start:
            path.append(v)
            v = prev[v]
        path = [start] + list(reversed(path[1:])) + [start]
        out.append(path)
    return out


def sub_edges(folder: Path) -> tuple[list[str], set[tuple[str, str]]]:
    """The submodules of a folder module (mod.rs aside) and their `super::B` / `crate::X::B` edges."""
    files = {p.stem: [p] for p in sorted(folder.glob("*.rs")) if p.stem != "mod"}
    single = re.compile(r"\b(?:super|crate::" + folder.name + r")::([a-z_][a-z0-9_]*)")
    group = re.compile(r"\buse\s+(?:super|crate::" + folder.name + r")::\{([^;]*)\}", re.S)
    return sorted(files), edges_among(files, single, group)


def main(argv: list[str]) -> int:
    root = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parent.parent
    srcs = [root / "src"] + sorted(p / "src" for p in (root / "crates").iterdir() if (p / "src").is_dir())
    report, total = {}, 0
    for src in srcs:
        mods = modules(src)
        edges = edges_among(mods, CRATE_REF, USE_GROUP)
        cyc = cycles_of(sorted(mods), edges)
        total += len(cyc)
        key = str(src.parent.relative_to(root)) or "."
        report[key] = {"modules": sorted(mods), "edges": sorted(map(list, edges)), "cycles": cyc}
        for name, files in sorted(mods.items()):
            folder = src / name
            if folder.is_dir() and (folder / "mod.rs").is_file():
                subs, sedges = sub_edges(folder)
                scyc = cycles_of(subs, sedges)
                total += len(scyc)
                report[f"{key}/{name}"] = {
                    "modules": subs,
                    "edges": sorted(map(list, sedges)),
                    "cycles": scyc,
                }
    json.dump({"crates": report, "cycles": total}, sys.stdout, indent=1)
    print()
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
