#!/usr/bin/env python3
"""Read an echoslam dataset (format versions 1 and 2) with numpy alone.

A dataset is a directory holding ``header.json`` and ``frames.bin``, and ``closed.json`` (frame count and
a CRC-32 per 256 records) once its writer has finished. The header's ``record_layout``
lists every field of the fixed-size little-endian frame record (name, numpy dtype, shape, byte offset),
so the numpy dtype is built from the header and nothing else. A compact dataset (version 2, ``storage``
in the header) keeps ADC'd sensors as int16 codes (value = code x ``adc_step``; :func:`echoes` scales
them) and its records as zstd frames in ``frames.zst``, which needs the ``zstandard`` package::

    header, frames, partial_bytes = load_dataset("run/dataset")
    radar = echoes(frames, "radar", header)  # float32 array [frames, channels, samples]
    xy_yaw = ground_truth(frames)            # [frames, 3], NaN where a frame has no ground truth
    t = frames["time_s"]

    dataset = Dataset.open("run/dataset")    # the same, memory-mapped, with frames as dicts
    for frame in dataset.frames():
        ...

This module needs numpy and nothing else for uncompressed datasets, and ``zstandard`` for ``frames.zst``
(no compiled extension of ours): copy it next to a script to read datasets without installing the package. Run it to print a summary: ``python3 dataset.py DATASET_DIR``.
"""

import io
import json
import os
import sys
import warnings
import zlib

import numpy as np

FORMAT_NAME = "echoslam-dataset"
FORMAT_VERSIONS = (1, 2)
ZSTD_MAGIC = 0xFD2FB528
FLAG_GROUND_TRUTH = 1 << 0
FLAG_WHEEL_TICKS = 1 << 1
FLAG_MOUNT_POSES = 1 << 2
STREAM_MAGIC = b"ECHOSLM1"


def record_dtype(header):
    """The numpy structured dtype of one frame record, built from ``header["record_layout"]``."""
    layout = header["record_layout"]
    if layout["byte_order"] != "little":
        raise ValueError("record_layout.byte_order: expected 'little', got %r" % layout["byte_order"])
    fields = layout["fields"]
    dtype = np.dtype([(f["name"], f["dtype"], tuple(f["shape"])) for f in fields])
    if dtype.itemsize != layout["record_bytes"]:
        raise ValueError("record_layout: fields add up to %d bytes, record_bytes says %d"
                         % (dtype.itemsize, layout["record_bytes"]))
    for f in fields:
        if dtype.fields[f["name"]][1] != f["offset"]:
            raise ValueError("record_layout: field %r is at byte %d, offset says %d"
                             % (f["name"], dtype.fields[f["name"]][1], f["offset"]))
    return dtype


def check_header(header, source):
    """Refuses headers of another format or version."""
    if header.get("format") != FORMAT_NAME:
        raise ValueError("%s: field 'format': expected %r, got %r" % (source, FORMAT_NAME, header.get("format")))
    if header.get("format_version") not in FORMAT_VERSIONS:
        raise ValueError("%s: field 'format_version': version %r is not supported (this reader knows %s)"
                         % (source, header.get("format_version"), FORMAT_VERSIONS))


def compressed(header):
    """True when the records are zstd chunks in ``frames.zst``."""
    return header.get("storage", {}).get("zstd_chunk_frames", 0) > 0


