"""Exception types. The library raises these; only ``videosprites.cli`` turns them into a
one-line message and exit code 2."""


class VideoSpritesError(Exception):
    """Base class: a problem the user can fix, with a message saying how."""


class InputError(VideoSpritesError):
    """An input file is missing, unreadable or of the wrong kind."""


class FormatError(InputError):
    """A project file has the wrong format version or lacks a dataset."""


class ParameterError(VideoSpritesError, ValueError):
    """An option or argument is out of range."""


class StaleError(VideoSpritesError):
    """A stage's input changed after the stage ran; the message names the stage to rerun."""


class ExtractionError(VideoSpritesError):
    """The object could not be extracted well enough from the video."""


class DiskFullError(VideoSpritesError):
    """The file system of an output has no room; nothing was changed."""
