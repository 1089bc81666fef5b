"""What every law reports after a sample: the same six outputs, kept as a list in a fixed order.

A list rather than a dict: the controller FMU hands it to pythonfmu as it is, once per sample."""

from __future__ import annotations


class SampledLaw:
    """The six outputs every sampled law reports, in one fixed order (u, u1, u2, u3, theta_d, f)."""
    outputs = ("u", "u1", "u2", "u3", "theta_d", "f")
    values: list[float]  # set by ``step``, in the order of ``outputs``

    @property
    def last(self) -> dict[str, float]:
        """The outputs of the last sample by name."""
        return dict(zip(self.outputs, self.values, strict=True))
