#!/usr/bin/env python3
"""Export the gait2392 muscle model as a polynomial surrogate for genu (build-time tool).

What it computes
----------------
For every muscle of both legs of the OpenSim gait2392 model (the back/trunk muscles are
skipped) it writes, into one JSON file (format ``genu-muscle-model/2``, docs/configuration.md):

* ``max_isometric_force_n`` (F0), read from the model;
* ``crosses``: which of genu's five coordinates (hip_flexion, hip_adduction, hip_rotation,
  knee_angle, ankle_angle) the muscle spans, derived from the bodies its path points sit on
  (pelvis -> femur spans the hip, femur -> tibia the knee, tibia -> talus/calcn/toes the ankle)
  and verified against OpenSim's moment arms;
* ``moment_arms``: a multivariate polynomial, in exactly the crossed coordinates, fitted to
  OpenSim's own ``Muscle.computeMomentArm(state, coordinate)`` about each crossed coordinate;
* ``thelen2003``: the muscle's Thelen2003Muscle parameters (optimal fibre length, tendon slack
  length, pennation at optimal, max contraction velocity and the curve shape factors), read
  from the model, for genu's force-length-velocity functions;
* ``musculotendon_length_m``: a polynomial for the path length l_MT(q) (``getLength``), fitted
  like the moment arms; its derivative is checked against them (r = -dL/dq);
* ``knee_line`` (knee-crossing muscles only): polynomials for the frontal-plane line of action
  at the knee, ``medial_offset_m`` u and ``axial_cosine`` c (definitions below);
* ``segments``: thigh and shank lengths at the default pose;
* ``checks``: held-out 5-D states per leg with OpenSim's exact values, for the Rust tests;
* ``provenance``: model hash, versions, ranges, sample counts, seed.

How
---
1. Coordinates not among the five (pelvis, lumbar, subtalar, mtp) stay at 0.  The five are
   sampled only over the range gait uses (``RANGES_DEG``).  Muscles that cross the same joints
   share one sample set ("hip", "hip+knee", "knee", "knee+ankle", "ankle"); the same sample
   values are applied to both legs at once, so the model state is realised once per sample
   and every muscle of the set (both legs) is evaluated on it.  Multi-dimensional sets use
   Latin-hypercube samples (training and held-out drawn independently); 1-D sets use a dense
   uniform training grid and random held-out points.
2. Each quantity is fitted by linear least squares (numpy.linalg.lstsq on the training set
   only) with a complete monomial basis of total degree d in the normalised inputs
   x = (q - center) / half_range in [-1, 1] (the OpenSimRT approach: a polynomial in exactly
   the coordinates the muscle spans).  d runs over ``DEGREES_BY_DIM`` (2..8, 2..12 for 1-D
   curves); the smallest d whose held-out RMS and max errors meet ``TARGETS`` is kept,
   otherwise the d with the smallest held-out max error.  A degree needs >= 3 training points
   per coefficient.  Coefficients are rounded to 10 significant digits and all reported
   errors are those of the rounded (exported) polynomial.
   The knee offset u is fitted so that c_fit * u_fit reproduces c * u (the only form in which
   u enters the point-contact equations), ignoring points with |c| < C_MIN where the plane
   crossing is ill-defined (fit_knee_offset explains why).
3. Knee line: the muscle's active path points (``GeometryPath.getCurrentPath``) are expressed
   in the tibia frame of that leg; the knee joint's child frame is the tibia origin in
   gait2392 (checked at run time), so the knee centre is the tibia origin and the knee
   transverse plane is y_tibia = 0.  The net force a path applies to the shank+foot acts at
   the first path point on a distal body (tibia/talus/calcn/toes) and points toward the
   preceding (proximal) point: the forces at later distal points cancel pairwise along
   segments fixed in a body.  This is also the segment that crosses the plane, except for the
   quadriceps, whose tibial (moving) point lies above the plane: there the same line is
   extended to the plane.  With the crossing point z (tibia frame, z to the subject's right on
   both legs) and s = +1 right / -1 left:
       u = -s * z                       (> 0 medial on both legs)
       c = y_tibia . (p_proximal - p_distal) / |p_proximal - p_distal|
   (c > 0: the muscle pulls the tibia toward the femur, compressing the joint).  Because the
   line is taken at y = 0, the muscle's frontal-plane moment about any point on the tibial
   z axis at knee-centre height is exactly -(z - z_P) * T * c, which is what the point-contact
   equations need (docs/static-optimisation.md).
4. Cross-checks printed at the end (and copied into models/README.md): moment-arm signs,
   u signs, left/right mirror equality, moment arms versus -dL/dq by central differences,
   the knee line versus ``GeometryPath.getPointForceDirections``, and crossing versus
   moment arms.

Run from the repository root (about 1.5 minutes on one core):
    python models/export_gait2392.py --model data/models/gait2392_thelen2003muscle.osim \
        --out models/gait2392.json
Set SOURCE_DATE_EPOCH to make ``generated_utc`` (the only time-dependent field) reproducible.

Facts relied on (from the model file and OpenSim 4.x docs/source):
* gait2392 has no wrap objects and no patella; quadriceps end at MovingPathPoints on the tibia,
  and some hamstring/gracilis/gastrocnemius/vasti/rectus/iliopsoas points are
  ConditionalPathPoints switched by knee_angle or hip_flexion (see the .osim file).
* Coordinate signs: knee_angle < 0 is flexion; hip_adduction_l/hip_rotation_l use mirrored
  axes (-x, -y) so a positive value means the same anatomically on both legs; ankle_angle > 0
  is dorsiflexion.
* OpenSim's moment arm is r = -dL/dq (PathActuator::computeMomentArm, MomentArmSolver);
  the tool checks this by central differences.
* GeometryPath::getPointForceDirections gives, per active path point, the unit force the path
  applies to that point's body; only segments between different bodies contribute, so the
  resultant on the shank+foot is the unit vector from the first distal point toward the
  preceding point (checked numerically by the tool).
"""

import argparse
import datetime
import hashlib
import itertools
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import opensim as osim

FORMAT = "genu-muscle-model/2"
TOOL = "models/export_gait2392.py"
COORDS = ["hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle"]
# Ranges gait uses (degrees); knee_angle < 0 is flexion in gait2392.
RANGES_DEG = {
    # Walking peaks at about 35-40 deg of hip flexion (late swing); gait2392's iliacus and psoas
    # have a conditional path point that switches at 45 deg, a step no polynomial can follow,
    # so the range stops short of it.
    "hip_flexion": [-30.0, 44.0],
    "hip_adduction": [-20.0, 20.0],
    "hip_rotation": [-25.0, 25.0],
    # Walking swing peaks near 60-70 deg of knee flexion; stopping at 80 deg keeps the fits
    # clear of the rect_fem and vas_int conditional points (switching at -83.7 and -81.4 deg).
    "knee_angle": [-80.0, 5.0],
    "ankle_angle": [-30.0, 25.0],
}
JOINT_COORDS = {"hip": COORDS[0:3], "knee": ["knee_angle"], "ankle": ["ankle_angle"]}
# Body chain of one leg, proximal to distal.  A path spanning levels a..b crosses every joint
# between them; subtalar (talus->calcn) and mtp (calcn->toes) are not genu coordinates.
BODY_LEVEL = {"pelvis": 0, "femur": 1, "tibia": 2, "talus": 3, "calcn": 4, "toes": 5}
JOINT_BETWEEN = {1: "hip", 2: "knee", 3: "ankle"}  # joint between level-1 and level
DISTAL_OF_KNEE = ("tibia", "talus", "calcn", "toes")

