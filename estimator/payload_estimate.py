"""The result of every estimator: :class:`PayloadEstimate`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dynamics.validation import frozen

#: Order of the estimated parameters in ``covariance`` and ``identifiable``.
PARAMETERS = ("mass", "cx", "cy", "cz")


def _frozen(value, shape) -> np.ndarray:
    return frozen(np.array(value, dtype=float).reshape(shape))


@dataclass(frozen=True, eq=False)
class PayloadEstimate:
    """Payload mass and centre of mass, with how sure we are of them.

    A component that the data cannot determine is NaN, with its
    ``identifiable`` entry False: never a made-up number.

    Attributes:
        mass: Payload mass [kg] (NaN if not identifiable).
        com: Centre of mass in the tool frame (3,) [m]; NaN entries where not
            identifiable.
        mass_std: Standard deviation of ``mass`` [kg].
        com_std: Standard deviations of ``com`` (3,) [m].
        covariance: 4×4 covariance of (m [kg], cx, cy, cz [m]); rows and
            columns of non-identifiable components are NaN.
        identifiable: 4 booleans, order (m, cx, cy, cz).
        valid: The mass may be used. Batch: identifiable, solver converged,
            std ≤ ``valid_mass_std``, nothing pinned at its box. Online:
            ``valid_count`` accepted samples in a row with mass std below
            ``valid_std``, lost after ``invalid_count`` bad ones.
        settled: Batch: the solver converged. Online: the mass std has
            fallen below ``settled_std`` since the last change (it then
            stays set until the next change).
        residual_rms: RMS of the torque residuals [N·m].
        condition_number: Condition number of the (scaled) information
            matrix of the identifiable part.
        n_samples: Samples used.
        n_rejected: Samples rejected (gated, flagged or dropped).
        events: Event names of the sample (online: ``"grasp"``, ``"release"``,
            ``"gated"``, ``"nonfinite"``, …; see :mod:`estimator.online.layout`).
        t: Time of the estimate [s] (online), NaN for a batch fit.
    """

    mass: float
    com: np.ndarray
    mass_std: float
    com_std: np.ndarray
    covariance: np.ndarray
    identifiable: np.ndarray
    valid: bool
    settled: bool
    residual_rms: float = float("nan")
    condition_number: float = float("nan")
    n_samples: int = 0
    n_rejected: int = 0
    events: tuple[str, ...] = ()
    t: float = float("nan")
    extras: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "mass", float(self.mass))
        set_(self, "com", _frozen(self.com, (3,)))
        set_(self, "mass_std", float(self.mass_std))
        set_(self, "com_std", _frozen(self.com_std, (3,)))
        set_(self, "covariance", _frozen(self.covariance, (4, 4)))
        mask = np.array(self.identifiable, dtype=bool).reshape(4)
        mask.flags.writeable = False
        set_(self, "identifiable", mask)
        set_(self, "events", tuple(self.events))

    @classmethod
    def from_parameters(
        cls, theta, covariance, identifiable, **kwargs
    ) -> PayloadEstimate:
        """Build from θ = (m, cx, cy, cz), its covariance and the mask.

        Components outside the mask become NaN, as do their covariance rows
        and columns.
        """
        mask = np.array(identifiable, dtype=bool).reshape(4)
        theta = np.where(mask, np.asarray(theta, dtype=float), np.nan)
        cov = np.array(covariance, dtype=float).reshape(4, 4)
        cov[~mask, :] = np.nan
        cov[:, ~mask] = np.nan
        std = np.sqrt(np.abs(np.diag(cov)))
        return cls(
            mass=theta[0],
            com=theta[1:],
            mass_std=std[0],
            com_std=std[1:],
            covariance=cov,
            identifiable=mask,
            **kwargs,
        )
