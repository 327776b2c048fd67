"""The manifest of ``torch-ssgi denoise-many``: which sequences to denoise and the folder name of each.

Two forms, told apart by the file's first non-blank character:

- a text file, one input per line (an ``.npz`` file, an EXR folder or an EXR frame pattern such as
  ``shot_a/frame_####.exr``); ``#`` starts a comment (at the start of a line or after whitespace), blank
  lines are ignored;
- a JSON list (first character ``[``) of objects ``{"input": PATH, "name": NAME}``, ``name`` optional.

Relative input paths are relative to the manifest's folder, so a manifest moves with its data. NAME, the
sequence's folder under ``--out``, defaults to the input's stem (``shot_a.npz`` -> ``shot_a``; for a
frame pattern the file stem without its frame placeholder, else the pattern's folder: ``shot_a/####.exr``
-> ``shot_a``; for a folder its name). Names are single path components; two inputs with one name are an
error naming both, raised while parsing, before any work starts.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ManifestError", "SequenceSpec", "default_name", "is_pattern", "read_manifest"]

#: Reserved under ``--out``: the job's own files.
RESERVED_NAMES = frozenset({"summary.json"})

_PLACEHOLDER = re.compile(r"[#*]+")


class ManifestError(ValueError):
    """The manifest is missing, unreadable or malformed; one line naming the file and the line or entry."""


@dataclass(frozen=True)
class SequenceSpec:
    """One sequence of the job.

    Attributes:
        name: the folder name under ``--out`` (one path component).
        input: the input path (absolute): an ``.npz`` file, an EXR folder or an EXR frame pattern.
        where: the manifest line or entry it came from (``jobs.txt:3``), for messages.
    """

    name: str
    input: Path
    where: str


def is_pattern(path: Path) -> bool:
    """True when ``path``'s file name holds a frame placeholder (``####`` or ``*``)."""
    return bool(_PLACEHOLDER.search(path.name))


def default_name(path: Path) -> str:
    """The folder name a sequence gets when the manifest names none (see the module docstring).

    Example:
        >>> default_name(Path("shots/shot_a.npz")), default_name(Path("shots/b/frame_####.exr"))
        ('shot_a', 'frame')
        >>> default_name(Path("shots/b/####.exr")), default_name(Path("shots/c/"))
        ('b', 'c')
    """
    if is_pattern(path):
        stem = _PLACEHOLDER.sub("", path.name.rsplit(".", 1)[0]).strip("._- ")
        return stem or path.parent.name
    return path.stem if path.suffix else path.name


def _check_name(name: object, where: str) -> str:
    if not isinstance(name, str) or not name.strip():
        raise ManifestError(f"{where}: name: expected a non-empty string, got {name!r}")
    name = name.strip()
    if name in (".", "..") or "/" in name or "\\" in name or "\0" in name:
        raise ManifestError(
            f"{where}: name: expected one folder name (no '/', not '.' or '..'), got {name!r}"
        )
    if name in RESERVED_NAMES:
        raise ManifestError(f"{where}: name: {name!r} is reserved for the job's own file under --out")
    return name


def _text_entries(text: str, source: str) -> list[tuple[str, str | None, str]]:
    entries = []
    for number, line in enumerate(text.splitlines(), start=1):
        # '#' starts a comment at the line start or after whitespace (a '#' inside a name is a frame
        # placeholder: shots/frame_####.exr).
        body = re.split(r"(?:^|\s)#", line, maxsplit=1)[0].strip()
        if body:
            entries.append((body, None, f"{source}:{number}"))
    return entries


def _json_entries(text: str, source: str) -> list[tuple[str, str | None, str]]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ManifestError(f"{source}: not valid JSON: {err}") from None
    if not isinstance(data, list):
        raise ManifestError(f"{source}: expected a JSON list of {{'input': PATH, 'name': NAME}}")
    entries = []
    for i, item in enumerate(data):
        where = f"{source}[{i}]"
        if not isinstance(item, dict) or "input" not in item:
            raise ManifestError(
                f"{where}: expected an object with 'input' (and optional 'name'), got {item!r}"
            )
        unknown = sorted(set(item) - {"input", "name"})
        if unknown:
            raise ManifestError(f"{where}: unknown key(s) {', '.join(unknown)}; expected 'input' and 'name'")
        if not isinstance(item["input"], str) or not item["input"].strip():
            raise ManifestError(f"{where}: input: expected a non-empty path string, got {item['input']!r}")
        name = item.get("name")
        entries.append((item["input"].strip(), _check_name(name, where) if name is not None else None, where))
    return entries


def read_manifest(path: str | Path) -> list[SequenceSpec]:
    """Reads a manifest (text or JSON, see the module docstring) into one spec per sequence, in its order.

    Inputs are not opened here: a missing one is reported by the job as that sequence's failure.

    Raises:
        ManifestError: the file is missing or unreadable, malformed, empty, a name is not one folder
            name, or two inputs share a name (the message names both, with their lines).

    Example:
        >>> import tempfile, os
        >>> folder = tempfile.mkdtemp()
        >>> manifest = os.path.join(folder, "jobs.txt")
        >>> _ = open(manifest, "w").write("# two shots\\nshot_a.npz\\nshots/b/frame_####.exr  # EXR\\n")
        >>> [(s.name, s.input.name) for s in read_manifest(manifest)]
        [('shot_a', 'shot_a.npz'), ('frame', 'frame_####.exr')]
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ManifestError(f"{path}: manifest not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ManifestError(f"{path}: cannot read the manifest: {err}") from None
    source = path.name
    raw = _json_entries(text, source) if text.lstrip().startswith("[") else _text_entries(text, source)
    if not raw:
        raise ManifestError(f"{path}: the manifest lists no input")
    base = path.resolve().parent
    specs: list[SequenceSpec] = []
    seen: dict[str, SequenceSpec] = {}
    for given, name, where in raw:
        input_path = Path(given).expanduser()
        input_path = input_path if input_path.is_absolute() else base / input_path
        spec = SequenceSpec(_check_name(name or default_name(input_path), where), input_path, where)
        if spec.name in seen:
            first = seen[spec.name]
            raise ManifestError(
                f"two inputs have the name {spec.name!r}: {first.input} ({first.where}) and {spec.input} "
                f"({spec.where}); give them different names (a JSON manifest with 'name')"
            )
        seen[spec.name] = spec
        specs.append(spec)
    return specs
