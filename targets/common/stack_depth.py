#!/usr/bin/env python3
"""Worst stack depth of a call tree from GCC's -fcallgraph-info=su output (docs/targets.md).

    stack_depth.py ROOT[,ROOT...] FILE.ci...

For each ROOT (a function name), prints the largest sum of the frames (the "N bytes" of -fstack-usage,
attached to the call graph's nodes) along any call path from it, and that path. Functions without a
frame size in the given files (the C library's memcpy, expf, sqrtf ...) count as 0 and are listed: their
frames are in the measured high-water mark, not in this bound. Recursion, a dynamic frame or an indirect
call makes the bound unknown: the script says so and exits with status 1."""
import re
import sys

NODE = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: stack_depth.py ROOT[,ROOT...] FILE.ci...")
    frames, kinds, calls = {}, {}, {}
    for path in sys.argv[2:]:
        try:
            text = open(path, encoding="utf-8").read()
        except OSError as e:
            sys.exit(f"stack_depth.py: {e}")
        for title, label in NODE.findall(text):
            m = re.search(r"\\n(\d+) bytes \(([a-z,]+)\)", label)
            if m:
                frames[title] = int(m.group(1))
                kinds[title] = m.group(2)
        for src, dst in EDGE.findall(text):
            calls.setdefault(src, []).append(dst)
    if not frames:
        sys.exit("stack_depth.py: no frame sizes in the files (compile with -fcallgraph-info=su)")
    short = {t.rsplit(":", 1)[-1] if ":" in t else t: t for t in frames}
    unknown, problems = set(), []
    memo = {}

    def depth(f, stack):
        if f in stack:
            problems.append("recursion: " + " -> ".join(stack[stack.index(f):] + [f]))
            return 0, [f]
        if f in memo:
            return memo[f]
        if f not in frames:
            if f == "__indirect_call":
                problems.append("indirect call in " + stack[-1])
            unknown.add(f)
            return 0, [f]
        if kinds[f] != "static":
            problems.append(f"{f}: {kinds[f]} frame")
        best, path = 0, []
        for g in calls.get(f, []):
            d, p = depth(g, stack + [f])
            if d > best:
                best, path = d, p
        memo[f] = (frames[f] + best, [f] + path)
        return memo[f]

    status = 0
    for root in sys.argv[1].split(","):
        title = root if root in frames else short.get(root)
        if title is None:
            sys.exit(f"stack_depth.py: {root} is not among the call graphs' functions")
        d, path = depth(title, [])
        names = [p.rsplit(":", 1)[-1] for p in path]
        print(f"stack_depth: {root}: {d} bytes, via " + " -> ".join(f"{n} ({frames.get(p, 0)})" for n, p in zip(names, path)))
    if unknown:
        print("stack_depth: not in the call graphs (library functions, counted as 0): " + " ".join(sorted(unknown)))
    for p in sorted(set(problems)):
        print("stack_depth: bound unknown: " + p)
        status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
