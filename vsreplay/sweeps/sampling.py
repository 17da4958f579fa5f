"""Sampled initial poses and overrides of a sweep's servo trials (``[[sample]]``).

Each ``[[sample]]`` entry draws one quantity for ``samples`` trials from its own stream
(``SeedSequence(sample_seed, spawn_key=(entry position,))``: adding an entry changes no
other entry's draws). A pose quantity perturbs the desired camera pose ``D`` (the servo
scenario's) in this order, every step optional:

1. ``distance_m``: the camera moves along its optical axis until the target's centroid is
   at that depth;
2. ``rotation_deg``: a rotation by the drawn angle about a uniformly random axis, about
   the target's centroid (``pivot = "target"``: the camera orbits, the centroid stays on
   its ray) or about the camera's centre (``pivot = "camera"``);
3. ``roll_deg``: a rotation about the camera's optical axis;
4. ``translation_m``: a shift in the camera's frame (uniform in a ball or a box).

A ``path`` entry draws a value for any field of the servo spec (``control.gain``), set into
each trial's spec like ``--set``. The draws are recorded per trial (``sample:NAME``
columns), and so is the resulting initial pose's distance and angle from the desired one.
"""

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from vsreplay.geometry import se3
from vsreplay.synth.spec import _Model

#: Pose quantities a ``[[sample]]`` entry may draw (see the module docstring).
POSE_QUANTITIES = ("distance_m", "rotation_deg", "roll_deg", "translation_m")

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class Sample(_Model):
    """One sampled quantity: a pose quantity or a servo spec ``path``, and its law."""

    quantity: Literal["distance_m", "rotation_deg", "roll_deg", "translation_m"] | None = None
    path: Annotated[str, Field(min_length=1)] | None = None
    name: str | None = None
    uniform: tuple[Finite, Finite] | None = None
    normal: tuple[Finite, Positive] | None = None
    values: Annotated[list[Any], Field(min_length=1)] | None = None
    ball: Positive | None = None
    box: tuple[Finite, Finite, Finite] | None = None
    pivot: Literal["target", "camera"] = "target"

    @model_validator(mode="after")
    def _one_of_each(self):
        if (self.quantity is None) == (self.path is None):
            raise ValueError("give exactly one of 'quantity' and 'path'")
        laws = [k for k in ("uniform", "normal", "values", "ball", "box")
                if getattr(self, k) is not None]
        if len(laws) != 1:
            raise ValueError(f"give exactly one distribution of uniform, normal, values, "
                             f"ball, box; got {laws or 'none'}")
        law = laws[0]
        if self.quantity == "translation_m" and law not in ("ball", "box"):
            raise ValueError("translation_m: give 'ball' (radius, m) or 'box' (half-sides, m)")
        if self.quantity != "translation_m" and law in ("ball", "box"):
            raise ValueError(f"'{law}' draws translation_m only")
        if self.uniform is not None and self.uniform[0] > self.uniform[1]:
            raise ValueError(f"uniform: expected [low, high] with low <= high, got "
                             f"{list(self.uniform)}")
        if self.box is not None and min(self.box) < 0:
            raise ValueError(f"box: expected half-sides >= 0, got {list(self.box)}")
        if self.pivot != "target" and self.quantity != "rotation_deg":
            raise ValueError("'pivot' applies to rotation_deg only")
        if self.quantity and self.values is not None and not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in self.values):
            raise ValueError(f"{self.quantity}: 'values' must be numbers, got {self.values}")
        if self.quantity == "distance_m":
            if self.normal is not None:
                raise ValueError("distance_m: give 'uniform' or 'values' (a normal law draws "
                                 "distances <= 0)")
            low = self.uniform[0] if self.uniform is not None else min(self.values)
            if low <= 0:
                raise ValueError(f"distance_m: expected distances > 0, got {low}")
        return self

    @property
    def label(self):
        """The entry's name in results (its ``name``, else its quantity or path)."""
        return self.name or self.quantity or self.path


def check_samples(entries):
    """ValueError for two entries of one label or one pose quantity."""
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise ValueError(f"two [[sample]] entries share a name: {labels}")
    quantities = [e.quantity for e in entries if e.quantity]
    if len(set(quantities)) != len(quantities):
        raise ValueError(f"a pose quantity is sampled twice: {quantities}")


def _scalar(entry, rng, n):
    """``n`` draws of a scalar distribution, float64 (``values``: any JSON values)."""
    if entry.uniform is not None:
        return rng.uniform(entry.uniform[0], entry.uniform[1], n)
    if entry.normal is not None:
        return rng.normal(entry.normal[0], entry.normal[1], n)
    picks = rng.integers(0, len(entry.values), n)
    return [entry.values[i] for i in picks]


