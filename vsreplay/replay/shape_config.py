"""The seed tracker's settings (:class:`ShapeTrackerConfig`), scaled with the image width."""

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ShapeTrackerConfig:
    """Parameters of :class:`ShapeTracker` (units in the names; rates per second)."""

    n_samples: int = 128
    n_control: int = 32
    fps: float = 25.0
    translation_beta: float = 1.0
    translation_omega: float = 0.0
    translation_rms_px: float = 150.0
    deformation_beta: float = 1.0
    deformation_omega: float = 0.0
    deformation_rms: float = 0.3
    measurement_sigma_px: float = 1.0
    min_half_length_px: float = 4.0
    max_half_length_px: float = 25.0
    init_translation_std_px: float = 2.0
    init_deformation_std: float = 0.01
    edge_sigma_px: float = 1.2
    edge_step_px: float = 0.5
    edge_threshold: float = 6.0
    edge_ratio_sigma: float = 0.25
    # a plain target's colour model (:mod:`vsreplay.replay.colour`): the same surface is
    # within colour_chroma_tol of chromaticity (L1) and a brightness ratio in
    # [colour_ratio_min, colour_ratio_max] (a shadow), read colour_depths_px inside;
    # colour_adapt: the first image's colour times the camera's gains, re-estimated a frame
    colour_check: bool = True
    colour_chroma_tol: float = 0.08
    colour_ratio_min: float = 0.45
    colour_ratio_max: float = 2.2
    colour_depths_px: tuple = (2.0, 3.0, 4.0)
    colour_points: bool = True
    colour_adapt: bool = True
    plain_detect_every: int = 10
    # on a plain polygon, a hidden part moves like the rest since the last frame seen whole
    match_anchor: bool = True
    match_iterations: int = 10
    match_half_length_px: float = 4.0
    match_tol_px: float = 0.1
    match_max_std_px: float = 0.5
    match_free_normal_share: float = 0.05
    match_reuse_edges: bool = True
    tukey_c: float = 4.685
    min_valid_fraction: float = 0.25
    min_inlier_fraction: float = 0.3
    points: bool = True
    max_points: int = 80
    point_min_distance_px: float = 8.0
    point_erode_px: int = 6
    point_min_noise_ratio: float = 2.0
    point_fb_px: float = 0.0
    flow_margin_px: float = 24.0
    flow_window_px: int = 13
    flow_levels: int = 3
    flow_iterations: int = 30
    flow_eps_px: float = 0.01
    point_weight: float = 0.1
    point_sigma_px: float = 1.0
    point_deformation_sigma: float = 0.003
    point_drop_px: float = 3.0
    point_refill_fraction: float = 0.75
    coarse_motion: bool = True
    coarse_scale: float = 0.5
    coarse_margin_px: float = 40.0
    coarse_sigma_px: float = 1.5
    coarse_min_response: float = 0.08
    coarse_recheck_fraction: float = 0.6
    coarse_check_px: float = 2.0
    reference_width_px: int = 640
    # integrity (:mod:`vsreplay.replay.integrity`): the template's cells found again in the
    # image warped back by the homography; "lost" when the outline they imply is more than
    # integrity_fire_px (RMS) from the tracker's (then the tracker moves there)
    integrity: bool = True
    integrity_fire_px: float = 4.0
    integrity_min_ncc: float = 0.7
    integrity_min_cells: int = 8
    integrity_relocate: bool = True
    # the windowed NIS test (frames, first frames for the noise scale, false alarm rate)
    integrity_nis: bool = False
    integrity_nis_window: int = 10
    integrity_nis_alpha: float = 1e-3

    #: the parameters whose px are image motion or search reach: scaled with the image
    #: width beyond ``reference_width_px`` (:meth:`for_width`); noise, edge blur and
    #: localisation stay in px
    SCALED_PX = ("translation_rms_px", "min_half_length_px", "max_half_length_px",
                 "init_translation_std_px", "match_half_length_px", "point_min_distance_px",
                 "point_drop_px", "flow_margin_px", "coarse_margin_px", "coarse_check_px")

    def __post_init__(self):
        """Check the colour model's and the corner back-off's fields (their nonsense
        values would divide by zero or silently refuse every edge)."""
        if not (isinstance(self.plain_detect_every, int) and self.plain_detect_every >= 1):
            raise ValueError(f"plain_detect_every: expected an integer >= 1, got "
                             f"{self.plain_detect_every!r}")
        depths = tuple(self.colour_depths_px)
        if not depths or not all(np.isfinite(d) and d > 0 for d in depths):
            raise ValueError(f"colour_depths_px: expected positive px, got {depths!r}")
        if not (self.colour_chroma_tol > 0 and 0 < self.colour_ratio_min < 1
                < self.colour_ratio_max):
            raise ValueError(
                "colour_chroma_tol, colour_ratio_min, colour_ratio_max: expected a "
                "tolerance > 0 and ratios min < 1 < max, got "
                f"{self.colour_chroma_tol!r}, {self.colour_ratio_min!r}, "
                f"{self.colour_ratio_max!r}")
        self._check_integrity()

    def _check_integrity(self):
        """The integrity tests' fields: a distance, a correlation, counts and a rate."""
        checks = (
            ("integrity_fire_px", self.integrity_fire_px, self.integrity_fire_px > 0,
             "px > 0"),
            ("integrity_min_ncc", self.integrity_min_ncc, -1 < self.integrity_min_ncc < 1,
             "an NCC in (-1, 1)"),
            ("integrity_min_cells", self.integrity_min_cells,
             isinstance(self.integrity_min_cells, int) and self.integrity_min_cells >= 6,
             "an integer >= 6 (a homography's fit needs a margin over its 4 points)"),
            ("integrity_nis_window", self.integrity_nis_window,
             isinstance(self.integrity_nis_window, int) and self.integrity_nis_window >= 1,
             "an integer >= 1 (frames)"),
            ("integrity_nis_alpha", self.integrity_nis_alpha,
             0 < self.integrity_nis_alpha < 1, "a probability in (0, 1)"))
        for name, value, ok, expected in checks:
            if not ok:
                raise ValueError(f"{name}: expected {expected}, got {value!r}")

    def for_width(self, width_px):
        """This configuration for images ``width_px`` wide: the motion and reach
        parameters (:attr:`SCALED_PX`, and the flow window and point erosion) scaled by
        ``width_px / reference_width_px`` when that exceeds 1 (the defaults were set at
        640x480; a camera of the same field of view at 1280x960 sees every motion twice
        as many px long). Smaller images keep them."""
        k = width_px / self.reference_width_px
        if k <= 1.0:
            return self
        scaled = {name: getattr(self, name) * k for name in self.SCALED_PX}
        scaled["flow_window_px"] = 2 * round(self.flow_window_px * k / 2) + 1
        scaled["point_erode_px"] = round(self.point_erode_px * k)
        return dataclasses.replace(self, **scaled)
