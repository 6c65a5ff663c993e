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
from functools import cached_property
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


def _npy_header(member) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, Fortran order, dtype) from the ``.npy`` header at the start of ``member``."""
    version = np.lib.format.read_magic(member)
    header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    return header(member)


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    with archive.open(info) as member:
        shape, fortran_order, dtype = _npy_header(member)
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

    @cached_property
    def row_bytes(self) -> int:
        return self.dtype.itemsize * math.prod(self.shape[1:])

    def read(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start..stop`` (along the first axis), or `error` naming the file."""
        descriptor = self._open()
        try:
            data = self._span(descriptor, start, stop)
        finally:
            os.close(descriptor)
        return np.frombuffer(data, dtype=self.dtype).reshape(-1, *self.shape[1:])

    def rows(self, indices) -> np.ndarray:
        """The rows at ``indices``, in their order (`gather_rows` of this array alone)."""
        indices = np.asarray(indices, dtype=np.int64)
        return gather_rows([self], np.zeros_like(indices), indices)

    def _open(self) -> int:
        try:
            return os.open(self.path, os.O_RDONLY)
        except OSError as failure:
            raise self.error(f"{self.path}: cannot be read: {failure}") from failure

    def _span(self, descriptor: int, start: int, stop: int) -> bytes:
        """The bytes of rows ``start..stop``, read with one ``pread`` from the open file."""
        if not 0 <= start <= stop <= self.shape[0]:
            raise self.error(f"{self.path}: rows {start}..{stop} are outside the stored {self.shape[0]}")
        size = (stop - start) * self.row_bytes
        try:
            data = os.pread(descriptor, size, self.offset + start * self.row_bytes)
        except OSError as failure:
            raise self.error(f"{self.path}: cannot be read: {failure}") from failure
        if len(data) != size:
            raise self.error(f"{self.path}: truncated since it was indexed: {len(data)} of {size} bytes read")
        return data


def gather_rows(arrays: list[StoredArray], which, rows) -> np.ndarray:
    """Row ``rows[i]`` of ``arrays[which[i]]`` for every ``i``, in that order: what a
    batch of a streaming dataset needs. Each file is opened once and each run of
    consecutive rows of a file read with one ``pread``, each row once. The arrays share
    one dtype and row shape (or the first one's error says which differs)."""
    which, rows = np.asarray(which, dtype=np.int64).ravel(), np.asarray(rows, dtype=np.int64).ravel()
    first = arrays[0]
    order = np.lexsort((rows, which))
    file, row = which[order], rows[order]
    distinct = np.ones(len(row), dtype=bool)
    distinct[1:] = (file[1:] != file[:-1]) | (row[1:] != row[:-1])
    inverse = np.empty(len(rows), dtype=np.int64)
    inverse[order] = np.cumsum(distinct) - 1
    file, row = file[distinct], row[distinct]
    starts = np.ones(len(row), dtype=bool)
    starts[1:] = (file[1:] != file[:-1]) | (row[1:] != row[:-1] + 1)
    runs = np.flatnonzero(starts)
    lengths = np.diff(runs, append=len(row))
    chunks, current, descriptor = [], None, None
    try:
        for run, length in zip(runs.tolist(), lengths.tolist()):
            array = arrays[int(file[run])]
            if array is not current:
                if array.dtype != first.dtype or array.shape[1:] != first.shape[1:]:
                    raise first.error(
                        f"{array.path}: rows of {array.dtype} {array.shape[1:]}, expected as {first.path}"
                    )
                if descriptor is not None:
                    os.close(descriptor)
                current, descriptor = array, None
                descriptor = array._open()
            chunks.append(array._span(descriptor, int(row[run]), int(row[run]) + length))
    finally:
        if descriptor is not None:
            os.close(descriptor)
    distinct_rows = np.frombuffer(b"".join(chunks), dtype=first.dtype).reshape(-1, *first.shape[1:])
    return distinct_rows[inverse]


@dataclass(frozen=True)
class _Member:
    start: int  # byte offset of the member (its .npy header) in the file
    size: int  # bytes of the member
    crc: int  # the zip's CRC-32 of those bytes
    offset: int  # byte offset of the array's data
    dtype: np.dtype
    shape: tuple[int, ...]


