"""Hostile-input-safe YAML reading that keeps line numbers.

Mission files come from users and from the network (a task typed into a web form, a file in
a shared folder). `yaml.safe_load` alone is not enough: a few hundred bytes of nested aliases
expand to billions of nodes ("billion laughs"), deep nesting overflows PyYAML's recursive
composer, and binary junk produces confusing errors. This module refuses all of those before
or while composing, cheaply, and returns plain Python data together with a map from each
data path (`("steps", 2, "navigate_to", "target")`) to the 1-based line it came from, so
validation errors can say `file:line: field: message`.
"""

from __future__ import annotations

import errno
import os
import stat
from dataclasses import dataclass, field
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

#: Mission files are a few kB; anything much larger is not a mission.
MAX_BYTES = 256 * 1024
#: Nesting deeper than this is refused before composing (PyYAML's composer recurses).
MAX_DEPTH = 32
#: Nodes after alias expansion; stops alias bombs.
MAX_NODES = 20_000

Path = tuple[str | int, ...]


class YamlInputError(ValueError):
    """The text is not acceptable YAML for us. `line` is 1-based (0 when unknown)."""

    def __init__(self, message: str, line: int = 0) -> None:
        super().__init__(message)
        self.message = message
        self.line = line


@dataclass
class LocatedData:
    """Plain data (dicts, lists, scalars) and where each piece came from."""

    data: Any
    lines: dict[Path, int] = field(default_factory=dict)

    def line_of(self, path: Path) -> int:
        """Line of the deepest known prefix of `path` (1 when nothing is known)."""
        for end in range(len(path), -1, -1):
            line = self.lines.get(tuple(path[:end]))
            if line:
                return line
        return 1


