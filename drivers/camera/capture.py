"""When a camera export was taken: a radiometric JPEG's EXIF DateTimeOriginal (with its
SubSecTimeOriginal and OffsetTimeOriginal), the camera's own clock; a file without one (a FLIR
Tools CSV) has only its modification time. Pillow reads the EXIF block."""

from __future__ import annotations

from datetime import datetime, timedelta
from pathlib import Path

from PIL import Image, UnidentifiedImageError

_EXIF_IFD, _DATE_ORIGINAL, _SUBSEC_ORIGINAL, _OFFSET_ORIGINAL = 0x8769, 0x9003, 0x9291, 0x9011


class CaptureTimeError(ValueError):
    """The file's capture time cannot be read: not a JPEG, or a malformed DateTimeOriginal."""


def exif_original(path: Path) -> datetime | None:
    """The EXIF capture time (aware when the file gives its offset, else the camera's wall time);
    None when the image has none."""
    try:
        with Image.open(path) as image:
            exif = image.getexif().get_ifd(_EXIF_IFD)
    except (OSError, UnidentifiedImageError) as exc:
        raise CaptureTimeError(f"not a readable JPEG ({exc}): truncated, or not an image") from None
    stamp = exif.get(_DATE_ORIGINAL)
    if not stamp:
        return None
    text = str(stamp).strip("\x00 ")
    offset = str(exif.get(_OFFSET_ORIGINAL, "")).strip("\x00 ")
    try:
        moment = datetime.strptime(text + offset, "%Y:%m:%d %H:%M:%S" + ("%z" if offset else ""))
    except ValueError:
        raise CaptureTimeError(f"EXIF DateTimeOriginal {text!r} is not YYYY:MM:DD HH:MM:SS") from None
    subsec = str(exif.get(_SUBSEC_ORIGINAL, "")).strip("\x00 ")
    return moment + timedelta(seconds=float(f"0.{subsec}")) if subsec.isdigit() else moment


def captured_epoch(path: Path) -> float:
    """Seconds since 1970 the export was taken: EXIF (a time without offset read in this PC's
    zone, which the camera's clock is set to) or, lacking it, the file's modification time."""
    moment = None
    if path.suffix.lower() in (".jpg", ".jpeg"):
        try:
            moment = exif_original(path)
        except CaptureTimeError:
            moment = None   # the reader reports a bad file; its time is then the file's own
    if moment is None:
        return path.stat().st_mtime
    return (moment if moment.tzinfo is not None else moment.astimezone()).timestamp()
