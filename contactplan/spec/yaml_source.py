"""Safe YAML loading that remembers where every value came from.

PyYAML's safe loader refuses Python object tags; on top of it we bound the document size
(alias bombs expand a few lines into gigabytes) and keep a map from field path to (line,
column) so errors can point into the user's file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import yaml

from contactplan.spec.errors import Problem, SpecError, format_path

MAX_FILE_BYTES = 4 * 1024 * 1024
MAX_NODES = 200_000

Loc = tuple[str | int, ...]


@dataclass
class YamlSource:
    """A parsed YAML file: its data and where each field path starts."""

    path: Path
    data: Any
    marks: dict[Loc, tuple[int, int]]

    def where(self, loc: Loc) -> tuple[int | None, int | None]:
        """Line and column (1-based) of the deepest known prefix of `loc`."""
        for end in range(len(loc), -1, -1):
            mark = self.marks.get(tuple(loc[:end]))
            if mark is not None:
                return mark
        return None, None

    def problem(self, loc: Loc, message: str, suggestion: str | None = None) -> Problem:
        line, column = self.where(loc)
        return Problem(str(self.path), format_path(loc), message, line, column, suggestion)


def _fail(path: Path, message: str, line: int | None = None, column: int | None = None,
          loc: Loc = ()) -> NoReturn:
    raise SpecError([Problem(str(path), format_path(loc), message, line, column)])


MAP_TAG = "tag:yaml.org,2002:map"
SEQ_TAG = "tag:yaml.org,2002:seq"
MERGE_TAG = "tag:yaml.org,2002:merge"
NULL_TAG = "tag:yaml.org,2002:null"


def _mark(node: yaml.Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _pairs(node: yaml.MappingNode, loc: Loc, path: Path,
           constructor: yaml.SafeConstructor) -> list[tuple[Any, yaml.Node, yaml.Node]]:
    """(key, key node, value node) of a mapping after `<<` merges.

    Keys written in the mapping override merged ones (and among merged mappings the first
    wins), as YAML's merge key specifies; a key written twice in the mapping is an error.
    The node is left holding only the winning pairs, so an alias to it reads the same.
    """
    written_count = sum(1 for key_node, _ in node.value if key_node.tag != MERGE_TAG)
    constructor.flatten_mapping(node)
    merged_count = len(node.value) - written_count
    pairs: dict[Any, tuple[Any, yaml.Node, yaml.Node]] = {}
    written: dict[Any, int] = {}
    for index, (key_node, value_node) in enumerate(node.value):
        if not isinstance(key_node, yaml.ScalarNode):
            _fail(path, "mapping keys must be plain scalars", *_mark(key_node), loc=loc)
        key = constructor.construct_object(key_node, deep=True)
        if not isinstance(key, str | int | float | bool):
            _fail(path, "mapping keys must be plain scalars", *_mark(key_node), loc=loc)
        if index < merged_count:
            if key in pairs:
                continue  # an earlier merged mapping already gave this key
        elif key in written:
            _fail(path, f"duplicate key '{key}' (first given on line {written[key]})",
                  *_mark(key_node), loc=(*loc, str(key)))
        else:
            written[key] = _mark(key_node)[0]
        pairs[key] = (key, key_node, value_node)
    node.value = [(key_node, value_node) for _, key_node, value_node in pairs.values()]
    return list(pairs.values())


def _construct(node: yaml.Node, loc: Loc, marks: dict[Loc, tuple[int, int]], path: Path,
               budget: list[int], constructor: yaml.SafeConstructor) -> Any:
    """Build Python data from a node graph, counting expanded nodes to stop alias bombs."""
    budget[0] -= 1
    if budget[0] < 0:
        _fail(path, f"the document expands to more than {MAX_NODES} values "
                    "(YAML aliases nested too deeply?); refusing to load it")
    marks.setdefault(loc, _mark(node))
    if isinstance(node, yaml.MappingNode | yaml.SequenceNode):
        if node.tag not in (MAP_TAG, SEQ_TAG):
            _fail(path, f"unsupported YAML tag '{node.tag}' (only plain data is allowed)",
                  *_mark(node), loc=loc)
    if isinstance(node, yaml.MappingNode):
        result: dict[Any, Any] = {}
        for key, key_node, value_node in _pairs(node, loc, path, constructor):
            child = (*loc, str(key))
            marks[child] = _mark(key_node)
            result[key] = _construct(value_node, child, marks, path, budget, constructor)
        return result
    if isinstance(node, yaml.SequenceNode):
        return [
            _construct(item, (*loc, i), marks, path, budget, constructor)
            for i, item in enumerate(node.value)
        ]
    try:
        return constructor.construct_object(node, deep=True)
    except yaml.constructor.ConstructorError as exc:
        _fail(path, f"unsupported YAML: {exc.problem}", *_mark(node), loc=loc)


def load_yaml(path: Path) -> YamlSource:
    """Load one YAML file safely, or raise a `SpecError` that says what is wrong with it."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        _fail(path, "file not found")
    except IsADirectoryError:
        _fail(path, "is a directory, not a YAML file")
    except OSError as exc:
        _fail(path, f"cannot read: {exc.strerror}")
    if len(raw) > MAX_FILE_BYTES:
        _fail(path, f"file is larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB")
    if b"\x00" in raw:
        _fail(path, "not a text file (it contains NUL bytes)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        _fail(path, f"not UTF-8 text (byte {exc.start})")
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except RecursionError:
        _fail(path, "the document is nested too deeply")
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        line = mark.line + 1 if mark else None
        column = mark.column + 1 if mark else None
        _fail(path, f"invalid YAML: {exc.problem}", line, column)
    except yaml.YAMLError as exc:
        _fail(path, f"invalid YAML: {exc}")
    if node is None or (isinstance(node, yaml.ScalarNode) and node.tag == NULL_TAG):
        _fail(path, "the file is empty")
    marks: dict[Loc, tuple[int, int]] = {}
    try:
        data = _construct(node, (), marks, path, [MAX_NODES], yaml.constructor.SafeConstructor())
    except RecursionError:
        _fail(path, "the document is nested too deeply")
    except yaml.constructor.ConstructorError as exc:
        mark = exc.problem_mark
        _fail(path, f"unsupported YAML: {exc.problem}",
              mark.line + 1 if mark else None, mark.column + 1 if mark else None)
    return YamlSource(path, data, marks)
