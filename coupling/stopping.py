"""Conditions that end a coupled run early (``[run.stop_when]``, :class:`StopWhen`).

:func:`stop_reason` is called by :class:`coupling.driver.CoupledSimulation` after every
coupled step from ``after_s`` on; a non-None answer ends the run with the status
``"condition met: <answer> at step N"`` (:data:`coupling.run_summary.CONDITION_MET`).
The driver's ``stop_when`` callable is asked after these.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from coupling.scene import FractureDomain

if TYPE_CHECKING:
    from coupling.scene import Scene, StopWhen

__all__ = ["stop_reason", "wall_gaps_m"]


def wall_gaps_m(scene: Scene, wall: str, positions_m: np.ndarray, radii_m: np.ndarray,
                reach_m: float) -> np.ndarray:
    """Gap [m] between each particle's surface and ``wall``, shape (n,).

    A plane wall of a box: the centre's distance to the face less the radius.  A wall of
    a fracture: the distance to its triangles (:func:`coupling.fracture.wall_distances_m`,
    exact below ``reach_m`` plus the largest radius, a lower bound above) less the radius.
    """
    r = np.asarray(radii_m, dtype=float)
    if isinstance(scene.domain, FractureDomain):
        from coupling.fracture import wall_distances_m

        lower, upper = wall_distances_m(scene.domain.geometry, positions_m,
                                        reach_m + float(r.max()))
        return (lower if wall == "lower" else upper) - r
    axis = "xyz".index(wall[0])
    if wall.endswith("lo"):
        return positions_m[:, axis] - r
    return scene.domain.extent_m[axis] - positions_m[:, axis] - r


def stop_reason(scene: Scene, time_s: float, positions_m: np.ndarray,
                velocities_m_s: np.ndarray, radii_m: np.ndarray) -> str | None:
    """Which ``[run.stop_when]`` condition holds at ``time_s``, in words, or None.

    Parameters
    ----------
    scene : the run's scene; None is returned without ``run.stop_when``.
    time_s : simulated time [s] of the state (after the coupled step).
    positions_m, velocities_m_s : (n, 3) particle state [m], [m/s].
    radii_m : (n,) radii [m].
    """
    stop: StopWhen | None = scene.run.stop_when
    if stop is None or not len(radii_m) or time_s < stop.after_s * (1.0 - 1e-12):
        return None
    if stop.gap_below_m is not None and stop.wall is not None:
        gaps = wall_gaps_m(scene, stop.wall, positions_m, radii_m, stop.gap_below_m)
        i = int(np.argmin(gaps))
        if gaps[i] < stop.gap_below_m:
            return (f"particle {i + 1} is {gaps[i]:.4g} m from wall {stop.wall} "
                    f"(gap_below_m = {stop.gap_below_m:g})")
    if stop.speed_below_m_s is not None:
        fastest = float(np.sqrt((velocities_m_s * velocities_m_s).sum(axis=1)).max())
        if fastest < stop.speed_below_m_s:
            return (f"every particle is slower than {stop.speed_below_m_s:g} m/s "
                    f"(fastest {fastest:.4g} m/s)")
    return None
