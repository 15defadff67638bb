"""How the common motion-capture and force LSL sources lay out their channels, and how genu
reads them. Pure: it sees channel metadata as plain dicts, never a socket, so every rule has a
test without LSL.

Conventions followed, with where each comes from:

- XDF MoCap meta-data (sccn/xdf wiki, "MoCap Meta-Data"): ``channels/channel`` with
  ``label``, ``marker``, ``object``, ``type`` (``PositionX``/``Y``/``Z``, ``Orientation*``,
  ``Confidence``) and ``unit`` (meters preferred).
- Qualisys LSL app (qualisys/qualisys_lsl_app, ``qlsl/config.py``): type ``Mocap``, labelled
  markers first as ``<marker>_X``/``_Y``/``_Z`` with ``marker``, ``type`` PositionX.. and unit
  ``meters``; rigid bodies after them carry an ``object`` child. An occluded marker is NaN
  (QTM's real-time protocol sends NaN for missing 3-D data).
- OptiTrack LSL app (labstreaminglayer/App-OptiTrack, ``mainwindow.cpp``): the same labels,
  unit ``meters`` (v2.x) or ``millimeters`` (v1.4); a marker that is not delivered stays at
  exactly 0, 0, 0. Its ``_Conf`` channels belong to rigid bodies and hold a mean error, not a
  validity.
- PhaseSpace LSL app (labstreaminglayer/App-PhaseSpace): ``<marker>_X/_Y/_Z`` plus
  ``<marker>_Conf`` (type ``Confidence``); a confidence ≤ 0 is a marker not seen.
- A Vicon DataStream bridge (attackofthetitan/vicon-lsl-sync, ``StreamSchema.cpp``):
  ``<subject>:<marker>:X``/``:Y``/``:Z`` in ``mm`` plus ``:Valid`` (0 or 1), no ``type``
  children; occluded markers are NaN with Valid 0.
- AMTI force-plate LSL app (labstreaminglayer/App-AMTIForcePlate, ``mainwindow.cpp``): type
  ``Force``, per plate k ``Fxk Fyk Fzk Mxk Myk Mzk`` (types ``ForceX``.., ``MomentumX``..) and
  a ``Trig`` channel, no units, moments about the plate's origin.

None of these declares the lab's axes, so the up axis is the bridge's setting, not the
stream's. genu's own force layout (what ``genu lsl source`` sends and any bridge may) is per
plate k ``Fxk Fyk Fzk`` (N), ``COPxk COPyk COPzk`` (m) and ``Tzk`` (N·m, free moment), in
the lab frame, force on the body.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Dict, List, Optional, Sequence

# Unit spellings seen in the sources above, and the SI factor each stands for.
_LENGTH_UNITS = {
    "m": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "metre": 1.0,
    "metres": 1.0,
    "mm": 1e-3,
    "millimeter": 1e-3,
    "millimeters": 1e-3,
    "millimetre": 1e-3,
    "millimetres": 1e-3,
    "cm": 1e-2,
    "centimeters": 1e-2,
    "centimetres": 1e-2,
}
_FORCE_UNITS = {"n": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1e3}
_MOMENT_UNITS = {
    "nm": 1.0,
    "n*m": 1.0,
    "n.m": 1.0,
    "n·m": 1.0,
    "newton-meters": 1.0,
    "nmm": 1e-3,
    "n*mm": 1e-3,
    "n.mm": 1e-3,
    "n·mm": 1e-3,
}

# A separator is required: a marker may itself be named e.g. "RKNX".
_AXIS_LABEL = re.compile(r"^(.+?)[_:.]([XYZxyz])$")
_FLAG_LABEL = re.compile(r"^(.*?)[_:](Conf|Valid|conf|valid)$")
_FORCE_LABEL = re.compile(r"^(F|M|COP|Cop|cop)([xyzXYZ])(\d*)$")
_FREE_MOMENT_LABEL = re.compile(r"^(Tz|TZ|tz|FreeMoment|Mfree)(\d*)$")


class ChannelError(ValueError):
    """A stream whose channels genu cannot read; the message names the channel and the fix."""


@dataclasses.dataclass(frozen=True)
class Channel:
    """One channel's metadata, as ``desc/channels/channel`` declares it (empty when absent)."""

    label: str
    type: str = ""
    unit: str = ""
    marker: str = ""
    object: str = ""


