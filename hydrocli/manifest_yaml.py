"""Reading a manifest file: bounded, safe YAML that keeps each key's line, errors in one line.

:func:`load_yaml` returns the document and a map key path -> line number; :func:`validation_error`
turns pydantic's first error into a :class:`~hydrocli.errors.ManifestError` naming the file,
the key (with its line) and what is expected.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

from hydrocli.errors import ManifestError

__all__ = [
    "MAX_MANIFEST_BYTES",
    "MAX_YAML_NODES",
    "MAX_YAML_DEPTH",
    "read_bounded",
    "load_yaml",
    "validation_error",
    "pattern_message",
    "nearest_line",
    "key_at",
]

#: Bounds on what a manifest may ask for, so that validation and runs stay fast and in memory.
MAX_MANIFEST_BYTES = 1 << 20
MAX_YAML_NODES = 100_000  # after alias expansion
MAX_YAML_DEPTH = 40


def read_bounded(path: Path) -> str:
    """The manifest's text, reading at most :data:`MAX_MANIFEST_BYTES` (``/dev/zero`` ends)."""
    try:
        if path.is_dir():
            raise ManifestError(path, "", "is a folder (expected a YAML manifest)")
        with open(path, "rb") as f:
            data = f.read(MAX_MANIFEST_BYTES + 1)
    except FileNotFoundError:
        raise ManifestError(path, "", "file not found (expected a YAML manifest)") from None
    except OSError as exc:
        raise ManifestError(path, "", f"cannot read the file ({exc.strerror or exc})") from None
    if len(data) > MAX_MANIFEST_BYTES:
        raise ManifestError(
            path, "", f"larger than {MAX_MANIFEST_BYTES >> 10} KiB (not a manifest)"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ManifestError(path, "", f"not UTF-8 text (byte {exc.start})") from None


#: Text libyaml reads as PyYAML does: printable ASCII, tabs and line ends (PyYAML counts
#: more characters as line breaks, and checks others as unprintable, than libyaml does).
PLAIN_TEXT = re.compile(r"[\t\n\r\x20-\x7e]*")


try:  # libyaml's parser, ~8x faster; PyYAML may be built without it
    from yaml._yaml import CParser
except ImportError:
    CParser = None

if CParser is None:
    FAST_LOADER: type | None = None
else:
    # yaml.CSafeLoader, but with PyYAML's own (Python) composer: the C composer recurses on the
    # C stack, so a deeply nested document would crash the interpreter, not raise RecursionError
    class _FastSafeLoader(Composer, CParser, SafeConstructor, Resolver):  # type: ignore[misc]
        """PyYAML's safe loader on libyaml's parser, with PyYAML's composer."""

        def __init__(self, stream: str):
            CParser.__init__(self, stream)
            Composer.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)

    FAST_LOADER = _FastSafeLoader


def load_yaml(path: Path, text: str) -> tuple[Any, dict[tuple[str, ...], int]]:
    """Safe YAML load that also records each key's line and rejects duplicate keys.

    Plain ASCII text is parsed by libyaml (:data:`FAST_LOADER`); whatever that refuses is
    read again by PyYAML's own parser, so that every error and its message is PyYAML's.
    """
    fast = FAST_LOADER if PLAIN_TEXT.fullmatch(text) else None
    if fast is not None:
        try:
            return parse(path, text, fast)
        except Exception:  # noqa: BLE001 - PyYAML says what is wrong, in its own words
            pass
    return parse(path, text, yaml.SafeLoader)


def parse(path: Path, text: str, loader_class: Any) -> tuple[Any, dict[tuple[str, ...], int]]:
    """The document and its key lines, read by ``loader_class``; YAML errors as one line."""
    loader = None
    try:
        loader = loader_class(text)
        node = loader.get_single_node()
        if node is None:
            return None, {}
        lines: dict[tuple[str, ...], int] = {}
        _walk(path, node, (), lines, _Budget())
        return loader.construct_document(node), lines
    except RecursionError:
        raise ManifestError(path, "", f"nested deeper than {MAX_YAML_DEPTH} levels") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        if mark:
            where = f"line {mark.line + 1}"
        elif isinstance(exc, yaml.reader.ReaderError):  # an unprintable character
            where = f"line {text.count(chr(10), 0, exc.position) + 1}"
        else:
            where = "?"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ManifestError(path, where, f"YAML syntax error: {problem}") from None
    finally:
        if loader is not None:
            loader.dispose()


