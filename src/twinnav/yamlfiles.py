"""Reading the YAML files users hand us (scenarios, reality profiles) by built-in name or path.

One place decides whether a string is a path, reads it, and turns every read or syntax error into
``error(source, key, problem)``: the caller's own exception type, so messages name the file, the
key path (here: the line and column) and the problem. A file larger than ``MAX_YAML_BYTES`` is
refused before it is parsed (a scenario at its obstacle bound is about 50 kB).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

MAX_YAML_BYTES = 256 * 1024  # 5x a scenario at its obstacle bound; docs/LIMITS.md
# libyaml's parser when PyYAML was built with it (about 6x faster), the same safe constructors.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_named_yaml(
    name_or_path: str | Path, folder: str, builtins: Iterable[str], what: str,
    error: Callable[[str, str, str], Exception], hint: str = "",
) -> tuple[Any, str]:  # fmt: skip
    """(parsed document, source) of a built-in ``folder/NAME.yaml`` or of a YAML file's path
    (``hint``: what else a name may be, for the message on an unknown one)."""
    text_path = str(name_or_path)
    path = Path(text_path)
    if not (path.suffix in (".yaml", ".yml") or "/" in text_path or _exists(path)):
        names = sorted(builtins)
        if text_path not in names:
            raise error(
                text_path, "", f"no such built-in {what} (built-ins: {', '.join(names)}{hint})"
            )
        res = resources.files("twinnav") / folder / f"{text_path}.yaml"
        source = f"built-in:{text_path}"
        return parse_yaml(res.read_text(encoding="utf-8"), source, error), source
    try:
        if path.is_dir():
            raise error(text_path, "", "names a folder, not a YAML file")
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise error(text_path, "", f"{size} bytes; at most {MAX_YAML_BYTES} (docs/LIMITS.md)")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(text_path, "", "file not found") from None
    except (OSError, ValueError) as e:  # UnicodeDecodeError and embedded NULs are ValueErrors
        raise error(text_path, "", f"cannot read: {e}") from None
    return parse_yaml(text, text_path, error), text_path


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except (OSError, ValueError):  # a name too long for the system, an embedded NUL
        return False


def parse_yaml(text: str, source: str, error: Callable[[str, str, str], Exception]) -> Any:
    """``yaml.safe_load`` (libyaml's when present).

    A syntax error becomes ``error(source, 'line L, column C', ...)``.
    """
    if len(text) > MAX_YAML_BYTES:
        raise error(source, "", f"{len(text)} characters; at most {MAX_YAML_BYTES}")
    try:
        return yaml.load(text, Loader=_LOADER)  # noqa: S506 - a safe loader
    except RecursionError:
        raise error(source, "", "invalid YAML: nested too deeply") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise error(source, where, f"invalid YAML: {problem}") from None
