"""The ``.npz`` files of nrns (shards, graphs, feature caches): written deterministically and
atomically, read back with every byte accounted for.

`read_npz` reads each member's ``.npy`` header first and checks that the data it declares
fills the member exactly, before allocating anything; the zip's CRC is checked as the data
is read. So a truncated, bit-flipped or hand-edited file raises the caller's `InputError`
naming the file and the member, never a zipfile, zlib or numpy exception, nor a huge
allocation from a damaged shape.

`stored_array` locates one member in its file, so that streaming datasets read a few rows
of it (`StoredArray`) without reading the file.
"""

from __future__ import annotations

import io
import math
import os
import struct
import tokenize
import zipfile
import zlib
from dataclasses import dataclass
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


@dataclass(frozen=True)
class StoredArray:
    """Where one C-ordered member of an uncompressed ``.npz`` lies in its file, so that a
    streaming dataset reads a few of its rows with one ``pread`` each and nothing else of
    the file. Made by `stored_array`; rows are read in any process (DataLoader workers)."""

    path: Path
    offset: int  # byte offset of the array's data in the file
    dtype: np.dtype
    shape: tuple[int, ...]
    error: type[InputError]  # what a failed read raises

    @property
    def row_bytes(self) -> int:
        return self.dtype.itemsize * math.prod(self.shape[1:])

    def read(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start..stop`` (along the first axis), or `error` naming the file."""
        if not 0 <= start <= stop <= self.shape[0]:
            raise self.error(f"{self.path}: rows {start}..{stop} are outside the stored {self.shape[0]}")
        size = (stop - start) * self.row_bytes
        try:
            with open(self.path, "rb") as handle:
                data = os.pread(handle.fileno(), size, self.offset + start * self.row_bytes)
        except OSError as failure:
            raise self.error(f"{self.path}: cannot be read: {failure}") from failure
        if len(data) != size:
            raise self.error(f"{self.path}: truncated since it was indexed: {len(data)} of {size} bytes read")
        return np.frombuffer(data, dtype=self.dtype).reshape(stop - start, *self.shape[1:])

    def rows(self, indices: np.ndarray) -> np.ndarray:
        """The rows at ``indices``, in their order."""
        if len(indices) == 0:
            return np.zeros((0, *self.shape[1:]), dtype=self.dtype)
        return np.concatenate([self.read(int(i), int(i) + 1) for i in indices])


_LOCAL_HEADER = struct.Struct("<4s22xHH")  # signature, ..., file name length, extra field length


def stored_array(path: Path, name: str, error: type[InputError]) -> StoredArray:
    """Locate member ``name`` of an ``.npz`` written by `write_npz` (stored, not compressed;
    C order), or ``error`` naming the file and the member. Its bytes are checked only as
    far as the header goes: read the file once with `read_npz` to check the rest."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            info = archive.getinfo(f"{name}.npy")
            if info.compress_type != zipfile.ZIP_STORED:
                raise ValueError("is compressed; only stored members can be read in place")
            with archive.open(info) as member:
                version = np.lib.format.read_magic(member)
                read_header = (
                    np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                )
                shape, fortran_order, dtype = read_header(member)
                header_bytes = member.tell()
            if fortran_order or dtype.hasobject or not shape:
                raise ValueError(f"is {dtype} {shape}, expected a C-ordered array of rows")
            if header_bytes + math.prod(shape) * dtype.itemsize != info.file_size:
                raise ValueError(f"header declares {dtype} {shape}, which does not fill its {info.file_size} bytes")
            with open(path, "rb") as handle:
                handle.seek(info.header_offset)
                signature, name_length, extra_length = _LOCAL_HEADER.unpack(handle.read(_LOCAL_HEADER.size))
            if signature != b"PK\x03\x04":
                raise ValueError("local file header is damaged")
    except _DAMAGE as damage:
        raise error(f"{path}: member {name}.npy cannot be read in place: {damage}") from damage
    start = info.header_offset + _LOCAL_HEADER.size + name_length + extra_length + header_bytes
    return StoredArray(path, start, dtype, tuple(shape), error)
