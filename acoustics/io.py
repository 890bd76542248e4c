"""Reading recordings: WAV (PCM 16/24/32, float), FLAC and OGG through soundfile.

Two ways in:

* :func:`read_recording` reads one channel of a whole file into memory as float64
  (refused above ``max_samples``, default 2**25 samples = 256 MiB, so that a huge file
  is never loaded by accident);
* :func:`iter_blocks` yields overlapping blocks of one channel, so that a recording of
  any length is processed in bounded memory (a 2-hour 96 kHz file is 691 M samples:
  5.5 GB as float64 at once, ~100 MB per block here).

Every soundfile/libsndfile failure becomes an :class:`~model.errors.AudioError`
whose one-line message names the file and what is wrong. Samples are returned in the
file's full scale (±1.0 for PCM); NaN or infinite samples (possible in float files)
are an error.

The default channel of a multichannel file is the one with the most *impulsive*
energy (see :func:`select_channel`).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import soundfile as sf
from scipy import signal

from model.errors import AudioError, ParameterError

__all__ = [
    "Recording",
    "AudioInfo",
    "probe",
    "read_recording",
    "iter_blocks",
    "select_channel",
    "read_envelope",
    "MIN_FS_HZ",
    "MAX_WHOLE_SAMPLES",
]

MIN_FS_HZ = 8000.0  # lowest sample rate accepted (telephone quality)
MAX_WHOLE_SAMPLES = 2**25  # 33.5 M samples = 256 MiB of float64: larger files go block-wise


@dataclass(frozen=True)
class AudioInfo:
    """What the header of a recording says (no samples read)."""

    path: Path
    fs_Hz: float
    n_frames: int
    n_channels: int
    subtype: str
    format: str

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fs_Hz


@dataclass
class Recording:
    """One channel of a recording, in memory.

    Attributes
    ----------
    samples : ndarray, shape (n,)
        float64 samples in file full scale (PCM: ±1.0).
    fs_Hz : float
        Sample rate in Hz.
    channel : int
        Index (from 0) of the channel read.
    n_channels : int
        Number of channels in the file.
    duration_s : float
        Length in seconds.
    subtype : str
        soundfile subtype (``PCM_16``, ``FLOAT``, ``VORBIS``, ...).
    path : Path or None
        Where it was read from.
    """

    samples: np.ndarray
    fs_Hz: float
    channel: int = 0
    n_channels: int = 1
    duration_s: float = field(default=0.0)
    subtype: str = ""
    path: Path | None = None

    def __post_init__(self):
        if not self.duration_s:
            self.duration_s = len(self.samples) / self.fs_Hz


def _audio_error(path, exc: Exception) -> AudioError:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return AudioError(f"{path}: cannot read as audio ({msg}); expected WAV, FLAC or OGG")


def probe(path: str | os.PathLike) -> AudioInfo:
    """Read the header of ``path``; raise :class:`AudioError` for anything unusable.

    Checks: the file exists and is a regular file, is not empty, may be read (permission),
    libsndfile can parse it, it has at least one frame, and its sample rate is at least 8 kHz.
    """
    path = Path(path)
    if not path.exists():
        raise AudioError(f"{path}: no such file")
    if not path.is_file():
        raise AudioError(f"{path}: not a regular file")
    if path.stat().st_size == 0:
        raise AudioError(f"{path}: empty file (0 bytes)")
    try:  # libsndfile says only "System error." for a file it may not open
        with open(path, "rb"):
            pass
    except OSError as exc:
        why = (exc.strerror or type(exc).__name__).lower()
        raise AudioError(f"{path}: cannot read the file ({why})") from None
    try:
        info = sf.info(str(path))
    except Exception as exc:  # soundfile raises LibsndfileError/RuntimeError/TypeError
        raise _audio_error(path, exc) from None
    frames = int(info.frames)
    if frames <= 0 or frames >= 2**62:  # libsndfile reports huge counts for some broken files
        raise AudioError(f"{path}: recording has no samples")
    if info.samplerate < MIN_FS_HZ:
        raise AudioError(
            f"{path}: sample rate {info.samplerate} Hz is below {MIN_FS_HZ:.0f} Hz; "
            "impact timing needs at least 8 kHz"
        )
    return AudioInfo(
        path,
        float(info.samplerate),
        frames,
        int(info.channels),
        str(info.subtype),
        str(info.format),
    )


def wav_truncation(path: str | os.PathLike) -> tuple[int, int] | None:
    """``(declared_bytes, present_bytes)`` of a WAV whose sample data is cut short, else None.

    libsndfile silently counts the frames a truncated WAV still holds, so a file cut by a
    full disk or an interrupted copy reads as a shorter recording. This walks the RIFF
    chunks to the ``data`` chunk and compares its declared size with the bytes present.
    Non-WAV files, RF64 and streaming headers (size 0 or 0xFFFFFFFF) give None.
    """
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            return None
        pos = 12
        while pos + 8 <= size:
            f.seek(pos)
            chunk = f.read(8)
            if len(chunk) < 8:
                return None
            cid, n = chunk[:4], int.from_bytes(chunk[4:], "little")
            if cid == b"data":
                if n in (0, 0xFFFFFFFF):
                    return None
                present = size - (pos + 8)
                return (n, present) if present < n else None
            pos += 8 + n + (n & 1)  # chunks are padded to an even size
    return None


def ogg_truncated(path: str | os.PathLike) -> bool:
    """True for an Ogg file cut short: its last page is incomplete or lacks end-of-stream.

    Every Ogg logical stream ends with a page whose header-type byte has bit 0x04 set
    (RFC 3533, Sec. 6), and a page is 27 header bytes, its lacing table and the body the
    table declares; a file cut by a full disk or an interrupted copy ends inside a page or
    after an ordinary one, and libsndfile then reads the part present without a word.
    Only the last 64 kB are read. Non-Ogg files give False.
    """
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as f:
        if f.read(4) != b"OggS":
            return False
        f.seek(max(0, size - 65536))
        tail = f.read()
    k = tail.rfind(b"OggS")
    if k < 0 or k + 27 > len(tail):
        return True
    n_seg = tail[k + 26]
    if k + 27 + n_seg > len(tail):
        return True
    end = k + 27 + n_seg + sum(tail[k + 27 : k + 27 + n_seg])  # header, lacing, body
    return end != len(tail) or not (tail[k + 5] & 0x04)


def _check_channel(channel, n_channels: int, path) -> int:
    if isinstance(channel, bool) or not isinstance(channel, int | np.integer):
        raise ParameterError(f"channel must be an integer, got {channel!r}")
    if not 0 <= channel < n_channels:
        raise AudioError(
            f"{path}: channel {channel} does not exist; the file has {n_channels} channel(s) "
            f"(valid: 0..{n_channels - 1})"
        )
    return int(channel)


def _check_finite(x: np.ndarray, path, start_frame: int, fs_Hz: float) -> None:
    if not np.isfinite(x).all():
        bad = np.flatnonzero(~np.isfinite(x))
        t = (start_frame + bad[0]) / fs_Hz
        raise AudioError(
            f"{path}: recording contains {bad.size} NaN/infinite sample(s), the first at "
            f"t = {t:.6f} s; repair or trim the file"
        )


# WAV integer PCM subtypes read as integers and scaled once: libsndfile's float64 output
# for them is the integer times a power of two (2**-15; 24-bit is read into the top bits of
# an int32, then 2**-31), so the values are bit-identical and decoding is ~2x faster.
_INT_PCM = {
    "PCM_16": ("int16", 2.0**-15),
    "PCM_24": ("int32", 2.0**-31),
    "PCM_32": ("int32", 2.0**-31),
}


def _read_frames(f: sf.SoundFile, frames: int, path, channel: int | None = None) -> np.ndarray:
    """``frames`` frames as float64, shape (n, channels); or one channel, shape (n,)."""
    fast = _INT_PCM.get(f.subtype) if f.format in ("WAV", "WAVEX") else None
    try:
        data = f.read(frames, dtype=fast[0] if fast else "float64", always_2d=True)
    except Exception as exc:
        raise _audio_error(path, exc) from None
    if channel is not None:
        data = data[:, channel]
    if fast:
        return np.multiply(data, fast[1], dtype=np.float64)
    return np.ascontiguousarray(data) if channel is not None else data


def impulsiveness(x: np.ndarray, *, fs_Hz: float) -> float:
    """Impulsive energy of a signal: energy of its high-passed frames far above the floor.

    The signal is high-passed at 1 kHz (removes DC, hum and rumble), cut into 1 ms
    frames; the score is the summed energy of the frames that exceed 10x the median
    frame energy (the background). Stationary noise scores ~0, silence 0, impacts high.
    """
    if x.size < 16:
        return 0.0
    fc = min(1000.0, 0.2 * fs_Hz)
    sos = signal.butter(2, fc, btype="highpass", fs=fs_Hz, output="sos")
    y = signal.sosfilt(sos, x - np.mean(x))
    nf = max(1, int(round(1e-3 * fs_Hz)))  # 1 ms frames
    m = (y.size // nf) * nf
    if m == 0:
        return 0.0
    e = np.sum(y[:m].reshape(-1, nf) ** 2, axis=1)
    bg = np.median(e)
    return float(np.sum(e[e > 10.0 * bg] - bg))


def select_channel(
    path: str | os.PathLike, *, n_probe_blocks: int = 16, block_s: float = 2.0
) -> int:
    """Index of the channel with the most impulsive energy (see :func:`impulsiveness`).

    Reads at most ``n_probe_blocks`` blocks of ``block_s`` seconds spread evenly over
    the file (so long files are not read whole). Ties (e.g. all silent) give channel 0.
    """
    info = probe(path)
    if info.n_channels == 1:
        return 0
    blk = max(1, int(block_s * info.fs_Hz))
    starts = np.unique(np.linspace(0, max(0, info.n_frames - blk), n_probe_blocks).astype(int))
    scores = np.zeros(info.n_channels)
    with sf.SoundFile(str(info.path)) as f:
        for s in starts:
            f.seek(int(s))
            data = _read_frames(f, blk, info.path)
            if data.size == 0:
                continue
            data = np.where(np.isfinite(data), data, 0.0)
            for c in range(info.n_channels):
                scores[c] += impulsiveness(data[:, c], fs_Hz=info.fs_Hz)
    return int(np.argmax(scores))


def read_recording(
    path: str | os.PathLike, *, channel: int | None = None, max_samples: int = MAX_WHOLE_SAMPLES
) -> Recording:
    """Read one channel of a recording into memory as float64.

    Parameters
    ----------
    path : str or Path
        WAV (PCM 16/24/32, float), FLAC or OGG file, sample rate >= 8 kHz.
    channel : int, optional
        Channel index from 0; default: :func:`select_channel`.
    max_samples : int
        Refuse files longer than this (use :func:`iter_blocks` or
        :func:`acoustics.pipeline.analyse_recording`, which works block-wise).

    Returns
    -------
    Recording

    Raises
    ------
    AudioError
        Missing, empty, unreadable, truncated/corrupt (no frames decodable), NaN/inf
        samples, channel index out of range, too long for memory.
    """
    info = probe(path)
    ch = (
        select_channel(path)
        if channel is None
        else _check_channel(channel, info.n_channels, info.path)
    )
    if info.n_frames > max_samples:
        raise AudioError(
            f"{info.path}: {info.n_frames} samples is too long to read at once "
            f"(limit {max_samples}); process it block-wise (acoustics.io.iter_blocks)"
        )
    try:
        with sf.SoundFile(str(info.path)) as f:
            x = _read_frames(f, -1, info.path, ch)
    except AudioError:
        raise
    except Exception as exc:
        raise _audio_error(info.path, exc) from None
    if x.shape[0] == 0:
        raise AudioError(f"{info.path}: no samples could be decoded (truncated or corrupt file)")
    _check_finite(x, info.path, 0, info.fs_Hz)
    return Recording(
        samples=x,
        fs_Hz=info.fs_Hz,
        channel=ch,
        n_channels=info.n_channels,
        duration_s=x.size / info.fs_Hz,
        subtype=info.subtype,
        path=info.path,
    )


def iter_blocks(
    path: str | os.PathLike,
    *,
    channel: int | None = None,
    block_frames: int = 2**21,
    overlap_frames: int = 0,
    info: AudioInfo | None = None,
    first_block: int = 0,
) -> Iterator[tuple[int, np.ndarray, bool]]:
    """Yield ``(start_frame, samples, is_last)`` blocks of one channel, in order.

    Block ``k`` has the nominal range ``[k*block_frames, (k+1)*block_frames)`` and is
    extended by up to ``overlap_frames`` on both sides (clipped to the file), so a caller
    can work on the nominal range with full context; ``samples`` covers
    ``[start_frame, start_frame + len(samples))``. The last block (``is_last``) runs to the
    end of the decodable data; ``first_block`` starts the iteration at block
    ``first_block`` (the same blocks as from 0: for parallel work on one file). Memory use is about
    ``(block_frames + 2*overlap_frames) * n_channels`` float64 values. ``info``: the
    file's :func:`probe` result if the caller has it already (saves reading the header).

    Raises
    ------
    AudioError
        As :func:`read_recording` (checked block by block).
    """
    info = probe(path) if info is None else info
    ch = (
        select_channel(path)
        if channel is None
        else _check_channel(channel, info.n_channels, info.path)
    )
    if block_frames < 1 or overlap_frames < 0 or first_block < 0:
        raise ParameterError("block_frames must be >= 1, overlap_frames >= 0 and first_block >= 0")
    got_any = False
    with sf.SoundFile(str(info.path)) as f:
        nominal = first_block * block_frames
        while True:
            start = max(0, nominal - overlap_frames)
            want = nominal + block_frames + overlap_frames - start
            try:
                f.seek(start)
            except Exception as exc:
                if got_any:
                    break
                raise _audio_error(info.path, exc) from None
            x = _read_frames(f, want, info.path, ch)
            if x.shape[0] == 0 or (got_any and x.shape[0] <= nominal - start):
                break
            if not info.subtype.startswith(("PCM", "ULAW", "ALAW")):  # integers cannot be NaN
                _check_finite(x, info.path, start, info.fs_Hz)
            got_any = True
            last = x.shape[0] < want or start + x.shape[0] >= info.n_frames
            yield start, x, last
            if last:
                break
            nominal += block_frames
    if not got_any:
        raise AudioError(f"{info.path}: no samples could be decoded (truncated or corrupt file)")


class SegmentReader:
    """``read(lo, hi)``: samples ``[lo, hi)`` of one channel of a file kept open.

    For short windows of a long recording (the guided pass of :mod:`acoustics.guided`);
    use as a context manager.
    """

    def __init__(self, path: str | os.PathLike, channel: int, info: AudioInfo | None = None):
        self.info = probe(path) if info is None else info
        self.channel = int(channel)
        self._f = None

    def __enter__(self):
        self._f = sf.SoundFile(str(self.info.path))
        return self

    def __exit__(self, *exc):
        self._f.close()

    def __call__(self, lo: int, hi: int) -> np.ndarray:
        lo = max(0, int(lo))
        self._f.seek(lo)
        return _read_frames(self._f, max(0, int(hi) - lo), self.info.path, self.channel)


def read_envelope(
    path: str | os.PathLike, *, channel: int | None = None, n_max: int = 200_000
) -> tuple[np.ndarray, np.ndarray]:
    """A min/max envelope of one channel with about ``n_max`` points, read block-wise.

    Returns ``(t_s, values)`` for plotting: each bucket of samples contributes its
    minimum and maximum in time order, so impacts stay visible in hours of recording.
    """
    info = probe(path)
    bucket = max(1, int(np.ceil(2 * info.n_frames / n_max)))
    block = bucket * max(1, 2**20 // bucket)
    ts, vs = [], []
    for start, x, _ in iter_blocks(path, channel=channel, block_frames=block):
        if bucket == 1:
            ts.append((start + np.arange(x.size)) / info.fs_Hz)
            vs.append(x)
            continue
        m = (x.size // bucket) * bucket
        if m == 0:
            continue
        xs = x[:m].reshape(-1, bucket)
        i1, i2 = xs.argmin(axis=1), xs.argmax(axis=1)
        lo, hi = np.minimum(i1, i2), np.maximum(i1, i2)
        base = start + np.arange(xs.shape[0]) * bucket
        idx = np.empty(2 * xs.shape[0], dtype=np.int64)
        idx[0::2], idx[1::2] = base + lo, base + hi
        ts.append(idx / info.fs_Hz)
        vs.append(x[idx - start])
    return np.concatenate(ts), np.concatenate(vs)
