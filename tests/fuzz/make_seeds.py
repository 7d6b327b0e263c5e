#!/usr/bin/env python3
"""Write the seed corpora of the fuzz targets to tests/fuzz/seeds/<target>/.

Seeds are the example scenes (examples/*.toml) and the string literals of the loader's tests
(fbs-core/tests/load.rs, and fbs-core/tests/anim.rs where present): scene texts (with `format!`
placeholders such as {OBJ} filled in) for `scene`, `lower_render`, `render_tiles` and `animated`, the other strings for `expr` and `combine` (the combine seeds
start with the byte 8: every fixed object name exists). Every expression is also wrapped into a
one-object scene. Run from anywhere: python3 tests/fuzz/make_seeds.py
"""
import hashlib
import pathlib
import re

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent
OUT = HERE / "seeds"

LITERAL = re.compile(r'(format!\(\s*)?"((?:[^"\\]|\\.)*)"', re.S)
ESCAPES = {"n": "\n", "t": "\t", "r": "\r", '"': '"', "\\": "\\", "'": "'", "0": "\0"}


def unescape(s):
    out, i = [], 0
    while i < len(s):
        c = s[i]
        if c != "\\":
            out.append(c)
            i += 1
            continue
        n = s[i + 1]
        if n in ESCAPES:
            out.append(ESCAPES[n])
            i += 2
        elif n == "u":
            j = s.index("}", i)
            out.append(chr(int(s[i + 3 : j], 16)))
            i = j + 1
        elif n == "\n":  # line continuation: skip the newline and leading whitespace
            i += 2
            while i < len(s) and s[i] in " \t\n":
                i += 1
        else:
            out.append(n)
            i += 2
    return "".join(out)


def fill(s, consts):
    s = s.replace("{{", "\0L").replace("}}", "\0R")
    s = re.sub(r"\{(\w+)\}", lambda m: consts.get(m.group(1), "1"), s)
    return s.replace("\0L", "{").replace("\0R", "}")


def main():
    src = "\n".join(
        p.read_text() for p in [ROOT / "fbs-core/tests/load.rs", ROOT / "fbs-core/tests/anim.rs"] if p.exists()
    )
    consts = {}
    for m in re.finditer(r'(?:const|let)\s+(\w+)(?::\s*&str)?\s*=\s*"((?:[^"\\]|\\.)*)"', src):
        consts[m.group(1)] = unescape(m.group(2))
    scenes, exprs = set(), set()
    for m in LITERAL.finditer(src):
        text = unescape(m.group(2))
        if m.group(1):
            text = fill(text, consts)
        if "\n" in text or "=" in text or "[" in text:
            scenes.add(text)
        elif text.strip():
            exprs.add(text)
    for p in sorted((ROOT / "examples").glob("*.toml")):
        scenes.add(p.read_text())
    for e in list(exprs):
        if '"' not in e and "\\" not in e:
            scenes.add(f'[[object]]\nbase = "{e}"\n')
    corpora = {
        "scene": [s.encode() for s in scenes],
        "lower_render": [s.encode() for s in scenes],
        "render_tiles": [s.encode() for s in scenes],
        "animated": [s.encode() for s in scenes],
        "expr": [e.encode() for e in exprs],
        "combine": [b"\x08" + e.encode() for e in exprs],
    }
    for name, seeds in corpora.items():
        d = OUT / name
        d.mkdir(parents=True, exist_ok=True)
        for f in d.iterdir():
            f.unlink()
        for s in seeds:
            (d / hashlib.sha1(s).hexdigest()[:16]).write_bytes(s)
        print(f"{name}: {len(seeds)} seeds")


if __name__ == "__main__":
    main()
