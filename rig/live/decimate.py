"""Min/max decimation of sample blocks for the screen.

Each bucket of `bucket` samples becomes two points, its minimum and its
maximum at their own sample times, in time order (one, when they are the
same sample: a flat bucket). NaN samples are neither. A series decimated this
way keeps every peak and valley the eye would see, at no more than
2 * rate_hz / bucket points per second. Partial buckets carry over between
blocks so the output is the same however the input was cut.
"""

from __future__ import annotations

import math

import numpy as np


def bucket_samples(rate_hz: float, max_rate_hz: float) -> int:
    """Samples per bucket keeping two points per bucket within `max_rate_hz`; 1 = all samples."""
    if rate_hz <= max_rate_hz:
        return 1
    return math.ceil(2.0 * rate_hz / max_rate_hz)


class MinMaxDecimator:
    """Decimates one clocked group's (n, k) blocks into per-series (sample_index, value) points."""

    def __init__(self, n_series: int, bucket: int) -> None:
        self.bucket = bucket
        self._carry = np.empty((0, n_series), dtype=np.float64)
        self._carry_start = 0
        self._next_index = 0

    def add(self, start: int, block: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Feed samples start..start+n; return (sample indices, values) per series.

        A block that does not follow on from the previous one (a skipped block)
        drops the unfinished bucket and starts afresh.
        """
        values = block.astype(np.float64, copy=False)
        if self.bucket == 1:
            indices = np.arange(start, start + len(values), dtype=np.int64)
            return [(indices, values[:, column]) for column in range(values.shape[1])]
        if start != self._next_index:
            self._carry = self._carry[:0]
            self._carry_start = start
        self._next_index = start + len(values)
        pending = np.concatenate([self._carry, values])
        n_buckets = len(pending) // self.bucket
        done = n_buckets * self.bucket
        shaped = pending[:done].reshape(n_buckets, self.bucket, pending.shape[1])
        bucket_start = self._carry_start + np.arange(n_buckets, dtype=np.int64) * self.bucket
        self._carry = pending[done:]
        self._carry_start += done
        # a NaN (an unread sample) is neither extreme: the bucket's numbers still show
        missing = np.isnan(shaped)
        low_at = np.where(missing, np.inf, shaped).argmin(axis=1)
        high_at = np.where(missing, -np.inf, shaped).argmax(axis=1)
        out = []
        for column in range(shaped.shape[2]):
            first = np.minimum(low_at[:, column], high_at[:, column])
            second = np.maximum(low_at[:, column], high_at[:, column])
            offsets = np.stack([first, second], axis=1).reshape(-1)
            rows = np.repeat(np.arange(n_buckets), 2)
            indices = np.repeat(bucket_start, 2) + offsets
            # a flat bucket (its minimum is its maximum, at one sample) is one point, not two
            kept = np.ones(2 * n_buckets, dtype=bool)
            kept[1::2] = first != second
            out.append((indices[kept], shaped[rows, offsets, column][kept]))
        return out
