"""A/D converter of one controller: a sample instant for every channel.

The dsPIC samples its channels in sequence, one conversion after the other, so channel
``k`` is held at ``start + k * conversion_s`` and the last conversion is done at
``start + n * conversion_s``. The paper quotes "approximately 3 us maximum across 8
channels" (McKillip & Keller 2011, "Electronic System Delays"): that is the
first-to-last spread, ``(8 - 1) * conversion_s``.
"""

from __future__ import annotations


class Adc:
    """Multi-channel A/D.

    Parameters
    ----------
    n_channels : int
    conversion_s : float
        Time per channel conversion [s].
    simultaneous : bool
        Every channel held at the start (a simultaneous sample-and-hold): no skew, the
        conversions still take ``n * conversion_s``.
    """

    def __init__(self, n_channels: int, conversion_s: float, simultaneous: bool = False):
        self.n_channels = n_channels
        self.conversion_s = conversion_s
        self.simultaneous = simultaneous
        #: Sample instant of each channel after the start [s].
        self.offsets_s = tuple(0.0 if simultaneous else k * conversion_s for k in range(n_channels))

    @property
    def skew_s(self) -> float:
        """First-to-last channel spread [s]."""
        return self.offsets_s[-1] - self.offsets_s[0] if self.offsets_s else 0.0

    @property
    def busy_s(self) -> float:
        """Start of conversion to the last result ready [s]."""
        return self.n_channels * self.conversion_s
