"""What the servo twin offers, as plain data: its laws, robots, feature sources and noise
models (names, what each needs, descriptions, references), read by ``vsreplay servo list``
without importing the numerics."""

import fnmatch
from pathlib import Path

#: Every control law: name -> (needs, description, reference, feature names, per point).
#: :mod:`vsreplay.servo.laws` gives each its features and interaction matrix.
LAW_INFO = {
    "ibvs": ("points", "classic IBVS on the image points (x, y)",
             "Chaumette & Hutchinson 2006; Cervera et al. Sec. 1", ("x", "y"), True),
    "hybrid": ("planar", "normalised area and centroid (s_x, s_y, s_a) for translation, θu "
               "from the homography for rotation", "Li, Chaumette & Tahri Eq. 16-17",
               ("s_x", "s_y", "s_a", "θu_x", "θu_y", "θu_z"), False),
    "2half-d": ("planar", "2½-D: a reference point (x, y), log(Z/Z*) and θu from the "
                "homography", "Malis, Chaumette & Boudet 1999",
                ("x", "y", "log Z/Z*", "θu_x", "θu_y", "θu_z"), False),
    "points-depth": ("points", "image points with their depth, (u Z, v Z, Z) = A p per point",
                     "Cervera et al. Sec. 2.1, Eq. 4-6", ("uZ", "vZ", "Z"), True),
    "disparity": ("stereo", "stereo points ((u_l + u_r)/d, (v_l + v_r)/d, 1/d) of a "
                  "parallel rig", "Cervera et al. Sec. 2.2, Eq. 12-15 (L of the left camera)",
                  ("(u_l+u_r)/d", "(v_l+v_r)/d", "1/d"), True),
    "points3d": ("points", "3-D points in the camera frame (PnP pose, or stereo "
                 "triangulation)", "Cervera et al. Sec. 2.3, Eq. 16-20", ("X", "Y", "Z"),
                 True),
    "pose-fp": ("points", "the object's pose in the frame F_p: its centroid and uθ of "
                "dRoᵀ cRo", "Cervera et al. Sec. 3, Eq. 21-32",
                ("t_x", "t_y", "t_z", "uθ_x", "uθ_y", "uθ_z"), False),
    "pbvs": ("points", "classic PBVS: the camera's position in the desired frame c*t_c and "
             "θu of c*R_c (a straight camera path)",
             "Cervera et al. Eq. 29; Chaumette & Hutchinson 2006",
             ("c*t_c x", "c*t_c y", "c*t_c z", "θu_x", "θu_y", "θu_z"), False),
    "pbvs-cto": ("points", "classic PBVS: the object's position in the camera frame c t_o "
                 "and θu of c*R_c (a straight image path of the object's origin)",
                 "Cervera et al. Eq. 29; Chaumette & Hutchinson 2006",
                 ("ct_o x", "ct_o y", "ct_o z", "θu_x", "θu_y", "θu_z"), False),
    "moments": ("planar", "image moments: x_n, y_n, a_n, the invariants c1 = I1/I2 and "
                "c2 = I3/I4 (a symmetric desired view: S_x, S_y) for ω_x, ω_y, and the "
                "orientation α (modulo π with S_x, S_y) for ω_z",
                "Tahri & Chaumette 2003; 2005 (S_x, S_y); Chaumette 2004 (moment "
                "interaction matrix)", ("x_n", "y_n", "a_n", "c1 (S_x)", "c2 (S_y)", "α"),
                False),
}

#: The named robots (URDF files in vsreplay/servo/urdf).
ROBOTS = {
    "gantry": "6-axis Cartesian gantry after IRISA's Afma6 (ViSP vpAfma6): "
              "3 prismatic axes and a 3-revolute wrist",
    "arm": "Mitsubishi PA-10-6C: 6 revolute joints, links 317/450/480/70 mm",
}

#: The feature sources of a servo run.
SOURCES = {"truth": "exact features from the twin's pose",
           "noise:NAME": "a noise model on the image measurements, the geometry re-estimated "
                         "from them (PnP, triangulation, homography); see the noise models",
           "rendered[:TRACKER]": "each step rendered from the twin's pose (the synth scene: "
                                 "clutter, shadows, occluders, noise) and measured by a "
                                 "tracker (any of 'vsreplay trackers', a plug-in or "
                                 "trax:NAME; default seed, dots for point targets); the "
                                 "frames are saved as a dataset in the run folder",
           "replay:RUN_DIR": "the errors of a replay run (a score run folder of a tracker "
                             "on a dataset of the same target): an error model fitted to "
                             "them (bias, covariance and lag-1 autocorrelation of the "
                             "contour error's perspective components, lost spells) applied "
                             "to the true features; its parameters go to run.json"}

#: The noise models of ``noise:NAME`` sources.
NOISE_MODELS = {
    "cervera": "uniform ±1 px on u and ±2 px on v, rounded to whole pixels (Cervera et al.)",
    "gaussian": "Gaussian with sigma_px on u and v (and an optional dropout rate)",
    "dropout": "each point or outline sample missing with probability dropout (default 0.1)",
}


def servo_catalogue_dir():
    """Folder of the named servo scenarios: ``<catalogue>/servo``."""
    from vsreplay.synth.scenarios import catalogue_dir

    return catalogue_dir() / "servo"


def list_servo_scenarios():
    """Named servo scenarios as ``(name, description, path)``, sorted by name."""
    from vsreplay.errors import SpecError
    from vsreplay.fileio import read_document

    root = servo_catalogue_dir()
    return [(p.stem, str(read_document(p, "servo spec", "toml", error=SpecError).get(
        "description", "")), p) for p in sorted(root.glob("*.toml"))]


def expand_servo_names(names):
    """Names with shell wildcards (``table1-*``) matched against the servo catalogue; a
    name ``!PATTERN`` drops what it matches from those before it (``'!*-rendered'``)."""
    from vsreplay.errors import InputError

    known = [n for n, _, _ in list_servo_scenarios()]
    out = []
    for name in names:
        if name.startswith("!"):
            dropped = [n for n in out if fnmatch.fnmatch(n, name[1:])]
            if not dropped:
                raise InputError(f"servo scenario pattern {name!r}: drops none of "
                                 f"{', '.join(out) or 'the names before it'}")
            out = [n for n in out if n not in dropped]
            continue
        if any(c in name for c in "*?[") and not Path(name).exists():
            hits = fnmatch.filter(known, name)
            if not hits:
                raise InputError(f"servo scenario pattern {name!r}: matches none of "
                                 f"{', '.join(known)}")
            out += hits
        else:
            out.append(name)
    return out
