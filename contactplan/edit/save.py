"""Write a nominal pose back into the user's task file, changing nothing else.

A round-trip through a YAML library re-emits the whole document (it re-indents sequences,
re-wraps flow mappings and drops comments inside them), so instead the file is edited as
text: PyYAML's composer gives the exact character span of every node, and only the scalars
of the edited pose are replaced (`knee: 2.15` -> `knee: 1.9`) or new keys
appended in the style of the mapping they join. Comments, layout and every other phase stay
byte for byte as the user wrote them. The result is validated like any task file before it
replaces the original.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import yaml

MERGE_TAG = "tag:yaml.org,2002:merge"
LINE_LENGTH = 100


class NominalEditError(ValueError):
    """The nominal pose cannot be edited in place (anchors, merges, unexpected shapes)."""


@dataclass(frozen=True)
class NominalPose:
    """What to write: the base pose and the joints that must be set explicitly."""

    position: tuple[float, float, float]
    rpy: tuple[float, float, float]
    joints: dict[str, float]


def number(value: float, digits: int = 4) -> str:
    """A short decimal for a YAML float: 4 digits (0.1 mm, 1e-4 rad), never '-0.0'."""
    rounded = round(float(value), digits)
    if rounded == 0.0 or not math.isfinite(rounded):
        rounded = 0.0
    text = repr(rounded)
    return text if ("." in text or "e" in text) else text + ".0"


def _flow_sequence(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(number(v) for v in values) + "]"


@dataclass
class _Edit:
    start: int
    end: int
    text: str


def _pairs(node: yaml.MappingNode) -> list[tuple[yaml.ScalarNode, yaml.Node]]:
    for key, _ in node.value:
        if key.tag == MERGE_TAG:
            raise NominalEditError("the nominal pose uses a YAML merge key ('<<'); write its "
                                   "keys out to edit it here")
    return node.value


def _get(node: yaml.MappingNode, key: str) -> yaml.Node | None:
    for k, v in _pairs(node):
        if isinstance(k, yaml.ScalarNode) and k.value == key:
            return v
    return None


def _line_start(text: str, index: int) -> int:
    return text.rfind("\n", 0, index) + 1


def _line_end(text: str, index: int) -> int:
    end = text.find("\n", index)
    return len(text) if end < 0 else end


class _Splicer:
    """Collects non-overlapping text edits inside one node's span and applies them."""

    def __init__(self, text: str, owner: yaml.Node) -> None:
        self.text = text
        self.span = (owner.start_mark.index, owner.end_mark.index)
        self.edits: list[_Edit] = []

    def _check(self, node: yaml.Node) -> None:
        start, end = node.start_mark.index, node.end_mark.index
        if start < self.span[0] or end > self.span[1]:
            raise NominalEditError("the nominal pose refers to a YAML anchor defined elsewhere; "
                                   "write its values out to edit it here")

    def replace(self, node: yaml.Node, text: str) -> None:
        self._check(node)
        self.edits.append(_Edit(node.start_mark.index, node.end_mark.index, text))

    def insert(self, index: int, text: str) -> None:
        self.edits.append(_Edit(index, index, text))

    def scalar(self, node: yaml.Node, value: float) -> None:
        """Replace a number unless it already reads as the same 4-digit value."""
        if not isinstance(node, yaml.ScalarNode):
            raise NominalEditError(f"expected a number at line {node.start_mark.line + 1}")
        try:
            same = number(float(node.value)) == number(value)
        except ValueError:
            same = False
        if not same:
            self.replace(node, number(value))

    def add_keys(self, mapping: yaml.MappingNode, items: list[tuple[str, str]]) -> None:
        """Append `key: value` items to a mapping, in its own (flow or block) style."""
        if not items:
            return
        self._check(mapping)
        pairs = _pairs(mapping)
        if mapping.flow_style:
            self._add_flow(mapping, pairs, items)
            return
        if not pairs:
            line = mapping.start_mark.line + 1
            raise NominalEditError(f"unexpected empty mapping at line {line}")
        indent = " " * pairs[0][0].start_mark.column
        last = pairs[-1][1].end_mark.index
        if last > 0 and self.text[last - 1] == "\n":  # a nested block ends on the next line
            lines = "".join(f"{indent}{k}: {v}\n" for k, v in items)
            self.insert(last, lines)
        else:  # after the comment that may end the last value's line
            self.insert(_line_end(self.text, last), "".join(f"\n{indent}{k}: {v}"
                                                            for k, v in items))

    def _add_flow(self, mapping: yaml.MappingNode, pairs, items: list[tuple[str, str]]) -> None:
        close = mapping.end_mark.index - 1
        if self.text[close] != "}":
            line = mapping.start_mark.line + 1
            raise NominalEditError(f"unexpected flow mapping at line {line}")
        if pairs:
            at = pairs[-1][1].end_mark.index
            column = pairs[0][0].start_mark.column
            separator = ", "
        else:
            at = mapping.start_mark.index + 1
            column = mapping.start_mark.column + 1
            separator = ""
        line = self.text[_line_start(self.text, at):at]
        tail = len(self.text[at:_line_end(self.text, at)])  # what follows on that line
        out = ""
        length = len(line)
        for k, v in items:
            item = f"{k}: {v}"
            if separator and length + len(separator) + len(item) + tail > LINE_LENGTH - 1:
                out += ",\n" + " " * column + item
                length = column + len(item)
            else:
                out += separator + item
                length += len(separator) + len(item)
            separator = ", "
        self.insert(at, out)

    def apply(self) -> str:
        text = self.text
        for edit in sorted(self.edits, key=lambda e: (e.start, e.end), reverse=True):
            text = text[: edit.start] + edit.text + text[edit.end :]
        return text


