"""YAML loading that remembers where every value came from.

Scenario errors must name the file, the line and the field. PyYAML's safe
loader builds plain dicts and lists; here mappings and sequences are built as
``Node`` containers that also remember the line of each key/item. The safe
loader never constructs arbitrary Python objects, so scenario text can never
run code.
"""
from __future__ import annotations

from pathlib import Path

import yaml


class ScenarioError(Exception):
    """Invalid user input. Exit code 2 in the CLI."""

    def __init__(self, file, line, field, expected, got=None):
        self.file, self.line, self.field, self.expected = file, line, field, expected
        where = f"{file}:{line}" if line else f"{file}"
        got_text = "" if got is None else f", got {got!r}"
        super().__init__(f"{where}: {field}: expected {expected}{got_text}")


class Mapping(dict):
    """A dict that knows the line of each key (1-based)."""

    line: int = 0
    key_lines: dict

    def line_of(self, key) -> int:
        return self.key_lines.get(key, self.line)


class Sequence(list):
    """A list that knows the line of each item (1-based)."""

    line: int = 0
    item_lines: list

    def line_of(self, index) -> int:
        if 0 <= index < len(self.item_lines):
            return self.item_lines[index]
        return self.line


class _LineLoader(yaml.SafeLoader):
    pass


def _construct_mapping(loader, node):
    loader.flatten_mapping(node)
    result = Mapping()
    result.line = node.start_mark.line + 1
    result.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "found an unhashable key", key_node.start_mark) from None
        if key in result:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        result[key] = loader.construct_object(value_node, deep=True)
        result.key_lines[key] = key_node.start_mark.line + 1
    return result


def _construct_sequence(loader, node):
    result = Sequence(loader.construct_object(child, deep=True) for child in node.value)
    result.line = node.start_mark.line + 1
    result.item_lines = [child.start_mark.line + 1 for child in node.value]
    return result


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


def load_yaml(path: Path):
    """Parse a YAML file into Mapping/Sequence nodes; errors become ScenarioError."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(path, 0, "(file)", "an existing scenario file", str(path))
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(path, 0, "(file)", "a readable UTF-8 text file", str(e)) from None
    try:
        return yaml.load(text, Loader=_LineLoader)  # noqa: S506 — SafeLoader subclass
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark else 0
        raise ScenarioError(path, line, "(syntax)", "well-formed YAML", str(e.problem or e)) from None
    except yaml.YAMLError as e:
        raise ScenarioError(path, 0, "(syntax)", "well-formed YAML", str(e)) from None
