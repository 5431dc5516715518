"""YAML loading that remembers where every value came from.

Scenario errors must name the file, the line and the field. PyYAML's safe
loader builds plain dicts and lists; here mappings and sequences are built as
``Node`` containers that also remember the line of each key/item. The safe
loader never constructs arbitrary Python objects, so scenario text can never
run code.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import yaml

from telecosim.errors import ScenarioError  # noqa: F401 — re-exported: the scenario modules raise it


class Mapping(dict):
    """A dict that knows the file it came from and the line of each key (1-based)."""

    line: int = 0
    key_lines: dict
    file = None
    key_files = None     # after a merge: key -> file it came from, where not `file`
    replace = False      # tagged !replace: an extending file replaces the base's mapping whole

    def line_of(self, key) -> int:
        return self.key_lines.get(key, self.line)

    def _adopt(self, other: "Mapping") -> "Mapping":
        """Take over ``other``'s origin (file, lines) in a copy of it."""
        self.file, self.line, self.key_lines = other.file, other.line, dict(other.key_lines)
        self.key_files, self.replace = other.key_files, other.replace
        return self

    def file_of(self, key):
        return (self.key_files or {}).get(key, self.file)


class Sequence(list):
    """A list that knows the file it came from and the line of each item (1-based)."""

    line: int = 0
    item_lines: list
    file = None

    def line_of(self, index) -> int:
        if 0 <= index < len(self.item_lines):
            return self.item_lines[index]
        return self.line

    def file_of(self, index):
        return self.file


def finite_number(value) -> bool:
    """A real number that fits a float and is finite (YAML integers may be of any size; bools are not numbers)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def is_file(path) -> bool:
    """Path.is_file that says False, not OSError, for a name the system refuses (too long, bad bytes)."""
    try:
        return Path(path).is_file()
    except (OSError, ValueError):
        return False


def plain(node):
    """Mapping/Sequence trees of the loader -> plain dicts and lists (for yaml.safe_dump)."""
    if isinstance(node, dict):
        return {k: plain(v) for k, v in node.items()}
    if isinstance(node, list):
        return [plain(v) for v in node]
    return node


# libyaml's parser where PyYAML has it (15× faster on a scenario: ~1 ms against ~19 ms for experiment1.yaml, which
# every run and sweep point pays), PyYAML's own otherwise: both keep every node's line and refuse control characters.
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _LineLoader(_SAFE_LOADER):
    source_file = None


def _construct_mapping(loader, node):
    loader.flatten_mapping(node)
    result = Mapping()
    result.file = loader.source_file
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
    result.file = loader.source_file
    result.line = node.start_mark.line + 1
    result.item_lines = [child.start_mark.line + 1 for child in node.value]
    return result


def _construct_replacing_mapping(loader, node):
    """``!replace {..}``: in a scenario that extends another, replace the base's mapping whole."""
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, "!replace applies to a mapping only (lists always replace the base's list)",
            node.start_mark)
    result = _construct_mapping(loader, node)
    result.replace = True
    return result


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_LineLoader.add_constructor("!replace", _construct_replacing_mapping)
_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


def load_yaml(path: Path, texts: dict | None = None):
    """Parse a YAML file into Mapping/Sequence nodes; errors become ScenarioError.

    ``texts`` (resolved path -> text) gets the text parsed: what a run records is what it read,
    not the file as it is when the record is written."""
    path = Path(path)
    if not is_file(path):
        raise ScenarioError(path, 0, "(file)", "an existing scenario file", str(path))
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(path, 0, "(file)", "a readable UTF-8 text file", str(e)) from None
    if texts is not None:
        texts[path.resolve()] = text
    loader = None
    try:
        loader = _LineLoader(text)        # the reader refuses control characters already here
        loader.source_file = path
        return loader.get_single_data()
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark else 0
        raise ScenarioError(path, line, "(syntax)", "well-formed YAML", str(e.problem or e)) from None
    except yaml.YAMLError as e:
        raise ScenarioError(path, 0, "(syntax)", "well-formed YAML", str(e)) from None
    except RecursionError:
        raise ScenarioError(path, 0, "(syntax)", "YAML nested less deeply (hundreds of levels are refused)") from None
    finally:
        if loader is not None:
            loader.dispose()


MAX_EXTENDS = 5


def load_scenario_tree(path: Path, _chain=(), texts: dict | None = None):
    """Load a scenario, resolving ``extends: BASE.yaml`` (relative to the file).

    The file's fields are merged over the base's: mappings key by key, recursively
    (so one unit's parameter can be overridden alone), anything else replaced; a
    mapping tagged ``!replace`` replaces the base's mapping whole.
    Every node keeps the file it came from, so errors point at the right file.
    Returns (merged root, list of files read); ``texts`` gets their texts (``load_yaml``).
    """
    path = Path(path).resolve()
    if path in _chain:
        raise ScenarioError(path, 0, "extends", "no cycle of extends", " -> ".join(str(p) for p in _chain + (path,)))
    if len(_chain) >= MAX_EXTENDS:
        raise ScenarioError(path, 0, "extends", f"at most {MAX_EXTENDS} levels of extends")
    root, files = resolve_extends(load_yaml(path, texts), path, _chain, texts)
    return root, files + [path]


