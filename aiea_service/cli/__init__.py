"""The ``aiea`` command line (contract in docs/contracts.md): the composition root.

``aiea_service`` is the domain and imports neither Ray nor HTTP (fastapi, starlette, uvicorn) nor
``workers``/``api``; this package is the one part of it that may: it wires the domain to the Ray
layer (``workers/``: the default evaluator, the study's run manager) and to the coordinator
(``api/``: ``aiea serve``). The rule is checked by import-linter (pyproject.toml, ``lint-imports``).

- ``parser``: every command, its flags and its help
- ``task_tools``: ``tasks``, ``task-info``, ``replay``, ``render``, ``demo``, ``bench``
- ``run_commands``: ``run``, ``resume``, ``verify``, ``accuracy``, ``report``, ``runs``
- ``progress``: the status line of a run on stderr
- ``export``: ``export`` (a run's best robot as files: body, a*, plain SB3 zip, GIF)
- ``study``: ``study run|status|report|estimate``
- ``serve``: the coordinator
- ``common``: the one-line error, JSON output, the archive check

Heavy libraries (Taichi) are imported only after the input has been validated, so bad
input fails fast with one line and exit status 2.
"""

from __future__ import annotations

import sys

from ..errors import SetupError
from .common import CliError
from .parser import build_parser

__all__ = ["CliError", "build_parser", "main"]


def main(argv: list[str] | None = None) -> int:
    from ..tasks.replay import InputError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.fn(args)
    except (CliError, InputError, SetupError) as exc:
        print(f"aiea: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aiea: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0
