#!/usr/bin/env python3
"""Worst stack depth of a call tree from GCC's -fcallgraph-info=su output (docs/targets.md).

    stack_depth.py [--callback-in FUNC[,FUNC...]] ROOT[,ROOT...] FILE.ci...

For each ROOT (a function name), prints the largest sum of the frames (the "N bytes" of -fstack-usage,
attached to the call graph's nodes) along any call path from it, and that path. Functions without a
frame size in the given files (the C library's memcpy, expf, sqrtf ...) count as 0 and are listed: their
frames are in the measured high-water mark, not in this bound. Recursion, a dynamic frame or an indirect
call makes the bound unknown: the script says so and exits with status 1, except an indirect call inside a
function named by --callback-in, which is taken to be a callback the caller supplies (the solver's
opt.clock_us): it is listed, and the callback's own frames add to the bound printed."""
import re
import sys

NODE = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def main():
    args = sys.argv[1:]
    callback_in = set()
    if args and args[0] == "--callback-in":
        if len(args) < 2:
            sys.exit("stack_depth.py: --callback-in needs a function name")
        callback_in = set(args[1].split(","))
        args = args[2:]
    if len(args) < 2:
        sys.exit("usage: stack_depth.py [--callback-in FUNC[,FUNC...]] ROOT[,ROOT...] FILE.ci...")
    frames, kinds, calls = {}, {}, {}
    for path in args[1:]:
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
    unknown, problems, callbacks = set(), [], set()
    memo = {}

    def depth(f, stack):
        if f in stack:
            problems.append("recursion: " + " -> ".join(stack[stack.index(f):] + [f]))
            return 0, [f]
        if f in memo:
            return memo[f]
        if f not in frames:
            if f == "__indirect_call":
                caller = stack[-1].rsplit(":", 1)[-1]
                if caller in callback_in:
                    callbacks.add(caller)
                else:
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
    for root in args[0].split(","):
        title = root if root in frames else short.get(root)
        if title is None:
            sys.exit(f"stack_depth.py: {root} is not among the call graphs' functions")
        d, path = depth(title, [])
        names = [p.rsplit(":", 1)[-1] for p in path]
        print(f"stack_depth: {root}: {d} bytes, via " + " -> ".join(f"{n} ({frames.get(p, 0)})" for n, p in zip(names, path)))
    if unknown:
        print("stack_depth: not in the call graphs (library functions, counted as 0): " + " ".join(sorted(unknown)))
    for c in sorted(callbacks):
        print(f"stack_depth: the caller's callback in {c} is not counted: its frames add to the bound")
    for p in sorted(set(problems)):
        print("stack_depth: bound unknown: " + p)
        status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
