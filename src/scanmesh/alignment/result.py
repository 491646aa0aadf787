"""The result of a pairwise registration: :class:`Alignment`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Alignment:
    """A rigid registration of a source point set onto a target point set.

    - ``transform (4, 4) float64``: maps source points into the target frame
      (``apply_transform(source, transform)`` lies on the target), read-only.
    - ``fitness``: share of the source points (as used in the final iteration, i.e.
      after any down-sampling) that have a target point within ``threshold``, in [0, 1].
    - ``inlier_rmse``: root-mean-square distance of those correspondences, in the
      points' units (0 when there are none).
    - ``n_iter``: ICP iterations run in total (all pyramid levels); for global
      registration, RANSAC iterations plus the refinement's iterations.
    - ``converged``: the last level stopped on ``tolerance`` (not on ``max_iterations``);
      for global registration, also that the coarse match was accepted.
    - ``degenerate`` / ``degenerate_reason``: the problem does not pin down all six
      degrees of freedom (e.g. a plane sliding on a plane), or global registration found
      no acceptable match; ``degenerate_reason`` says which in one line ("" otherwise).
    - ``threshold``: the correspondence distance used at the finest level, points' units.
    - ``method``: ``"point_to_plane"``, ``"point_to_point"`` or ``"fpfh_ransac+<icp method>"``.
    - ``seconds``: wall time of the call.
    - ``moved_degrees`` / ``moved_distance``: how far the result lies from the start
      (``init``; identity for global registration): the rotation angle of
      ``transform @ inverse(init)`` and how far the source's centroid moved (points' units).
    - ``uncertainty``: the RMS displacement of the source points that the noise of the
      final point-to-plane matches alone predicts (their residual's standard deviation
      through the inverse of the 6x6 system; points' units, NaN for point-to-point): how
      precisely the data fix the pose, not whether it is the right one.
    - ``warning``: one line when the result is evidently not the pose sought — ICP from
      the identity settled where global registration finds a clearly better fit (the start
      was not in ICP's basin); "" otherwise.
    """

    transform: np.ndarray
    fitness: float
    inlier_rmse: float
    n_iter: int
    converged: bool
    degenerate: bool = False
    degenerate_reason: str = ""
    threshold: float = float("nan")
    method: str = "point_to_plane"
    seconds: float = 0.0
    moved_degrees: float = 0.0
    moved_distance: float = 0.0
    uncertainty: float = float("nan")
    warning: str = ""

    def __post_init__(self) -> None:
        T = np.array(self.transform, dtype=np.float64)
        if T.shape != (4, 4):
            raise ValueError(f"transform must be 4x4, got shape {T.shape}")
        T.flags.writeable = False
        object.__setattr__(self, "transform", T)
        for name in ("fitness", "inlier_rmse", "threshold", "seconds", "moved_degrees", "moved_distance", "uncertainty"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "n_iter", int(self.n_iter))
        object.__setattr__(self, "converged", bool(self.converged))
        object.__setattr__(self, "degenerate", bool(self.degenerate))

    @property
    def rotation(self) -> np.ndarray:
        """The ``(3, 3)`` rotation block of :attr:`transform`."""
        return self.transform[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        """The ``(3,)`` translation of :attr:`transform`."""
        return self.transform[:3, 3]

    def as_dict(self) -> dict:
        """JSON-ready summary (transform as nested lists)."""
        return {
            "transform": self.transform.tolist(),
            "fitness": self.fitness,
            "inlier_rmse": self.inlier_rmse,
            "n_iter": self.n_iter,
            "converged": self.converged,
            "degenerate": self.degenerate,
            "degenerate_reason": self.degenerate_reason,
            "threshold": self.threshold,
            "method": self.method,
            "seconds": self.seconds,
            "moved_degrees": self.moved_degrees,
            "moved_distance": self.moved_distance,
            "uncertainty": self.uncertainty,
            "warning": self.warning,
        }

    def summary_line(self) -> str:
        """One line: method, fitness, RMSE, iterations, how far it moved, and the warnings if any."""
        text = (
            f"{self.method}: fitness {self.fitness:.3f}, rmse {self.inlier_rmse:.3g}, "
            f"{self.n_iter} iterations{'' if self.converged else ' (not converged)'}, "
            f"moved {self.moved_degrees:.3g} deg / {self.moved_distance:.3g}"
        )
        text += f"; WARNING: {self.degenerate_reason}" if self.degenerate else ""
        return text + (f"; WARNING: {self.warning}" if self.warning else "")