GROUPS = {
    "rect_fem": "quadriceps", "vas_med": "quadriceps", "vas_int": "quadriceps",
    "vas_lat": "quadriceps",
    "semimem": "hamstrings", "semiten": "hamstrings", "bifemlh": "hamstrings",
    "bifemsh": "hamstrings",
    "med_gas": "gastrocnemius", "lat_gas": "gastrocnemius",
    "glut_med1": "gluteus_medius", "glut_med2": "gluteus_medius", "glut_med3": "gluteus_medius",
    "glut_min1": "gluteus_minimus", "glut_min2": "gluteus_minimus",
    "glut_min3": "gluteus_minimus",
    "glut_max1": "gluteus_maximus", "glut_max2": "gluteus_maximus",
    "glut_max3": "gluteus_maximus",
    "add_long": "adductors", "add_brev": "adductors", "add_mag1": "adductors",
    "add_mag2": "adductors", "add_mag3": "adductors", "pect": "adductors",
    "grac": "gracilis",
    "iliacus": "hip_flexors", "psoas": "hip_flexors",
    "sar": "sartorius",
    "tfl": "tfl",
    "quad_fem": "deep_hip_rotators", "gem": "deep_hip_rotators", "peri": "deep_hip_rotators",
    "soleus": "soleus",
    "tib_post": "ankle_plantarflexors_other", "flex_dig": "ankle_plantarflexors_other",
    "flex_hal": "ankle_plantarflexors_other", "per_brev": "ankle_plantarflexors_other",
    "per_long": "ankle_plantarflexors_other",
    "tib_ant": "ankle_dorsiflexors", "ext_dig": "ankle_dorsiflexors",
    "ext_hal": "ankle_dorsiflexors", "per_tert": "ankle_dorsiflexors",
}
TRUNK_MUSCLES = ("ercspn", "intobl", "extobl")  # pelvis -> torso; not part of genu's legs

LEGS = (("right", "r", 1.0), ("left", "l", -1.0))  # name, suffix, s

# Samples per set by dimension (train, holdout).  More dimensions need more points: a complete
# degree-8 basis has 9, 45, 165, 495 terms in 1..4 variables; we want >= 3 points per term.
SAMPLES_BY_DIM = {1: (1501, 400), 2: (1500, 400), 3: (2000, 500), 4: (3000, 600)}
# Total degrees tried.  1-D curves (knee-only and ankle-only muscles) are cheap, and the vasti
# curves have sharp features near full extension (the Delp knee's splines): allow up to 12.
DEGREES_BY_DIM = {1: range(2, 13), 2: range(2, 9), 3: range(2, 9), 4: range(2, 9)}
MIN_POINTS_PER_TERM = 3.0
# Acceptance targets on held-out points.  Moment arms and u: RMS <= 0.5 mm, max <= 2 mm (brief).
# c has no external target; 0.005 / 0.02 means a <= 2 % error in the compressive share.
TARGETS = {"length": (0.5e-3, 2.0e-3), "cosine": (0.005, 0.02)}
# |c| below which the plane crossing u is ill-defined (line within ~12 deg of the plane):
# such points do not enter the u fit (see fit_knee_offset).  Only deep flexion (> ~80 deg).
C_MIN = 0.2
N_CHECKS = 16  # per leg: the neutral pose + 15 Latin-hypercube states in all five coordinates
SIG_DIGITS = 10


# ----------------------------------------------------------------------------- helpers

def sig(x, n=SIG_DIGITS):
    """Round to n significant digits (keeps the JSON commit-sized; 1e-10 relative is noise)."""
    x = float(x)
    if x == 0.0 or not math.isfinite(x):
        return x
    return float(f"{x:.{n}g}")


def vec3(v):
    return np.array([v.get(0), v.get(1), v.get(2)])


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def latin_hypercube(rng, n, k):
    """n points in [0,1)^k, one per stratum per dimension (McKay et al. 1979)."""
    u = (rng.random((n, k)) + np.arange(n)[:, None]) / n
    for j in range(k):
        u[:, j] = u[rng.permutation(n), j]
    return u


def exponent_list(k, d):
    """All exponent tuples of total degree <= d, graded, first variable highest first."""
    out = [e for e in itertools.product(range(d + 1), repeat=k) if sum(e) <= d]
    out.sort(key=lambda e: (sum(e), tuple(-x for x in e)))
    return np.array(out, dtype=int).reshape(len(out), k)


def design(x, exps):
    """Monomial design matrix: x (n,k) normalised inputs, exps (t,k)."""
    return np.prod(x[:, None, :] ** exps[None, :, :], axis=2)


def rms_max(err):
    return float(np.sqrt(np.mean(err ** 2))), float(np.max(np.abs(err)))


class Poly:
    """A fitted polynomial in the normalised coordinates, as exported."""

    def __init__(self, vars_, exps, coefs):
        self.vars = list(vars_)
        lo = np.radians([RANGES_DEG[v][0] for v in vars_])
        hi = np.radians([RANGES_DEG[v][1] for v in vars_])
        self.center = (lo + hi) / 2.0
        self.half = (hi - lo) / 2.0
        self.exps = exps
        self.coefs = np.array([sig(c) for c in coefs])  # exported values; errors use these

    def normalise(self, q):
        return (np.atleast_2d(q) - self.center) / self.half

    def __call__(self, q):
        return design(self.normalise(q), self.exps) @ self.coefs

    def grad(self, q):
        """d poly / dq for one state q (k,), in the units of the value per radian."""
        x = self.normalise(q)[0]
        out = np.zeros(len(self.vars))
        for j in range(len(self.vars)):
            e = self.exps[:, j]
            lower = self.exps.copy()
            lower[:, j] = np.maximum(e - 1, 0)
            mono = np.prod(x[None, :] ** lower, axis=1)
            out[j] = float(np.dot(self.coefs * e, mono)) / self.half[j]
        return out

    def to_json(self):
        return {
            "vars": self.vars,
            "center": [float(c) for c in self.center],
            "half_range": [float(h) for h in self.half],
            "exponents": self.exps.tolist(),
            "coefficients": [float(c) for c in self.coefs],
        }


def fit_quantity(vars_, q_train, y_train, q_hold, y_hold, kind, s_train=None, s_hold=None,
                 use_train=None, use_hold=None):
    """Choose the total degree by held-out error; least squares on the training set only.

    The residual minimised and reported is s * poly(q) - y, with s = 1 by default (s is used
    for the knee offset u, see fit_knee_offset); use_train / use_hold select the points that
    enter the least squares and the degree choice (default: all).
    Returns (poly, rms, max, degree, table) where table maps degree -> (rms, max)."""
    rms_t, max_t = TARGETS[kind]
    k = len(vars_)
    s_train = np.ones(len(q_train)) if s_train is None else s_train
    s_hold = np.ones(len(q_hold)) if s_hold is None else s_hold
    if use_train is not None:
        q_train, y_train, s_train = q_train[use_train], y_train[use_train], s_train[use_train]
    if use_hold is not None:
        q_hold, y_hold, s_hold = q_hold[use_hold], y_hold[use_hold], s_hold[use_hold]
    table = {}
    best = None
    chosen = None
    for d in DEGREES_BY_DIM[k]:
        exps = exponent_list(k, d)
        if len(q_train) < MIN_POINTS_PER_TERM * len(exps):
            break  # too few samples to trust this degree; higher ones are worse
        probe = Poly(vars_, exps, np.zeros(len(exps)))
        A = design(probe.normalise(q_train), exps) * s_train[:, None]
        coefs, *_ = np.linalg.lstsq(A, y_train, rcond=None)
        poly = Poly(vars_, exps, coefs)
        r, m = rms_max(s_hold * poly(q_hold) - y_hold)
        table[d] = (r, m)
        if best is None or m < best[2]:
            best = (poly, r, m, d)
        if r <= rms_t and m <= max_t:
            chosen = (poly, r, m, d)
            break
    if chosen is None:
        chosen = best
    return chosen + (table,)


def fit_knee_offset(vars_, q_train, u_train, c_train, q_hold, u_hold, c_hold, c_poly):
    """Fit u so that the product the model uses, c_fit(q) * u_fit(q), matches c * u.

    Why: u is where the line of action meets the plane y_tibia = 0.  When the line turns
    nearly parallel to that plane (c -> 0: hamstrings, gracilis, short head and the
    quadriceps in deep flexion) the crossing runs off to +-infinity (metres), although the
    muscle's frontal-plane moment per unit tension about the knee centre, w = c * u
    (= -s * (p x e)_x for any point p on the line, e its unit direction), stays small and
    smooth.  The point-contact equations (docs/static-optimisation.md) only use the product c*u, so we
    minimise sum (c_fit * u_fit - c * u)^2, which is linear in u's coefficients once c is
    fitted; it weights u by |c| and keeps u bounded where it is ill-defined.
    Where |c| is near 0 no bounded u can reproduce w (u = w / c has a pole); those points
    would act as outliers and spoil the fit where it matters (stance: knee flexion < 30 deg,
    c > 0.8), so points with |c| < C_MIN take no part in the fit or the degree choice.
    Returns the fit_quantity tuple (errors over |c| >= C_MIN) and the all-points
    (rms, max) of |c_fit * u_fit - c * u| (m, the error in frontal moment per unit tension)."""
    w_train, w_hold = u_train * c_train, u_hold * c_hold
    res = fit_quantity(vars_, q_train, w_train, q_hold, w_hold, "length",
                       c_poly(q_train), c_poly(q_hold),
                       np.abs(c_train) >= C_MIN, np.abs(c_hold) >= C_MIN)
    return res, rms_max(c_poly(q_hold) * res[0](q_hold) - w_hold)


