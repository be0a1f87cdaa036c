"""The limits of the values linegraph accepts, each with its reason: the one place they are stated.

The boundaries where data enters -- the event constructors (:mod:`linegraph.stream`), the
line model (:mod:`linegraph.line_model`), the GTSAM factors (:mod:`linegraph.factors`) and
the line extractors (:mod:`linegraph.frontend`) -- refuse a value outside them with a
one-line :class:`~linegraph.errors.DataError` naming the field. The limits are loose on
purpose: they catch corrupt, mis-scaled and absurd values, never a real measurement of the
sensors and vehicles linegraph models (the marina log's largest values are quoted beside).
"""

import math

#: |t| (s). Times are seconds: from 0 in a simulation, Unix or day time in a log (the marina
#: log: 1.09e9). 1e10 s is 317 years: beyond it a value is a timestamp in ms / us / ns, or garbage
MAX_ABS_TIME = 1e10

#: control interval dt (s). A velocity held for over an hour is a gap in the log, not a
#: dead-reckoning sample (the marina DVL: 0.2 s at most)
MAX_CONTROL_DT = 3600.0

#: |v_x|, |v_y| (m/s). 20 m/s (39 kn) is beyond any AUV, ROV or survey boat, and a DVL loses
#: bottom lock far below it (the marina: 1.5 m/s)
MAX_SPEED = 20.0

#: |omega| (rad/s). Two turns a second is beyond any vehicle's yaw rate and inside a MEMS
#: gyro's measuring range (the marina: 0.18 rad/s)
MAX_YAW_RATE = 4.0 * math.pi

#: |x|, |y| of a pose and |rho| of a map line (m), and |e_rho| of a line residual. A local map
#: frame in metres: 1e7 m is the size of the Earth. Bounded inputs also keep every whitened
#: squared error finite (1e7 m over the sigma floor below squares to 1e28, far from overflow)
MAX_COORDINATE = 1e7

#: |angle| (rad) of a heading, a pose angle or a line angle. Unwrapped angles are fine; beyond
#: 1e4 rad (1600 turns) the value is in a wrong unit or garbage (float spacing is still 2e-12 rad)
MAX_ANGLE = 1e4

#: |rho| (m) of a measured line in the vehicle frame: ten times the longest range of the modelled
#: sonars (P900 900 kHz, 100 m; the marina's Miniking: 50 m)
MAX_RANGE = 1e3

#: floor of a measurement's standard deviation: of a line's rho (m) and theta (rad), of a
#: heading (rad). Five orders below the finest resolution of any modelled sensor (1 cm range
#: bins, 0.18-deg beams, a 0.5-deg compass), so no real measurement is refused, while an
#: over-confident covariance (issue 12: line covariances x 1e-12 drove the EKF kilometres
#: away) is. The factor graphs' ill-conditioned test problems sit at this floor
SIGMA_MIN = 1e-7

#: ceiling of a line's rho standard deviation (m): a line uncertain by more than the sonar
#: range limit carries no information
SIGMA_RHO_MAX = MAX_RANGE

#: ceiling of an angle's standard deviation (rad), a line's theta or a heading: uncertain over
#: half a turn, an angle carries no information (and wrapping makes larger values meaningless)
SIGMA_ANGLE_MAX = math.pi

#: condition number (largest / smallest eigenvalue) of a 2x2 line covariance. Beyond it the
#: matrix is singular in all but name: whitening amplifies rounding by its square root (1e5).
#: Real ones stay far below: the marina's (a 50-m lever arm on the floors) reach 3e5
MAX_CONDITION = 1e10

#: standard deviation of a velocity noise (``Control.Q``; m/s for v_x, v_y, rad/s for omega):
#: a noise larger than the largest plausible speed or yaw rate carries no information
SIGMA_SPEED_MAX = MAX_SPEED
SIGMA_YAW_RATE_MAX = MAX_YAW_RATE

#: a sonar intensity or point weight: fractions of full scale, or raw ADC counts (32-bit: 4.3e9).
#: Beyond it a value is garbage or in a wrong unit, and the weighted moments of the line fits
#: (w x^2 summed over 1e6 points at MAX_RANGE) stay twenty orders below overflow
MAX_INTENSITY = 1e12

#: the smallest positive point weight: the fits square the weights (effective point count
#: ``(sum w)^2 / sum w^2``), which underflow to zero below ~1e-154. A weight this far below any
#: intensity scale (float32 denormals reach 1e-45) is a wrong unit; zero weights are dropped
MIN_WEIGHT = 1e-100

#: cells of a Hough accumulator (2**24, 128 MB of float64). The defaults need 1.2e5 (multibeam,
#: 100 m at 15 cm x 2 deg) and 6e4 (MSIS, 50 m at 30 cm x 1 deg); a finer grid is a mistake
MAX_ACCUMULATOR_CELLS = 2 ** 24

#: pixels of a polar-to-Cartesian resampling (about 45 bytes each for the remap tables and their
#: temporaries: ~1 GB). The MB2250 at 2 cm needs 3.5e5; a long-range sonar needs coarser pixels
MAX_CARTESIAN_PIXELS = 2 * 10 ** 7
