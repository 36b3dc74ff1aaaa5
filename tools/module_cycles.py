#!/usr/bin/env python3
"""Fails when a module of a workspace crate imports (via `crate::`) a module that imports it back,
directly or through others. Modules are a crate's top-level `src/*.rs` files and `src/*/`
directories; `lib.rs`/`main.rs` (the re-export roots) and `tests`/`bench` modules are not nodes.

Usage: python3 tools/module_cycles.py [crates-dir]   (exit 1 and the cycle on failure)
"""
import pathlib
import re
import sys

USE = re.compile(r"\bcrate::([a-z_][a-z0-9_]*)")


def top_module(src: pathlib.Path, path: pathlib.Path) -> str | None:
    rel = path.relative_to(src).parts
    name = rel[0][:-3] if rel[0].endswith(".rs") else rel[0]
    return None if name in ("lib", "main", "bin") else name


def graph(src: pathlib.Path) -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {}
    for path in src.rglob("*.rs"):
        module = top_module(src, path)
        if module is None or path.name == "tests.rs" or "tests" in path.parts[len(src.parts):-1]:
            continue
        text = re.sub(r"#\[cfg\(test\)\]\s*mod tests \{.*", "", path.read_text(), flags=re.S)
        targets = {m for m in USE.findall(text) if m != module}
        edges.setdefault(module, set()).update(targets)
    return edges


def cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if nxt not in edges:
                continue  # an item re-exported by the root, not a module
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if state.get(nxt) is None:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if state.get(node) is None:
            found = visit(node)
            if found:
                return found
    return None


def main() -> int:
    crates = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent.parent / "crates")
    bad = 0
    for src in sorted(crates.glob("*/src")):
        found = cycle(graph(src))
        if found:
            print(f"{src.parent.name}: module cycle {' -> '.join(found)}")
            bad += 1
    if not bad:
        print(f"no module cycles in {len(list(crates.glob('*/src')))} crates")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
