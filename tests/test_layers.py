"""The layer rules hold: import-linter's contracts (pyproject.toml) and no import cycle at all."""

import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aiea_service", "workers", "api")


def test_import_contracts_are_kept():
    lint = Path(sys.executable).with_name("lint-imports")
    r = subprocess.run([str(lint), "--no-cache"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0 and " 0 broken" in r.stdout, r.stdout + r.stderr


def test_no_module_imports_itself_through_others():
    """Module level, over all three packages, function-level imports included (annotation-only imports
    under TYPE_CHECKING excluded: they never run)."""
    graph = grimp.build_graph(*PACKAGES, cache_dir=None, exclude_type_checking_imports=True)  # annotations only
    imports = {m: graph.find_modules_directly_imported_by(m) for m in graph.modules}
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in sorted(imports):
        stack = [(start, iter(sorted(imports[start])))]
        if state.get(start):
            continue
        state[start] = 1
        while stack:
            node, todo = stack[-1]
            nxt = next(todo, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                path = [n for n, _ in stack]
                raise AssertionError("import cycle: " + " -> ".join(path[path.index(nxt):] + [nxt]))
            elif not state.get(nxt):
                state[nxt] = 1
                stack.append((nxt, iter(sorted(imports[nxt]))))
