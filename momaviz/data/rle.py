"""Compressed COCO RLE strings decoded with numpy alone: the one decoder the validator (which checks
every string of a file with it) and the fill painter (which draws the masks) share. Imports nothing
heavier than numpy, so the painting processes start quickly."""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def decode_runs(
    c: np.ndarray, lens: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Decode concatenated compressed RLE strings: ``c`` their characters minus 48 (uint8), ``lens``
    (S,) their lengths (> 0). Returns (run lengths of all strings, each string's first number,
    numbers per string, characters per number, the continuation bits, each string's last char)."""
    ends = np.cumsum(lens) - 1  # last char of each string
    more = (c & 0x20) != 0  # a continuation bit: the number goes on in the next char
    stop = ~more
    stop[ends] = True
    num_end = np.flatnonzero(stop)
    num_start = np.empty_like(num_end)
    num_start[0] = 0
    num_start[1:] = num_end[:-1] + 1
    nlen = num_end - num_start + 1
    # 5 bits a char, little-endian: most numbers are one char, so add the further chars by position
    v = (c & 0x1F).astype(np.int64)
    x = v[num_start]
    longer = np.flatnonzero(nlen > 1)
    j = 1
    while longer.size and j < 8:
        x[longer] += v[num_start[longer] + j] << (5 * j)
        j += 1
        longer = longer[nlen[longer] > j]
    x -= ((c[num_end] & 0x10) != 0).astype(np.int64) << (5 * np.minimum(nlen, 8))  # the sign bit
    last = np.zeros(c.size, bool)
    last[ends] = True
    firstnum = np.empty(num_end.size, bool)
    firstnum[0] = True
    firstnum[1:] = last[num_end[:-1]]
    first = np.flatnonzero(firstnum)  # each string's first number
    per = np.diff(np.r_[first, num_end.size])
    odd = ((np.arange(num_end.size) - np.repeat(first, per)) & 1).astype(bool)
    # delta coding: cnts[m] = x[m] + cnts[m - 2] for m > 2, in two chains (even from 2, odd from 1)
    od = np.where(odd, x, 0)
    ev = x - od
    ev[first] = 0
    cse, cso = np.cumsum(ev), np.cumsum(od)
    cse -= np.repeat(cse[first], per)  # the even chain from m = 2 (cse[first] is 0 + earlier strings)
    cso -= np.repeat(cso[first] - od[first], per)
    cnts = np.where(odd, cso, cse)
    cnts[first] = x[first]
    return cnts, first, per, nlen, more, ends


def rle_runs(counts: str | bytes) -> np.ndarray:
    """Run lengths (int64) of one compressed COCO RLE string, by the decoder ``validate.bad_rle_counts`` uses."""
    return rle_runs_flat([counts])[0]


def rle_runs_flat(counts: Sequence[str | bytes]) -> tuple[np.ndarray, np.ndarray]:
    """``rle_runs`` of each string, decoded in one vectorised pass (strings decode independently):
    all the run lengths (int64) one string after another, and how many each string has (int64)."""
    raws = [c.encode("ascii") if isinstance(c, str) else bytes(c) for c in counts]
    lens = np.fromiter(map(len, raws), np.int64, len(raws))
    per = np.zeros(len(raws), np.int64)
    nz = np.flatnonzero(lens)
    if not nz.size:
        return np.zeros(0, np.int64), per
    c = np.frombuffer(b"".join(raws), np.uint8) - np.uint8(48)
    cnts, _first, per[nz], *_ = decode_runs(c, lens[nz])
    return cnts, per


def rows_of(ids: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(N,) int64: the row of each of ``ids`` in ``table`` (the first, if ``table`` repeats an id),
    -1 where it is not there. One sorted search, no per-entry Python."""
    if not table.size:
        return np.full(ids.size, -1, np.int64)
    order = np.argsort(table, kind="stable")
    at = np.minimum(np.searchsorted(table, ids, sorter=order), table.size - 1)
    row = order[at]
    return np.where(table[row] == ids, row, -1).astype(np.int64)


def _rle_chunk(counts: list[str], areas: np.ndarray) -> np.ndarray:
    n = len(counts)
    lens = np.fromiter(map(len, counts), np.int64, n)
    bad = lens == 0
    nz = ~bad
    if not nz.any():
        return bad
    text = "".join(counts)
    if not text.isascii():
        bad |= np.fromiter((not s.isascii() for s in counts), bool, n)
        text = text.encode("ascii", errors="replace").decode()  # '?' would be valid: marked above
    c = np.frombuffer(text.encode("ascii"), np.uint8)
    badch = (c < 48) | (c > 111)
    cnts, first, per, nlen, more, ends = decode_runs(c - np.uint8(48), lens[nz])
    starts = ends - lens[nz] + 1
    badnum = (cnts < 0) | (cnts >= 2**32) | (nlen > 7)
    sub = np.logical_or.reduceat(badch, starts) | more[ends] | np.logical_or.reduceat(badnum, first)
    sub |= np.add.reduceat(cnts, first) != areas[nz]
    bad[nz] |= sub
    return bad


def bad_rle_counts(counts: list[str], areas: np.ndarray, chunk_chars: int = 1 << 18) -> np.ndarray:
    """(N,) bool: True where a compressed COCO RLE ``counts`` string is not a valid RLE of
    ``areas[i]`` (= h * w) pixels: a character outside '0'..'o', a number cut off at the end, a
    negative or oversized run, or runs that do not add up to h * w. Vectorised (numpy), in chunks
    of about ``chunk_chars`` characters, whose arrays stay in cache (measured: 256K characters
    decode 1.6x faster than 860K), on two threads (numpy releases the GIL)."""
    areas = np.asarray(areas, dtype=np.int64)
    n = len(counts)
    if not n:
        return np.zeros(0, bool)
    chars = np.cumsum(np.fromiter(map(len, counts), np.int64, n))
    cuts = np.searchsorted(chars, np.arange(chunk_chars, int(chars[-1]), chunk_chars), side="right")
    bounds = np.unique(np.r_[0, cuts, n]).tolist()
    spans = list(zip(bounds[:-1], bounds[1:], strict=True))

    def one(span: tuple[int, int]) -> np.ndarray:
        a, b = span
        return _rle_chunk(counts[a:b], areas[a:b])

    if len(spans) > 1 and (os.cpu_count() or 1) > 1:
        with ThreadPoolExecutor(2) as pool:
            out = list(pool.map(one, spans))
    else:
        out = [one(sp) for sp in spans]
    return np.concatenate(out)


def bad_rle_lists(counts: list[list[int]], areas: np.ndarray) -> np.ndarray:
    """Uncompressed RLE (a list of runs, as crowd regions are written): runs >= 0 summing to h * w."""
    return np.array([min(c, default=0) < 0 or sum(c) != a for c, a in zip(counts, areas, strict=True)], bool)
