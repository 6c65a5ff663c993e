"""The ``.npz`` files of nrns (shards, graphs, feature caches): written deterministically and
atomically, read back with every byte accounted for.

`read_npz` reads each member's ``.npy`` header first and checks that the data it declares
fills the member exactly, before allocating anything; the zip's CRC is checked as the data
is read. So a truncated, bit-flipped or hand-edited file raises the caller's `InputError`
naming the file and the member, never a zipfile, zlib or numpy exception, nor a huge
allocation from a damaged shape.
"""

from __future__ import annotations

import io
import math
import struct
import tokenize
import zipfile
import zlib
from pathlib import Path

import numpy as np

from nrns.errors import InputError
from nrns.runinfo import atomic_write_bytes

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
# What zipfile and numpy's header parser raise on damaged bytes: zipfile raises
# NotImplementedError for an unknown compression method and RuntimeError for an
# "encrypted" flag, both one flipped bit away; numpy's header parser lets the tokenizer's
# and the parser's own errors through (found by tests/test_damaged_files.py).
_DAMAGE = (
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
    EOFError,
    OSError,
    ValueError,
    KeyError,
    NotImplementedError,
    RuntimeError,
    OverflowError,
    SyntaxError,
    tokenize.TokenError,
)


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Uncompressed ``.npz`` with fixed zip timestamps (the same arrays give the same
    bytes), written to a temporary name and renamed."""
    archive_bytes = io.BytesIO()
    with zipfile.ZipFile(archive_bytes, "w", compression=zipfile.ZIP_STORED) as archive:
        for name in sorted(arrays):
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            archive.writestr(info, buffer.getvalue())
    atomic_write_bytes(path, archive_bytes.getvalue())


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    with archive.open(info) as member:
        version = np.lib.format.read_magic(member)
        header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, fortran_order, dtype = header(member)
        if dtype.hasobject:
            raise ValueError("holds Python objects")
        count = math.prod(shape)
        if member.tell() + count * dtype.itemsize != info.file_size:
            raise ValueError(f"header declares {dtype} {shape}, which does not fill its {info.file_size} bytes")
        flat = np.empty(count, dtype=dtype)
        if member.readinto(memoryview(flat).cast("B")) != flat.nbytes or member.read(1):
            raise ValueError("data is cut short")
    return flat.reshape(shape, order="F" if fortran_order else "C")


def read_npz(path: Path, error: type[InputError], names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """The arrays of ``path`` (only ``names``, when given, where present), or ``error``
    naming the file and the damaged member."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: file is missing")
    member = None
    try:
        with zipfile.ZipFile(path) as archive:
            arrays = {}
            for info in archive.infolist():
                member = info.filename
                name = member.removesuffix(".npy")
                if names is None or name in names:
                    arrays[name] = _read_member(archive, info)
    except _DAMAGE as damage:
        where = f" (member {member})" if member else ""
        raise error(f"{path}: not a readable .npz, truncated or corrupted{where}: {damage}") from damage
    return arrays


def scalar_text(path: Path, arrays: dict[str, np.ndarray], name: str, error: type[InputError]) -> str:
    """A 0-d string field of a file read by `read_npz`."""
    value = arrays[name]
    if value.shape != () or value.dtype.kind != "U":
        raise error(f"{path}: field {name} must be a string, got {value.dtype} {value.shape}")
    return str(value)