@dataclass(frozen=True)
class NpzLayout:
    """Where every member of an uncompressed ``.npz`` lies, with its CRC, found once: the
    file is then read again (`read`) with one ``pread`` and no zip or header parsing, each
    member checked against its CRC (a streaming dataset reads a small file per item)."""

    path: Path
    size: int
    members: dict[str, _Member]
    error: type[InputError]

    def read(self) -> dict[str, np.ndarray]:
        """Every member's array, as `read_npz` gives them."""
        buffer = np.empty(self.size, dtype=np.uint8)
        try:
            descriptor = os.open(self.path, os.O_RDONLY)
            try:
                count = os.preadv(descriptor, [buffer], 0)
            finally:
                os.close(descriptor)
        except OSError as failure:
            raise self.error(f"{self.path}: cannot be read: {failure}") from failure
        if count != self.size:
            raise self.error(f"{self.path}: truncated since it was indexed: {count} of {self.size} bytes read")
        arrays = {}
        for name, member in self.members.items():
            if zlib.crc32(buffer[member.start : member.start + member.size]) != member.crc:
                raise self.error(f"{self.path}: member {name}.npy is corrupted (its CRC differs from the zip's)")
            data = buffer[member.offset : member.start + member.size]
            arrays[name] = data.view(member.dtype).reshape(member.shape)
        return arrays

    def array(self, name: str) -> StoredArray:
        """Member ``name``, to be read a few rows at a time."""
        member = self.members.get(name)
        if member is None:
            raise self.error(f"{self.path}: field {name} is missing")
        if not member.shape:
            raise self.error(f"{self.path}: member {name}.npy is {member.dtype} (), expected an array of rows")
        return StoredArray(self.path, member.offset, member.dtype, member.shape, self.error)


_LOCAL_HEADER = struct.Struct("<4s22xHH")  # signature, ..., file name length, extra field length


def npz_layout(path: Path, error: type[InputError]) -> NpzLayout:
    """Locate every member of an ``.npz`` written by `write_npz` (stored, not compressed;
    C order), or ``error`` naming the file and the member. Only headers are read here: the
    data is checked against its CRC when it is read."""
    path = Path(path)
    members, name = {}, None
    try:
        size = path.stat().st_size
        with zipfile.ZipFile(path) as archive, open(path, "rb") as handle:
            for info in archive.infolist():
                name = info.filename.removesuffix(".npy")
                if info.compress_type != zipfile.ZIP_STORED:
                    raise ValueError("is compressed; only stored members can be read in place")
                with archive.open(info) as member:
                    shape, fortran_order, dtype = _npy_header(member)
                    header_bytes = member.tell()
                if fortran_order or dtype.hasobject:
                    raise ValueError(f"is {dtype} {shape} in Fortran order or of objects, expected a C-ordered array")
                if header_bytes + math.prod(shape) * dtype.itemsize != info.file_size:
                    raise ValueError(f"header declares {dtype} {shape}, which does not fill its {info.file_size} bytes")
                handle.seek(info.header_offset)
                signature, name_length, extra_length = _LOCAL_HEADER.unpack(handle.read(_LOCAL_HEADER.size))
                if signature != b"PK\x03\x04":
                    raise ValueError("local file header is damaged")
                start = info.header_offset + _LOCAL_HEADER.size + name_length + extra_length
                if start + info.file_size > size:
                    raise ValueError("lies past the end of the file")
                members[name] = _Member(start, info.file_size, info.CRC, start + header_bytes, dtype, tuple(shape))
    except _DAMAGE as damage:
        where = f" (member {name}.npy)" if name else ""
        raise error(f"{path}: cannot be read in place{where}: {damage}") from damage
    return NpzLayout(path, size, members, error)


def stored_array(path: Path, name: str, error: type[InputError]) -> StoredArray:
    """Member ``name`` of an ``.npz`` written by `write_npz`, to be read a few rows at a
    time (`npz_layout`)."""
    return npz_layout(path, error).array(name)