def _unit_vectors(rng, n):
    """``n`` directions uniform on the sphere, (n, 3)."""
    v = rng.standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _translations(entry, rng, n):
    """``n`` offsets (n, 3), m: uniform in the ball or the box."""
    if entry.ball is not None:
        return _unit_vectors(rng, n) * (entry.ball * rng.uniform(0.0, 1.0, n) ** (1 / 3))[:, None]
    return rng.uniform(-1.0, 1.0, (n, 3)) * np.asarray(entry.box)


def draw(entries, n, seed):
    """The draws of every entry for ``n`` trials.

    Parameters
    ----------
    entries : sequence of Sample
    n : int
    seed : int

    Returns
    -------
    dict
        Per entry label: ``{"quantity" or "path", "values"}`` with values (n,) float64, a
        list (``values`` of a path), (n, 3) for ``translation_m``, and for
        ``rotation_deg`` also ``"axis"`` (n, 3) unit vectors.
    """
    out = {}
    for i, entry in enumerate(entries):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
        item = {"entry": entry}
        if entry.quantity == "translation_m":
            item["values"] = _translations(entry, rng, n)
        elif entry.quantity == "rotation_deg":
            item["axis"] = _unit_vectors(rng, n)
            item["values"] = np.asarray(_scalar(entry, rng, n), dtype=np.float64)
        else:
            vals = _scalar(entry, rng, n)
            item["values"] = vals if entry.path else np.asarray(vals, dtype=np.float64)
        out[entry.label] = item
    return out


def _rotation_about(axis, angle_rad):
    return se3.exp(np.r_[0.0, 0.0, 0.0, np.asarray(axis) * angle_rad])


def initial_pose(desired_cam2world, centroid_world, picks):
    """One trial's initial ``cam2world`` from its draws (the module docstring's order).

    Parameters
    ----------
    desired_cam2world : ndarray, shape (4, 4), m
    centroid_world : ndarray, shape (3,), m
        The target's centroid (the pivot and the distance's reference).
    picks : dict
        Pose quantity -> ``(value, extra)``: ``distance_m`` m, ``rotation_deg`` (deg, the
        unit axis (3,)) and its pivot, ``roll_deg`` deg, ``translation_m`` (3,) m.

    Returns
    -------
    ndarray, shape (4, 4), float64
    """
    T = np.array(desired_cam2world, dtype=np.float64)
    c = np.asarray(centroid_world, dtype=np.float64)
    if "distance_m" in picks:
        depth = float((se3.invert(T) @ np.r_[c, 1.0])[2])
        T[:3, 3] += T[:3, 2] * (depth - float(picks["distance_m"][0]))
    if "rotation_deg" in picks:
        angle, (axis, pivot) = picks["rotation_deg"]
        R = _rotation_about(axis, np.deg2rad(angle))
        if pivot == "target":
            T = se3.make_pose(np.eye(3), c) @ R @ se3.make_pose(np.eye(3), -c) @ T
        else:
            T = T @ R
    if "roll_deg" in picks:
        T = T @ _rotation_about([0.0, 0.0, 1.0], np.deg2rad(picks["roll_deg"][0]))
    if "translation_m" in picks:
        T = T @ se3.make_pose(np.eye(3), picks["translation_m"][0])
    return T


def trial_draws(draws, i):
    """Trial ``i``'s draws: ``(pose picks for initial_pose, {path: value},
    {column: number or value})`` (the columns recorded in the results)."""
    picks, paths, columns = {}, {}, {}
    for label, item in draws.items():
        entry, value = item["entry"], item["values"][i]
        if entry.path:
            value = value.item() if isinstance(value, np.generic) else value
            paths[entry.path] = value
            columns[f"sample:{label}"] = value
        elif entry.quantity == "translation_m":
            picks["translation_m"] = (np.asarray(value, dtype=np.float64), None)
            for axis, x in zip("xyz", value, strict=True):
                columns[f"sample:{label}_{axis}"] = float(x)
        elif entry.quantity == "rotation_deg":
            axis = item["axis"][i]
            picks["rotation_deg"] = (float(value), (axis, entry.pivot))
            columns[f"sample:{label}"] = float(value)
            for name, x in zip("xyz", axis, strict=True):
                columns[f"sample:{label}_axis_{name}"] = float(x)
        else:
            picks[entry.quantity] = (float(value), None)
            columns[f"sample:{label}"] = float(value)
    return picks, paths, columns


def pose_offsets(cam2world, desired_cam2world, centroid_world):
    """What a report bins an initial pose by: its rotation from the desired one (deg) and
    its camera centre's distance to the target's centroid (m)."""
    d = se3.invert(desired_cam2world) @ cam2world
    angle = float(np.rad2deg(np.linalg.norm(se3.log(d)[3:])))
    return angle, float(np.linalg.norm(cam2world[:3, 3] - np.asarray(centroid_world)))