def resolve_extends(root, path: Path, _chain=(), texts: dict | None = None):
    """Merge ``root`` (read from ``path``, or built in memory with that origin) over its ``extends:`` base.

    Returns (merged root, list of base files read)."""
    if not isinstance(root, Mapping) or "extends" not in root:
        return root, []
    base_name = root["extends"]
    if not isinstance(base_name, str) or not base_name:
        raise ScenarioError(path, root.line_of("extends"), "extends", "a path to a base scenario file", base_name)
    base_path = path.parent / base_name
    if not is_file(base_path):
        raise ScenarioError(path, root.line_of("extends"), "extends", "an existing base scenario file", str(base_path))
    base, files = load_scenario_tree(base_path, _chain + (path,), texts)
    if not isinstance(base, Mapping):
        raise ScenarioError(base_path, 1, "(top level)", "a mapping of scenario fields", type(base).__name__)
    root = Mapping(root)._adopt(root)
    del root["extends"]
    return merge(base, root), files


def tree_from_data(data, origin: Path):
    """Plain dicts and lists (a scenario built in memory) -> Mapping/Sequence nodes from ``origin``.

    They carry no line numbers (0), so errors name the origin and the field. A dict
    whose ``replace`` attribute is true (see ``Replace``) replaces the base's mapping whole.
    """
    if isinstance(data, dict):
        node = Mapping((k, tree_from_data(v, origin)) for k, v in data.items())
        node.file, node.line, node.key_lines = origin, 0, {}
        node.replace = bool(getattr(data, "replace", False))
        return node
    if isinstance(data, (list, tuple)):
        node = Sequence(tree_from_data(v, origin) for v in data)
        node.file, node.line, node.item_lines = origin, 0, []
        return node
    return data


class Replace(dict):
    """A mapping in an in-memory scenario that replaces the base's mapping whole (``!replace`` in a file)."""

    replace = True


def merge(base: Mapping, over: Mapping) -> Mapping:
    """``over`` merged onto ``base``, mapping by mapping; a mapping of ``over`` tagged replace replaces the base's.
    The result keeps ``base``'s own tag: two overlays merged first (the API's overrides onto a mapping) still
    replace what the first one replaced."""
    out = Mapping(base)
    out.file, out.line, out.key_lines = base.file, base.line, dict(base.key_lines)
    out.key_files, out.replace = dict(base.key_files or {}), base.replace
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), Mapping) and not value.replace:
            out[key] = merge(base[key], value)
        else:
            out[key] = value
        out.key_lines[key] = over.line_of(key)
        out.key_files[key] = over.file_of(key)
    return out


# ---------------------------------------------------------------- reading fields (both validation passes)

def field_error(scn_path, node, key, field_name, expected, got=None):
    """An error at `node[key]`, naming the file that value came from (extends: may merge files)."""
    if isinstance(node, (Mapping, Sequence)):
        return ScenarioError(node.file_of(key) or scn_path, node.line_of(key), field_name, expected, got)
    return ScenarioError(scn_path, 0, field_name, expected, got)


def number_field(node, key, path, field_name, *, positive=False, nonneg=False, default=None, low=None, high=None):
    value = node.get(key, default) if isinstance(node, dict) else default
    if not finite_number(value):
        raise field_error(path, node, key, field_name, number_expected(value), value)
    if positive and value <= 0:
        raise field_error(path, node, key, field_name, "a positive number", value)
    if nonneg and value < 0:
        raise field_error(path, node, key, field_name, "a non-negative number", value)
    if low is not None and not (low <= value <= high):
        raise field_error(path, node, key, field_name, f"a value in [{low}, {high}]", value)
    return float(value)


YAML11_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def number_expected(value) -> str:
    """What a number field expects, with the YAML 1.1 trap spelled out (PyYAML reads 1e3 as text)."""
    if isinstance(value, str) and YAML11_FLOAT.fullmatch(value.strip()):
        mantissa, exponent = value.strip().lower().split("e")
        return (f"a finite number (YAML reads {value!r} as text: write it with a decimal point and a sign, "
                f"{float(mantissa):.1f}e{int(exponent):+d})")
    return "a finite number"


def mapping_field(node, key, path, field_name, required=False):
    value = node.get(key)
    if value is None and not required:
        empty = Mapping()
        empty.line, empty.key_lines = node.line_of(key), {}
        return empty
    if not isinstance(value, dict):
        raise field_error(path, node, key, field_name, "a mapping", value)
    return value


def sequence_field(node, key, path, field_name):
    value = node.get(key)
    if value is None:
        empty = Sequence()
        empty.line, empty.item_lines = node.line_of(key), []
        return empty
    if not isinstance(value, list):
        raise field_error(path, node, key, field_name, "a list", value)
    return value


def check_fields(node, allowed, path, where):
    unknown = [k for k in node if k not in allowed]
    if unknown:
        raise field_error(path, node, unknown[0], f"{where}{unknown[0]}", f"one of {sorted(allowed)}", unknown[0])