def zstd_frames(data, path):
    """Splits ``data`` into its whole zstd frames (RFC 8878 frame and block headers); returns the list of
    frames and the count of trailing bytes of an incomplete frame (an interrupted write)."""
    frames, pos, n, view = [], 0, len(data), memoryview(data)
    while pos < n:
        start = pos
        if n - pos < 5:
            return frames, n - start
        if int.from_bytes(data[pos:pos + 4], "little") != ZSTD_MAGIC:
            raise ValueError("%s: byte %d: not the start of a zstd frame" % (path, start))
        descriptor = data[pos + 4]
        pos += 5
        single_segment = descriptor & 0x20
        size_bytes = [1 if single_segment else 0, 2, 4, 8][descriptor >> 6]
        pos += (0 if single_segment else 1) + [0, 1, 2, 4][descriptor & 3] + size_bytes
        while True:
            if pos + 3 > n:
                return frames, n - start
            block = int.from_bytes(data[pos:pos + 3], "little")
            pos += 3 + (1 if (block >> 1) & 3 == 1 else block >> 3)
            if block & 1:
                break
        pos += 4 if descriptor & 0x04 else 0
        if pos > n:
            return frames, n - start
        frames.append(view[start:pos])
    return frames, 0


def read_compressed_records(path, record_bytes):
    """The records of ``frames.zst`` decompressed (bytes), and the size of a trailing partial chunk."""
    try:
        import zstandard
    except ImportError as e:
        raise ImportError("%s is zstd-compressed: reading it needs the zstandard package "
                          "(pip install zstandard)" % path) from e
    with open(path, "rb") as f:
        data = f.read()
    chunks, partial = zstd_frames(data, path)
    decompressor = zstandard.ZstdDecompressor()
    records = b"".join(decompressor.decompress(c) for c in chunks)
    if len(records) % record_bytes:
        raise ValueError("%s: chunks hold %d bytes, not whole records of %d" % (path, len(records), record_bytes))
    return records, partial


def check_closed(path, record_bytes, records=None, partial=0):
    """Checks the records (``frames.bin``, or ``records``: the decompressed bytes of ``frames.zst`` with
    ``partial`` trailing bytes) against ``closed.json``: raises ``ValueError`` naming the frames when the
    records changed after the dataset was closed; warns (and returns None) when the dataset was never closed
    (its writer was interrupted or is still writing); else returns the closing record."""
    closed_path = os.path.join(path, "closed.json")
    frames_path = os.path.join(path, "frames.bin" if records is None else "frames.zst")
    if not os.path.exists(closed_path):
        warnings.warn("%s: dataset was not closed (no closed.json: its writer was interrupted or is still "
                      "writing); its frames are read unchecked" % path)
        return None
    with open(closed_path, "r", encoding="utf-8") as f:
        closed = json.load(f)
    if records is None:
        whole, extra = divmod(os.path.getsize(frames_path), record_bytes)
    else:
        whole, extra = len(records) // record_bytes, partial
    if whole != closed["frames"] or extra:
        raise ValueError("%s holds %d whole frames and %d bytes more, but closed.json says %d frames were "
                         "written: the records changed after the dataset was closed"
                         % (frames_path, whole, extra, closed["frames"]))
    chunk = closed["chunk_frames"]
    with (open(frames_path, "rb") if records is None else io.BytesIO(records)) as f:
        for i, expected in enumerate(closed["crc32"]):
            found = zlib.crc32(f.read(chunk * record_bytes))
            if found != expected:
                last = min((i + 1) * chunk, closed["frames"]) - 1
                raise ValueError("%s: frames %d\u2013%d: checksum %08x, closed.json says %08x: the records "
                                 "changed after they were written" % (frames_path, i * chunk, last, found, expected))
    return closed


