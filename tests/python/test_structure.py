"""The layout rules of the code base, checked on the sources: no file in `crates/*/src` over 800
lines, and no import cycle between the modules of a crate (module `a` naming `crate::b` or a
sibling through `super::`, transitively back to `a`)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CRATES = sorted(p for p in (ROOT / "crates").iterdir() if (p / "src").is_dir())
MAX_LINES = 800


def modules(crate: Path) -> dict[str, str]:
    """Module path (`a::b`) → source, without comments and the `tests` module."""
    src = crate / "src"
    out = {}
    for path in src.rglob("*.rs"):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "mod":
            parts = parts[:-1]
        if parts in (["lib"], ["main"]) or parts[0] == "bin":
            continue
        text = path.read_text()
        text = text.split("#[cfg(test)]\nmod tests")[0]
        text = "\n".join(l for l in text.splitlines() if not l.strip().startswith("//"))
        out["::".join(parts)] = text
    return out


def edges(mods: dict[str, str]) -> dict[str, set[str]]:
    names = set(mods)
    out = {m: set() for m in mods}
    for m, text in mods.items():
        for ref in re.findall(r"crate::([a-z_0-9]+(?:::[a-z_0-9]+)?)", text):
            parts = ref.split("::")
            for k in (2, 1):
                cand = "::".join(parts[:k])
                if cand in names:
                    related = cand == m or cand.startswith(m + "::") or m.startswith(cand + "::")
                    if not related:
                        out[m].add(cand)
                    break
        if "::" in m:
            base = m.rsplit("::", 1)[0]
            for ref in re.findall(r"super::([a-z_0-9]+)", text):
                cand = f"{base}::{ref}"
                if cand in names and cand != m:
                    out[m].add(cand)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    found = []

    def walk(start, node, path):
        for n in sorted(graph.get(node, ())):
            if n == start:
                found.append(path + [start])
            elif n not in path and n > start:
                walk(start, n, path + [n])

    for s in sorted(graph):
        walk(s, s, [s])
    return found


def test_no_source_file_over_800_lines():
    long = []
    for crate in CRATES:
        for path in (crate / "src").rglob("*.rs"):
            n = len(path.read_text().splitlines())
            if n > MAX_LINES:
                long.append(f"{path.relative_to(ROOT)}: {n}")
    assert not long, long


def test_no_import_cycle_between_modules():
    for crate in CRATES:
        found = cycles(edges(modules(crate)))
        assert not found, f"{crate.name}: {[' -> '.join(c) for c in found]}"


def test_the_cycle_check_finds_a_cycle():
    # The checker itself, on a made-up crate: a -> b -> a.
    mods = {"a": "use crate::b::X;", "b": "fn f() { crate::a::g() }", "c": "use crate::a;"}
    assert cycles(edges(mods)) == [["a", "b", "a"]]
