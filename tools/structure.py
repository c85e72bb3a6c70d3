#!/usr/bin/env python3
"""Structure figures of the README's layout section, for a checkout at ROOT (default: here).

  python3 tools/structure.py [ROOT] [--list]

- Module import cycles: each source file of core, record, drivers and app is a module; a module
  imports another when its code names that module's path (`use crate::..`, `super::..`,
  `vader_x::..`; a module's own ancestors do not count); test modules (`#[cfg(test)] mod ..` to the
  end of the file) and comments are left out. Cycles are the strongly connected groups.
- `Result<_, String>`: lines outside test modules and comments that hold `Result<.., String>`.
- Text searches in tests: `.contains(`, `.starts_with(` or `.ends_with(` in test code (the test
  folders, benches and examples of every workspace crate, and the test modules of its sources)
  on an error's or a report's words: the receiver is `to_string()` or a name that holds `err`,
  `why`, `fault`, `reason`, `detail`, `refus` or `message`. Searches of a command's standard
  error (`stderr`), the CLI's one-line `error: what failed: why`, are counted apart.

Written in Python because it only reads the source as text: nothing in the build depends on it.
"""
import os
import re
import sys

CRATES = {"core": "vader_core", "record": "vader_record", "drivers": "vader_drivers", "app": "vader_app"}
TEST_MODULE = re.compile(r"#\[cfg\(test\)\]\s*(pub(\(crate\))? )?mod .*", re.S)


def sources(root):
    """(module path, file) for every source file of the crates."""
    for crate, name in CRATES.items():
        src = os.path.join(root, crate, "src")
        for folder, _, files in os.walk(src):
            for f in files:
                if f.endswith(".rs"):
                    rel = os.path.relpath(os.path.join(folder, f), src)[:-3].split(os.sep)
                    if rel[-1] in ("mod", "lib", "main"):
                        rel = rel[:-1]
                    yield tuple([name] + rel), os.path.join(folder, f)


def product_text(path):
    """The file without its test modules, comments and raw strings."""
    s = TEST_MODULE.sub("", open(path).read())
    s = re.sub(r"//[^\n]*", "", s)
    return re.sub(r'r#".*?"#', "", s, flags=re.S)


def cycles(root):
    mods = dict(sources(root))
    paths_in = re.compile(r"\b((?:crate|super|self|vader_\w+)(?:::\w+)+)")
    groups = re.compile(r"use\s+((?:crate|super|self|vader_\w+)(?:::\w+)*)::\{([^;]*)\};", re.S)

    def resolve(path):
        for n in range(len(path), 0, -1):
            if tuple(path[:n]) in mods:
                return tuple(path[:n])
        return None

    edges = {m: set() for m in mods}
    for m, f in mods.items():
        s = product_text(f)
        named = []
        for g in groups.finditer(s):
            prefix = g.group(1).split("::")
            for item in re.sub(r"\{[^}]*\}", "", g.group(2)).split(","):
                item = item.strip().split(" as ")[0]
                if item:
                    named.append(prefix + [i for i in item.split("::") if i])
        named += [t.group(1).split("::") for t in paths_in.finditer(s)]
        for p in named:
            first, rest = p[0], p[1:]
            base = {"crate": [m[0]], "self": list(m), "super": list(m[:-1])}.get(first, [first])
            while rest and rest[0] == "super":
                base, rest = base[:-1], rest[1:]
            r = resolve(base + rest)
            if r and r != m and not (len(r) < len(m) and m[: len(r)] == r):
                edges[m].add(r)
    # Tarjan's strongly connected components.
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted("::".join(x) for x in group))

    for v in mods:
        if v not in index:
            visit(v)
    return found


def string_results(root):
    hits = []
    for _, f in sources(root):
        for i, line in enumerate(product_text(f).split("\n")):
            if re.search(r"Result<[^;]*,\s*String>", line):
                hits.append(f"{os.path.relpath(f, root)}:{i + 1}: {line.strip()}")
    return hits


WORKSPACE = ["core", "record", "drivers", "app", "tests", "testkit"]
SEARCH = re.compile(r"([A-Za-z_]\w*(?:\(\))?)\s*\.\s*(?:contains|starts_with|ends_with)\(")
WORDS = re.compile(r"err|why|fault|reason|detail|refus|message")


def test_texts(root):
    """The test code of every workspace crate: (file, text) for test files, and the test
    modules of source files."""
    for crate in WORKSPACE:
        for folder, _, files in os.walk(os.path.join(root, crate)):
            if os.sep + "target" in folder:
                continue
            for f in files:
                if not f.endswith(".rs"):
                    continue
                path = os.path.join(folder, f)
                rel = os.path.relpath(path, os.path.join(root, crate)).split(os.sep)
                text = open(path).read()
                if rel[0] in ("tests", "benches", "examples") or crate in ("tests", "testkit"):
                    yield path, text
                else:
                    m = TEST_MODULE.search(text)
                    if m:
                        yield path, text[: m.start()].count("\n") * "\n" + m.group(0)


def text_searches(root):
    """(error-text searches, stderr searches), each a list of `file:line: code`."""
    errors, stderr = [], []
    for path, text in test_texts(root):
        text = re.sub(r"//[^\n]*", "", text)
        for m in SEARCH.finditer(text):
            receiver = m.group(1)
            line = text.count("\n", 0, m.start()) + 1
            where = f"{os.path.relpath(path, root)}:{line}: {receiver}"
            if receiver == "stderr":
                stderr.append(where)
            elif receiver == "to_string()" or WORDS.search(receiver.lower()):
                errors.append(where)
    return errors, stderr


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    root = args[0] if args else "."
    found = cycles(root)
    print(f"module cycles: {len(found)}")
    for group in found:
        print("  " + "  ".join(group))
    hits = string_results(root)
    print(f"Result<_, String>: {len(hits)}")
    if "--list" in sys.argv:
        print("\n".join("  " + h for h in hits))
    errors, stderr = text_searches(root)
    print(f"text searches in tests: {len(errors)} of error words, {len(stderr)} of CLI stderr")
    if "--list" in sys.argv:
        print("\n".join("  " + h for h in errors))
