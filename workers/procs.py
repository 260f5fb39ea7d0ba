"""The machine's process tree from /proc (Linux; no psutil): what the scripts that start and stop Ray
nodes (deploy/e2e_local.py, benchmarks/ray_checks.py) use to find and end what a node left."""

from __future__ import annotations

from pathlib import Path


def proc_table() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, command line)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except (OSError, ValueError, IndexError):
            continue
        out[int(d.name)] = (ppid, cmd)
    return out


def descendants(pid: int) -> list[tuple[int, str]]:
    """Every process below ``pid`` (children, theirs, ...), with its command line."""
    table = proc_table()
    kids: dict[int, list[int]] = {}
    for p, (pp, _) in table.items():
        kids.setdefault(pp, []).append(p)
    out, todo = [], [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.append((c, table[c][1]))
            todo.append(c)
    return out