def _flow_mapping(items: list[tuple[str, str]], column: int) -> str:
    """`{k: v, ...}` wrapped under LINE_LENGTH, continuation lines aligned after the brace."""
    out, length = "{", column + 1
    for i, (k, v) in enumerate(items):
        item = f"{k}: {v}"
        if i and length + len(item) + 3 > LINE_LENGTH:
            out += ",\n" + " " * (column + 1)
            length = column + 1
        elif i:
            out += ", "
            length += 2
        out += item
        length += len(item)
    return out + "}"


def _nominal_node(root: yaml.Node, phase: int, nominal: int) -> yaml.MappingNode:
    def fail() -> NominalEditError:
        return NominalEditError(f"phases[{phase}].nominal[{nominal}] is not a mapping in the file")

    if not isinstance(root, yaml.MappingNode):
        raise fail()
    phases = _get(root, "phases")
    if not isinstance(phases, yaml.SequenceNode) or phase >= len(phases.value):
        raise fail()
    phase_node = phases.value[phase]
    if not isinstance(phase_node, yaml.MappingNode):
        raise fail()
    nominals = _get(phase_node, "nominal")
    if not isinstance(nominals, yaml.SequenceNode) or nominal >= len(nominals.value):
        raise fail()
    node = nominals.value[nominal]
    if not isinstance(node, yaml.MappingNode):
        raise fail()
    return node


def _edit_sequence(s: _Splicer, node: yaml.Node, values: tuple[float, ...]) -> None:
    if isinstance(node, yaml.SequenceNode) and len(node.value) == len(values):
        for element, value in zip(node.value, values, strict=True):
            s.scalar(element, value)
    else:
        s.replace(node, _flow_sequence(values))


def _edit_base(s: _Splicer, entry: yaml.MappingNode, pose: NominalPose) -> None:
    base = _get(entry, "base")
    needs_rpy = any(number(v) != "0.0" for v in pose.rpy)
    if base is None:
        items = [("position", _flow_sequence(pose.position))]
        if needs_rpy:
            items.append(("rpy", _flow_sequence(pose.rpy)))
        text = "base: " + _flow_mapping(items, 0)
        pairs = _pairs(entry)
        if entry.flow_style or not pairs:
            s.add_keys(entry, [("base", _flow_mapping(items, 0))])
        else:  # first key, so it reads base-then-joints like the other poses
            first = pairs[0][0]
            s.insert(first.start_mark.index, text + "\n" + " " * first.start_mark.column)
        return
    if not isinstance(base, yaml.MappingNode):
        raise NominalEditError(f"'base' at line {base.start_mark.line + 1} is not a mapping")
    missing: list[tuple[str, str]] = []
    position = _get(base, "position")
    if position is None:
        missing.append(("position", _flow_sequence(pose.position)))
    else:
        _edit_sequence(s, position, pose.position)
    rpy = _get(base, "rpy")
    if rpy is not None:
        _edit_sequence(s, rpy, pose.rpy)
    elif needs_rpy:
        missing.append(("rpy", _flow_sequence(pose.rpy)))
    s.add_keys(base, missing)


def _edit_joints(s: _Splicer, entry: yaml.MappingNode, joints: dict[str, float]) -> None:
    node = _get(entry, "joints")
    items = [(name, number(value)) for name, value in joints.items()]
    if node is None:
        if items:
            column = entry.value[0][0].start_mark.column if entry.value else 0
            s.add_keys(entry, [("joints", _flow_mapping(items, column + len("joints: ")))])
        return
    if isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:null":
        column = node.start_mark.column
        text = _flow_mapping(items, column) if items else "{}"
        if node.start_mark.index == node.end_mark.index:  # `joints:` with nothing after it
            s.insert(node.start_mark.index, " " + text)
        else:
            s.replace(node, text)
        return
    if not isinstance(node, yaml.MappingNode):
        raise NominalEditError(f"'joints' at line {node.start_mark.line + 1} is not a mapping")
    present = {k.value: v for k, v in _pairs(node)}
    for name, value in joints.items():
        if name in present:
            s.scalar(present[name], value)
    s.add_keys(node, [(name, text) for name, text in items if name not in present])


def edit_nominal_text(text: str, phase: int, nominal: int, pose: NominalPose) -> str:
    """The task file text with phases[phase].nominal[nominal] set to `pose`."""
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    entry = _nominal_node(root, phase, nominal)
    splicer = _Splicer(text, entry)
    _edit_base(splicer, entry, pose)
    _edit_joints(splicer, entry, pose.joints)
    return splicer.apply()


def save_nominal(path: Path, phase: int, nominal: int, pose: NominalPose,
                 validate: Callable[[Path], None]) -> str:
    """Edit the task file in place; `validate(tmp)` must accept the new text first.

    The new text goes to a temporary file beside the original (so relative robot and
    environment paths resolve the same), is validated there, and only then replaces the
    original, so a failed save leaves the user's file untouched. Returns the new text.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    new_text = edit_nominal_text(text, phase, nominal, pose)
    tmp = path.with_name(f".{path.name}.editor.tmp")
    try:
        tmp.write_text(new_text, encoding="utf-8")
        validate(tmp)
        os.chmod(tmp, path.stat().st_mode & 0o7777)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return new_text