@dataclass
class _Budget:
    """Nodes visited so far (aliases count each time they are used) and the open ancestors."""

    nodes: int = 0
    open: set[int] = field(default_factory=set)


def _walk(path: Path, node: yaml.Node, key: tuple[str, ...], lines: dict, budget: _Budget) -> None:
    budget.nodes += 1
    where = ".".join(key)
    if budget.nodes > MAX_YAML_NODES:
        raise ManifestError(
            path, where, f"more than {MAX_YAML_NODES} values after expanding aliases"
        )
    if len(key) > MAX_YAML_DEPTH:
        raise ManifestError(path, where, f"nested deeper than {MAX_YAML_DEPTH} levels")
    if id(node) in budget.open:
        raise ManifestError(path, where, "a YAML alias refers to itself (recursive structure)")
    if isinstance(node, yaml.MappingNode):
        budget.open.add(id(node))
        seen: set[str] = set()
        for k, v in node.value:
            name = str(k.value)[:80]
            if name in seen:
                raise ManifestError(
                    path, ".".join((*key, name)), f"duplicate key (line {k.start_mark.line + 1})"
                )
            seen.add(name)
            lines[(*key, name)] = k.start_mark.line + 1
            _walk(path, v, (*key, name), lines, budget)
        budget.open.discard(id(node))
    elif isinstance(node, yaml.SequenceNode):
        budget.open.add(id(node))
        for i, v in enumerate(node.value):
            lines[(*key, str(i))] = v.start_mark.line + 1
            _walk(path, v, (*key, str(i)), lines, budget)
        budget.open.discard(id(node))


def validation_error(
    path: Path,
    exc: ValidationError,
    lines: dict,
    root: type[BaseModel],
    prefix: tuple[str, ...] = (),
) -> ManifestError:
    """pydantic's first error as a ManifestError naming the key (and its line)."""
    err = exc.errors()[0]
    loc = tuple(str(p) for p in (*prefix, *err["loc"]))
    key = ".".join(loc)
    line = nearest_line(lines, loc)
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        msg = "unknown key" + _allowed_keys(root, err)
    elif err["type"] == "missing":
        msg = "required key is missing"
    elif err["type"] in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        ctx = err["ctx"]
        op, bound = next((o, ctx[k]) for k, o in _BOUNDS.items() if k in ctx)
        msg = f"must be {op} {bound:g}, got {err.get('input')!r:.40}"
    elif err["type"] == "string_pattern_mismatch":
        msg = pattern_message(err, _field_description(root, err))
    if line:
        key = f"{key} (line {line})"
    return ManifestError(path, key, msg)


_BOUNDS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}


def pattern_message(err: ErrorDetails, description: str | None) -> str:
    """A ``string_pattern_mismatch`` said in words (the field's ``description``), not as a regex."""
    what = description or "a value of the documented form"
    return f"{err.get('input')!r:.60} is not valid; expected {what}"


def _field_description(root: type[BaseModel], err: ErrorDetails) -> str | None:
    try:
        model = _model_at(root, err["loc"][:-1])
        return model.model_fields[str(err["loc"][-1])].description if model else None
    except Exception:
        return None


def _allowed_keys(root: type[BaseModel], err: ErrorDetails) -> str:
    try:
        model = _model_at(root, err["loc"][:-1])
    except Exception:
        return ""
    return f" (allowed: {', '.join(model.model_fields)})" if model else ""


def _model_at(root: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The model of the mapping at ``loc`` inside ``root`` (None if not a plain model)."""
    model: Any = root
    for part in loc:
        if model is None or not hasattr(model, "model_fields"):
            return None
        f = model.model_fields.get(part)
        model = f.annotation if f else None
    return model if model is not None and hasattr(model, "model_fields") else None


def nearest_line(lines: dict, loc: tuple[str, ...]) -> int | None:
    """The line of ``loc``, else of its nearest enclosing key (None if the file has neither)."""
    for n in range(len(loc), 0, -1):
        if loc[:n] in lines:
            return lines[loc[:n]]
    return None


def key_at(lines: dict, *key: str) -> str:
    """``a.b.c (line 12)``: the key path and the nearest line the file gives for it."""
    line = nearest_line(lines, key)
    return ".".join(key) + (f" (line {line})" if line else "")