def length_factor(unit: str) -> Optional[float]:
    """Metres per ``unit``, or None for a spelling genu does not know."""
    return _LENGTH_UNITS.get(unit.strip().lower())


@dataclasses.dataclass
class MarkerChannels:
    """Where each marker's x, y, z (and validity, when the source has one) sit in a sample."""

    names: List[str]
    xyz: List[tuple]
    scale: List[float]
    # Per marker: index of a validity/confidence channel (≤ 0 means not seen), or None.
    valid: List[Optional[int]]
    # Channels left out, with why (rigid bodies, triggers...), for the start-up report.
    skipped: List[str]

    def positions(self, sample: Sequence[float]):
        """Each marker's position in metres, in the stream's own axes, or None when the
        sample says it is not seen (NaN, a zero validity, a non-positive confidence, or
        exactly 0, 0, 0, as OptiTrack and many exporters write a gap)."""
        out = []
        for (ix, iy, iz), s, v in zip(self.xyz, self.scale, self.valid):
            x, y, z = sample[ix], sample[iy], sample[iz]
            seen = all(math.isfinite(c) for c in (x, y, z))
            if seen and v is not None:
                seen = math.isfinite(sample[v]) and sample[v] > 0
            # OptiTrack leaves undelivered markers at 0, 0, 0, and so do other sources' gaps:
            # a marker exactly at the lab origin is not a sample (genu's readers agree).
            if seen and x == 0.0 and y == 0.0 and z == 0.0:
                seen = False
            out.append((x * s, y * s, z * s) if seen else None)
        return out


def _marker_key(ch: Channel, stem: str) -> str:
    return ch.marker or stem


def parse_markers(
    channels: Sequence[Channel],
    manufacturer: str = "",
    default_unit: Optional[str] = None,
    stream: str = "the marker stream",
) -> MarkerChannels:
    """The markers of a mocap stream. ``default_unit`` stands in for channels that declare
    none; without it such a stream is refused rather than guessed at."""
    axes: Dict[str, Dict[str, int]] = {}
    units: Dict[str, float] = {}
    order: List[str] = []
    flags: Dict[str, int] = {}
    skipped: List[str] = []
    for i, ch in enumerate(channels):
        kind = ch.type.strip()
        if ch.object or kind.lower().startswith("orientation"):
            skipped.append(f"{ch.label or i} (rigid body)")
            continue
        flag = _FLAG_LABEL.match(ch.label)
        if kind.lower() == "confidence" or flag:
            key = ch.marker or (flag.group(1) if flag else ch.label)
            flags[key] = i
            continue
        axis = None
        stem = ch.label
        if kind.lower() in ("positionx", "positiony", "positionz"):
            axis = kind[-1].upper()
            m = _AXIS_LABEL.match(ch.label)
            stem = m.group(1) if m else ch.label
        else:
            m = _AXIS_LABEL.match(ch.label)
            if m:
                axis, stem = m.group(2).upper(), m.group(1)
        if axis is None:
            skipped.append(f"{ch.label or i} (not a position)")
            continue
        key = _marker_key(ch, stem)
        unit = ch.unit or default_unit
        if not unit:
            raise ChannelError(
                f"{stream}: channel {i} ({ch.label!r}) declares no unit; pass "
                "--marker-unit mm|cm|m for a source that does not say"
            )
        factor = length_factor(unit)
        if factor is None:
            raise ChannelError(
                f"{stream}: channel {i} ({ch.label!r}) is in {unit!r}; genu reads "
                "meters, millimeters and centimeters"
            )
        if key not in axes:
            axes[key] = {}
            order.append(key)
        if axis in axes[key]:
            raise ChannelError(f"{stream}: marker {key!r} has two {axis} channels")
        axes[key][axis] = i
        if units.setdefault(key, factor) != factor:
            raise ChannelError(f"{stream}: marker {key!r} mixes units across its axes")
    names, xyz, scale, valid = [], [], [], []
    for key in order:
        a = axes[key]
        missing = [c for c in "XYZ" if c not in a]
        if missing:
            raise ChannelError(
                f"{stream}: marker {key!r} has no {'/'.join(missing)} channel; "
                "each marker needs X, Y and Z"
            )
        names.append(key)
        xyz.append((a["X"], a["Y"], a["Z"]))
        scale.append(units[key])
        # OptiTrack's _Conf channels are rigid-body mean errors, never a marker's validity.
        is_optitrack = manufacturer.strip().lower() in ("naturalpoint", "optitrack")
        valid.append(None if is_optitrack else flags.get(key))
    if not names:
        raise ChannelError(
            f"{stream}: no marker position channels (labels <marker>_X/_Y/_Z or types "
            "PositionX/Y/Z)"
        )
    names = _without_common_subject(names)
    if len(set(names)) != len(names):
        raise ChannelError(f"{stream}: two markers share a name after the subject prefix")
    return MarkerChannels(
        names=names,
        xyz=xyz,
        scale=scale,
        valid=valid,
        skipped=skipped,
    )


