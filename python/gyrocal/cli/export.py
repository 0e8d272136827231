"""``gyrocal export``: calibration JSON <-> firmware image, and a C header for firmware.

The input's kind is read from its bytes (an image starts with the magic ``GYROCAL\\x1a``;
anything else is read as a calibration file), the output's from its extension: ``.bin`` /
``.img`` an image, ``.h`` a C header, ``.json`` a calibration file.  Every output is written
atomically and only after the whole conversion (and the image checks) succeeded.
"""
from __future__ import annotations

import hashlib
import os
import pathlib

from ._usage import UsageError

__all__ = ["run", "OUTPUT_KINDS"]

OUTPUT_KINDS = {".bin": "image", ".img": "image", ".h": "header", ".json": "json"}


def run(args) -> int:
    from .. import __version__
    from ..files import atomic_write_bytes, atomic_write_text, check_writable
    from ..files import calibration_file as cf
    from ..files import calibration_image as ci
    from ..files.calibration_header import header_text

    src = pathlib.Path(args.input)
    dst = pathlib.Path(args.output)
    kind = OUTPUT_KINDS.get(dst.suffix.lower())
    if kind is None:
        raise UsageError(f"output {dst}: extension {dst.suffix or '(none)'!r} is not one of "
                         f"{', '.join(OUTPUT_KINDS)} (image, C header, calibration JSON)")
    if args.c_prefix is not None and kind != "header":
        raise UsageError("--c-prefix applies to a .h output only")
    if not src.is_file():
        raise FileNotFoundError(f"input {src} does not exist")
    if dst.exists() and os.path.samefile(src, dst):
        raise FileExistsError(f"{dst} is the input; inputs are never modified (choose another -o)")
    check_writable(dst, args.force)

    data = src.read_bytes()
    if ci.is_image(data):
        img = ci.unpack_image(data, src)
        doc = ci.document_from_image(img, src.resolve(), hashlib.sha256(data).hexdigest(),
                                     __version__)
    elif kind == "json":
        raise UsageError(f"{src} is a calibration file already: export converts JSON to an "
                         f"image (.bin) or a C header (.h), and an image back to JSON")
    else:
        img = ci.image_from_document(cf.read_calibration_file(src), src)

    if kind == "image":
        atomic_write_bytes(dst, ci.pack_image(img, src), force=args.force)
    elif kind == "header":
        prefix = args.c_prefix or "gyrocal_cal"
        try:
            text = header_text(img, prefix, origin=src.name)
        except ValueError as err:
            raise UsageError(str(err)) from None
        atomic_write_text(dst, text, force=args.force)
    else:
        cf.write_calibration_file(dst, doc, force=args.force)
    return 0