def load_dataset(path, mmap=False, verify=True):
    """Returns ``(header, frames, partial_bytes)``.

    ``header`` is the parsed ``header.json`` (a dict), ``frames`` a structured array with one element per
    whole record, and ``partial_bytes`` the size of a trailing partial record (an interrupted write),
    which is ignored. With ``mmap=True`` the frames are memory-mapped instead of read (a compressed
    dataset is always decompressed into memory). With ``verify`` the records are checked against
    ``closed.json`` first (:func:`check_closed`), which reads them once.
    """
    header_path = os.path.join(path, "header.json")
    with open(header_path, "r", encoding="utf-8") as f:
        header = json.load(f)
    check_header(header, header_path)
    dtype = record_dtype(header)
    if compressed(header):
        frames_path = os.path.join(path, "frames.zst")
        records, partial = read_compressed_records(frames_path, dtype.itemsize)
        if verify:
            check_closed(path, dtype.itemsize, records, partial)
        frames = np.frombuffer(records, dtype=dtype)
        if np.any(frames["index"] != np.arange(len(frames), dtype=np.uint64)):
            raise ValueError("%s: frame indices are not 0, 1, 2, ... (file corrupt)" % frames_path)
        return header, frames, partial
    if verify:
        check_closed(path, dtype.itemsize)
    frames_path = os.path.join(path, "frames.bin")
    size = os.path.getsize(frames_path)
    count, partial = divmod(size, dtype.itemsize)
    if count == 0:
        frames = np.zeros(0, dtype=dtype)
    elif mmap:
        frames = np.memmap(frames_path, dtype=dtype, mode="r", shape=(count,))
    else:
        frames = np.fromfile(frames_path, dtype=dtype, count=count)
    if np.any(frames["index"] != np.arange(count, dtype=np.uint64)):
        raise ValueError("%s: frame indices are not 0, 1, 2, ... (file corrupt)" % frames_path)
    return header, frames, partial


def read_stream(stream):
    """Reads a frame stream (pipe or socket file object): magic, u64 header length, header JSON, records.

    Returns ``(header, frames, partial_bytes)`` like :func:`load_dataset`, reading to the end of stream.
    """
    magic = stream.read(8)
    if magic != STREAM_MAGIC:
        raise ValueError("<stream>: does not start with %r" % STREAM_MAGIC)
    (length,) = np.frombuffer(stream.read(8), dtype="<u8")
    header = json.loads(stream.read(int(length)).decode("utf-8"))
    check_header(header, "<stream>")
    dtype = record_dtype(header)
    data = stream.read()
    count, partial = divmod(len(data), dtype.itemsize)
    frames = np.frombuffer(data[: count * dtype.itemsize], dtype=dtype)
    return header, frames, partial


def echoes(frames, sensor, header=None):
    """The echoes of one sensor: float32 array ``[frames, channels, samples]``. A sensor stored as int16
    ADC codes (compact datasets) needs ``header`` for its ``adc_step``; its values are computed exactly as
    the writer checked them, ``float32(float64(code) * adc_step)``."""
    data = frames["echo." + sensor]
    if data.dtype.kind == "f":
        return data
    if header is None:
        raise ValueError("echo.%s holds int16 ADC codes: pass the header to scale them" % sensor)
    step = next(s["adc_step"] for s in header["sensors"] if s["name"] == sensor)
    return (data.astype(np.float64) * step).astype(np.float32)


def ground_truth(frames):
    """Ground-truth chassis poses ``[frames, 3]`` (x m, y m, yaw rad); NaN rows where absent."""
    gt = np.stack([frames["ground_truth_x_m"], frames["ground_truth_y_m"], frames["ground_truth_yaw_rad"]], axis=1)
    gt[(frames["flags"] & FLAG_GROUND_TRUTH) == 0] = np.nan
    return gt


def odometry(frames):
    """Odometry increments ``[frames, 3]`` (dx m forward, dy m left, dyaw rad), in the previous body frame."""
    return np.stack([frames["odometry_dx_m"], frames["odometry_dy_m"], frames["odometry_dyaw_rad"]], axis=1)


def mount_pose(frames, mount):
    """World poses of one mount ``[frames, 7]`` (x, y, z m; quaternion w, x, y, z); NaN where absent."""
    return frames["mount_pose." + mount]