def _without_common_subject(names: List[str]) -> List[str]:
    """Vicon names markers ``<subject>:<marker>``; genu tracks one subject and its marker
    sets name the markers alone, so a prefix shared by every marker is dropped."""
    parts = [n.rsplit(":", 1) for n in names]
    if all(len(p) == 2 for p in parts) and len({p[0] for p in parts}) == 1:
        return [p[1] for p in parts]
    return names


@dataclasses.dataclass
class PlateChannels:
    """Where one plate's quantities sit in a force sample, and their SI factors."""

    number: int
    force: tuple
    force_scale: float
    cop: Optional[tuple] = None
    cop_scale: float = 1.0
    free_moment: Optional[int] = None
    moment: Optional[tuple] = None
    moment_scale: float = 1.0


def _factor(table: dict, unit: str, what: str, ch: Channel, stream: str, default: str):
    unit = unit or default
    f = table.get(unit.strip().lower())
    if f is None:
        raise ChannelError(
            f"{stream}: channel {ch.label!r} is a {what} in {unit!r}, a unit genu does not read"
        )
    return f


def parse_forces(
    channels: Sequence[Channel],
    stream: str = "the force stream",
    default_length_unit: str = "m",
) -> List[PlateChannels]:
    """The plates of a force stream: per plate force with COP (and free moment), or force
    with moments about the plate origin. Channels without a unit are taken as N, N·m and
    ``default_length_unit`` for COP."""
    found: Dict[int, Dict[str, tuple]] = {}
    for i, ch in enumerate(channels):
        label = ch.label.strip()
        m = _FORCE_LABEL.match(label)
        if m:
            kind = {"f": "F", "m": "M", "cop": "COP"}[m.group(1).lower()]
            plate = int(m.group(3) or 1)
            found.setdefault(plate, {})[f"{kind}{m.group(2).lower()}"] = (i, ch)
            continue
        m = _FREE_MOMENT_LABEL.match(label)
        if m:
            found.setdefault(int(m.group(2) or 1), {})["Tz"] = (i, ch)
    plates = []
    for number in sorted(found):
        q = found[number]

        def index(keys):
            return tuple(q[k][0] for k in keys) if all(k in q for k in keys) else None

        force = index(("Fx", "Fy", "Fz"))
        if force is None:
            raise ChannelError(f"{stream}: plate {number} lacks one of Fx{number} Fy{number} Fz{number}")
        f_ch = q["Fx"][1]
        plate = PlateChannels(
            number=number,
            force=force,
            force_scale=_factor(_FORCE_UNITS, f_ch.unit, "force", f_ch, stream, "N"),
        )
        cop = index(("COPx", "COPy"))
        if cop is not None:
            z = q.get("COPz", (None, None))[0]
            plate.cop = cop + (z,)
            c_ch = q["COPx"][1]
            plate.cop_scale = _factor(
                _LENGTH_UNITS, c_ch.unit, "COP", c_ch, stream, default_length_unit
            )
            if "Tz" in q:
                plate.free_moment = q["Tz"][0]
                t_ch = q["Tz"][1]
                plate.moment_scale = _factor(_MOMENT_UNITS, t_ch.unit, "moment", t_ch, stream, "N*m")
        else:
            moment = index(("Mx", "My", "Mz"))
            if moment is None:
                raise ChannelError(
                    f"{stream}: plate {number} has neither COPx{number}/COPy{number} nor "
                    f"Mx{number} My{number} Mz{number}: genu cannot place its force"
                )
            plate.moment = moment
            m_ch = q["Mx"][1]
            plate.moment_scale = _factor(_MOMENT_UNITS, m_ch.unit, "moment", m_ch, stream, "N*m")
        plates.append(plate)
    if not plates:
        raise ChannelError(
            f"{stream}: no force channels (labels Fx1 Fy1 Fz1 with COPx1 COPy1 [Tz1] or "
            "Mx1 My1 Mz1, one set per plate)"
        )
    return plates