_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def read_regular_file(path: "str | os.PathLike[str]", max_bytes: int = MAX_BYTES) -> bytes:
    """The bytes of a regular file of at most `max_bytes`; YamlInputError (line 0) otherwise.

    The type is checked on the opened descriptor (a symlink to /dev/zero is a device, whatever
    its name), the open does not block (a FIFO with no writer would hang it), and the read
    itself is bounded (`st_size` is 0 for devices and can lie for files that grow)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if exc.errno == errno.ENXIO:  # a FIFO or socket nobody is writing to
            raise YamlInputError("cannot read: not a regular file (a FIFO or socket)") from None
        raise YamlInputError(f"cannot read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
            raise YamlInputError(f"cannot read: it is {kind}, not a regular file")
        chunks, total = [], 0
        while total <= max_bytes:
            chunk = os.read(fd, min(65536, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > max_bytes:
            raise YamlInputError(
                f"file is larger than {max_bytes} bytes; files of this kind are limited to {max_bytes} bytes"
            )
        return b"".join(chunks)
    except OSError as exc:
        raise YamlInputError(f"cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def _check_text(raw: bytes, max_bytes: int = MAX_BYTES) -> str:
    if len(raw) > max_bytes:
        raise YamlInputError(f"file is {len(raw)} bytes; mission files are limited to {max_bytes} bytes")
    if b"\x00" in raw:
        raise YamlInputError("file contains NUL bytes; it looks binary, not YAML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise YamlInputError(f"not UTF-8 text (byte {exc.start})", line) from None
    return text


_OPEN = (
    yaml.BlockMappingStartToken,
    yaml.BlockSequenceStartToken,
    yaml.FlowMappingStartToken,
    yaml.FlowSequenceStartToken,
)
_CLOSE = (yaml.BlockEndToken, yaml.FlowMappingEndToken, yaml.FlowSequenceEndToken)


def _check_depth(text: str) -> None:
    """Scan tokens (linear, not recursive) and refuse deep nesting before composing."""
    depth = 0
    try:
        for token in yaml.scan(text, Loader=yaml.SafeLoader):
            if isinstance(token, _OPEN):
                depth += 1
                if depth > MAX_DEPTH:
                    raise YamlInputError(f"nesting deeper than {MAX_DEPTH} levels", token.start_mark.line + 1)
            elif isinstance(token, _CLOSE):
                depth -= 1
    except yaml.MarkedYAMLError as exc:
        raise _marked(exc) from None
    except yaml.YAMLError as exc:  # ReaderError: control characters
        raise _unmarked(exc, text) from None


def _unmarked(exc: yaml.YAMLError, text: str) -> YamlInputError:
    position = getattr(exc, "position", None)
    line = text[:position].count("\n") + 1 if isinstance(position, int) else 0
    return YamlInputError(f"not acceptable YAML text: {exc}".split("\n")[0], line)


def _marked(exc: yaml.MarkedYAMLError) -> YamlInputError:
    mark = exc.problem_mark or exc.context_mark
    line = mark.line + 1 if mark is not None else 0
    what = " ".join(part for part in (exc.context, exc.problem) if part)
    return YamlInputError(f"YAML syntax error: {what}", line)


_PLAIN_TAGS = ("tag:yaml.org,2002:seq", "tag:yaml.org,2002:map")


class _Converter:
    """Composed nodes -> plain data, counting nodes (aliases included) and recording lines."""

    def __init__(self, max_nodes: int = MAX_NODES) -> None:
        self.lines: dict[Path, int] = {}
        self.nodes = 0
        self.max_nodes = max_nodes
        self._constructor = yaml.SafeLoader("")  # only used to construct scalars

    def convert(self, node: Node, path: Path) -> Any:
        self.nodes += 1
        if self.nodes > self.max_nodes:
            raise YamlInputError(
                f"more than {self.max_nodes} values (after expanding aliases); refusing a possible alias bomb",
                node.start_mark.line + 1,
            )
        self.lines.setdefault(path, node.start_mark.line + 1)
        if not isinstance(node, ScalarNode) and node.tag not in _PLAIN_TAGS:
            raise YamlInputError(f"unsupported YAML value: tag {node.tag!r}", node.start_mark.line + 1)
        if isinstance(node, ScalarNode):
            return self._scalar(node)
        if isinstance(node, SequenceNode):
            return [self.convert(child, (*path, i)) for i, child in enumerate(node.value)]
        if isinstance(node, MappingNode):
            return self._mapping(node, path)
        raise YamlInputError(f"unsupported YAML node {type(node).__name__}", node.start_mark.line + 1)

    def _scalar(self, node: ScalarNode) -> Any:
        try:
            return self._constructor.construct_object(node, deep=True)
        except yaml.constructor.ConstructorError as exc:
            raise YamlInputError(f"unsupported YAML value: {exc.problem}", node.start_mark.line + 1) from None

    def _mapping(self, node: MappingNode, path: Path) -> dict[Any, Any]:
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                raise YamlInputError("merge keys (<<) are not supported in mission files", key_node.start_mark.line + 1)
            if not isinstance(key_node, ScalarNode):
                raise YamlInputError("mapping keys must be plain scalars", key_node.start_mark.line + 1)
            key = self._scalar(key_node)
            if not isinstance(key, (str, int, float, bool)) or key is None:
                key = str(key)
            if key in out:
                raise YamlInputError(f"duplicate key '{key}'", key_node.start_mark.line + 1)
            self.lines[(*path, key)] = key_node.start_mark.line + 1
            out[key] = self.convert(value_node, (*path, key))
            # The key's own line is the best place to report errors about its value.
            self.lines[(*path, key)] = key_node.start_mark.line + 1
        return out


def load_located(raw: bytes | str, max_bytes: int = MAX_BYTES, max_nodes: int = MAX_NODES) -> LocatedData:
    """Parse one YAML document into plain data with line numbers; raise YamlInputError."""
    text = _check_text(raw.encode("utf-8") if isinstance(raw, str) else raw, max_bytes)
    _check_depth(text)
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.composer.ComposerError as exc:
        if "another document" in str(exc.problem or ""):
            raise YamlInputError(
                "expected one YAML document, found several", exc.problem_mark.line + 1 if exc.problem_mark else 0
            ) from None
        raise _marked(exc) from None
    except yaml.MarkedYAMLError as exc:
        raise _marked(exc) from None
    except yaml.YAMLError as exc:
        raise _unmarked(exc, text) from None
    except RecursionError:
        raise YamlInputError(f"nesting deeper than {MAX_DEPTH} levels") from None
    if node is None:
        raise YamlInputError("file is empty", 1)
    converter = _Converter(max_nodes)
    data = converter.convert(node, ())
    return LocatedData(data=data, lines=converter.lines)
