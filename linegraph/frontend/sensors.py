"""Sonar sensor models as plain data (docs/METHOD.md §4.1).

Frames: the *sonar head frame* has x along the boresight, y to the left and z up. A beam's
bearing ``b`` is measured counter-clockwise from the boresight in the head's horizontal plane
(radians in code, degrees in the data fields whose names end in ``_deg``). Ranges are metres.

Beam profile (docs/METHOD.md §4.2): a ray hitting a surface at incidence ``beta`` (degrees, between the
ray and the surface normal) gives the range profile ``I(r) = A exp(-(r - r_hit)^2 / sigma^2)``
with ``A = m_A beta + b_A`` (fraction of full scale) and ``sigma = m_s beta + b_s``
(centimetres). Parameters ``[m_A, b_A, m_s, b_s]`` are the published BlueView figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BeamProfile:
    """Incidence-dependent Gaussian beam profile ``[m_A, b_A, m_s, b_s]``.

    ``amplitude(beta) = m_A beta + b_A`` (clipped at 0: steeply grazing walls return nothing);
    ``sigma(beta) = (m_s beta + b_s) / 100`` in metres. ``beta`` in degrees.
    """

    m_A: float
    b_A: float
    m_s: float
    b_s: float

    def amplitude(self, beta_deg):
        return np.clip(self.m_A * np.asarray(beta_deg, dtype=float) + self.b_A, 0.0, None)

    def sigma_m(self, beta_deg):
        # sigma is published in centimetres; a floor keeps the Gaussian finite at any beta.
        return np.maximum(self.m_s * np.asarray(beta_deg, dtype=float) + self.b_s, 0.1) / 100.0

MB2250_PROFILE = BeamProfile(-0.01, 0.65, 0.02, 2.17)
P900_PROFILE = BeamProfile(-0.013, 0.5, 0.07, 1.81)


@dataclass(frozen=True)
class SonarModel:
    """An imaging sonar: geometry of the fan, resolution, rate, beam profile, line noise.

    ``sigma_rho`` (m) and ``sigma_theta`` (rad) are the *constant* line uncertainty of docs/METHOD.md
    §4.5 for lines extracted from this sensor's images (tuned once, see
    :func:`linegraph.frontend.uncertainty.constant_covariance`).
    """

    name: str
    fov_h_deg: float
    fov_v_deg: float
    max_range: float
    beam_width_h_deg: float
    beam_width_v_deg: float
    n_beams: int
    beam_spacing_deg: float
    range_resolution: float
    max_rate_hz: float
    profile: BeamProfile
    min_range: float = 0.3
    sigma_rho: float = 0.03
    sigma_theta: float = float(np.deg2rad(1.0))
    mechanical: bool = False

    def __post_init__(self) -> None:
        if self.n_beams < 1 or self.range_resolution <= 0 or self.max_range <= self.min_range:
            raise ValueError(f"sensor {self.name!r}: inconsistent geometry")

    @property
    def n_bins(self) -> int:
        """Number of range bins from 0 to ``max_range``."""
        return int(round(self.max_range / self.range_resolution))

    def bearings(self) -> np.ndarray:
        """Beam bearings (rad, head frame, ascending = counter-clockwise).

        A multibeam fan spans ``fov_h`` symmetrically about the boresight. An MSIS
        (``mechanical``) steps ``beam_spacing`` over a full turn, one beam per ping.
        """
        if self.mechanical:
            return np.deg2rad(np.arange(self.n_beams) * self.beam_spacing_deg) - np.pi
        half = np.deg2rad(self.fov_h_deg) / 2.0
        return np.linspace(-half, half, self.n_beams)

    def ranges(self) -> np.ndarray:
        """Range of each bin centre (m)."""
        return (np.arange(self.n_bins) + 0.5) * self.range_resolution


# BlueView MB2250: 90 x 1 deg, 10 m, 512 beams, 1 cm bins, 40 Hz (manufacturer's sheet).
MB2250 = SonarModel("MB2250", 90.0, 1.0, 10.0, 1.0, 1.0, 512, 0.18, 0.01, 40.0, MB2250_PROFILE,
                    sigma_rho=0.03, sigma_theta=float(np.deg2rad(1.0)))
# BlueView P900-2250, low-frequency (900 kHz) head: 45 x 20 deg, 100 m, 2.5 cm bins.
P900_900KHZ = SonarModel("P900-2250 900kHz", 45.0, 20.0, 100.0, 1.0, 20.0, 256, 0.18, 0.025, 15.0,
                         P900_PROFILE, min_range=1.0, sigma_rho=0.08, sigma_theta=float(np.deg2rad(1.0)))
# BlueView P900-2250, high-frequency (2.25 MHz) head: 45 x 20 deg, 8 m, 1 cm bins.
P900_2250KHZ = SonarModel("P900-2250 2.25MHz", 45.0, 20.0, 8.0, 1.0, 20.0, 256, 0.18, 0.01, 15.0,
                          P900_PROFILE, sigma_rho=0.03, sigma_theta=float(np.deg2rad(1.0)))
# Mechanically scanned imaging sonar like the Tritech Miniking of the marina log: 50 m range,
# 0.1 m bins, 1.8 deg steps (200 pings a turn). Beam widths are the Miniking's nominal
# 3 x 40 deg; the update rate is pings per second. No published beam profile exists, so it
# borrows the P900 one (used only when simulating it).
MSIS_MINIKING = SonarModel("MSIS Miniking", 360.0, 40.0, 50.0, 3.0, 40.0, 200, 1.8, 0.1, 30.0,
                           P900_PROFILE, min_range=0.5, sigma_rho=0.3, sigma_theta=float(np.deg2rad(2.0)),
                           mechanical=True)

SENSORS: dict[str, SonarModel] = {
    "mb2250": MB2250,
    "p900-900khz": P900_900KHZ,
    "p900-2250khz": P900_2250KHZ,
    "msis": MSIS_MINIKING,
}


def get_sensor(name: str | SonarModel) -> SonarModel:
    """Look a sensor up by key (``mb2250``, ``p900-900khz``, ``p900-2250khz``, ``msis``)."""
    if isinstance(name, SonarModel):
        return name
    try:
        return SENSORS[name.lower()]
    except KeyError:
        raise ValueError(f"unknown sensor {name!r}; known: {', '.join(SENSORS)}") from None