def cop_from_moments(force_n, moment_nm, origin_m, surface_z_m: float):
    """Centre of pressure and free moment from the force and the moment about a plate origin.

    With d = COP − origin on the surface (d_z = surface_z − origin_z), the moment about the
    origin is M = d × F + (0, 0, T_z). Solving its x and y rows for d_x and d_y, and its z row
    for T_z, gives the standard plate equations (e.g. Kistler's and AMTI's manuals). Returns
    None while the plate carries no vertical load to place.
    """
    fx, fy, fz = force_n
    mx, my, mz = moment_nm
    if not all(math.isfinite(v) for v in (fx, fy, fz, mx, my, mz)) or abs(fz) < 1e-9:
        return None
    dz = surface_z_m - origin_m[2]
    dx = (dz * fx - my) / fz
    dy = (mx + dz * fy) / fz
    tz = mz - dx * fy + dy * fx
    return (origin_m[0] + dx, origin_m[1] + dy, surface_z_m), tz


def to_z_up(v, up: str):
    """A vector in the stream's axes into genu's Z-up lab frame. A Y-up lab (Motive,
    OpenSim) maps (x, y, z) → (x, −z, y), as genu's file readers do."""
    if up == "z":
        return tuple(v)
    x, y, z = v
    return (x, -z, y)


@dataclasses.dataclass(frozen=True)
class EmgChannels:
    """Which of an EMG stream's channels go onto ``P/emg``, in order, and their labels."""

    index: List[int]
    labels: List[str]

    def values(self, sample: Sequence[float]) -> List[float]:
        """The published channels' values of one sample."""
        return [float(sample[i]) for i in self.index]


#: LSL channel formats an EMG stream may have: float32 and double64 (pylsl's cf_ codes 1, 2).
EMG_FORMATS = {1: "float32", 2: "double64"}


def parse_emg(
    channels: Sequence[Channel],
    channel_format: int,
    wanted: Optional[Sequence[str]],
    max_channels: int,
    stream: str = "the EMG stream",
) -> EmgChannels:
    """The channels of an EMG stream genu publishes: those ``wanted`` names, in that order
    (genud numbers ``[emg.muscles]`` alphabetically, and checks the labels' id), or every
    channel in the stream's order. A value is published as the stream gives it: the EMG's
    normalisation divides any unit out."""
    if channel_format not in EMG_FORMATS:
        raise ChannelError(
            f"{stream}: channel format {channel_format}; an EMG stream must be float32 or "
            "double64 samples"
        )
    labels = [c.label for c in channels]
    if wanted:
        index = []
        for name in wanted:
            found = [i for i, label in enumerate(labels) if label == name]
            if len(found) != 1:
                what = "has no channel" if not found else "has more than one channel"
                raise ChannelError(
                    f"{stream} {what} labelled {name!r}; it has: "
                    + ", ".join(label or f"(unlabelled {i})" for i, label in enumerate(labels))
                )
            index.append(found[0])
        chosen = list(wanted)
    else:
        index = list(range(len(labels)))
        chosen = labels
    if len(index) > max_channels:
        raise ChannelError(
            f"{stream}: {len(index)} channels; P/emg carries at most {max_channels}: pass "
            "--emg-channels with the labels genud's [emg.muscles] maps"
        )
    if not index:
        raise ChannelError(f"{stream}: no channels")
    return EmgChannels(index=index, labels=chosen)
