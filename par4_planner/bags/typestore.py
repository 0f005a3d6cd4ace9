"""rosbag2 files with par4 messages, written and read by the pure-Python ``rosbags`` library.

rosbag2 itself is not available as a PyPI wheel; ``rosbags`` writes real rosbag2 directories
(``metadata.yaml`` + mcap or sqlite3 storage) that ``ros2 bag play`` on a full install accepts.
The par4_msgs types are registered from the installed ``.msg`` files, so a bag's type definitions
are exactly the ones the running stack uses.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict

__all__ = ["find_msg_dir", "par4_typestore"]

_REPO_MSG_DIR = Path(__file__).resolve().parent.parent / "par4_msgs" / "msg"


def find_msg_dir() -> Path:
    """Return the directory of the installed par4_msgs ``.msg`` files.

    Searches ``AMENT_PREFIX_PATH`` (``<prefix>/share/par4_msgs/msg``) and falls back to the source
    tree. Raises ``FileNotFoundError`` naming the places searched.
    """
    searched = []
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        candidate = Path(prefix) / "share" / "par4_msgs" / "msg"
        searched.append(str(candidate))
        if candidate.is_dir():
            return candidate
    searched.append(str(_REPO_MSG_DIR))
    if _REPO_MSG_DIR.is_dir():
        return _REPO_MSG_DIR
    raise FileNotFoundError(f"par4_msgs .msg files not found; searched {searched}")


def par4_typestore(msg_dir: Path | None = None) -> Typestore:
    """Return a ROS 2 Jazzy typestore with every ``par4_msgs/msg`` type registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: Typesdict = {}
    for path in sorted((msg_dir or find_msg_dir()).glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"par4_msgs/msg/{path.stem}"))
    store.register(types)
    return store