# ----------------------------------------------------------------------------- model access

def thelen_parameters(mu):
    """The Thelen2003Muscle properties genu's force-length-velocity functions need (Thelen
    2003, J Biomech Eng 125:70-77, as OpenSim 4 implements it), with units in the names."""
    t = osim.Thelen2003Muscle.safeDownCast(mu)
    if t is None:
        raise SystemExit(f"{mu.getName()}: not a Thelen2003Muscle")
    return {
        "optimal_fiber_length_m": sig(t.getOptimalFiberLength()),
        "tendon_slack_length_m": sig(t.getTendonSlackLength()),
        "pennation_angle_at_optimal_rad": sig(t.getPennationAngleAtOptimalFiberLength()),
        # in optimal fibre lengths per second
        "max_contraction_velocity_per_s": sig(t.getMaxContractionVelocity()),
        "kshape_active": sig(t.get_KshapeActive()),
        "kshape_passive": sig(t.get_KshapePassive()),
        "fmax_muscle_strain": sig(t.get_FmaxMuscleStrain()),
        "fmax_tendon_strain": sig(t.get_FmaxTendonStrain()),
        "af": sig(t.get_Af()),
        "flen": sig(t.get_Flen()),
        "fv_linear_extrap_threshold": sig(t.get_fv_linear_extrap_threshold()),
        "maximum_pennation_angle_rad": sig(t.get_maximum_pennation_angle()),
    }


class Gait2392:
    def __init__(self, path):
        # OpenSim would otherwise write opensim.log into the working directory (repo root).
        osim.Logger.removeFileSink()
        osim.Logger.setLevelString("error")  # missing .vtp geometry warnings are irrelevant
        self.model = osim.Model(str(path))
        self.state = self.model.initSystem()
        self.cs = self.model.getCoordinateSet()
        self.bodies = self.model.getBodySet()
        self.zero_all()
        self.muscles = self._collect_muscles()

    def zero_all(self):
        """Every coordinate at 0 (pelvis translations too: moment arms and lines are
        relative quantities, so the pelvis placement does not matter)."""
        for i in range(self.cs.getSize()):
            self.cs.get(i).setValue(self.state, 0.0, False)
        self.model.realizePosition(self.state)

    def coord(self, name, suffix):
        return self.cs.get(f"{name}_{suffix}")

    def set_q(self, values, suffixes=("r", "l")):
        """values: dict genu coordinate -> radians, applied to the given legs; then realise."""
        for suf in suffixes:
            for name, v in values.items():
                self.coord(name, suf).setValue(self.state, float(v), False)
        self.model.realizePosition(self.state)

    def _collect_muscles(self):
        out = []
        ms = self.model.getMuscles()
        for i in range(ms.getSize()):
            mu = ms.get(i)
            name = mu.getName()
            base, _, suf = name.rpartition("_")
            if base in TRUNK_MUSCLES:
                continue
            if suf not in ("r", "l") or base not in GROUPS:
                raise SystemExit(f"unexpected muscle {name!r}: extend GROUPS")
            leg, _, s = next(L for L in LEGS if L[1] == suf)
            pps = mu.getGeometryPath().getPathPointSet()
            levels = set()
            for j in range(pps.getSize()):
                body, _, bsuf = pps.get(j).getParentFrame().getName().rpartition("_")
                if body == "" and pps.get(j).getParentFrame().getName() == "pelvis":
                    body, bsuf = "pelvis", suf
                if bsuf != suf or body not in BODY_LEVEL:
                    raise SystemExit(f"{name}: path point on unexpected body")
                levels.add(BODY_LEVEL[body])
            joints = [JOINT_BETWEEN[l] for l in sorted(JOINT_BETWEEN)
                      if min(levels) < l <= max(levels)]
            crosses = [c for c in COORDS if any(c in JOINT_COORDS[j] for j in joints)]
            # Conditional path points switching inside the sampled range cause steps.
            switches = []
            for j in range(pps.getSize()):
                cpp = osim.ConditionalPathPoint.safeDownCast(pps.get(j))
                if cpp is None:
                    continue
                cname = cpp.getCoordinate().getName().rpartition("_")[0]
                lo, hi = (math.radians(x) for x in RANGES_DEG.get(cname, [0, 0]))
                for edge in (cpp.get_range(0), cpp.get_range(1)):
                    if cname in crosses and lo < edge < hi:
                        switches.append((cpp.getName(), cname, edge))
            out.append({
                "name": name, "base": base, "leg": leg, "suffix": suf, "s": s,
                "group": GROUPS[base], "f0": mu.getMaxIsometricForce(),
                "joints": joints, "crosses": crosses, "obj": mu,
                "knee": "knee" in joints, "switches": switches,
                "thelen": thelen_parameters(mu),
            })
        return out

    def moment_arm(self, m, cname):
        return m["obj"].computeMomentArm(self.state, self.coord(cname, m["suffix"]))

    def knee_line(self, m):
        """(u, c, extrapolated, z, e_tibia) of the line of action on the shank (see docstring)."""
        st = self.state
        tib = self.bodies.get(f"tibia_{m['suffix']}")
        cp = m["obj"].getGeometryPath().getCurrentPath(st)
        names, pts = [], []
        for i in range(cp.getSize()):
            p = cp.get(i)
            f = p.getParentFrame()
            names.append(f.getName().rpartition("_")[0] or f.getName())
            pts.append(vec3(f.findStationLocationInAnotherFrame(st, p.getLocation(st), tib)))
        j = next(i for i, n in enumerate(names) if n in DISTAL_OF_KNEE)
        pd, pp = pts[j], pts[j - 1]
        d = pp - pd
        e = d / np.linalg.norm(d)
        t = -pd[1] / d[1]  # pd + t*d lies on y = 0
        z = pd[2] + t * d[2]
        return -m["s"] * z, e[1], not (0.0 <= t <= 1.0), z, e

    def pfd_line(self, m):
        """Line of action from GeometryPath.getPointForceDirections: resultant of the unit-
        tension point forces on the distal bodies, in the tibia frame, and its crossing z."""
        st = self.state
        tib = self.bodies.get(f"tibia_{m['suffix']}")
        ground = self.model.getGround()
        arr = osim.ArrayPointForceDirection()
        m["obj"].getGeometryPath().getPointForceDirections(st, arr)
        F = np.zeros(3)
        M = np.zeros(3)
        for i in range(arr.getSize()):
            pfd = arr.get(i)
            fr = pfd.frame()
            if (fr.getName().rpartition("_")[0] or fr.getName()) not in DISTAL_OF_KNEE:
                continue
            r = vec3(fr.findStationLocationInAnotherFrame(st, pfd.point(), tib))
            dvec = vec3(ground.expressVectorInAnotherFrame(st, pfd.direction(), tib))
            F += dvec
            M += np.cross(r, dvec)
        # point on the line with y = 0: p x F = M  ->  p_z = -M_x / F_y
        return F / np.linalg.norm(F), -M[0] / F[1]

    def path_length(self, m):
        return m["obj"].getGeometryPath().getLength(self.state)

    def segments(self):
        """Thigh (hip centre -> knee centre) and shank (knee centre -> ankle centre) lengths at
        the default pose; joint centres are the joints' child-frame origins in ground."""
        self.zero_all()
        out = {}
        js = self.model.getJointSet()
        for leg, suf, _ in LEGS:
            c = {j: vec3(js.get(f"{j}_{suf}").getChildFrame().getPositionInGround(self.state))
                 for j in ("hip", "knee", "ankle")}
            out[leg] = {"thigh_length_m": sig(np.linalg.norm(c["hip"] - c["knee"])),
                        "shank_length_m": sig(np.linalg.norm(c["knee"] - c["ankle"]))}
        return out

    def check_knee_frame(self):
        """The knee joint centre on the tibia must be the tibia origin (y_tibia = 0 plane)."""
        js = self.model.getJointSet()
        for _, suf, _ in LEGS:
            cf = js.get(f"knee_{suf}").getChildFrame()
            X = cf.findTransformInBaseFrame()
            p = vec3(X.p())
            R = X.R().asMat33()
            Rn = np.array([[R.get(i, j) for j in range(3)] for i in range(3)])
            base = cf.findBaseFrame().getName()
            if base != f"tibia_{suf}" or np.abs(p).max() > 1e-12 or np.abs(Rn - np.eye(3)).max() > 1e-12:
                raise SystemExit(f"knee_{suf} child frame is not the tibia origin; "
                                 "the knee-line plane must be moved")
        return True


