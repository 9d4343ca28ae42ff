"""Compressed COCO RLE strings decoded with numpy alone: the one decoder the validator (which checks
every string of a file with it) and the fill painter (which draws the masks) share. Imports nothing
heavier than numpy, so the painting processes start quickly."""

from __future__ import annotations

from collections.abc import Sequence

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
