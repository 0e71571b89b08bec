#!/usr/bin/env python3
"""Checks every #include "dir/..." of fjdem's sources against the layer matrix (README, Layout).

Usage: check_layers.py [ROOT]      exit 0 when every include points down the layers, 1 otherwise
       check_layers.py --self-test  shows that a wrong-way include is caught (exit 0 when it is)
"""
import pathlib
import re
import sys
import tempfile

# What each folder may include (besides itself). The layers, top to bottom:
# apps > calibrate > lab > analysis > io > coupling > core + kernels.
ALLOWED = {
    "apps": {"calibrate", "lab", "analysis", "io", "coupling", "core", "kernels"},
    "calibrate": {"lab", "analysis", "io", "core"},
    "lab": {"analysis", "io", "coupling", "core", "kernels"},
    "analysis": {"core"},
    "io": {"core"},
    "coupling": {"core", "kernels"},
    "core": {"kernels"},
    "kernels": {"core"},
    "bench": {"bench", "apps", "calibrate", "lab", "analysis", "io", "coupling", "core", "kernels"},
    "tests": {"tests", "apps", "calibrate", "lab", "analysis", "io", "coupling", "core", "kernels"},
}
# Kernels sit below the time loop: they use core's data types, never the loop itself.
FORBIDDEN_FILES = {"kernels": {"core/simulation.hpp"}}
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)


def violations(root):
    for folder in ALLOWED:
        for path in sorted((root / folder).rglob("*")):
            if path.suffix not in (".hpp", ".cpp"):
                continue
            text = path.read_text()
            for m in INCLUDE.finditer(text):
                target = m.group(1)
                line = text.count("\n", 0, m.start()) + 1
                where = f"{path.relative_to(root)}:{line}"
                if "/" not in target:
                    yield f'{where}: #include "{target}" names no layer folder: write it as "dir/{target}"'
                    continue
                to = target.split("/")[0]
                if to == folder:
                    continue
                if to not in ALLOWED:
                    yield f'{where}: #include "{target}": {to}/ is not a layer'
                elif to not in ALLOWED[folder]:
                    yield f'{where}: #include "{target}": {folder}/ may not include {to}/ (allowed: {", ".join(sorted(ALLOWED[folder]))})'
                elif target in FORBIDDEN_FILES.get(folder, ()):
                    yield f'{where}: #include "{target}": {folder}/ may not include the time loop'


def self_test():
    """A tree with one include that goes up (kernels/ -> lab/) and one that goes down."""
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        for folder in ALLOWED:
            (root / folder).mkdir()
        (root / "lab" / "laboratory.hpp").write_text('#include "kernels/walls.hpp"\n')
        (root / "kernels" / "walls.hpp").write_text('#include "core/particles.hpp"\n#include "lab/laboratory.hpp"\n')
        found = list(violations(root))
    for v in found:
        print("self-test found:", v)
    ok = len(found) == 1 and "kernels/walls.hpp:2" in found[0] and "may not include lab/" in found[0]
    print("check_layers self-test:", "the wrong-way include is caught" if ok else "FAILED")
    return 0 if ok else 1


def main():
    if sys.argv[1:] == ["--self-test"]:
        return self_test()
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent)
    found = list(violations(root))
    for v in found:
        print(v)
    print(f"check_layers: {len(found)} include(s) against the layers" if found else "check_layers: every include points down the layers")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