# ----------------------------------------------------------------------------- sampling

def to_rad_samples(u, vars_):
    lo = np.radians([RANGES_DEG[v][0] for v in vars_])
    hi = np.radians([RANGES_DEG[v][1] for v in vars_])
    return lo + u * (hi - lo)


def make_samples(seed, set_index, vars_, n_train, n_hold):
    """Deterministic train/holdout samples for one set (independent streams per set/purpose)."""
    k = len(vars_)
    rng_t = np.random.default_rng(np.random.SeedSequence([seed, set_index, 0]))
    rng_h = np.random.default_rng(np.random.SeedSequence([seed, set_index, 1]))
    if k == 1:
        u_train = np.linspace(0.0, 1.0, n_train)[:, None]  # dense grid incl. the range ends
        u_hold = rng_h.random((n_hold, 1))
    else:
        u_train = latin_hypercube(rng_t, n_train, k)
        u_hold = latin_hypercube(rng_h, n_hold, k)
    return to_rad_samples(u_train, vars_), to_rad_samples(u_hold, vars_)


def evaluate_set(g, muscles, vars_, Q, label):
    """Realise each sample once (both legs), evaluate all muscles of the set on it."""
    n = len(Q)
    out = {m["name"]: {"ma": np.zeros((n, len(vars_))), "u": np.zeros(n), "c": np.zeros(n),
                       "L": np.zeros(n),
                       "extrap": np.zeros(n, dtype=bool)} for m in muscles}
    g.zero_all()
    t0 = time.time()
    for i, q in enumerate(Q):
        g.set_q(dict(zip(vars_, q)))
        for m in muscles:
            o = out[m["name"]]
            if m["knee"]:
                o["u"][i], o["c"][i], o["extrap"][i], _, _ = g.knee_line(m)
            for j, v in enumerate(vars_):
                o["ma"][i, j] = g.moment_arm(m, v)
            o["L"][i] = g.path_length(m)
        if (i + 1) % 500 == 0:
            print(f"    {label}: {i + 1}/{n} samples ({time.time() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    g.zero_all()
    return out


def check_length(f, m, qv, exact, errs, diag):
    """At a check state: the fitted l_MT against OpenSim's, and -d(l_MT fit)/dq against the
    fitted moment arms (the two fits are independent; OpenSim's r = -dL/dq ties them)."""
    ma_all, rec = exact
    errs["L"] = max(errs.get("L", 0.0), abs(f["L"][0](qv)[0] - rec["musculotendon_length_m"]))
    grad = f["L"][0].grad(qv)
    for j, v in enumerate(m["crosses"]):
        r_fit = f["ma"][v][0](qv)[0]
        diag["dldq"].append((m["name"], v, abs(-grad[j] - r_fit)))
        diag["dldq_exact"].append((m["name"], v, abs(-grad[j] - ma_all[v])))


# ----------------------------------------------------------------------------- JSON output

def _is_leaf_list(o):
    return isinstance(o, list) and all(
        not isinstance(x, (dict, list)) or (isinstance(x, list) and all(
            not isinstance(y, (dict, list)) for y in x)) for x in o)


def encode(o, level=0):
    """Indented JSON, with numeric arrays and flat objects on one line (diff-friendly, small)."""
    pad = "  " * level
    if isinstance(o, dict):
        if not o:
            return "{}"
        if all(not isinstance(v, (dict, list)) for v in o.values()) and len(o) <= 8:
            return "{" + ", ".join(f"{json.dumps(k)}: {json.dumps(v)}" for k, v in o.items()) + "}"
        inner = ",\n".join(f"{pad}  {json.dumps(k)}: {encode(v, level + 1)}" for k, v in o.items())
        return "{\n" + inner + "\n" + pad + "}"
    if isinstance(o, list):
        if _is_leaf_list(o):
            return json.dumps(o, separators=(",", ":"))
        inner = ",\n".join(f"{pad}  {encode(v, level + 1)}" for v in o)
        return "[\n" + inner + "\n" + pad + "]"
    return json.dumps(o)


# ----------------------------------------------------------------------------- main

def main():
    repo_root = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path,
                    default=repo_root / "data/models/gait2392_thelen2003muscle.osim",
                    help="gait2392 .osim file (default: data/models/"
                         "gait2392_thelen2003muscle.osim relative to the repo root)")
    ap.add_argument("--out", type=Path, default=repo_root / "models/gait2392.json",
                    help="output JSON (default: models/gait2392.json)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sample-scale", type=float, default=1.0,
                    help="scale all sample counts (e.g. 0.2 for a quick trial run)")
    ap.add_argument("--without-frontal-moment", action="store_true",
                    help="leave out knee_line.frontal_moment_arm_m, the polynomial for w = c*u "
                         "fitted directly, which genu uses in the point-contact equations "
                         "(see models/README.md)")
    args = ap.parse_args()
    t_start = time.time()

    g = Gait2392(args.model)
    g.check_knee_frame()
    leg_muscles = g.muscles
    print(f"model {args.model.name}: {len(leg_muscles)} leg muscles "
          f"({sum(m['leg'] == 'right' for m in leg_muscles)} right)", file=sys.stderr)

    # --- sample sets: one per set of crossed joints, shared by both legs
    set_defs = {}
    for m in leg_muscles:
        set_defs.setdefault("+".join(m["joints"]), []).append(m)
    set_order = sorted(set_defs, key=lambda s: [["hip", "knee", "ankle"].index(j)
                                                for j in s.split("+")])
    samples_meta = {}
    data = {}  # set -> {"vars", "train": (Q, out), "hold": (Q, out)}
    for idx, sname in enumerate(set_order):
        ms = set_defs[sname]
        vars_ = ms[0]["crosses"]
        n_train, n_hold = SAMPLES_BY_DIM[len(vars_)]
        n_train = max(20, int(round(n_train * args.sample_scale)))
        n_hold = max(20, int(round(n_hold * args.sample_scale)))
        Qt, Qh = make_samples(args.seed, idx, vars_, n_train, n_hold)
        print(f"  set {sname}: {len(ms)} muscles, vars {vars_}, {n_train}+{n_hold} samples",
              file=sys.stderr, flush=True)
        data[sname] = {"vars": vars_,
                       "train": (Qt, evaluate_set(g, ms, vars_, Qt, f"{sname} train")),
                       "hold": (Qh, evaluate_set(g, ms, vars_, Qh, f"{sname} holdout"))}
        samples_meta[sname] = {"train": n_train, "holdout": n_hold}
    t_sampled = time.time()

    # --- fits
    fits = {}
    for sname, d in data.items():
        vars_ = d["vars"]
        Qt, ot = d["train"]
        Qh, oh = d["hold"]
        for m in set_defs[sname]:
            n = m["name"]
            f = {"ma": {}, "deg": {}, "tables": {}}
            for j, v in enumerate(vars_):
                poly, r, mx, deg, tab = fit_quantity(vars_, Qt, ot[n]["ma"][:, j],
                                                     Qh, oh[n]["ma"][:, j], "length")
                f["ma"][v] = (poly, r, mx)
                f["deg"][v] = deg
                f["tables"][v] = tab
            # l_MT(q): same basis, same degree rule and targets as the moment arms
            f["L"] = fit_quantity(vars_, Qt, ot[n]["L"], Qh, oh[n]["L"], "length")
            if m["knee"]:
                f["c"] = fit_quantity(vars_, Qt, ot[n]["c"], Qh, oh[n]["c"], "cosine")
                f["u"], f["u_all"] = fit_knee_offset(vars_, Qt, ot[n]["u"], ot[n]["c"],
                                                     Qh, oh[n]["u"], oh[n]["c"], f["c"][0])
                # w = c*u fitted directly (exported unless --without-frontal-moment)
                f["w"] = fit_quantity(vars_, Qt, ot[n]["u"] * ot[n]["c"],
                                      Qh, oh[n]["u"] * oh[n]["c"], "length")
            fits[n] = f
    t_fitted = time.time()

    # --- held-out 5-D check states (same q for both legs, so a mirror test can use them)
    rng_c = np.random.default_rng(np.random.SeedSequence([args.seed, 99, 0]))
    Qc = np.vstack([np.zeros((1, 5)), to_rad_samples(latin_hypercube(rng_c, N_CHECKS - 1, 5),
                                                      COORDS)])
    checks = []
    diag = {"fd": [], "pfd_angle": [], "pfd_dz": [], "cross": [], "check_err": {},
            "dldq": [], "dldq_exact": []}
    g.zero_all()
    for leg, suf, _ in LEGS:
        mine = [m for m in leg_muscles if m["suffix"] == suf]
        for q in Qc:
            g.zero_all()
            g.set_q(dict(zip(COORDS, q)), suffixes=(suf,))
            entry = {"leg": leg, "q_rad": [sig(x) for x in q], "muscles": {}}
            exact = {}
            for m in mine:
                ma_all = {v: g.moment_arm(m, v) for v in COORDS}
                rec = {"moment_arms_m": {v: sig(ma_all[v]) for v in m["crosses"]},
                       "medial_offset_m": None, "axial_cosine": None,
                       "musculotendon_length_m": sig(g.path_length(m))}
                for v in COORDS:
                    if v not in m["crosses"]:
                        diag["cross"].append((m["name"], v, abs(ma_all[v])))
                if m["knee"]:
                    u, c, _, z, e = g.knee_line(m)
                    rec["medial_offset_m"] = sig(u)
                    rec["axial_cosine"] = sig(c)
                    e_pfd, z_pfd = g.pfd_line(m)
                    diag["pfd_angle"].append(math.degrees(math.acos(min(1.0, float(e @ e_pfd)))))
                    diag["pfd_dz"].append(abs(z - z_pfd))
                entry["muscles"][m["name"]] = rec
                exact[m["name"]] = (ma_all, rec)
            # -dL/dq by central differences (all muscles of the leg at once)
            h = 1e-6
            for v in COORDS:
                g.set_q({v: q[COORDS.index(v)] + h}, suffixes=(suf,))
                Lp = {m["name"]: g.path_length(m) for m in mine}
                g.set_q({v: q[COORDS.index(v)] - h}, suffixes=(suf,))
                Lm = {m["name"]: g.path_length(m) for m in mine}
                g.set_q({v: q[COORDS.index(v)]}, suffixes=(suf,))
                for m in mine:
                    fd = -(Lp[m["name"]] - Lm[m["name"]]) / (2 * h)
                    diag["fd"].append((m["name"], v, abs(fd - exact[m["name"]][0][v])))
            # fitted model at the check state
            for m in mine:
                f = fits[m["name"]]
                qv = np.array([q[COORDS.index(v)] for v in m["crosses"]])
                errs = diag["check_err"].setdefault(m["name"], {"ma": 0.0, "u": 0.0, "c": 0.0})
                for v in m["crosses"]:
                    errs["ma"] = max(errs["ma"], abs(f["ma"][v][0](qv)[0] -
                                                     exact[m["name"]][0][v]))
                if m["knee"]:
                    rec = exact[m["name"]][1]
                    ce, ue = rec["axial_cosine"], rec["medial_offset_m"]
                    uf, cf = f["u"][0](qv)[0], f["c"][0](qv)[0]
                    errs["u"] = max(errs["u"], abs(cf * uf - ce * ue))  # as fitted: c*u
                    errs["c"] = max(errs["c"], abs(cf - ce))
                    errs["w"] = max(errs.get("w", 0.0), abs(f["w"][0](qv)[0] - ce * ue))
                check_length(f, m, qv, exact[m["name"]], errs, diag)
            checks.append(entry)
    g.zero_all()
    t_checked = time.time()

    # --- assemble JSON
    muscles_json = []
    for m in leg_muscles:
        f = fits[m["name"]]
        fit = {
            "moment_arm_rms_m": {v: sig(f["ma"][v][1], 4) for v in m["crosses"]},
            "moment_arm_max_m": {v: sig(f["ma"][v][2], 4) for v in m["crosses"]},
            # all held-out points, as |c_fit*u_fit - c*u| (see fit_knee_offset)
            "medial_offset_rms_m": sig(f["u_all"][0], 4) if m["knee"] else None,
            "medial_offset_max_m": sig(f["u_all"][1], 4) if m["knee"] else None,
            "axial_cosine_rms": sig(f["c"][1], 4) if m["knee"] else None,
            "axial_cosine_max": sig(f["c"][2], 4) if m["knee"] else None,
            "musculotendon_length_rms_m": sig(f["L"][1], 4),
            "musculotendon_length_max_m": sig(f["L"][2], 4),
        }
        muscles_json.append({
            "name": m["name"], "leg": m["leg"], "group": m["group"],
            "max_isometric_force_n": sig(m["f0"]),
            "crosses": m["crosses"],
            "moment_arms": {v: f["ma"][v][0].to_json() for v in m["crosses"]},
            "knee_line": ({"medial_offset_m": f["u"][0].to_json(),
                           "axial_cosine": f["c"][0].to_json()} if m["knee"] else None),
            "thelen2003": m["thelen"],
            "musculotendon_length_m": f["L"][0].to_json(),
            "fit": fit,
        })
        if m["knee"] and not args.without_frontal_moment:
            muscles_json[-1]["knee_line"]["frontal_moment_arm_m"] = f["w"][0].to_json()
            fit["frontal_moment_arm_rms_m"] = sig(f["w"][1], 4)
            fit["frontal_moment_arm_max_m"] = sig(f["w"][2], 4)
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    now = (datetime.datetime.fromtimestamp(int(epoch), datetime.timezone.utc) if epoch
           else datetime.datetime.now(datetime.timezone.utc))
    doc = {
        "format": FORMAT,
        "provenance": {
            "model_file": args.model.name,
            "model_sha256": sha256(args.model),
            "opensim_version": osim.GetVersionAndDate(),
            "numpy_version": np.__version__,
            "tool": TOOL,
            "generated_utc": now.strftime("%Y-%m-%dT%H:%M:%SZ"),
            "seed": args.seed,
            "ranges_deg": RANGES_DEG,
            "samples": samples_meta,
        },
        "coordinates": COORDS,
        "segments": g.segments(),
        "muscles": muscles_json,
        "checks": checks,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    text = encode(doc) + "\n"
    args.out.write_text(text)
    t_end = time.time()

    report(leg_muscles, data, fits, diag, Qc, g, text, args, set_defs,
           {"sampling_s": t_sampled - t_start, "fitting_s": t_fitted - t_sampled,
            "checks_s": t_checked - t_fitted, "total_s": t_end - t_start})


# ----------------------------------------------------------------------------- report

def rigid_tendon_fiber_length(th, lmt):
    """Normalised fibre length under a rigid tendon and constant-thickness pennation (the
    fibre's projection on the tendon is l_MT - l_ts, its height l_opt sin(alpha_opt))."""
    h = th["optimal_fiber_length_m"] * math.sin(th["pennation_angle_at_optimal_rad"])
    x = lmt - th["tendon_slack_length_m"]
    return math.sqrt(h * h + x * x) / th["optimal_fiber_length_m"]


def report_lengths(P, right, fits, diag, hold, g):
    """l_MT fit table, the derivative check against the moment arms, and the gastrocnemii's
    and soleus's normalised fibre lengths over a walking-like range."""
    mm = 1e3
    P("\n## musculotendon length l_MT(q) fits (held-out)\n")
    P("| muscle | vars | degree | terms | RMS mm | max mm | l_opt m | l_ts m | l_MT range m |")
    P("|---|---|---|---|---|---|---|---|---|")
    n_ok = 0
    for m in right:
        poly, r, mx, deg, _ = fits[m["name"]]["L"]
        vars_, _, oh = hold(m)
        flag = " **x**" if (r > 0.5e-3 or mx > 2e-3) else ""
        n_ok += not flag
        th = m["thelen"]
        P(f"| {m['name'][:-2]} | {len(vars_)} | {deg} | {len(poly.coefs)} | {r * mm:.3f} | "
          f"{mx * mm:.2f}{flag} | {th['optimal_fiber_length_m']:.4f} | "
          f"{th['tendon_slack_length_m']:.4f} | {oh['L'].min():.4f} … {oh['L'].max():.4f} |")
    worst = max(fits[m["name"]]["L"][2] for m in right)
    P(f"\n{n_ok}/{len(right)} l_MT fits per leg meet RMS <= 0.5 mm and max <= 2 mm; worst held-out "
      f"max {worst * mm:.3f} mm; median RMS "
      f"{np.median([fits[m['name']]['L'][1] for m in right]) * mm:.3f} mm.")
    terms = sum(len(fits[m["name"]]["L"][0].coefs) for m in right)
    P(f"l_MT polynomial terms per leg: {terms}.")
    ce = diag["check_err"]
    wl = max(ce, key=lambda n: ce[n]["L"])
    P(f"\nAt the check states (both legs): max |l_MT fit − exact| {ce[wl]['L'] * mm:.3f} mm ({wl}).")
    d, de = diag["dldq"], diag["dldq_exact"]
    wd, wde = max(d, key=lambda t: t[2]), max(de, key=lambda t: t[2])
    P(f"Consistency r = −dL/dq at the check states ({len(d)} muscle-coordinate values): "
      f"|−d(l_MT fit)/dq − r fit| max {wd[2] * mm:.3f} mm ({wd[0]} {wd[1]}), median "
      f"{np.median([t[2] for t in d]) * mm:.3f} mm; against OpenSim's exact r: max "
      f"{wde[2] * mm:.3f} mm ({wde[0]} {wde[1]}), median {np.median([t[2] for t in de]) * mm:.3f} mm.")

    P("\n### normalised fibre length (rigid tendon, exact OpenSim l_MT), hip 0\n")
    knees, ankles = (0, -20, -40, -60), (-20, -10, 0, 10, 20)
    P("| muscle | knee ° \\ ankle ° | " + " | ".join(f"{a:+d}" for a in ankles) + " |")
    P("|---|---|" + "---|" * len(ankles))
    for base in ("med_gas_r", "lat_gas_r", "soleus_r"):
        m = next(x for x in right if x["name"] == base)
        for k in knees if "gas" in base else (0,):
            cells = []
            for a in ankles:
                g.zero_all()
                g.set_q({"knee_angle": math.radians(k), "ankle_angle": math.radians(a)}, ("r",))
                cells.append(f"{rigid_tendon_fiber_length(m['thelen'], g.path_length(m)):.2f}")
            P(f"| {base[:-2]} | {k if 'gas' in base else 'any'} | " + " | ".join(cells) + " |")
    g.zero_all()

def verify_json(text):
    """Re-read the written file, check the schema invariants the Rust loader relies on, and
    evaluate every exported polynomial at the check states (what the Rust test will do)."""
    doc = json.loads(text)
    C = doc["coordinates"]
    assert doc["format"] == FORMAT and C == COORDS
    by_name = {m["name"]: m for m in doc["muscles"]}

    def ev(P, q):
        x = (np.asarray(q) - np.asarray(P["center"])) / np.asarray(P["half_range"])
        return float(np.dot(P["coefficients"],
                            np.prod(x[None, :] ** np.asarray(P["exponents"]), axis=1)))

    for m in doc["muscles"]:
        assert m["crosses"] == [c for c in C if c in m["crosses"]]
        assert list(m["moment_arms"]) == m["crosses"]
        for P in m["moment_arms"].values():
            assert P["vars"] == m["crosses"] and len(P["exponents"]) == len(P["coefficients"])
        assert (m["knee_line"] is not None) == ("knee_angle" in m["crosses"])
    ratios = []
    worst = {"ma": (0.0, ""), "cu": (0.0, ""), "c": (0.0, ""), "L": (0.0, "")}
    for ch in doc["checks"]:
        for n, rec in ch["muscles"].items():
            m = by_name[n]
            assert m["leg"] == ch["leg"] and list(rec["moment_arms_m"]) == m["crosses"]
            q = [ch["q_rad"][C.index(v)] for v in m["crosses"]]
            for v, val in rec["moment_arms_m"].items():
                e = abs(ev(m["moment_arms"][v], q) - val)
                ratios.append(e / m["fit"]["moment_arm_max_m"][v])
                worst["ma"] = max(worst["ma"], (e, f"{n} {v}"))
            if m["knee_line"] is None:
                assert rec["medial_offset_m"] is None and rec["axial_cosine"] is None
                continue
            u = ev(m["knee_line"]["medial_offset_m"], q)
            c = ev(m["knee_line"]["axial_cosine"], q)
            e = abs(c * u - rec["axial_cosine"] * rec["medial_offset_m"])
            ratios.append(e / m["fit"]["medial_offset_max_m"])
            worst["cu"] = max(worst["cu"], (e, n))
            e = abs(c - rec["axial_cosine"])
            ratios.append(e / m["fit"]["axial_cosine_max"])
            worst["c"] = max(worst["c"], (e, n))
        for n, rec in ch["muscles"].items():
            m = by_name[n]
            q = [ch["q_rad"][C.index(v)] for v in m["crosses"]]
            e = abs(ev(m["musculotendon_length_m"], q) - rec["musculotendon_length_m"])
            ratios.append(e / m["fit"]["musculotendon_length_max_m"])
            worst["L"] = max(worst["L"], (e, n))
    print(f"- schema invariants hold; {len(doc['checks'])} check states, "
          f"{sum(len(ch['muscles']) for ch in doc['checks'])} muscle entries, {len(ratios)} values")
    print(f"- max |fitted − exact|: moment arm {worst['ma'][0] * 1e3:.2f} mm ({worst['ma'][1]}), "
          f"c·u {worst['cu'][0] * 1e3:.2f} mm ({worst['cu'][1]}), c {worst['c'][0]:.4f} "
          f"({worst['c'][1]}), l_MT {worst['L'][0] * 1e3:.2f} mm ({worst['L'][1]})")
    print(f"- largest ratio of a check error to that quantity's held-out max (fit.*_max): "
          f"{max(ratios):.2f}; {sum(r > 1 for r in ratios)} of {len(ratios)} values exceed 1 "
          f"(a Rust test comparing at these states needs a tolerance of at least "
          f"{max(ratios):.2f} × the fit max)")


def report(leg_muscles, data, fits, diag, Qc, g, text, args, set_defs, times):
    """Markdown report on stdout (models/README.md quotes it)."""
    P = print
    mm = 1e3
    by_name = {m["name"]: m for m in leg_muscles}
    right = [m for m in leg_muscles if m["suffix"] == "r"]

    def hold(m):
        sname = "+".join(m["joints"])
        return data[sname]["vars"], data[sname]["hold"][0], data[sname]["hold"][1][m["name"]]

    def all_samples(m, key, coord=None):
        sname = "+".join(m["joints"])
        arrs = []
        for part in ("train", "hold"):
            o = data[sname][part][1][m["name"]]
            arrs.append(o["ma"][:, data[sname]["vars"].index(coord)] if key == "ma" else o[key])
        return np.concatenate(arrs)

    def band_mask(m, vars_, Q, width_deg=5.0):
        """True for points farther than width_deg from every conditional-point switch."""
        keep = np.ones(len(Q), dtype=bool)
        for _, cname, edge in m["switches"]:
            keep &= np.abs(Q[:, vars_.index(cname)] - edge) > math.radians(width_deg)
        return keep

    P(f"# export report\n\nwrote {args.out} ({len(text) / 1e6:.2f} MB); "
      f"times (s): {', '.join(f'{k} {v:.1f}' for k, v in times.items())}\n")
    P("Left-leg fits equal the right-leg ones (see the mirror section), so tables list the "
      "right leg.\n")

    # ---- moment arms
    P("## moment-arm fits (held-out): degree / RMS mm / max mm per coordinate\n")
    short = {"hip_flexion": "hip_flexion", "hip_adduction": "hip_adduction",
             "hip_rotation": "hip_rotation", "knee_angle": "knee_angle",
             "ankle_angle": "ankle_angle"}
    P("| muscle | group | F0 (N) | " + " | ".join(short[c] for c in COORDS) + " |")
    P("|---|---|---|" + "---|" * len(COORDS))
    worst = []
    for m in right:
        f = fits[m["name"]]
        cells = []
        for c in COORDS:
            if c in m["crosses"]:
                _, r, mx = f["ma"][c]
                flag = " **x**" if (r > 0.5e-3 or mx > 2e-3) else ""
                cells.append(f"{f['deg'][c]} / {r * mm:.3f} / {mx * mm:.2f}{flag}")
                worst.append((mx, r, m["name"], c, f["deg"][c]))
            else:
                cells.append("")
        P(f"| {m['name'][:-2]} | {m['group']} | {m['f0']:.0f} | " + " | ".join(cells) + " |")
    worst.sort(reverse=True)
    n_ok = sum(1 for mx, r, *_ in worst if r <= 0.5e-3 and mx <= 2e-3)
    P(f"\n{n_ok}/{len(worst)} muscle-coordinate fits per leg meet RMS <= 0.5 mm and max <= 2 mm "
      "(**x** marks a miss).\n")
    all_r = np.array([r for _, r, *_ in worst])
    P(f"Median held-out RMS {np.median(all_r) * mm:.3f} mm; worst RMS "
      f"{all_r.max() * mm:.3f} mm.\n")

    P("### the 12 worst by held-out max, with the error away from conditional-point switches\n")
    P("| muscle | coordinate | degree | RMS mm | max mm | worst point (deg) | switches in range "
      "| RMS / max mm farther than 5° from a switch |")
    P("|---|---|---|---|---|---|---|---|")
    for mx, r, n, c, d in worst[:12]:
        m = by_name[n]
        vars_, Qh, oh = hold(m)
        res = fits[n]["ma"][c][0](Qh) - oh["ma"][:, vars_.index(c)]
        k = int(np.argmax(np.abs(res)))
        keep = band_mask(m, vars_, Qh)
        sw = ", ".join(f"{cn} {math.degrees(e):.1f}°" for _, cn, e in m["switches"]) or "—"
        away = (f"{rms_max(res[keep])[0] * mm:.3f} / {rms_max(res[keep])[1] * mm:.2f}"
                if m["switches"] and keep.any() else "—")
        P(f"| {n[:-2]} | {c} | {d} | {r * mm:.3f} | {mx * mm:.2f} | " +
          ", ".join(f"{v} {math.degrees(x):.1f}" for v, x in zip(vars_, Qh[k])) +
          f" | {sw} | {away} |")

    # ---- knee line
    P("\n## knee-line fits (held-out)\n")
    P(f"'u' errors are |c_fit·u_fit − c·u| (the frontal moment per unit tension, the only way u "
      f"enters the point-contact equations), over held-out points with |c| ≥ {C_MIN} (where u "
      f"is fitted) and over all; 'u plain' is |u_fit − u| over held-out points with "
      f"c ≥ 0.5; 'knee ≥ −60°' gives the max u and c errors on held-out points with at most 60° "
      f"flexion (stance and most of swing); 'w direct' is a polynomial fitted to w = c·u itself "
      f"(exported unless --without-frontal-moment).\n")
    P(f"| muscle | u deg | u RMS / max mm, abs(c) ≥ {C_MIN} | u RMS / max mm, all | "
      "u plain RMS / max mm | c deg | c RMS / max | "
      "knee ≥ −60°: u mm, c | w direct: deg, RMS / max mm | u range mm (c ≥ 0.5) | "
      "c range | extrapolated |")
    P("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for m in right:
        if not m["knee"]:
            continue
        f = fits[m["name"]]
        vars_, Qh, oh = hold(m)
        uf, cf = f["u"][0](Qh), f["c"][0](Qh)
        ok = oh["c"] >= 0.5
        pr, pm = rms_max(uf[ok] - oh["u"][ok])
        st = Qh[:, vars_.index("knee_angle")] >= math.radians(-60.0)
        su = rms_max(cf[st] * uf[st] - oh["c"][st] * oh["u"][st])[1]
        sc = rms_max(cf[st] - oh["c"][st])[1]
        ua, ca = all_samples(m, "u"), all_samples(m, "c")
        ex = all_samples(m, "extrap")
        P(f"| {m['name'][:-2]} | {f['u'][3]} | {f['u'][1] * mm:.3f} / {f['u'][2] * mm:.2f} | "
          f"{f['u_all'][0] * mm:.3f} / {f['u_all'][1] * mm:.2f} | {pr * mm:.3f} / {pm * mm:.2f} | {f['c'][3]} | {f['c'][1]:.4f} / {f['c'][2]:.4f} | "
          f"{su * mm:.2f}, {sc:.4f} | {f['w'][3]}, {f['w'][1] * mm:.3f} / {f['w'][2] * mm:.2f} | "
          f"{ua[ca >= 0.5].min() * mm:+.1f} … {ua[ca >= 0.5].max() * mm:+.1f} | "
          f"{ca.min():+.3f} … {ca.max():+.3f} | {100 * ex.mean():.0f} % |")
    P("\n'extrapolated': share of samples where the tibial end of the line lies above the plane "
      "(the line is extended to y = 0).\n")
    for m in right:
        if not m["knee"]:
            continue
        f = fits[m["name"]]
        for key, kind, scale, unit in (("u", "length", mm, "mm"), ("c", "cosine", 1.0, "")):
            _, r, mx, deg, tab = f[key]
            rt, xt = TARGETS[kind]
            if r > rt or mx > xt:
                vars_, Qh, oh = hold(m)
                if key == "u":
                    use = np.abs(oh["c"]) >= C_MIN
                    Qh, oh = Qh[use], {k: v[use] for k, v in oh.items()}
                    res = f["c"][0](Qh) * f["u"][0](Qh) - oh["c"] * oh["u"]
                else:
                    res = f["c"][0](Qh) - oh["c"]
                k = int(np.argmax(np.abs(res)))
                keep = band_mask(m, vars_, Qh)
                away = (f"; farther than 5° from a switch: {rms_max(res[keep])[0] * scale:.3f} / "
                        f"{rms_max(res[keep])[1] * scale:.3f}" if m["switches"] else "")
                P(f"- misses target: {m['name'][:-2]} {key} (deg {deg}) RMS {r * scale:.4f} "
                  f"max {mx * scale:.4f} {unit}, worst at " +
                  ", ".join(f"{v} {math.degrees(x):.1f}°" for v, x in zip(vars_, Qh[k])) +
                  f" (exact c there {oh['c'][k]:+.3f}){away}; by degree: " +
                  ", ".join(f"d{dd} {rr * scale:.3f}/{xx * scale:.3f}"
                            for dd, (rr, xx) in tab.items()))

    # term counts (evaluation cost for the daemon)
    terms = sum(len(fits[m["name"]]["ma"][v][0].coefs) for m in right for v in m["crosses"])
    kterms = sum(len(fits[m["name"]][k][0].coefs) for m in right if m["knee"] for k in ("u", "c"))
    P(f"\nPolynomial terms per leg: moment arms {terms}, knee line {kterms} "
      f"(total {terms + kterms}).")

    report_lengths(P, right, fits, diag, hold, g)

    P("\n## conditional path points switching inside the ranges\n")
    for m in right:
        if m["switches"]:
            P(f"- {m['name'][:-2]}: " + ", ".join(
                f"{pn[:-5] if pn.endswith('_r') else pn} at {cn} = {math.degrees(e):.1f}°"
                for pn, cn, e in m["switches"]))

    P(f"\n## independent 5-D check states ({len(Qc)} per leg; fitted vs exact, max abs error)\n")
    ce = diag["check_err"]
    kn = [n for n in ce if by_name[n]["knee"]]
    P(f"- moment arms: max {max(e['ma'] for e in ce.values()) * mm:.3f} mm "
      f"({max(ce, key=lambda n: ce[n]['ma'])}); median of per-muscle maxima "
      f"{np.median([e['ma'] for e in ce.values()]) * mm:.3f} mm")
    P(f"- c_fit·u_fit vs exact c·u: max {max(ce[n]['u'] for n in kn) * mm:.3f} mm "
      f"({max(kn, key=lambda n: ce[n]['u'])}); c: max {max(ce[n]['c'] for n in kn):.4f} "
      f"({max(kn, key=lambda n: ce[n]['c'])}); w direct: max "
      f"{max(ce[n]['w'] for n in kn) * mm:.3f} mm ({max(kn, key=lambda n: ce[n]['w'])})")

    # ---- sanity checks
    P("\n## sanity checks (exact OpenSim values over all training + held-out samples, both legs)\n")

    def sign_check(bases, coord, want):
        for b in bases:
            lines = []
            for suf in ("r", "l"):
                v = all_samples(by_name[f"{b}_{suf}"], "ma", coord)
                ok = np.all(v * want > 0)
                lines.append((ok, v.min(), v.max(), np.mean(v * want <= 0)))
            ok = all(x[0] for x in lines)
            _, lo, hi, bad = lines[0]
            P(f"- {b} {coord}: {lo * mm:+.1f} … {hi * mm:+.1f} mm -> " +
              ("OK (both legs)" if ok else f"SIGN VIOLATED in {100 * bad:.1f} % of samples"))
    sign_check(["vas_med", "vas_int", "vas_lat", "rect_fem"], "knee_angle", +1)
    sign_check(["semimem", "semiten", "bifemlh", "bifemsh", "med_gas", "lat_gas"], "knee_angle", -1)
    sign_check(["soleus"], "ankle_angle", -1)
    sign_check(["glut_med1", "glut_med2", "glut_med3"], "hip_adduction", -1)
    sign_check(["tfl"], "knee_angle", +1)

    P("\nMedial offset u (mm, > 0 medial) and c: neutral pose (exact), and range over samples "
      "with c ≥ 0.5 (u is only meaningful where the line is not near-parallel to the plane):")
    neutral = {}
    for e in json.loads(text)["checks"]:
        if all(x == 0 for x in e["q_rad"]):
            neutral.update(e["muscles"])
    for b, want in (("semimem", 1), ("semiten", 1), ("grac", 1), ("sar", 1), ("bifemlh", -1),
                    ("bifemsh", -1), ("tfl", -1), ("vas_med", 1), ("vas_int", 0),
                    ("vas_lat", -1), ("rect_fem", 0), ("med_gas", 1), ("lat_gas", -1)):
        res = []
        for suf in ("r", "l"):
            m = by_name[f"{b}_{suf}"]
            u, c = all_samples(m, "u"), all_samples(m, "c")
            ok = c >= 0.5
            res.append((np.all(u[ok] * want > 0) if want else None, u[ok].min(), u[ok].max(),
                        np.mean(ok), np.mean(u * c * want > 0) if want else None))
        nr, nl = neutral[f"{b}_r"], neutral[f"{b}_l"]
        verdict = ""
        if want:
            side = "medial" if want > 0 else "lateral"
            verdict = (f" -> {side} OK (both legs)" if all(r[0] for r in res) else
                       " -> SIGN VIOLATED")
            verdict += f"; c·u has the {side} sign in {100 * res[0][4]:.0f} % of all samples"
        P(f"- {b}: neutral u {nr['medial_offset_m'] * mm:+.1f} mm (left {nl['medial_offset_m'] * mm:+.1f}),"
          f" c {nr['axial_cosine']:.3f}; c ≥ 0.5 in {100 * res[0][3]:.0f} % of samples, u "
          f"{res[0][1] * mm:+.1f} … {res[0][2] * mm:+.1f} mm{verdict}")

    quads = ["rect_fem", "vas_med", "vas_int", "vas_lat"]
    P("\nQuadriceps at hip 0 (fitted model): F0-weighted mean u and the F0·c-weighted mean "
      "(the force-weighted mean the point-contact equations see at equal activation):")
    for kdeg in (0, -15, -30, -45, -60, -80, -100):
        num = den = numc = denc = 0.0
        parts = []
        for b in quads:
            m = by_name[f"{b}_r"]
            qv = np.array([[0.0 if v != "knee_angle" else math.radians(kdeg)
                            for v in m["crosses"]]])
            u = fits[m["name"]]["u"][0](qv)[0]
            c = fits[m["name"]]["c"][0](qv)[0]
            num += m["f0"] * u
            den += m["f0"]
            numc += m["f0"] * c * u
            denc += m["f0"] * c
            parts.append(f"{b} {u * mm:+.1f}")
        P(f"- knee {kdeg:4d}°: mean u {num / den * mm:+.1f} mm, c-weighted {numc / denc * mm:+.1f} mm"
          f" ({', '.join(parts)})")

    # ---- mirror: same q on both legs -> compare exact values and fits
    P("\n## left/right mirror (the same q applied to both legs)\n")
    raw = {"ma": 0.0, "u": 0.0, "c": 0.0}
    fit = {"ma": 0.0, "u": 0.0, "c": 0.0}
    for sname, d in data.items():
        Qh = d["hold"][0]
        for m in set_defs[sname]:
            if m["suffix"] != "r":
                continue
            nr, nl = m["name"], m["name"][:-1] + "l"
            for part in ("train", "hold"):
                o = d[part][1]
                raw["ma"] = max(raw["ma"], float(np.max(np.abs(o[nr]["ma"] - o[nl]["ma"]))))
                if m["knee"]:
                    ok = o[nr]["c"] >= 0.5
                    raw["u"] = max(raw["u"], float(np.max(np.abs(o[nr]["u"] - o[nl]["u"])[ok])))
                    raw["c"] = max(raw["c"], float(np.max(np.abs(o[nr]["c"] - o[nl]["c"]))))
            for v in m["crosses"]:
                fit["ma"] = max(fit["ma"], float(np.max(np.abs(
                    fits[nr]["ma"][v][0](Qh) - fits[nl]["ma"][v][0](Qh)))))
            if m["knee"]:
                for k in ("u", "c"):
                    fit[k] = max(fit[k], float(np.max(np.abs(
                        fits[nr][k][0](Qh) - fits[nl][k][0](Qh)))))
    P(f"- exact OpenSim values, max |right − left|: moment arms {raw['ma']:.1e} m, "
      f"u {raw['u']:.1e} m (c ≥ 0.5), c {raw['c']:.1e}")
    P(f"- fitted polynomials on the held-out points: moment arms {fit['ma']:.1e} m, "
      f"u {fit['u']:.1e} m, c {fit['c']:.1e}")

    P("\n## JSON round trip (the written file, evaluated independently at its check states)\n")
    verify_json(text)

    P("\n## other cross-checks\n")
    fd = diag["fd"]
    wfd = max(fd, key=lambda t: t[2])
    P(f"- computeMomentArm vs −dL/dq (central difference, h = 1e-6 rad, every muscle × all five "
      f"coordinates × check states, {len(fd)} values): max |diff| {wfd[2]:.1e} m ({wfd[0]} "
      f"{wfd[1]}), median {np.median([t[2] for t in fd]):.0e} m")
    P(f"- knee line vs GeometryPath.getPointForceDirections ({len(diag['pfd_angle'])} "
      f"muscle-states: resultant of the point forces on tibia/talus/calcn/toes, in the tibia "
      f"frame): max direction difference {max(diag['pfd_angle']):.1e}°, max difference of the "
      f"plane-crossing z {max(diag['pfd_dz']):.1e} m")
    nz = [t for t in diag["cross"] if t[2] > 1e-4]
    P(f"- moment arms about the coordinates a muscle does not cross (check states): max "
      f"{max(t[2] for t in diag['cross']):.1e} m; {len(nz)} above 0.1 mm"
      + (": " + ", ".join(f"{a} {b}" for a, b, _ in nz) if nz else ""))
    small = []
    for sname, d in data.items():
        for m in set_defs[sname]:
            mx = np.max(np.abs(d["train"][1][m["name"]]["ma"]), axis=0)
            for v, x in zip(d["vars"], mx):
                if x <= 1e-4:
                    small.append(f"{m['name']} {v} ({x:.1e} m)")
    P(f"- crossed coordinates whose |moment arm| never exceeds 0.1 mm in range: "
      f"{', '.join(small) if small else 'none (path bodies and moment arms agree)'}")
    P(f"- segments: {json.dumps(g.segments())}")


if __name__ == "__main__":
    main()
