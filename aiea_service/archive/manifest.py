"""The run manifest (``<run>/manifest.json``): config, status, seeds, code and schema version, times.

The manifest is rewritten whole (temp file + os.replace) on every change, so a reader sees
one consistent version. Status follows a small life cycle (``TRANSITIONS``): a run that
crashed is still ``running`` on disk, and resuming it (``running`` -> ``running``) is how a
new writer takes it over; ``completed`` is final.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import cache
from pathlib import Path
from typing import Any

from .atomic import write_bytes_atomic
from .errors import ArchiveCorruptError, ArchiveError, SchemaError, StatusTransitionError
from .names import check_name
from .schema import READABLE_SCHEMA_VERSIONS, SCHEMA_VERSION

FORMAT = "aiea-run"
RUN_STATUSES = ("pending", "running", "completed", "failed", "cancelled")
TERMINAL = ("completed", "failed", "cancelled")
TRANSITIONS: dict[str, tuple[str, ...]] = {
    "pending": ("running", "failed", "cancelled"),
    "running": ("running", "completed", "failed", "cancelled"),  # running -> running: resumed
    "failed": ("running",),  # resume after a crash or an error
    "cancelled": ("running",),  # resume a run the user stopped
    "completed": (),
}


def utc_now() -> str:
    """Current time as an ISO 8601 UTC string (the manifest's timestamp format)."""
    return datetime.now(UTC).isoformat(timespec="microseconds")


def to_json_object(value: Any, what: str = "config") -> dict[str, Any]:
    """A config (mapping, pydantic model or dataclass) as a plain JSON object; refuses NaN and non-JSON."""
    if hasattr(value, "model_dump"):  # pydantic v2
        value = value.model_dump(mode="json")
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if not isinstance(value, Mapping):
        raise SchemaError(f"{what} must be a JSON object (mapping, pydantic model or dataclass), "
                          f"got {type(value).__name__}")
    try:
        return json.loads(json.dumps(dict(value), allow_nan=False))
    except (TypeError, ValueError) as e:
        raise SchemaError(f"{what} is not JSON-serialisable: {e}") from None


def normalise_seeds(seeds: int | Mapping[str, int] | None, config: Mapping[str, Any]) -> dict[str, int]:
    """Seeds as ``{name: int}``: an int becomes ``{"run": seed}``; None takes ``config["seed"]``."""
    if seeds is None:
        seeds = config.get("seed")
        if seeds is None:
            return {}
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        return {"run": seeds}
    if isinstance(seeds, Mapping) and all(isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool)
                                          for k, v in seeds.items()):
        return dict(seeds)
    raise SchemaError(f"seeds must be an int or a mapping of names to ints, got {seeds!r}")


@cache
def code_version() -> str:
    """``aiea-service <version>`` plus ``+g<commit>[.dirty]`` when the package sits in a git checkout."""
    try:
        from importlib.metadata import version

        base = f"aiea-service {version('aiea-service')}"
    except Exception:  # not installed as a distribution
        base = "aiea-service unknown"
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return base
    return f"{base}+g{sha}" + (".dirty" if dirty else "")


