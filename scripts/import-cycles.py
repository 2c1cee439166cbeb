#!/usr/bin/env python3
"""Import cycles between the library's top-level modules (src/<module>/ or
src/<module>.rs), read from every `use crate::...` line and every inline
`crate::module::` path in src/ (binaries excluded: they sit above it all).
Prints the module graph's edges with one file that makes each, then each
strongly connected set of more than one module; exits 1 if there is one.
Usage: python3 scripts/import-cycles.py [--files]  (--files: the same at file level)."""
import os, re, sys

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
PATH = re.compile(r"\bcrate::([a-z_][a-z0-9_]*)((?:::[a-z_][a-z0-9_]*)*)")
GROUP = re.compile(r"\bcrate::([a-z_][a-z0-9_]*)::\{")


def module_of(rel):
    parts = rel[:-3].split(os.sep)
    return parts[0]


def file_node(rel):
    p = rel[:-3]
    return p[:-4] if p.endswith("/mod") else p


def edges(file_level):
    out = {}
    for root, _, files in os.walk(SRC):
        for f in files:
            if not f.endswith(".rs"):
                continue
            path = os.path.join(root, f)
            rel = os.path.relpath(path, SRC)
            if rel.startswith("bin" + os.sep) or rel == "lib.rs":
                continue
            me = file_node(rel) if file_level else module_of(rel)
            text = open(path, encoding="utf-8").read()
            # Comments are not imports.
            text = re.sub(r"//[^\n]*", "", text)
            for m in PATH.finditer(text):
                if file_level:
                    segs = [m.group(1)] + [s for s in m.group(2).split("::") if s]
                    # the longest prefix that is a file or folder
                    node = m.group(1)
                    for i in range(len(segs), 0, -1):
                        cand = "/".join(segs[:i])
                        if os.path.exists(os.path.join(SRC, cand + ".rs")) or os.path.isdir(os.path.join(SRC, cand)):
                            node = cand
                            break
                    to = node
                else:
                    to = m.group(1)
                if to != me:
                    out.setdefault((me, to), rel)
    return out


def sccs(nodes, adj):
    index, low, stack, on, res, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in adj.get(v, ()):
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
            res.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return [c for c in res if len(c) > 1]


def main():
    file_level = "--files" in sys.argv
    e = edges(file_level)
    adj, nodes = {}, set()
    for (a, b) in e:
        adj.setdefault(a, set()).add(b)
        nodes |= {a, b}
    for (a, b), f in sorted(e.items()):
        print(f"{a} -> {b}  ({f})")
    cyc = sccs(nodes, adj)
    for c in cyc:
        print("cycle: " + " <-> ".join(c))
        for (a, b), f in sorted(e.items()):
            if a in c and b in c:
                print(f"  {a} -> {b}  ({f})")
    if not cyc:
        print("no import cycle")
    sys.exit(1 if cyc else 0)


main()
