"""The one YAML reader of every dronevla file: bounded, strict, and every problem with its line.

    from dronevla_cli.yaml_load import read_yaml
    doc = read_yaml("missions/survey.yaml")      # doc.data (plain Python), doc.lines {key path: line}

Limits, checked before a value is built so that no input can take long or much memory: the file's size,
the nesting depth, the number of aliases and the size the document would expand to (an alias bomb is
refused as it is read, before any expansion), and an alias inside the node it names (a loop). The text
must be UTF-8; a key twice in one mapping is an error naming both lines; every number must be finite
(no .inf, .nan, 1e999 or 5000-digit integers). Problems raise YamlError with `file:line: field: message`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml
from yaml.events import AliasEvent

MAX_BYTES = 256 * 1024  # the shipped files are 0.3-3 kB
MAX_DEPTH = 32  # nested mappings and lists
MAX_ALIASES = 64
MAX_NODES = 50_000  # values in the document once aliases are expanded
MAX_INT_DIGITS = 19  # a signed 64-bit integer


class YamlError(Exception):
    """A YAML file that cannot be read; `problems` are `file:line: field: message` lines."""

    def __init__(self, path: Path | str, problems: list[str]):
        self.path = str(path)
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass(frozen=True)
class YamlDoc:
    data: object
    lines: dict[tuple, int]  # key path (strings and list indices) -> 1-based line


class _Refused(yaml.YAMLError):
    """A limit or rule of ours, with the line (1-based) and key path where it was broken."""

    def __init__(self, line: int, field: str, message: str):
        super().__init__(message)
        self.line, self.field, self.message = line, field, message


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that counts depth, aliases and expanded size while composing, and refuses loops."""

    def __init__(self, text: str):
        super().__init__(text)
        self._parents: list[int] = []  # ids of the collections being composed, outermost first
        self._aliases = 0
        self._weight: dict[int, int] = {}  # node id -> values it holds, its aliases expanded
        self._total = 0

    def compose_node(self, parent, index):
        self._parents.append(id(parent))
        try:
            line = self.peek_event().start_mark.line + 1
            if self.check_event(AliasEvent):
                self._count_alias(self.peek_event().anchor, line)
                return super().compose_node(parent, index)
            if len(self._parents) > MAX_DEPTH:
                raise _Refused(line, "(yaml)", f"nested deeper than {MAX_DEPTH} levels")
            before = self._total
            self._add(1, line)
            node = super().compose_node(parent, index)
            self._weight[id(node)] = self._total - before
            return node
        finally:
            self._parents.pop()

    def _count_alias(self, anchor: str, line: int) -> None:
        self._aliases += 1
        if self._aliases > MAX_ALIASES:
            raise _Refused(line, "(yaml)", f"more than {MAX_ALIASES} aliases (*name)")
        target = self.anchors.get(anchor)
        if target is None:
            return  # PyYAML reports the undefined alias
        if id(target) in self._parents:
            raise _Refused(line, "(yaml)", f"alias *{anchor} is inside the node it names (a loop)")
        self._add(self._weight.get(id(target), 1), line)

    def _add(self, n: int, line: int) -> None:
        self._total += n
        if self._total > MAX_NODES:
            raise _Refused(line, "(yaml)", f"expands to more than {MAX_NODES} values (an alias bomb?)")

    def construct_mapping(self, node, deep=False):
        seen: dict[object, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # `<<: *base` may override keys: that is what it is for
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = seen.get(key)
            except TypeError:
                raise _Refused(line, "(yaml)", "a key must be a plain value, not a list or mapping") from None
            if first is not None:
                raise _Refused(line, str(key), f"duplicate key (first on line {first})")
            seen[key] = line
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_float(self, node):
        value = super().construct_yaml_float(node)
        if not math.isfinite(value):
            raise _Refused(node.start_mark.line + 1, "", f"{_short(node.value)} is not a finite number")
        return value

    def construct_yaml_int(self, node):
        if len(node.value.replace("_", "").lstrip("+-")) > MAX_INT_DIGITS + 2:  # + room for 0x, 0o
            raise _Refused(node.start_mark.line + 1, "", f"the integer {_short(node.value)} is too large")
        return super().construct_yaml_int(node)


_BoundedLoader.add_constructor("tag:yaml.org,2002:float", _BoundedLoader.construct_yaml_float)
_BoundedLoader.add_constructor("tag:yaml.org,2002:int", _BoundedLoader.construct_yaml_int)


def _short(text: str, n: int = 24) -> str:
    return repr(text if len(text) <= n else f"{text[:n]}...")


def line_index(node: yaml.Node, prefix: tuple = ()) -> dict[tuple, int]:
    """Map every key path in a composed YAML tree to its 1-based line (keys point at the key's line)."""
    lines = {prefix: node.start_mark.line + 1}
    stack = [(node, prefix)]
    while stack:  # iterative: aliases are shared nodes, so each (node, path) is visited once per path
        node, path = stack.pop()
        if isinstance(node, yaml.MappingNode):
            for key_node, value_node in node.value:
                sub = (*path, key_node.value if isinstance(key_node, yaml.ScalarNode) else "?")
                lines.setdefault(sub, key_node.start_mark.line + 1)
                stack.append((value_node, sub))
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                lines.setdefault((*path, i), item.start_mark.line + 1)
                stack.append((item, (*path, i)))
    return lines


def _field_at(lines: dict[tuple, int], line: int) -> str:
    """The deepest key path written on `line`, for a value error that only knows its line."""
    paths = [p for p, n in lines.items() if n == line and p]
    return ".".join(str(k) for k in max(paths, key=len)) if paths else "(top level)"


def _decode(path: Path, raw: bytes) -> str:
    if len(raw) > MAX_BYTES:
        raise YamlError(path, [f"{path}:1: (file): larger than the {MAX_BYTES} bytes allowed"])
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise YamlError(path, [f"{path}:{line}: (file): not UTF-8 text (byte 0x{raw[exc.start]:02x} at "
                               f"offset {exc.start}); save the file as UTF-8"]) from None  # fmt: skip


def read_yaml(path: Path | str) -> YamlDoc:
    """Read and check one YAML document; YamlError (file:line: field: message) on any problem."""
    path = Path(path)
    if path.is_fifo():
        raise YamlError(path, [f"{path}: a pipe, not a file"])  # opening it would wait for a writer
    try:
        with path.open("rb") as f:  # at most one byte over the limit: /dev/zero or a FIFO cannot hang it
            raw = f.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise YamlError(path, [f"{path}: file not found"]) from None
    except IsADirectoryError:
        raise YamlError(path, [f"{path}: is a folder, not a file"]) from None
    except OSError as exc:
        raise YamlError(path, [f"{path}: cannot read: {exc.strerror}"]) from None
    text = _decode(path, raw)
    loader = None
    lines: dict[tuple, int] = {}
    try:
        loader = _BoundedLoader(text)  # its reader refuses control characters at once
        node = loader.get_single_node()
        if node is None:
            return YamlDoc(None, {})
        lines = line_index(node)
        data = loader.construct_document(node)
    except _Refused as exc:
        field = exc.field or _field_at(lines, exc.line)
        raise YamlError(path, [f"{path}:{exc.line}: {field}: {exc.message}"]) from None
    except yaml.reader.ReaderError as exc:
        line = text[: exc.position].count("\n") + 1
        ch = f"U+{exc.character:04X}" if isinstance(exc.character, int) else repr(exc.character)
        raise YamlError(path, [f"{path}:{line}: (yaml): the control character {ch} is not allowed in YAML "
                               "text"]) from None  # fmt: skip
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        line = mark.line + 1 if mark else 1
        problem = getattr(exc, "problem", None) or str(exc)
        raise YamlError(path, [f"{path}:{line}: (yaml): not valid YAML: {problem}"]) from None
    finally:
        if loader is not None:
            loader.dispose()
    return YamlDoc(data, lines)
