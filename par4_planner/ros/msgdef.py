"""Full ``ros2msg`` message definitions, built from the installed ``.msg`` files.

The text is what rosbag2's mcap storage writes as a channel's schema and what Foxglove parses:
the message's own ``.msg`` file, then one block per nested type (depth first, each type once)::

    <text of pkg/msg/Type.msg>
    ================================================================================
    MSG: std_msgs/Header
    <text of std_msgs/msg/Header.msg>
    ...

The ``.msg`` files are looked up as ``<prefix>/share/<pkg>/msg/<Type>.msg`` for each prefix on
``AMENT_PREFIX_PATH`` (a full ROS install, this workspace's ``install/``), then in the Python
environment's own prefix (``sys.prefix``), where the ROS 2 wheels from PyPI put their ``share/``
(a ``.venv`` is not on ``AMENT_PREFIX_PATH``). No rclpy here: this module only reads files.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

__all__ = ["MSG_SEPARATOR", "MsgDefinitionError", "find_msg_file", "full_definition", "prefixes"]

#: The line between two definitions (80 '='), as in rosbag2 and ROS 1 bags.
MSG_SEPARATOR = "=" * 80

# ROS 2 .msg primitive types (rosidl): fields of these types have no definition of their own.
_PRIMITIVES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)
# "float64[3]", "string<=10", "Point[<=5]", "int32[]": the type without bound or array suffix
_TYPE_RE = re.compile(r"^([A-Za-z][\w/]*)")


class MsgDefinitionError(LookupError):
    """A message type whose ``.msg`` file (or a nested type's) is not installed or malformed."""


def prefixes() -> list[Path]:
    """The prefixes searched for ``share/<pkg>/msg``: AMENT_PREFIX_PATH, then sys.prefix."""
    out = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    env = Path(sys.prefix)
    if env not in out:
        out.append(env)
    return out


def _split(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, Type)."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg" and parts[0] and parts[2]:
        return parts[0], parts[2]
    if len(parts) == 2 and all(parts):
        return parts[0], parts[1]
    raise MsgDefinitionError(
        f"message type '{type_name}' is not of the form pkg/msg/Type (or pkg/Type)"
    )


def find_msg_file(type_name: str, search: list[Path] | None = None) -> Path:
    """Return the installed ``.msg`` file of ``type_name`` (``pkg/msg/Type`` or ``pkg/Type``).

    Args:
        type_name: the message type.
        search: install prefixes to look in; default ``prefixes()``.

    Raises:
        MsgDefinitionError: no prefix has it; the message lists the paths tried.
    """
    pkg, name = _split(type_name)
    tried = []
    for prefix in prefixes() if search is None else search:
        path = prefix / "share" / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path
        tried.append(str(path))
    raise MsgDefinitionError(f"no .msg file for '{type_name}'; tried {tried}")


def _dependencies(text: str, pkg: str) -> list[str]:
    """The non-primitive field types of a ``.msg`` text, as ``pkg/Type``, in order of appearance.

    Constants (``uint8 PICKED = 0``) are always primitive, so every line's first token is enough.
    A type without a package is of the message's own package (``Header`` alone is
    ``std_msgs/Header``, as rosidl reads it).
    """
    deps: list[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        match = _TYPE_RE.match(line)
        if match is None:
            continue
        base = match.group(1)
        if base in _PRIMITIVES:
            continue
        if "/" in base:
            dep_pkg, dep_name = _split(base)
        elif base == "Header":
            dep_pkg, dep_name = "std_msgs", "Header"
        else:
            dep_pkg, dep_name = pkg, base
        full = f"{dep_pkg}/{dep_name}"
        if full not in deps:
            deps.append(full)
    return deps


def full_definition(type_name: str, search: list[Path] | None = None) -> str:
    """Return the ``ros2msg`` schema text of ``type_name``: its ``.msg``, then every nested type.

    Args:
        type_name: ``pkg/msg/Type`` (what ``get_topic_names_and_types`` reports) or ``pkg/Type``.
        search: install prefixes to look in; default ``prefixes()``.

    Raises:
        MsgDefinitionError: the type or one of its nested types is not installed.
    """
    pkg, name = _split(type_name)
    root = find_msg_file(type_name, search).read_text()
    blocks = [root.rstrip("\n")]
    seen = {f"{pkg}/{name}"}
    stack = list(reversed(_dependencies(root, pkg)))  # depth first, in field order
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        try:
            text = find_msg_file(dep, search).read_text()
        except MsgDefinitionError as err:
            raise MsgDefinitionError(f"{type_name} needs {dep}: {err}") from err
        blocks.append(f"{MSG_SEPARATOR}\nMSG: {dep}\n{text.rstrip(chr(10))}")
        dep_pkg = dep.split("/")[0]
        stack.extend(reversed([d for d in _dependencies(text, dep_pkg) if d not in seen]))
    return "\n".join(blocks) + "\n"
