"""Bag names as rosbag2 makes them (``rosbag2_YYYY_MM_DD-HH_MM_SS``), never reused."""

from pathlib import Path
import time
from typing import Optional, Union

__all__ = ['default_bag_name', 'unique_bag_path']


def default_bag_name(prefix: str = 'rosbag2', when: Optional[float] = None) -> str:
    """Return ``'<prefix>_YYYY_MM_DD-HH_MM_SS'`` for ``when`` (local time; default now)."""
    stamp = time.strftime('%Y_%m_%d-%H_%M_%S', time.localtime(when))
    return f'{prefix}_{stamp}'


def unique_bag_path(folder: Union[str, Path], name: Optional[str] = None,
                    prefix: str = 'rosbag2') -> Path:
    """
    Return a bag path that does not exist yet.

    That is ``folder/name`` (default name: :func:`default_bag_name`) if free, else the first
    free ``folder/name_1``, ``folder/name_2``, ... so that a new recorder never reuses a bag.

    The check and the writer's ``mkdir`` are separate steps; :class:`~.BagWriter` still
    refuses to overwrite if another process takes the name in between.

    """
    folder = Path(folder)
    name = name or default_bag_name(prefix)
    candidate = folder / name
    n = 0
    while candidate.exists():
        n += 1
        candidate = folder / f'{name}_{n}'
    return candidate
