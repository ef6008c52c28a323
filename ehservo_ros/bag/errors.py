"""
Every error the bag package raises, each a :class:`BagError` and a built-in exception.

``except BagError`` catches each of them; each is also the built-in exception its kind
suggests.

* :class:`BagError` (an :class:`OSError`): the bag cannot be written or read, e.g. the folder
  is not writable or the disk is full. ``errno`` and ``filename`` are set when known.
* :class:`BagExistsError` (also a :class:`FileExistsError`): the bag folder already exists; a
  bag is never overwritten.
* :class:`BagFormatError` (also a :class:`ValueError`): the files are not a rosbag2 MCAP bag,
  or are damaged beyond what the tolerant reader accepts.
* :class:`UnknownTopicError` (also a :class:`KeyError`): a topic was written before it was added.
* :class:`DefinitionNotFoundError` (also a :class:`LookupError`): no ``.msg`` definition was found
  for a message type among the installed ROS packages.
* :class:`BagClosedError` (also a :class:`ValueError`, as for a closed Python file): the writer was
  used after :meth:`~ehservo_ros.bag.BagWriter.finish`.
"""

__all__ = [
    'BagError',
    'BagExistsError',
    'BagFormatError',
    'UnknownTopicError',
    'DefinitionNotFoundError',
    'BagClosedError',
]


class BagError(OSError):
    """A bag cannot be written or read (I/O level: permissions, full disk, missing file)."""


class BagExistsError(BagError, FileExistsError):
    """The bag folder exists already; bags are never overwritten."""


class BagFormatError(BagError, ValueError):
    """The files are not a readable rosbag2 MCAP bag."""


class UnknownTopicError(BagError, KeyError):
    """A message was written to a topic that was not added to the bag."""


class DefinitionNotFoundError(BagError, LookupError):
    """No ``.msg`` definition was found for a message type."""


class BagClosedError(BagError, ValueError):
    """The writer was used after it was finished."""
