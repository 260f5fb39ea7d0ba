"""``aiea run``'s settings flags, derived from RunConfig's tree: one flag per field, nothing spelled twice.

A top-level field ``pop_size`` is ``--pop-size``; a field of the ``ppo`` part, ``learning_rate``,
is ``--ppo-learning-rate``. Each flag's help is the field's description and default; a choice
field (an enum in the model's JSON schema) gets argparse's choices. A flag left out leaves the field to the preset
(``--preset``) or to RunConfig's default, so a default lives only in the model. Values go to
pydantic as text (``4``, ``2.5e-4``, ``true``; a tuple as ``64,64``; ``none`` for an optional).
"""

from __future__ import annotations

import argparse
import typing
from typing import Any

from pydantic import BaseModel
from pydantic.fields import FieldInfo

# Fields with flags of their own (spelled in parser.py): the task is required, the algorithm is
# taken in any case with a suggestion, the audit is a comma list; the nested part has its own flags.
OWN_FLAGS = ("task", "algorithm", "audit", "ppo")
NESTED = {"ppo": "ppo"}  # part -> flag prefix


def _flag(name: str, prefix: str | None = None) -> str:
    return "--" + (f"{prefix}-" if prefix else "") + name.replace("_", "-")


def _shown_default(info: FieldInfo) -> str:
    if info.default_factory is not None:
        return "see its fields"
    d = info.default
    if d is None:
        return "none"
    if isinstance(d, tuple):
        return ",".join(str(x) for x in d)
    return str(d).lower() if isinstance(d, bool) else str(d)


def _metavar(info: FieldInfo) -> str:
    a = info.annotation
    if a is bool:
        return "true|false"
    if typing.get_origin(a) is tuple:
        return "N,N"
    return {int: "N", float: "X", str: "TEXT"}.get(a) or ("N|none" if a == int | None else
                                                        "X|none" if a == float | None else "TEXT")


def _help(info: FieldInfo) -> str:
    text = (info.description or "").split("; a stored config without")[0]  # the manifest note is not for users
    if "default" in text:  # the description says what its default means (e.g. the task's budget)
        return text
    return f"{text} (default {_shown_default(info)})".strip()


def _enums(model: type[BaseModel]) -> dict[str, list[str]]:
    """Each field's allowed values as the model's JSON schema lists them (a Literal's, or a
    registry-checked name's, whose enum is the registry read now), read once per model."""
    out = {}
    for name, prop in model.model_json_schema()["properties"].items():
        enum = prop.get("enum") or next((a["enum"] for a in prop.get("anyOf", ()) if "enum" in a), None)
        if enum:
            out[name] = [str(v) for v in enum]
    return out


def _add(parser, flag: str, dest: str, info: FieldInfo, choices: list[str] | None) -> None:
    parser.add_argument(flag, dest=dest, default=None, choices=choices,
                        metavar=None if choices else _metavar(info), help=_help(info))


def add_config_flags(parser: argparse.ArgumentParser, model: type[BaseModel]) -> None:
    """A flag for every field of ``model`` but OWN_FLAGS, and one per field of each nested part."""
    enums = _enums(model)
    for name, info in model.model_fields.items():
        if name not in OWN_FLAGS:
            _add(parser, _flag(name), name, info, enums.get(name))
    for part, prefix in NESTED.items():
        sub = model.model_fields[part].annotation
        group = parser.add_argument_group(f"{part} settings", f"RunConfig.{part}: {sub.__doc__.strip()}")
        sub_enums = _enums(sub)
        for name, info in sub.model_fields.items():
            _add(group, _flag(name, prefix), f"{part}.{name}", info, sub_enums.get(name))


def _value(text: str, info: FieldInfo) -> Any:
    """A flag's text as pydantic takes it: tuples split at commas, ``none`` for an optional field."""
    if text.strip().lower() in ("none", "null") and type(None) in typing.get_args(info.annotation):
        return None
    origin = typing.get_origin(info.annotation)
    if origin is tuple:
        return tuple(x.strip() for x in text.split(",") if x.strip())
    return text


def given_fields(args: argparse.Namespace, model: type[BaseModel]) -> dict:
    """The fields of ``model`` whose flags were given, nested parts as dicts (for ``model(**...)``)."""
    out: dict = {}
    for name, info in model.model_fields.items():
        if name in OWN_FLAGS:
            continue
        text = getattr(args, name, None)
        if text is not None:
            out[name] = _value(text, info)
    for part in NESTED:
        sub = model.model_fields[part].annotation
        given = {name: _value(text, info) for name, info in sub.model_fields.items()
                 if (text := getattr(args, f"{part}.{name}", None)) is not None}
        if given:
            out[part] = given
    return out


def flag_of(loc: tuple) -> str:
    """The flag a pydantic error location points at: ("ppo", "learning_rate") -> --ppo-learning-rate."""
    names = [str(x) for x in loc if not isinstance(x, int)]
    if len(names) >= 2 and names[0] in NESTED:
        return _flag(names[1], NESTED[names[0]])
    return _flag(names[0]) if names else "config"
