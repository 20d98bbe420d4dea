"""The T-S rule base as a scenario's ``[fuzzy]`` section declares it: operating points and
Gaussian membership widths (:class:`RuleBase`). The memberships and the T-S model that use
it are :mod:`quadformation.fuzzy`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadformation.errors import ParameterError

#: sigma = spacing / (2 sqrt(2 ln 2)): neighbouring memberships cross at 0.5.
HALF_CROSSING = 1.0 / (2.0 * np.sqrt(2.0 * np.log(2.0)))


def paper_centres(tilt_deg: float = 30.0, yaw_deg: float = 60.0) -> np.ndarray:
    """The paper's nine operating points (r = 9, three coincide at hover), rad, (9, 3)."""
    t, y = np.deg2rad(tilt_deg), np.deg2rad(yaw_deg)
    pts = [(-t, 0, 0), (0, 0, 0), (t, 0, 0),
           (0, -t, 0), (0, 0, 0), (0, t, 0),
           (0, 0, -y), (0, 0, 0), (0, 0, y)]
    return np.array(pts, dtype=float)


def grid_centres(tilt_deg: float = 30.0, yaw_deg: float = 60.0) -> np.ndarray:
    """The full 3 x 3 x 3 grid of operating points (27, 3), rad."""
    t, y = np.deg2rad(tilt_deg), np.deg2rad(yaw_deg)
    g = np.array(np.meshgrid([-t, 0, t], [-t, 0, t], [-y, 0, y], indexing="ij"))
    return g.reshape(3, -1).T.copy()


@dataclass(frozen=True)
class RuleBase:
    """Operating points and membership widths.

    Attributes
    ----------
    centres : (r, 3) rad, (phi, theta, psi) of each rule's operating point.
    sigmas : (3,) rad, Gaussian width per decision variable.
    name : how the rule base was made ("paper", "grid" or "custom").
    """

    centres: np.ndarray
    sigmas: np.ndarray
    name: str = "custom"

    def __post_init__(self) -> None:
        c = np.asarray(self.centres, dtype=float)
        s = np.asarray(self.sigmas, dtype=float)
        if c.ndim != 2 or c.shape[1] != 3 or len(c) < 1:
            raise ParameterError(f"rule centres must be (r, 3) (phi, theta, psi), got {c.shape}")
        if s.shape != (3,) or not np.all(s > 0) or not np.all(np.isfinite(s)):
            raise ParameterError(f"membership sigmas must be three positive numbers, got {s}")
        if not np.all(np.isfinite(c)):
            raise ParameterError("rule centres must be finite")

    @property
    def size(self) -> int:
        return len(self.centres)

    @property
    def inv_sigma(self) -> np.ndarray:
        """(3,) 1/rad."""
        return 1.0 / np.asarray(self.sigmas, dtype=float)

    @classmethod
    def make(cls, kind: str = "paper", *, tilt_deg: float = 30.0, yaw_deg: float = 60.0,
             sigma_tilt_deg: float | None = None, sigma_yaw_deg: float | None = None,
             centres_deg: np.ndarray | None = None) -> "RuleBase":
        """A rule base by name.

        Parameters
        ----------
        kind : "paper" (9 points), "grid" (27 points) or "custom" (``centres_deg``).
        tilt_deg, yaw_deg : spacing of the operating points, deg.
        sigma_tilt_deg, sigma_yaw_deg : Gaussian widths, deg; default spacing * 0.4247
            (neighbours cross at 0.5).
        """
        if kind == "paper":
            centres = paper_centres(tilt_deg, yaw_deg)
        elif kind == "grid":
            centres = grid_centres(tilt_deg, yaw_deg)
        elif kind == "custom":
            if centres_deg is None:
                raise ParameterError("a custom rule base needs centres_deg, a list of "
                                     "[phi, theta, psi] in degrees")
            centres = np.deg2rad(np.asarray(centres_deg, dtype=float))
        else:
            raise ParameterError(f"unknown rule base {kind!r}; accepted: paper, grid, custom")
        st = np.deg2rad(sigma_tilt_deg) if sigma_tilt_deg is not None else (
            np.deg2rad(tilt_deg) * HALF_CROSSING)
        sy = np.deg2rad(sigma_yaw_deg) if sigma_yaw_deg is not None else (
            np.deg2rad(yaw_deg) * HALF_CROSSING)
        return cls(centres=centres, sigmas=np.array([st, st, sy]), name=kind)