@dataclass
class Manifest:
    """Everything about a run except its evaluations; ``to_json`` is exactly what manifest.json holds."""

    run_id: str
    config: dict[str, Any]
    seeds: dict[str, int]
    code_version: str
    status: str = "pending"
    schema_version: int = SCHEMA_VERSION
    created_at: str = field(default_factory=utc_now)
    updated_at: str = ""
    started_at: str | None = None
    finished_at: str | None = None
    attempts: int = 0  # times the run entered `running` (1 + number of resumes)
    error: str | None = None
    summary: dict[str, Any] | None = None
    history: list[dict[str, Any]] = field(default_factory=list)
    # one entry per finished generation: generation, evals_used, budget, best_reward, at, and
    # batches (evaluation batch files committed by then: orders it among the rows for event streams)
    generations: list[dict[str, Any]] = field(default_factory=list)
    # real evaluations, best reward and its eval id as of the batch files committed when it was written
    # (archive.progress; None in manifests of older writers)
    progress: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if not self.updated_at:
            self.updated_at = self.created_at
        if not self.history:
            self.history = [{"status": self.status, "at": self.created_at}]

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, **dataclasses.asdict(self)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any], source: str = "manifest") -> Manifest:
        """Parse a manifest; refuses other formats, unknown statuses and other schema versions."""
        if not isinstance(data, Mapping) or data.get("format") != FORMAT:
            raise ArchiveCorruptError(f"{source} is not an aiea run manifest (format != {FORMAT!r})")
        version = data.get("schema_version")
        if version not in READABLE_SCHEMA_VERSIONS:  # older versions: new columns read as null
            readable = "/".join(map(str, READABLE_SCHEMA_VERSIONS))
            raise ArchiveError(f"{source} has archive schema version {version!r}; this code reads version "
                               f"{readable} (use the aiea-service version that wrote it)")
        names = {f.name for f in dataclasses.fields(cls)}
        _check_types(data, source)
        try:
            m = cls(**{k: v for k, v in data.items() if k in names})
        except TypeError as e:
            raise ArchiveCorruptError(f"{source} is missing fields: {e}") from None
        if m.status not in RUN_STATUSES:
            raise ArchiveCorruptError(f"{source} has unknown status {m.status!r}")
        check_name(m.run_id, "run id")
        return m

    def transition(self, status: str, *, error: str | None = None,
                   summary: Mapping[str, Any] | None = None) -> Manifest:
        """A copy with the new status (history, times and attempts updated); refuses illegal moves."""
        if status not in RUN_STATUSES:
            raise StatusTransitionError(f"unknown run status {status!r}; use one of {'|'.join(RUN_STATUSES)}")
        if status not in TRANSITIONS[self.status]:
            allowed = "|".join(TRANSITIONS[self.status]) or "nothing (it is final)"
            raise StatusTransitionError(f"run {self.run_id!r} is {self.status}: it can move to {allowed}, "
                                        f"not {status}")
        if status == "failed" and not error:
            raise StatusTransitionError("a failed run needs an error message")
        now = utc_now()
        m = dataclasses.replace(self, status=status, updated_at=now, history=[*self.history])
        entry: dict[str, Any] = {"status": status, "at": now}
        if status == "running":
            m.attempts += 1
            m.started_at = m.started_at or now
            m.finished_at, m.error = None, None
        if status in TERMINAL:
            m.finished_at = now
            m.error = error
            if error:
                entry["error"] = error
        if summary is not None:
            m.summary = to_json_object(summary, "summary")
        m.history.append(entry)
        return m


# The manifest's schema: JSON type(s) of every field (a manifest is data from disk: a wrong type must be
# a clear "damaged" error for that one run, never an exception deep inside a listing).
_STR, _INT, _OBJ, _LIST, _NULL = (str,), (int,), (dict,), (list,), (type(None),)
MANIFEST_SCHEMA: dict[str, tuple[tuple[type, ...], bool]] = {  # field -> (types, required)
    "run_id": (_STR, True), "config": (_OBJ, True), "seeds": (_OBJ, True), "code_version": (_STR, True),
    "status": (_STR, False), "created_at": (_STR, False), "updated_at": (_STR, False),
    "started_at": (_STR + _NULL, False), "finished_at": (_STR + _NULL, False), "attempts": (_INT, False),
    "error": (_STR + _NULL, False), "summary": (_OBJ + _NULL, False), "history": (_LIST, False),
    "generations": (_LIST, False), "progress": (_OBJ + _NULL, False),
}


