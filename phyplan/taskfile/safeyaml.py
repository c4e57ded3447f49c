"""Bounded YAML: how every task and experiment file is read.

``yaml.safe_load`` alone trusts its input's size: a ten-line file of nested anchors (an alias bomb) expands to a
billion nodes in whatever walks it next, a deeply nested flow list exhausts the stack, and a repeated key silently
replaces the first. :func:`load_yaml` reads with ``yaml.SafeLoader`` under fixed limits and turns every failure into
one :class:`TaskFileError` naming the file and, where known, the line:

* the file is at most :data:`MAX_BYTES` and strict UTF-8;
* nesting is at most :data:`MAX_DEPTH` levels;
* the document, with every alias expanded, has at most :data:`MAX_NODES` nodes and :data:`MAX_CHARS` characters of
  values (aliases are counted as often as they are used, so the bound holds for whatever reads the parsed data);
* a mapping names each key once;
* a scalar is at most :data:`MAX_SCALAR` characters.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from phyplan.core.errors import TaskFileError

MAX_BYTES = 1 << 20
MAX_DEPTH = 64
MAX_NODES = 100_000
MAX_SCALAR = 10_000
MAX_CHARS = 4 * MAX_BYTES


class _Limit(yaml.YAMLError):
    def __init__(self, problem: str, mark: Any = None):
        super().__init__(problem)
        self.problem, self.problem_mark = problem, mark


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that refuses deep nesting, repeated keys, long scalars and documents too big once expanded."""

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _Limit(f"nesting deeper than {MAX_DEPTH} levels", self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    twice = key in seen
                    seen.add(key)
                except TypeError:  # an unhashable key: SafeLoader reports it below
                    continue
                if twice:
                    raise _Limit(f"duplicate key {short_repr(key)}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


_TOO_MANY = (
    f"the document expands to more than {MAX_NODES} values or {MAX_CHARS} characters (anchors and aliases count each "
    "time they are used)"
)
_OPEN = (yaml.SequenceStartEvent, yaml.MappingStartEvent)
_CLOSE = (yaml.SequenceEndEvent, yaml.MappingEndEvent)


def _compose(text: str) -> Any:
    """The document's node graph, by libyaml where it is installed (a hundred times faster than pure Python on a
    large file), its depth checked on the event stream first (libyaml's composer recurses)."""
    if not getattr(yaml, "__with_libyaml__", False):
        return _BoundedLoader(text).get_single_node()
    depth = nodes = 0
    for event in yaml.parse(text, Loader=yaml.CSafeLoader):
        if isinstance(event, _OPEN):
            depth += 1
            if depth > MAX_DEPTH:
                raise _Limit(f"nesting deeper than {MAX_DEPTH} levels", event.start_mark)
        elif isinstance(event, _CLOSE):
            depth -= 1
            continue
        nodes += 1
        if nodes > MAX_NODES:
            raise _Limit(_TOO_MANY, event.start_mark)
    return yaml.compose(text, Loader=yaml.CSafeLoader)


def _check_size(root: Any) -> None:
    """Count the nodes and characters of the document with aliases expanded, without expanding them (each node is
    measured once, from its children's measures)."""
    sizes: dict[int, tuple[int, int]] = {}  # id(node) -> (nodes, characters) with aliases expanded
    open_: set[int] = set()  # nodes whose children are being measured: meeting one again is a recursive alias
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        if not children_done and id(node) in open_:
            raise _Limit("a recursive alias (a node that contains itself)", node.start_mark)
        if isinstance(node, yaml.ScalarNode):
            if len(node.value) > MAX_SCALAR:
                raise _Limit(f"a value longer than {MAX_SCALAR} characters", node.start_mark)
            sizes[id(node)] = (1, len(node.value))
            continue
        children = [c for pair in node.value for c in pair] if isinstance(node, yaml.MappingNode) else node.value
        if children_done:
            nodes = 1 + sum(sizes[id(c)][0] for c in children)
            chars = sum(sizes[id(c)][1] for c in children)
            if nodes > MAX_NODES or chars > MAX_CHARS:
                raise _Limit(_TOO_MANY, node.start_mark)
            sizes[id(node)] = (nodes, chars)
            open_.discard(id(node))
        else:
            open_.add(id(node))
            stack.append((node, True))
            stack.extend((c, False) for c in children if id(c) not in sizes)


def short_repr(value: Any, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def parse_yaml(text: str | bytes, file: str, kind: str = "task file") -> Any:
    """Parse YAML text under the limits above; raise TaskFileError naming ``file`` on any problem."""

    def fail(where: str, msg: str) -> TaskFileError:
        return TaskFileError(file, [(where, msg)], kind)

    if isinstance(text, bytes):
        if len(text) > MAX_BYTES:
            raise fail("", f"the file is {len(text)} bytes; at most {MAX_BYTES} are read")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise fail("", f"not UTF-8 text (byte {exc.start} is {text[exc.start]:#04x})") from None
    elif len(text) > MAX_BYTES:
        raise fail("", f"the text is {len(text)} characters; at most {MAX_BYTES} are read")
    loader = None
    try:
        loader = _BoundedLoader("")
        node = _compose(text)
        if node is None:
            return None
        _check_size(node)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        if "maximum nesting depth" in problem:  # libyaml's own limit (PyYAML >= 6.0.5), met while it scans ahead
            problem = f"nesting deeper than {MAX_DEPTH} levels"
        raise fail(where, f"not valid YAML: {problem}") from None
    except (ValueError, RecursionError, MemoryError, OverflowError) as exc:
        raise fail("", f"not valid YAML: {type(exc).__name__}: {short_repr(str(exc), 200)}") from None
    finally:
        if loader is not None:
            loader.dispose()


def load_yaml(path: str | Path, kind: str = "task file") -> Any:
    """Read and parse a YAML file under the limits above."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise TaskFileError(str(path), [("", f"cannot read the file: {exc.strerror or exc}")], kind) from None
    if len(data) > MAX_BYTES:
        raise TaskFileError(str(path), [("", f"the file is larger than {MAX_BYTES} bytes (the limit)")], kind)
    return parse_yaml(data, str(path), kind)
