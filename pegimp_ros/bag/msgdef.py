"""Message definitions in rosbag2's layout and their RIHS01 type hashes.

The definition text is built exactly as rosbag2 (Jazzy) does in
``LocalMessageDefinitionSource``: the root ``.msg`` file verbatim, then for every dependency
(sorted by name, expanded depth-first, each once) a newline, 80 ``=``, ``MSG: pkg/Type`` as
written in the field (bare names get the current package) and that file verbatim. Types with
only an ``.idl`` file use the ``ros2idl`` variant. The files come from the installed share
directories (``share/<pkg>/msg``), found through the ament index.
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Final

from pegimp_ros.bag.errors import DefinitionNotFoundError

SEPARATOR: Final = "=" * 80
PRIMITIVE_TYPES: Final = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string"})
# The same patterns rosbag2 uses to find dependencies in .msg and .idl texts.
_MSG_FIELD_TYPE: Final = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE: Final = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
_NAME: Final = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME: Final = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")
_MAX_DEPTH: Final = 50


@dataclass(frozen=True)
class MessageDefinition:
    """A full definition: ``encoding`` is ``ros2msg`` or ``ros2idl``, ``text`` the schema data."""

    type_name: str
    encoding: str
    text: str


def _prefixes() -> list[Path]:
    env = os.environ.get("AMENT_PREFIX_PATH", "")
    prefixes = [Path(p) for p in env.split(os.pathsep) if p]
    if Path(sys.prefix) not in prefixes:
        prefixes.append(Path(sys.prefix))
    return prefixes


@cache
def package_share_directory(package: str) -> Path:
    """Return the share directory of an installed ROS package.

    Uses ``ament_index_python`` when ``AMENT_PREFIX_PATH`` is set, else the ament index of the
    running interpreter's prefix (the pip-installed ROS wheels).

    :raises DefinitionNotFoundError: the package is not installed.
    """
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            return Path(get_package_share_directory(package))
        except PackageNotFoundError:
            pass
    for prefix in _prefixes():
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            return prefix / "share" / package
    raise DefinitionNotFoundError(
        f"ROS package {package!r} is not installed (not in the ament index of "
        f"{', '.join(str(p) for p in _prefixes())})")


def _split_type(type_name: str) -> tuple[str, str, str]:
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise DefinitionNotFoundError(
            f"message type {type_name!r} is not of the form pkg/msg/Type or pkg/Type")
    package, namespace, name = match.groups()
    return package, namespace or "msg", name


def _interface_file(type_name: str, extension: str) -> Path:
    package, namespace, name = _split_type(type_name)
    path = package_share_directory(package) / namespace / f"{name}{extension}"
    if not path.is_file():
        raise DefinitionNotFoundError(f"no {extension} definition for {type_name} ({path})")
    return path


def msg_dependencies(text: str, package: str) -> list[str]:
    """Return the sorted non-primitive field types of a .msg text, as rosbag2 names them."""
    dependencies: set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(dependencies)


def _idl_dependencies(text: str) -> list[str]:
    return sorted({match.group(1) for match in _IDL_INCLUDE.finditer(text)})


def _read(path: Path) -> str:
    # Binary read and UTF-8 decode keep the file byte for byte (no newline translation).
    return path.read_bytes().decode("utf-8")


def _full_text(root: str, extension: str, kind: str) -> str:
    seen: set[str] = set()

    def expand(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionNotFoundError(f"definition of {root} nests too deeply")
        text = _read(_interface_file(type_name, extension))
        if extension == ".msg":
            dependencies = msg_dependencies(text, _split_type(type_name)[0])
        else:
            dependencies = _idl_dependencies(text)
        for dependency in dependencies:
            if dependency not in seen:
                seen.add(dependency)
                text += f"\n{SEPARATOR}\n{kind}: {dependency}\n" + expand(dependency, depth - 1)
        return text

    if extension == ".msg":
        return expand(root, _MAX_DEPTH)
    return f"{SEPARATOR}\n{kind}: {root}\n" + expand(root, _MAX_DEPTH)


@cache
def message_definition(type_name: str) -> MessageDefinition:
    """Return the full definition of ``type_name`` (``pkg/msg/Type``) in rosbag2's layout.

    :raises DefinitionNotFoundError: neither a .msg nor an .idl file is installed.
    """
    try:
        return MessageDefinition(type_name, "ros2msg", _full_text(type_name, ".msg", "MSG"))
    except DefinitionNotFoundError as msg_error:
        try:
            return MessageDefinition(type_name, "ros2idl", _full_text(type_name, ".idl", "IDL"))
        except DefinitionNotFoundError:
            raise msg_error from None  # the .msg lookup's error is the one to show


@cache
def type_hash(type_name: str) -> str:
    """Return the RIHS01 type hash of ``type_name``.

    Taken from the type description that rosidl generated at build time
    (``share/<pkg>/msg/<Type>.json``); computed with rosbags from the definition text when
    that file is missing.

    :raises DefinitionNotFoundError: the type is not installed.
    """
    package, namespace, name = _split_type(type_name)
    full_name = f"{package}/{namespace}/{name}"
    description = package_share_directory(package) / namespace / f"{name}.json"
    if description.is_file():
        try:
            document = json.loads(description.read_text(encoding="utf-8"))
            for entry in document.get("type_hashes", []):
                if entry.get("type_name") == full_name:
                    return str(entry["hash_string"])
        except (ValueError, KeyError, TypeError, AttributeError):
            pass
    return computed_type_hash(full_name)


def computed_type_hash(type_name: str) -> str:
    """Compute the RIHS01 hash of ``type_name`` with rosbags from its definition text."""
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    definition = message_definition(type_name)
    store = get_typestore(Stores.EMPTY)
    if definition.encoding == "ros2msg":
        types = get_types_from_msg(definition.text, type_name)
    else:
        types = get_types_from_idl(definition.text)
    store.register(types)
    return store.hash_rihs01(type_name)