class Dataset:
    """A dataset folder as memory-mapped arrays: ``header`` (dict), ``records`` (structured array, one
    element per whole frame; a trailing partial frame of an interrupted write is left out and counted in
    ``partial_bytes``), and views of its fields."""

    def __init__(self, header, records, partial_bytes, path=None):
        self.header = header
        self.records = records
        self.partial_bytes = partial_bytes
        self.path = path

    @classmethod
    def open(cls, path):
        """Opens ``path`` (``header.json`` + ``frames.bin``) memory-mapped, read-only (``frames.zst``:
        decompressed into memory)."""
        header, records, partial = load_dataset(path, mmap=True)
        return cls(header, records, partial, path)

    @staticmethod
    def write(path, header, frames):
        """Writes the new dataset folder ``path`` from a header and frame dicts, each checked against the
        header; returns the frame count. Needs the compiled package (``echoslam.write_dataset``)."""
        from echoslam._native import write_dataset

        return write_dataset(path, header, frames)

    def __len__(self):
        return len(self.records)

    @property
    def sensors(self):
        """Sensor names in header order."""
        return [s["name"] for s in self.header["sensors"]]

    @property
    def time_s(self):
        return self.records["time_s"]

    @property
    def odometry(self):
        """Odometry increments ``[frames, 3]`` (dx m, dy m, dyaw rad)."""
        return odometry(self.records)

    @property
    def ground_truth(self):
        """Ground-truth poses ``[frames, 3]``; NaN rows where absent."""
        return ground_truth(self.records)

    @property
    def wheel_ticks(self):
        """Cumulative wheel ticks ``[frames, 2]``, or None where the frames carry none."""
        if len(self.records) == 0 or np.any(self.records["flags"] & FLAG_WHEEL_TICKS == 0):
            return None
        return self.records["wheel_ticks"]

    def echoes(self, sensor):
        """One sensor's echoes, float32 ``[frames, channels, samples]`` (a view of the mapped file, or
        the scaled int16 codes of a compact dataset)."""
        return echoes(self.records, sensor, self.header)

    def frame(self, i):
        """Frame ``i`` as a dict, the form ``Slam.step_frame`` and ``write_dataset`` take."""
        r = self.records[i]
        flags = int(r["flags"])
        return {
            "index": int(r["index"]),
            "time_s": float(r["time_s"]),
            "odometry": np.array([r["odometry_dx_m"], r["odometry_dy_m"], r["odometry_dyaw_rad"]]),
            "wheel_ticks": np.array(r["wheel_ticks"]) if flags & FLAG_WHEEL_TICKS else None,
            "ground_truth": np.array([r["ground_truth_x_m"], r["ground_truth_y_m"], r["ground_truth_yaw_rad"]])
            if flags & FLAG_GROUND_TRUTH else None,
            "mount_poses": np.array([r["mount_pose." + m] for m in self.header["mounts"]]).reshape(-1, 7)
            if flags & FLAG_MOUNT_POSES else np.zeros((0, 7)),
            "echoes": [np.asarray(echoes(self.records[i:i + 1], s, self.header)[0]) for s in self.sensors],
        }

    def frames(self):
        """Every frame as a dict, in order."""
        for i in range(len(self.records)):
            yield self.frame(i)


def main(argv):
    if len(argv) != 2:
        print("usage: dataset.py DATASET_DIR", file=sys.stderr)
        return 2
    header, frames, partial = load_dataset(argv[1])
    print("format %s version %d, %d frames of %d bytes"
          % (header["format"], header["format_version"], len(frames), frames.dtype.itemsize))
    if partial:
        print("dataset has %d whole frames; a trailing partial frame of %d bytes (interrupted write) is ignored"
              % (len(frames), partial))
    for s in header["sensors"]:
        print("sensor %s (%s): %d channels x %d samples at %g Hz, unit %s"
              % (s["name"], s["kind"], s["channels"], s["samples"], s["fs_hz"], s["unit"]))
    if len(frames):
        print("time %.6f s .. %.6f s" % (frames["time_s"][0], frames["time_s"][-1]))
        print("frames with ground truth: %d" % int(np.sum(frames["flags"] & FLAG_GROUND_TRUTH != 0)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
