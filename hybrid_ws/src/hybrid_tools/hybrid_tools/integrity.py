"""Message integrity from the per-publisher sequence counters (no ROS import)."""

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ['SequenceCheck', 'sequence_check']


@dataclass(frozen=True)
class SequenceCheck:
    """
    What a stream of sequence numbers says about the messages of one publisher.

    Attributes
    ----------
    received : int
        Messages in the stream.
    lost : int
        Numbers in ``0 .. expected-1`` (or ``0 .. max``) that never arrived, the start and
        the tail included.
    reordered : int
        Places where a number is lower than the one before.
    duplicated : int
        Numbers that arrived more than once.
    extra : int
        Numbers at or beyond ``expected`` (more than the publisher said it sent).
    invalid : int
        Entries that are not whole non-negative numbers.

    """

    received: int
    lost: int
    reordered: int
    duplicated: int
    extra: int
    invalid: int

    def to_dict(self):
        return asdict(self)

    @property
    def clean(self):
        return not (self.lost or self.reordered or self.duplicated or self.extra or self.invalid)


def sequence_check(seq, expected=None):
    """
    Check the counters ``seq`` of one publisher, which numbers from 0.

    Parameters
    ----------
    seq : array_like
        Counters as received.
    expected : int, optional
        How many the publisher said it sent (its final counter + 1); without it the tail
        cannot be judged and the largest number received stands in.

    """
    seq = np.asarray(seq, dtype=float)
    ok = np.isfinite(seq) & (seq >= 0) & (seq == np.round(seq)) & (seq < 2 ** 53)
    invalid = int(np.sum(~ok))
    s = seq[ok].astype(np.int64)
    reordered = int(np.sum(np.diff(s) < 0)) if s.size > 1 else 0
    uniq = np.unique(s)
    duplicated = int(s.size - uniq.size)
    if expected is None:
        n = int(uniq.max()) + 1 if uniq.size else 0
        extra = 0
    else:
        n = int(expected)
        extra = int(np.sum(uniq >= n))
    lost = n - int(np.sum(uniq < n))
    return SequenceCheck(received=int(seq.size), lost=lost, reordered=reordered,
                         duplicated=duplicated, extra=extra, invalid=invalid)