def _check_types(data: Mapping[str, Any], source: str) -> None:
    for name, (types, required) in MANIFEST_SCHEMA.items():
        if name not in data:
            if required:
                raise ArchiveCorruptError(f"{source} is damaged: field {name!r} is missing")
            continue
        v = data[name]
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            want = " or ".join("null" if t is type(None) else {str: "a string", int: "an integer", dict: "an object",
                                                                list: "a list"}[t] for t in types)
            raise ArchiveCorruptError(f"{source} is damaged: {name!r} should be {want}, not {type(v).__name__}")
    seeds = data["seeds"]
    if not all(isinstance(k, str) and isinstance(x, int) and not isinstance(x, bool) for k, x in seeds.items()):
        raise ArchiveCorruptError(f"{source} is damaged: 'seeds' should map names to integers")
    for name in ("history", "generations"):
        if not all(isinstance(e, dict) for e in data.get(name, [])):
            raise ArchiveCorruptError(f"{source} is damaged: every entry of {name!r} should be an object")
    if "created_at" in data:
        try:
            datetime.fromisoformat(data["created_at"])
        except ValueError:
            raise ArchiveCorruptError(f"{source} is damaged: 'created_at' is not an ISO 8601 time") from None


def manifest_name(path: Path) -> str:
    """``<run>/manifest.json``: how errors name a manifest (no machine path: they may reach API clients)."""
    path = Path(path)
    return f"{path.parent.name}/{path.name}"


MAX_DEPTH = 32  # nesting of a manifest's JSON (a real one is < 6 deep; 2,000 deep broke the recursion limit)
MAX_BYTES = 16 * 1024 * 1024  # a manifest is a few KB; a huge file is not read whole into memory


def transient_os_error(exc: BaseException) -> bool:
    """An OSError about this process or machine right now (no descriptors or memory left, a full disk, an
    interrupted call), not about the file: retry later, never call the run damaged."""
    import errno

    codes = {errno.EMFILE, errno.ENFILE, errno.ENOMEM, errno.ENOBUFS, errno.EAGAIN, errno.EINTR, errno.ENOSPC,
             errno.EDQUOT}
    return isinstance(exc, OSError) and (exc.errno in codes or "Too many open files" in str(exc))


def _depth_ok(data: Any, limit: int) -> bool:
    """Whether ``data`` nests at most ``limit`` containers deep (iterative: no recursion to exhaust)."""
    stack = [(data, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict | list):
            if d > limit:
                return False
            stack.extend((x, d + 1) for x in (v.values() if isinstance(v, dict) else v))
    return True


def read_manifest(path: Path) -> Manifest:
    """Load and check a manifest file (ArchiveCorruptError, naming ``<run>/manifest.json``, if it is damaged).

    Whatever is wrong with the file (garbage, wrong types, nesting deep enough to exhaust the parser's
    recursion, a huge size) is an ArchiveCorruptError. A missing file is FileNotFoundError, and an OSError of
    the moment (:func:`transient_os_error`: no descriptors left, a full disk) is raised as it is, so that
    callers retry instead of calling the run damaged.
    """
    name = manifest_name(path)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise
    except OSError as e:
        if transient_os_error(e):
            raise
        raise ArchiveCorruptError(f"{name} cannot be read: {type(e).__name__}: {e.strerror or e}") from None
    if len(raw) > MAX_BYTES:
        raise ArchiveCorruptError(f"{name} cannot be read: larger than {MAX_BYTES} bytes")
    try:
        data = json.loads(raw)
    except RecursionError:
        raise ArchiveCorruptError(f"{name} cannot be read: nested too deeply") from None
    except (ValueError, TypeError) as e:  # UnicodeDecodeError is a ValueError
        raise ArchiveCorruptError(f"{name} cannot be read: {type(e).__name__}: {e}") from None
    if not _depth_ok(data, MAX_DEPTH):
        raise ArchiveCorruptError(f"{name} is damaged: nested more than {MAX_DEPTH} levels deep")
    try:
        return Manifest.from_json(data, name)
    except ArchiveError:
        raise
    except Exception as e:  # noqa: BLE001 - any other surprise in a file from disk is damage, not a crash
        raise ArchiveCorruptError(f"{name} is damaged: {type(e).__name__}: {e}") from None


def write_manifest(path: Path, manifest: Manifest, tmp_dir: Path | None = None) -> None:
    """Atomically replace the manifest file."""
    try:
        text = json.dumps(manifest.to_json(), indent=2, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise SchemaError(f"manifest of run {manifest.run_id!r} is not JSON-serialisable: {e}") from None
    write_bytes_atomic(Path(path), (text + "\n").encode(), tmp_dir)
