#!/usr/bin/env python3
"""File-level dependency graph of lib/: #include lines, and which object's
undefined symbols another object of lib/ defines (nm). Prints the graph per
folder and fails on a cycle between files or on a dependency from a lower
folder into a higher one (LAYERS below), unless listed in the allow-list.

usage: check_layers.py [--build build/release] [--allow scripts/layers.allow]
"""
import argparse
import os
import re
import subprocess
import sys

# Lowest first. A file may depend on files of its own folder and of folders
# listed before it; folders in one tuple are peers that must not depend on
# each other. io sits above the computations because the weight files'
# sidecar embeds the cage and quality reports, and nothing in the engine
# reads or writes files itself; cl runs the methods of coords on a device
# and falls back to them. include/ (the public header) is beside every layer
# and tools/ holds build-time programs, not library code.
LAYERS = [("core",), ("geom",), ("coords", "plane"), ("io", "cl"), ("methods",)]
OUTSIDE = ("include", "tools")
RANK = {f: i for i, group in enumerate(LAYERS) for f in group}

INCLUDE = re.compile(r'^\s*#\s*include\s*"([^"]+)"', re.M)


def lib_files(root):
    out = []
    for d, _, names in os.walk(os.path.join(root, "lib")):
        for n in names:
            rel = os.path.relpath(os.path.join(d, n), root)
            if n.endswith((".c", ".h")) and folder(rel) not in OUTSIDE:
                out.append(rel)
    return sorted(out)


def folder(path):
    parts = path.split("/")
    return parts[1] if len(parts) > 2 else "."


def resolve(root, src, inc):
    """The lib/ file an #include "inc" in src names (as -Ilib/include -Ilib)."""
    for base in (os.path.dirname(src), "lib/include", "lib"):
        cand = os.path.normpath(os.path.join(base, inc))
        if os.path.isfile(os.path.join(root, cand)):
            return cand
    return None


def include_edges(root, files):
    edges = set()
    for f in files:
        with open(os.path.join(root, f), encoding="utf-8", errors="replace") as fh:
            for inc in INCLUDE.findall(fh.read()):
                t = resolve(root, f, inc)
                if t and t != f and t.startswith("lib/"):
                    edges.add((f, t, "include"))
    return edges


def nm(obj):
    res = subprocess.run(["nm", "-P", obj], capture_output=True, text=True, check=True)
    defined, undefined = set(), set()
    for line in res.stdout.splitlines():
        parts = line.split()
        if len(parts) < 2:
            continue
        name, kind = parts[0], parts[1]
        if kind == "U":
            undefined.add(name)
        elif kind in "TDBRCGSVWiu":  # global definitions (i: GNU ifunc); statics are lowercase
            defined.add(name)
    return defined, undefined


def symbol_edges(root, build, files):
    objs = {}
    for f in files:
        if f.endswith(".c"):
            o = os.path.join(root, build, f[:-2] + ".o")
            if os.path.isfile(o):
                objs[f] = o
    if not objs:
        sys.exit("check_layers: no objects under %s/lib (build first)" % build)
    owner, needs = {}, {}
    for f, o in objs.items():
        d, u = nm(o)
        for s in d:
            owner.setdefault(s, f)
        needs[f] = u
    edges = set()
    for f, syms in needs.items():
        for s in syms:
            t = owner.get(s)
            if t and t != f:
                edges.add((f, t, s))
    missing = [f for f in files if f.endswith(".c") and f not in objs]
    return edges, missing


def sccs(nodes, adj):
    """Tarjan's strongly connected components (iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]
    for v0 in nodes:
        if v0 in index:
            continue
        work = [(v0, iter(sorted(adj.get(v0, ()))))]
        index[v0] = low[v0] = counter[0]
        counter[0] += 1
        stack.append(v0)
        on.add(v0)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter[0]
                    counter[0] += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(adj.get(nxt, ())))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def load_allow(path):
    allow = set()
    if path and os.path.isfile(path):
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                line = line.split("#", 1)[0].strip()
                if line:
                    a, _, b = line.partition("->")
                    allow.add((a.strip(), b.strip()))
    return allow


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    ap.add_argument("--build", default="build/release")
    ap.add_argument("--allow", default=None)
    ap.add_argument("-q", "--quiet", action="store_true", help="print problems only")
    a = ap.parse_args()
    root = a.root
    allow = load_allow(a.allow or os.path.join(root, "scripts", "layers.allow"))
    files = lib_files(root)
    inc = include_edges(root, files)
    sym, missing = symbol_edges(root, a.build, files)
    # file -> file, with the reasons (header names or symbols)
    why = {}
    for s, t, r in inc | sym:
        why.setdefault((s, t), set()).add(r)
    adj = {}
    for (s, t) in why:
        adj.setdefault(s, set()).add(t)

    problems = []
    for f in missing:
        problems.append("no object for %s under %s (stale build?)" % (f, a.build))
    for f in files:
        if folder(f) not in RANK:
            problems.append("%s: folder '%s' has no place in LAYERS" % (f, folder(f)))

    if not a.quiet:
        by_folder = {}
        for (s, t) in sorted(why):
            by_folder.setdefault(folder(s), []).append((s, t))
        for fo in sorted(by_folder, key=lambda x: (RANK.get(x, -1), x)):
            print("lib/%s:" % fo)
            for s, t in by_folder[fo]:
                r = sorted(why[(s, t)])
                shown = ", ".join(r[:4]) + (", ..." if len(r) > 4 else "")
                print("  %-28s -> %-30s %s" % (s[4:], t[4:], shown))

    allowed_used = set()
    for (s, t), r in sorted(why.items()):
        fs, ft = folder(s), folder(t)
        if fs in RANK and ft in RANK and fs != ft and RANK[ft] >= RANK[fs]:
            if (s, t) in allow:
                allowed_used.add((s, t))
                continue
            problems.append("upward: %s (%s) -> %s (%s): %s"
                            % (s, fs, t, ft, ", ".join(sorted(r))))
    # Cycles, ignoring allowed edges.
    adj2 = {}
    for (s, t) in why:
        if (s, t) in allow:
            allowed_used.add((s, t))
            continue
        adj2.setdefault(s, set()).add(t)
    for comp in sccs(files, adj2):
        cyc = [(s, t) for (s, t) in why if s in comp and t in comp and (s, t) not in allow]
        problems.append("cycle between %s: %s" % (
            ", ".join(comp),
            "; ".join("%s -> %s (%s)" % (s, t, ", ".join(sorted(why[(s, t)])))
                      for s, t in sorted(cyc))))
    for e in sorted(allow - allowed_used):
        problems.append("allow-list entry %s -> %s is no longer needed: remove it" % e)

    for p in problems:
        print("check-layers: " + p, file=sys.stderr)
    if problems:
        print("check-layers: %d problem(s)" % len(problems), file=sys.stderr)
        return 1
    print("check-layers: %d files, %d dependencies, no cycles, no upward calls"
          % (len(files), len(why)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
