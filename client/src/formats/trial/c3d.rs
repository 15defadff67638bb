//! C3D captures: markers, analog channels and force plates, read with genu's own parser.
//!
//! **Owns**: the C3D binary layout (header, parameter section, data section; Intel, DEC and
//! MIPS number formats; integer and floating-point data), analog scaling, and the force-plate
//! maths that turns `FORCE_PLATFORM` channels into force on the body, COP and free moment in the
//! lab frame at the analog rate.
//!
//! **Why not c3dio 0.8**: its force maths reads one analog sample
//! per frame and ignores ORIGIN and the lab transform; it drops the parsed groups from
//! `parameters`, so the raw type-4 `CAL_MATRIX` (which its struct loses and transposes) cannot
//! be recovered; it loads truncated files silently; and its errors carry no byte offsets. The
//! format is small and fully specified, so one parser here gives all of that, with no
//! dependency, and is fuzzed with the rest of genu's readers.
//!
//! **Assumes**:
//! - The lab frame is right-handed Z-up (Vicon, Qualisys and Motion Analysis all write it).
//! - Analog channels of force plates are in N and N·(length) after
//!   `(raw − OFFSET)·SCALE·GEN_SCALE` (C3D spec, "ANALOG:SCALE"; type 4 then applies
//!   CAL_MATRIX); the length unit of moment channels is read from `ANALOG:UNITS` (`Nmm`, `Nm`)
//!   and defaults to `POINT:UNITS`.
//! - Frame numbers count from 1 at t = 0, so a trial cropped to start at frame 101 starts at
//!   t = 100 / rate, as in Vicon Nexus and Visual3D.
//!
//! Plate geometry (C3D User Guide, "FORCE_PLATFORM:CORNERS", "ORIGIN", "TYPE-2"):
//! - Corners 1–4 lie in the plate's +x+y, −x+y, −x−y, +x−y quadrants, so the plate x axis runs
//!   from corner 2 to corner 1, y from corner 4 to corner 1, z = x × y (usually down, into the
//!   floor). The centre of the working surface is the mean of the corners.
//! - ORIGIN (types 2, 4) is the vector **from the plate's sensor origin to the centre of the
//!   working surface**, in plate coordinates (the spec's "TYPE-2" page; ezc3d and Visual3D read
//!   it so too); its z is negative when the origin lies below the surface of a z-down plate.
//!   For type 3 it holds the sensor offsets (a, b, az0); type 1 ignores it.
//!
//! COP and free moment (Kwon3D "Force platform"; the same equations as Visual3D's "FP Type 2"):
//! with M the moment about the surface centre in plate coordinates and the COP c = (cx, cy, 0)
//! on the surface, M = c × F + T·ẑ gives cx = −My/Fz, cy = Mx/Fz and the free moment
//! T = Mz − cx·Fy + cy·Fx. The moment about the surface centre is M_origin − ORIGIN × F.
//! Below [`UNLOADED_FZ_N`] the COP is the plate centre and T the vertical moment about it.
//!
//! Corrections, each reported in [`C3dData::notes`] (decided per plate, from the data):
//! - **Force on the body.** The spec's plates measure the action on the plate, which genu
//!   negates; but Vicon Nexus stores its Bertec channels as the reaction (Fz ≈ −body weight in
//!   the z-down plate frame of `walking_1.c3d`). While loaded the body is pushed up on average,
//!   so the sign is chosen to make that so.
//! - **ORIGIN sign.** A surface below the sensor origin means a negated ORIGIN (Visual3D
//!   "FP ORIGIN": a positive z is multiplied by −1). With z ≈ 0 that rule is blind, and Vicon
//!   stores the Bertec treadmill ORIGIN with the wrong sign: if under 50 % of loaded COPs fall
//!   on the plate with ORIGIN as stored and at least 90 % with x, y negated, the negation wins.
//! - **Baseline.** A valid `FORCE_PLATFORM:ZERO` frame range is averaged and subtracted per
//!   channel, as Visual3D does; (0, 0) or an empty range (Vicon writes (1, 0)) means none.
//! - **Sanity only**: a median |free moment| above 1.5 % of the median vertical force (×1 m)
//!   is reported, not changed (it means an Mz channel inconsistent with Mx, My or ORIGIN).

use crate::vec3::{add, cross, dot, scale, sub, unit};
use std::path::Path;

use genu_schemas::Vec3;

use super::{ForceData, MarkerData, PlateSeries, ReadError, UNLOADED_FZ_N, origin_of};

/// Everything genu takes from a C3D capture.
#[derive(Debug, Clone, PartialEq)]
pub struct C3dData {
    /// Marker trajectories (`POINT` group), m, lab frame, at the point rate.
    pub markers: MarkerData,
    /// Force plates at the analog rate (`ForceData::rate_hz == analog_rate_hz`), in the order
    /// of the `FORCE_PLATFORM` parameters. Empty when the file has no plates.
    pub forces: ForceData,
    /// Analog sampling rate, Hz (0 when the file has no analog channels).
    pub analog_rate_hz: f64,
    /// Each plate's corners 1–4 (C3D order), m, lab frame.
    pub plate_corners_m: Vec<[Vec3; 4]>,
    /// What the reader assumed or corrected (e.g. the Vicon/Bertec ORIGIN sign fix), one
    /// sentence each, for the caller to log.
    pub notes: Vec<String>,
    /// POINT entries that are model outputs rather than positions (angles, forces, moments,
    /// powers, scalars: Vicon Nexus stores Plug-in Gait's results so), in file order. They
    /// are not in `markers`.
    pub model_outputs: Vec<ModelOutput>,
    /// Every analog channel, plates' included, in file order, scaled to its units, at
    /// `analog_rate_hz` (time of sample k: `forces.time_s[k]`).
    pub analog: Vec<AnalogChannel>,
}

/// One analog channel of a C3D file (EMG, a sync pulse, a plate's raw channel).
#[derive(Debug, Clone, PartialEq)]
pub struct AnalogChannel {
    /// `ANALOG:LABELS`, trimmed.
    pub label: String,
    /// `ANALOG:UNITS`, trimmed; empty when the file gives none.
    pub unit: String,
    /// The samples, (raw − offset) × scale × GEN_SCALE.
    pub samples: Vec<f64>,
}

/// A model output stored as a C3D POINT entry and named by one of the POINT group's type
/// lists (`POINT:ANGLES`, `POINT:MOMENTS`, …; C3D User Guide, "POINT:TYPE_GROUPS").
#[derive(Debug, Clone, PartialEq)]
pub struct ModelOutput {
    /// The point's label, e.g. `LKneeAnglesV`.
    pub label: String,
    /// The type list that names it: `ANGLES`, `FORCES`, `MOMENTS`, `POWERS`, `SCALARS`, or
    /// another that `POINT:TYPE_GROUPS` declares.
    pub group: String,
    /// Its unit as the file states it (`POINT:ANGLE_UNITS`, `POINT:MOMENT_UNITS`, …, e.g.
    /// `deg`, `Nmm`); empty when the file states none. The values are not converted: they
    /// are what the writer computed (Vicon's moments, for one, are per kg of body mass
    /// whatever the unit says).
    pub unit: String,
    /// One triple per point frame, as stored (integer data times `POINT:SCALE`); `[NaN; 3]`
    /// where the residual is negative (C3D: invalid) or a value is not finite. An all-zero
    /// triple is a value here (a zero angle), not a gap.
    pub values: Vec<Vec3>,
}

impl C3dData {
    /// The model output labelled `label`, if the file stores one.
    pub fn model_output(&self, label: &str) -> Option<&ModelOutput> {
        self.model_outputs.iter().find(|o| o.label == label)
    }
}

/// Reads a C3D file.
pub fn read_c3d(path: &Path) -> Result<C3dData, ReadError> {
    let bytes = std::fs::read(path).map_err(|e| ReadError::io(path, e))?;
    parse_c3d(&bytes, &origin_of(path))
}

/// Size of a C3D block, bytes.
const BLOCK: usize = 512;

/// The number format, from byte 4 of the parameter section (C3D spec, "Parameter header").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Processor {
    /// 84: little-endian IEEE.
    Intel,
    /// 85: little-endian integers, VAX F-float floats.
    Dec,
    /// 86: big-endian IEEE (SGI/MIPS).
    Mips,
}

/// Bounds-checked, processor-aware reads from the file's bytes.
struct Bytes<'a> {
    data: &'a [u8],
    file: &'a str,
    processor: Processor,
}

impl Bytes<'_> {
    fn err(&self, offset: usize, field: &str, message: impl Into<String>) -> ReadError {
        ReadError::byte(self.file, offset, field, message)
    }

    fn slice(&self, offset: usize, len: usize, field: &str) -> Result<&[u8], ReadError> {
        offset
            .checked_add(len)
            .and_then(|end| self.data.get(offset..end))
            .ok_or_else(|| {
                self.err(
                    offset,
                    field,
                    format!(
                        "the file ends at byte {} inside this field: truncated",
                        self.data.len()
                    ),
                )
            })
    }

    fn u8(&self, offset: usize, field: &str) -> Result<u8, ReadError> {
        Ok(self.slice(offset, 1, field)?[0])
    }

    fn i8(&self, offset: usize, field: &str) -> Result<i8, ReadError> {
        Ok(self.u8(offset, field)? as i8)
    }

    fn u16(&self, offset: usize, field: &str) -> Result<u16, ReadError> {
        let b = self.slice(offset, 2, field)?;
        Ok(decode_u16(self.processor, [b[0], b[1]]))
    }

    fn i16(&self, offset: usize, field: &str) -> Result<i16, ReadError> {
        Ok(self.u16(offset, field)? as i16)
    }

    fn f32(&self, offset: usize, field: &str) -> Result<f32, ReadError> {
        let b = self.slice(offset, 4, field)?;
        Ok(decode_f32(self.processor, [b[0], b[1], b[2], b[3]]))
    }
}

fn decode_u16(processor: Processor, b: [u8; 2]) -> u16 {
    match processor {
        Processor::Intel | Processor::Dec => u16::from_le_bytes(b),
        Processor::Mips => u16::from_be_bytes(b),
    }
}

fn decode_f32(processor: Processor, b: [u8; 4]) -> f32 {
    match processor {
        Processor::Intel => f32::from_le_bytes(b),
        Processor::Mips => f32::from_be_bytes(b),
        // VAX F-float: the two 16-bit halves are swapped relative to IEEE little-endian, and
        // the exponent bias is 2 higher (mantissa 0.1f rather than 1.f), hence the /4.
        Processor::Dec => f32::from_le_bytes([b[2], b[3], b[0], b[1]]) / 4.0,
    }
}

/// One parameter's location and shape (C3D spec, "Parameter Format").
#[derive(Debug, Clone)]
struct Param {
    group: String,
    name: String,
    /// −1 char, 1 byte, 2 int16, 4 float.
    kind: i8,
    dims: Vec<usize>,
    /// Byte offset of the first value.
    data_offset: usize,
    /// Number of values (product of dims; for chars, of all dims).
    count: usize,
}

impl Param {
    fn field(&self) -> String {
        format!("{}:{}", self.group, self.name)
    }

    /// An error about this parameter's values, located at the first of them.
    fn err(&self, b: &Bytes<'_>, message: impl Into<String>) -> ReadError {
        b.err(self.data_offset, &self.field(), message)
    }
}

/// The parsed parameter section.
struct Params<'a> {
    bytes: &'a Bytes<'a>,
    list: Vec<Param>,
    /// Byte offset of the parameter section, for errors about a missing parameter.
    section_offset: usize,
}

impl<'a> Params<'a> {
    fn parse(bytes: &'a Bytes<'a>, start: usize, bound: usize) -> Result<Self, ReadError> {
        let mut groups: Vec<(u8, String)> = Vec::new();
        let mut raw: Vec<(u8, Param)> = Vec::new();
        let mut pos = start + 4;
        loop {
            if pos.checked_add(2).is_none_or(|e| e > bound) {
                return Err(bytes.err(
                    pos,
                    "parameter section",
                    format!("no terminating entry before byte {bound}: truncated or corrupt"),
                ));
            }
            let nchars = bytes.i8(pos, "parameter name length")?;
            let id = bytes.i8(pos + 1, "parameter group id")?;
            if nchars == 0 || id == 0 {
                break;
            }
            let name_len = usize::from(nchars.unsigned_abs());
            let name = latin1(bytes.slice(pos + 2, name_len, "parameter name")?)
                .trim()
                .to_ascii_uppercase();
            let link = pos + 2 + name_len;
            let next = bytes.i16(link, &format!("{name}: offset to next entry"))?;
            if id < 0 {
                // unsigned_abs: −128 is a valid group id whose negation overflows i8.
                groups.push((id.unsigned_abs(), name));
            } else {
                raw.push((id.unsigned_abs(), read_param(bytes, link, name, bound)?));
            }
            if next == 0 {
                break;
            }
            let Some(target) = link
                .checked_add_signed(isize::from(next))
                .filter(|&t| t > link + 1)
            else {
                return Err(bytes.err(
                    link,
                    "parameter section",
                    format!("entry offset {next} does not point forward: corrupt"),
                ));
            };
            pos = target;
        }
        let list = raw
            .into_iter()
            .map(|(id, mut p)| {
                p.group = groups
                    .iter()
                    .find(|(g, _)| *g == id)
                    .map_or_else(|| format!("GROUP{id}"), |(_, n)| n.clone());
                p
            })
            .collect();
        Ok(Params {
            bytes,
            list,
            section_offset: start,
        })
    }

    fn get(&self, group: &str, name: &str) -> Option<&Param> {
        self.list
            .iter()
            .find(|p| p.group == group && p.name == name)
    }

    fn missing(&self, group: &str, name: &str) -> ReadError {
        self.bytes.err(
            self.section_offset,
            &format!("{group}:{name}"),
            "required parameter is missing",
        )
    }

    fn floats(&self, p: &Param) -> Result<Vec<f64>, ReadError> {
        let b = self.bytes;
        let f = p.field();
        (0..p.count)
            .map(|i| match p.kind {
                4 => b.f32(p.data_offset + 4 * i, &f).map(f64::from),
                2 => b.i16(p.data_offset + 2 * i, &f).map(f64::from),
                1 => b.u8(p.data_offset + i, &f).map(f64::from),
                _ => Err(b.err(p.data_offset, &f, "text where numbers are expected")),
            })
            .collect()
    }

    /// Whole numbers; int16 values are read as signed unless `unsigned`.
    fn ints(&self, p: &Param, unsigned: bool) -> Result<Vec<i64>, ReadError> {
        let b = self.bytes;
        let f = p.field();
        (0..p.count)
            .map(|i| match p.kind {
                2 if unsigned => b.u16(p.data_offset + 2 * i, &f).map(i64::from),
                2 => b.i16(p.data_offset + 2 * i, &f).map(i64::from),
                1 => b.u8(p.data_offset + i, &f).map(i64::from),
                4 => {
                    let v = b.f32(p.data_offset + 4 * i, &f)?;
                    if v.fract() == 0.0 && v.abs() < 1e9 {
                        Ok(v as i64)
                    } else {
                        Err(b.err(
                            p.data_offset + 4 * i,
                            &f,
                            format!("{v} is not a whole number"),
                        ))
                    }
                }
                _ => Err(b.err(p.data_offset, &f, "text where numbers are expected")),
            })
            .collect()
    }

    fn strings(&self, p: &Param) -> Result<Vec<String>, ReadError> {
        if p.kind != -1 {
            return Err(self.bytes.err(
                p.data_offset,
                &p.field(),
                "numbers where text is expected",
            ));
        }
        // The first dimension is the string length, the rest count the strings, so the values
        // (`count`, the checked product of all dimensions) split into chunks of that length.
        // With length 0 nothing is stored, whatever the other dimensions claim.
        let len = p.dims.first().copied().unwrap_or(1);
        if len == 0 {
            return Ok(Vec::new());
        }
        let all = self.bytes.slice(p.data_offset, p.count, &p.field())?;
        Ok(all
            .chunks(len)
            .map(|c| {
                latin1(c)
                    .trim_matches(|ch: char| ch == '\0' || ch.is_whitespace())
                    .to_owned()
            })
            .collect())
    }

    fn scalar_f64(&self, group: &str, name: &str) -> Result<Option<(f64, usize)>, ReadError> {
        let Some(p) = self.get(group, name) else {
            return Ok(None);
        };
        let v = self.floats(p)?;
        match v.first() {
            Some(&x) => Ok(Some((x, p.data_offset))),
            None => Ok(None),
        }
    }

    fn scalar_int(&self, group: &str, name: &str) -> Result<Option<(i64, usize)>, ReadError> {
        let Some(p) = self.get(group, name) else {
            return Ok(None);
        };
        Ok(self.ints(p, false)?.first().map(|&x| (x, p.data_offset)))
    }

    /// `NAME`, `NAME2`, `NAME3`, … concatenated (C3D spec: LABELS2 etc. continue a parameter
    /// past 255 entries).
    fn concat<T>(
        &self,
        group: &str,
        name: &str,
        read: impl Fn(&Self, &Param) -> Result<Vec<T>, ReadError>,
    ) -> Result<Option<Vec<T>>, ReadError> {
        let Some(p) = self.get(group, name) else {
            return Ok(None);
        };
        let mut out = read(self, p)?;
        for k in 2.. {
            let Some(p) = self.get(group, &format!("{name}{k}")) else {
                break;
            };
            out.extend(read(self, p)?);
        }
        Ok(Some(out))
    }
}

/// One parameter's entry after its name (`link` is where its offset to the next entry is):
/// its type, dimensions and where its values are, checked against the section's `bound`.
/// Its group is filled in once every group is known.
fn read_param(
    bytes: &Bytes<'_>,
    link: usize,
    name: String,
    bound: usize,
) -> Result<Param, ReadError> {
    let field = name.clone();
    let kind = bytes.i8(link + 2, &field)?;
    if !matches!(kind, -1 | 1 | 2 | 4) {
        return Err(bytes.err(link + 2, &field, format!("unknown data type {kind}")));
    }
    let ndims = usize::from(bytes.u8(link + 3, &field)?);
    let dims: Vec<usize> = bytes
        .slice(link + 4, ndims, &field)?
        .iter()
        .map(|&d| usize::from(d))
        .collect();
    let data_offset = link + 4 + ndims;
    // Up to 255 dimensions of up to 255 each: the product can overflow.
    let count = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    let size = count.and_then(|c| c.checked_mul(usize::from(kind.unsigned_abs())));
    let (Some(count), Some(size)) = (count, size) else {
        return Err(bytes.err(link + 3, &field, format!("dimensions {dims:?} overflow")));
    };
    if data_offset.checked_add(size).is_none_or(|end| end > bound) {
        return Err(bytes.err(
            data_offset,
            &field,
            format!("{size} bytes of values run past byte {bound}: truncated or corrupt"),
        ));
    }
    Ok(Param {
        group: String::new(),
        name,
        kind,
        dims,
        data_offset,
        count,
    })
}

/// Bytes as text, one char per byte (C3D predates UTF-8; Latin-1 never fails).
fn latin1(b: &[u8]) -> String {
    b.iter().map(|&c| char::from(c)).collect()
}

/// Metres per unit of a length unit name (`POINT:UNITS`).
fn metres_per(units: &str) -> Option<f64> {
    match units.trim().to_ascii_lowercase().as_str() {
        "mm" => Some(1e-3),
        "cm" => Some(1e-2),
        "dm" => Some(1e-1),
        "m" => Some(1.0),
        _ => None,
    }
}

/// Metres per length unit of a moment unit name (`Nmm`, `N.mm`, `N·m`, …), if it names one.
fn moment_metres_per(units: &str) -> Option<f64> {
    let u: String = units
        .chars()
        .filter(|c| !matches!(c, '.' | '·' | '*' | ' ' | '-'))
        .collect::<String>()
        .to_ascii_lowercase();
    let length = u.strip_prefix('n')?;
    metres_per(length)
}

/// A length vector in m, printed in mm for notes.
fn mm(v: Vec3) -> String {
    format!("({:.1}, {:.1}, {:.1})", v[0] * 1e3, v[1] * 1e3, v[2] * 1e3)
}

/// A plate's frame: surface centre and axes in the lab (m), half extents along its axes.
#[derive(Debug, Clone, Copy)]
struct PlateFrame {
    centre_m: Vec3,
    /// Plate x, y, z axes, as lab vectors.
    axes: [Vec3; 3],
    half_x_m: f64,
    half_y_m: f64,
}

impl PlateFrame {
    /// From corners in C3D order (C3D spec, "FORCE_PLATFORM:CORNERS"). Both edges along each
    /// axis are averaged, and y is re-orthogonalised against x.
    fn from_corners(c: &[Vec3; 4]) -> Option<Self> {
        let centre_m = scale(add(add(c[0], c[1]), add(c[2], c[3])), 0.25);
        let x = unit(add(sub(c[0], c[1]), sub(c[3], c[2])))?;
        let y_raw = add(sub(c[0], c[3]), sub(c[1], c[2]));
        let z = unit(cross(x, y_raw))?;
        let y = cross(z, x);
        let half = |axis: Vec3| {
            c.iter()
                .map(|p| dot(sub(*p, centre_m), axis).abs())
                .fold(0.0, f64::max)
        };
        Some(PlateFrame {
            centre_m,
            axes: [x, y, z],
            half_x_m: half(x),
            half_y_m: half(y),
        })
    }

    fn rotate(&self, v: Vec3) -> Vec3 {
        add(
            add(scale(self.axes[0], v[0]), scale(self.axes[1], v[1])),
            scale(self.axes[2], v[2]),
        )
    }

    /// Vertical (lab Z) component of a plate-frame vector.
    fn vertical(&self, v: Vec3) -> f64 {
        self.rotate(v)[2]
    }
}

/// One analog sample of one plate, in the plate frame and SI units.
#[derive(Debug, Clone, Copy)]
enum Wrench {
    /// Types 2, 3, 4: force on the plate, N, and moment about the sensor origin, N·m.
    AtOrigin { force: Vec3, moment: Vec3 },
    /// Type 1: force, N; COP relative to the surface centre, m; free moment, N·m.
    Direct { force: Vec3, cop: Vec3, tz: f64 },
}

/// COP (relative to the surface centre, plate frame) and free moment about the plate z axis,
/// from the force and the moment about the surface centre (derivation in the module doc).
/// Unloaded (|Fz| < [`UNLOADED_FZ_N`]): the centre, and the moment about it.
fn cop_and_free_moment(force: Vec3, moment_centre: Vec3) -> (Vec3, f64) {
    let [fx, fy, fz] = force;
    if fz.abs() < UNLOADED_FZ_N || !fz.is_finite() {
        return ([0.0; 3], moment_centre[2]);
    }
    let cx = -moment_centre[1] / fz;
    let cy = moment_centre[0] / fz;
    ([cx, cy, 0.0], moment_centre[2] - cx * fy + cy * fx)
}

/// Plate-frame COP and free moment of every sample, using `r` as the vector from the sensor
/// origin to the surface centre (plate frame, m): M_centre = M_origin − r × F.
fn solve(wrenches: &[Wrench], r: Vec3) -> Vec<(Vec3, Vec3, f64)> {
    wrenches
        .iter()
        .map(|w| match *w {
            Wrench::AtOrigin { force, moment } => {
                let (cop, tz) = cop_and_free_moment(force, sub(moment, cross(r, force)));
                (force, cop, tz)
            }
            Wrench::Direct { force, cop, tz } => {
                let cop = if force[2].abs() < UNLOADED_FZ_N {
                    [0.0; 3]
                } else {
                    cop
                };
                (force, cop, tz)
            }
        })
        .collect()
}

/// Fraction of loaded samples whose COP lies on the plate, and how many samples were loaded.
fn inside_fraction(frame: &PlateFrame, solved: &[(Vec3, Vec3, f64)]) -> (f64, usize) {
    let loaded: Vec<&Vec3> = solved
        .iter()
        .filter(|(f, _, _)| f[2].abs() >= UNLOADED_FZ_N)
        .map(|(_, c, _)| c)
        .collect();
    let inside = loaded
        .iter()
        .filter(|c| c[0].abs() <= frame.half_x_m && c[1].abs() <= frame.half_y_m)
        .count();
    (inside as f64 / loaded.len().max(1) as f64, loaded.len())
}

/// The header words genu uses (C3D spec, "The Header Section"): 1-based word n is at byte
/// 2(n−1).
#[derive(Debug, Clone, Copy)]
struct Header {
    points: usize,
    analog_per_frame: usize,
    first_frame: usize,
    last_frame: usize,
    scale: f64,
    data_block: usize,
    samples_per_frame: usize,
    rate_hz: f64,
}

impl Header {
    fn read(b: &Bytes<'_>) -> Result<Self, ReadError> {
        b.slice(0, BLOCK, "header")?;
        Ok(Header {
            points: usize::from(b.u16(2, "header: number of points")?),
            analog_per_frame: usize::from(b.u16(4, "header: analog values per frame")?),
            first_frame: usize::from(b.u16(6, "header: first frame")?),
            last_frame: usize::from(b.u16(8, "header: last frame")?),
            scale: f64::from(b.f32(12, "header: scale factor")?),
            data_block: usize::from(b.u16(16, "header: data start block")?),
            samples_per_frame: usize::from(b.u16(18, "header: analog samples per frame")?),
            rate_hz: f64::from(b.f32(20, "header: frame rate")?),
        })
    }
}

/// Finds the parameter section and its processor type (header byte 0 is the section's
/// 1-based block number, byte 1 the C3D key 0x50; the processor is byte 4 of the section).
fn open<'a>(data: &'a [u8], origin: &'a str) -> Result<(Bytes<'a>, usize), ReadError> {
    let probe = Bytes {
        data,
        file: origin,
        processor: Processor::Intel,
    };
    let param_block = usize::from(probe.u8(0, "header: parameter block")?);
    let key = probe.u8(1, "header: key")?;
    if key != 0x50 {
        return Err(probe.err(
            1,
            "header: key",
            format!("0x{key:02x}, not 0x50: not a C3D file"),
        ));
    }
    if param_block < 2 {
        return Err(probe.err(
            0,
            "header: parameter block",
            format!("{param_block}: the parameter section must follow the header block"),
        ));
    }
    let param_start = (param_block - 1) * BLOCK;
    let field = "parameter section: processor type";
    let processor = match probe.u8(param_start + 3, field)? {
        84 => Processor::Intel,
        85 => Processor::Dec,
        86 => Processor::Mips,
        p => {
            return Err(probe.err(
                param_start + 3,
                field,
                format!("{p}: expected 84 (Intel), 85 (DEC) or 86 (MIPS)"),
            ));
        }
    };
    Ok((
        Bytes {
            data,
            file: origin,
            processor,
        },
        param_start,
    ))
}

/// Where the data section is and how it is laid out, resolved from header and parameters.
#[derive(Debug, Clone)]
struct Layout {
    data_offset: usize,
    /// 4-byte floats (POINT:SCALE < 0) rather than 16-bit integers.
    float_data: bool,
    /// |POINT:SCALE|: file units per integer step (integer data only).
    point_scale: f64,
    point_rate_hz: f64,
    /// Metres per POINT:UNITS unit.
    units_m: f64,
    labels: Vec<String>,
    /// Per point: the index into `output_groups` of the type list naming it as a model
    /// output, or `None` for a position (a marker).
    point_output: Vec<Option<usize>>,
    /// (type list, unit) of each group of model outputs, e.g. (`ANGLES`, `deg`).
    output_groups: Vec<(String, String)>,
    points: usize,
    first_frame: usize,
    frames: usize,
    channels: usize,
    samples_per_frame: usize,
    analog_rate_hz: f64,
    /// ANALOG:FORMAT UNSIGNED: integer samples (and OFFSETs) are 0..65535.
    unsigned: bool,
    analog_scale: Vec<f64>,
    analog_offset: Vec<f64>,
    gen_scale: f64,
    analog_units: Vec<String>,
    /// ANALOG:LABELS, one per channel (empty names where the file gives fewer).
    analog_labels: Vec<String>,
}

impl Layout {
    fn value_bytes(&self) -> usize {
        if self.float_data { 4 } else { 2 }
    }

    fn frame_bytes(&self) -> usize {
        (4 * self.points + self.channels * self.samples_per_frame) * self.value_bytes()
    }

    fn resolve(
        b: &Bytes<'_>,
        h: &Header,
        params: &Params<'_>,
        notes: &mut Vec<String>,
    ) -> Result<Self, ReadError> {
        let point = PointParams::resolve(b, h, params, notes)?;
        let (first, frames) = frame_range(b, h, params, notes)?;
        let analog = AnalogParams::resolve(b, h, params, point.rate_hz)?;
        Ok(Layout {
            data_offset: h.data_block.saturating_sub(1) * BLOCK,
            float_data: point.scale < 0.0,
            point_scale: point.scale.abs(),
            point_rate_hz: point.rate_hz,
            units_m: point.units_m,
            labels: point.labels,
            point_output: point.point_output,
            output_groups: point.output_groups,
            points: h.points,
            first_frame: first,
            frames,
            channels: analog.channels,
            samples_per_frame: analog.samples_per_frame,
            analog_rate_hz: analog.rate_hz,
            unsigned: analog.unsigned,
            analog_scale: analog.scale,
            analog_offset: analog.offset,
            gen_scale: analog.gen_scale,
            analog_units: analog.units,
            analog_labels: analog.labels,
        })
    }

    /// The file must hold every frame the header announces (c3d.md: c3dio silently loads a
    /// truncated file as a shorter one).
    fn check_complete(&self, b: &Bytes<'_>) -> Result<(), ReadError> {
        let frame_bytes = self.frame_bytes();
        let needed = self
            .frames
            .checked_mul(frame_bytes)
            .and_then(|n| n.checked_add(self.data_offset));
        if needed.is_some_and(|n| n <= b.data.len()) {
            return Ok(());
        }
        let whole = b.data.len().saturating_sub(self.data_offset) / frame_bytes.max(1);
        Err(b.err(
            self.data_offset + whole * frame_bytes,
            "data section",
            format!(
                "the header says {} frames (first {}, last {}) of {frame_bytes} bytes from byte {}, but the file \
                 ends at byte {} after {whole} whole frames: truncated",
                self.frames,
                self.first_frame,
                self.first_frame + self.frames - 1,
                self.data_offset,
                b.data.len()
            ),
        ))
    }

    /// Time of the first frame: frame numbers count from 1 at t = 0 (Vicon, Visual3D).
    fn t0_s(&self) -> f64 {
        self.first_frame.saturating_sub(1) as f64 / self.point_rate_hz
    }
}

/// Where a parameter's data is, for an error about it; the parameter section's start when
/// it is missing.
fn param_offset(params: &Params<'_>, group: &str, name: &str) -> usize {
    params
        .get(group, name)
        .map_or(params.section_offset, |p| p.data_offset)
}

/// The POINT group, resolved against the header.
struct PointParams {
    /// POINT:SCALE (negative for float data).
    scale: f64,
    rate_hz: f64,
    /// Metres per POINT:UNITS unit.
    units_m: f64,
    labels: Vec<String>,
    /// As [`Layout::point_output`].
    point_output: Vec<Option<usize>>,
    /// As [`Layout::output_groups`].
    output_groups: Vec<(String, String)>,
}

impl PointParams {
    fn resolve(
        b: &Bytes<'_>,
        h: &Header,
        params: &Params<'_>,
        notes: &mut Vec<String>,
    ) -> Result<Self, ReadError> {
        let at = |group: &str, name: &str| param_offset(params, group, name);
        if let Some((used, off)) = params.scalar_int("POINT", "USED")?
            && usize::try_from(used).ok() != Some(h.points)
        {
            let msg = format!("{used}, but header word 2 says {} points", h.points);
            return Err(b.err(off, "POINT:USED", msg));
        }
        let scale = params
            .scalar_f64("POINT", "SCALE")?
            .map_or(h.scale, |(s, _)| s);
        let point_rate_hz = params
            .scalar_f64("POINT", "RATE")?
            .map_or(h.rate_hz, |(r, _)| r);
        if !(point_rate_hz.is_finite() && point_rate_hz > 0.0) {
            let msg = format!("{point_rate_hz} Hz is not a positive rate");
            return Err(b.err(at("POINT", "RATE"), "POINT:RATE", msg));
        }
        let units_m = match params.get("POINT", "UNITS") {
            Some(p) => {
                let u = params.strings(p)?.into_iter().next().unwrap_or_default();
                metres_per(&u).ok_or_else(|| {
                    b.err(
                        p.data_offset,
                        "POINT:UNITS",
                        format!("unknown length unit `{u}`"),
                    )
                })?
            }
            None => {
                notes.push("POINT:UNITS is missing: positions taken to be in mm.".to_owned());
                1e-3
            }
        };
        let mut labels = params
            .concat("POINT", "LABELS", Params::strings)?
            .unwrap_or_default();
        if labels.len() < h.points {
            let msg = format!("{} labels for {} points", labels.len(), h.points);
            return Err(b.err(at("POINT", "LABELS"), "POINT:LABELS", msg));
        }
        labels.truncate(h.points);
        let (point_output, output_groups) = model_output_groups(params, &labels)?;

        Ok(PointParams {
            scale,
            rate_hz: point_rate_hz,
            units_m,
            labels,
            point_output,
            output_groups,
        })
    }
}

/// The first frame and the number of frames: the header's first/last frame, or
/// TRIAL:ACTUAL_*_FIELD (two 16-bit words, low then high) when the header's 16-bit last frame
/// has saturated at 65535.
fn frame_range(
    b: &Bytes<'_>,
    h: &Header,
    params: &Params<'_>,
    notes: &mut Vec<String>,
) -> Result<(usize, usize), ReadError> {
    let (mut first, mut last) = (h.first_frame, h.last_frame);
    if h.last_frame == usize::from(u16::MAX)
        && let Some(s) = params.get("TRIAL", "ACTUAL_START_FIELD")
        && let Some(e) = params.get("TRIAL", "ACTUAL_END_FIELD")
    {
        let word = |p: &Param| -> Result<usize, ReadError> {
            let w = params.ints(p, true)?;
            let part = |i: usize| usize::try_from(w.get(i).copied().unwrap_or(0)).unwrap_or(0);
            Ok(part(0) + 65536 * part(1))
        };
        (first, last) = (word(s)?, word(e)?);
    }
    let Some(frames) = last.checked_sub(first).and_then(|d| d.checked_add(1)) else {
        let msg = format!("last frame {last} is before first frame {first}");
        return Err(b.err(8, "header: last frame", msg));
    };
    if let Some(p) = params.get("POINT", "FRAMES")
        && let Some(&f) = params.ints(p, true)?.first()
        && usize::try_from(f).ok() != Some(frames)
        && frames < 65536
    {
        notes.push(format!(
            "POINT:FRAMES says {f} frames, the header {frames}; the header is used."
        ));
    }

    Ok((first, frames))
}

/// The ANALOG group, resolved against the header and the point rate.
struct AnalogParams {
    channels: usize,
    samples_per_frame: usize,
    rate_hz: f64,
    /// ANALOG:FORMAT UNSIGNED.
    unsigned: bool,
    scale: Vec<f64>,
    offset: Vec<f64>,
    gen_scale: f64,
    units: Vec<String>,
    labels: Vec<String>,
}

impl AnalogParams {
    fn resolve(
        b: &Bytes<'_>,
        h: &Header,
        params: &Params<'_>,
        point_rate_hz: f64,
    ) -> Result<Self, ReadError> {
        let at = |group: &str, name: &str| param_offset(params, group, name);
        let channels = match params.scalar_int("ANALOG", "USED")? {
            Some((u, off)) => usize::try_from(u)
                .map_err(|_| b.err(off, "ANALOG:USED", format!("{u} channels")))?,
            None => 0,
        };
        let samples_per_frame = h.analog_per_frame.checked_div(channels).unwrap_or(0);
        if channels * samples_per_frame != h.analog_per_frame
            || (channels > 0
                && h.samples_per_frame != 0
                && h.samples_per_frame != samples_per_frame)
        {
            let msg = format!(
                "{channels} channels do not divide the header's {} analog values per frame ({} samples per frame)",
                h.analog_per_frame, h.samples_per_frame
            );
            return Err(b.err(at("ANALOG", "USED"), "ANALOG:USED", msg));
        }
        if 4 * h.points + h.analog_per_frame == 0 {
            return Err(b.err(
                2,
                "header: number of points",
                "the file holds no points and no analog channels",
            ));
        }
        let analog_rate_hz = if channels == 0 {
            0.0
        } else {
            let expected = point_rate_hz * samples_per_frame as f64;
            match params.scalar_f64("ANALOG", "RATE")? {
                Some((r, off)) if !r.is_finite() || (r - expected).abs() > 1e-3 * expected => {
                    let msg =
                        format!("{r} Hz is not POINT:RATE × samples per frame = {expected} Hz");
                    return Err(b.err(off, "ANALOG:RATE", msg));
                }
                Some((r, _)) => r,
                None => expected,
            }
        };
        let unsigned = match params.get("ANALOG", "FORMAT") {
            Some(p) => params
                .strings(p)?
                .first()
                .is_some_and(|f| f.eq_ignore_ascii_case("UNSIGNED")),
            None => false,
        };
        let analog_scale = per_channel(b, params, "SCALE", channels, unsigned)?;
        let analog_offset = per_channel(b, params, "OFFSET", channels, unsigned)?;
        let gen_scale = match params.scalar_f64("ANALOG", "GEN_SCALE")? {
            Some((g, _)) => g,
            None if channels == 0 => 1.0,
            None => return Err(params.missing("ANALOG", "GEN_SCALE")),
        };
        let analog_units = params
            .concat("ANALOG", "UNITS", Params::strings)?
            .unwrap_or_default();
        let mut analog_labels = params
            .concat("ANALOG", "LABELS", Params::strings)?
            .unwrap_or_default();
        analog_labels.resize(channels, String::new());

        Ok(AnalogParams {
            channels,
            samples_per_frame,
            rate_hz: analog_rate_hz,
            unsigned,
            scale: analog_scale,
            offset: analog_offset,
            gen_scale,
            units: analog_units,
            labels: analog_labels,
        })
    }
}

/// ANALOG:SCALE or ANALOG:OFFSET, one value per channel (the OFFSETs as integers, unsigned
/// under ANALOG:FORMAT UNSIGNED), read across the group's continuation parameters.
fn per_channel(
    b: &Bytes<'_>,
    params: &Params<'_>,
    name: &str,
    channels: usize,
    unsigned: bool,
) -> Result<Vec<f64>, ReadError> {
    let at = |group: &str, name: &str| param_offset(params, group, name);
    let read = |ps: &Params<'_>, p: &Param| {
        if name == "OFFSET" {
            Ok(ps
                .ints(p, unsigned)?
                .into_iter()
                .map(|v| v as f64)
                .collect())
        } else {
            ps.floats(p)
        }
    };
    match params.concat("ANALOG", name, read)? {
        Some(v) if v.len() >= channels => Ok(v),
        Some(v) => {
            let msg = format!("{} values for {channels} channels", v.len());
            Err(b.err(at("ANALOG", name), &format!("ANALOG:{name}"), msg))
        }
        None if channels == 0 => Ok(Vec::new()),
        None => Err(params.missing("ANALOG", name)),
    }
}

/// The type lists a file may name model outputs in when it has no `POINT:TYPE_GROUPS`, with
/// the prefix of their unit parameter (C3D User Guide, "POINT:TYPE_GROUPS"; Vicon Nexus
/// writes the first four).
const DEFAULT_TYPE_GROUPS: [(&str, &str); 5] = [
    ("ANGLES", "ANGLE"),
    ("FORCES", "FORCE"),
    ("MOMENTS", "MOMENT"),
    ("POWERS", "POWER"),
    ("SCALARS", "SCALAR"),
];

/// Which points are model outputs: `POINT:TYPE_GROUPS` holds pairs (type list, unit prefix),
/// e.g. (`ANGLES`, `ANGLE`): `POINT:ANGLES` names the points, `POINT:ANGLE_UNITS` their
/// unit. Without it, the standard lists are looked for. A listed label that no point has is
/// ignored; a point in two lists takes the first.
#[allow(clippy::type_complexity)]
fn model_output_groups(
    params: &Params<'_>,
    labels: &[String],
) -> Result<(Vec<Option<usize>>, Vec<(String, String)>), ReadError> {
    let pairs: Vec<(String, String)> = match params.get("POINT", "TYPE_GROUPS") {
        Some(p) => params
            .strings(p)?
            .chunks_exact(2)
            .map(|c| (c[0].to_ascii_uppercase(), c[1].to_ascii_uppercase()))
            .collect(),
        None => DEFAULT_TYPE_GROUPS
            .iter()
            .map(|(l, u)| (l.to_string(), u.to_string()))
            .collect(),
    };
    let mut point_output = vec![None; labels.len()];
    let mut groups = Vec::new();
    for (list, prefix) in pairs {
        let Some(names) = params.concat("POINT", &list, Params::strings)? else {
            continue;
        };
        let unit = match params.get("POINT", &format!("{prefix}_UNITS")) {
            Some(p) => params.strings(p)?.into_iter().next().unwrap_or_default(),
            None => String::new(),
        };
        let group = groups.len();
        let mut used = false;
        for name in names.iter().filter(|n| !n.is_empty()) {
            for (slot, label) in point_output.iter_mut().zip(labels) {
                if slot.is_none() && label == name {
                    *slot = Some(group);
                    used = true;
                }
            }
        }
        if used {
            groups.push((list, unit));
        }
    }
    Ok((point_output, groups))
}

/// One empty series per model output the layout names, in point order.
fn empty_outputs(l: &Layout) -> Vec<ModelOutput> {
    l.point_output
        .iter()
        .zip(&l.labels)
        .filter_map(|(g, label)| {
            let (group, unit) = l.output_groups.get((*g)?)?;
            Some(ModelOutput {
                label: label.clone(),
                group: group.clone(),
                unit: unit.clone(),
                values: Vec::with_capacity(l.frames),
            })
        })
        .collect()
}

/// The labels of the points that are markers (not model outputs), in point order.
fn marker_labels(l: &Layout) -> Vec<String> {
    l.labels
        .iter()
        .zip(&l.point_output)
        .filter(|(_, g)| g.is_none())
        .map(|(label, _)| label.clone())
        .collect()
}

/// Decodes the data section: markers (m, invalid → NaN), the model outputs (as stored), and
/// scaled analog channels `analog[channel][sample]`. The caller has checked that every frame
/// is present.
fn read_frames(b: &Bytes<'_>, l: &Layout) -> (MarkerData, Vec<ModelOutput>, Vec<Vec<f64>>) {
    let vb = l.value_bytes();
    let value = |offset: usize, unsigned: bool| -> f64 {
        // In range: `Layout::check_complete` passed. `get` keeps that an assumption that fails
        // soft (NaN) rather than a panic.
        match b.data.get(offset..offset + vb) {
            Some(&[b0, b1, b2, b3]) => f64::from(decode_f32(b.processor, [b0, b1, b2, b3])),
            Some(&[b0, b1]) if unsigned => f64::from(decode_u16(b.processor, [b0, b1])),
            Some(&[b0, b1]) => f64::from(decode_u16(b.processor, [b0, b1]) as i16),
            _ => f64::NAN,
        }
    };
    let t0 = l.t0_s();
    let mut frames = Vec::with_capacity(l.frames);
    let mut time_s = Vec::with_capacity(l.frames);
    let samples = l.frames * l.samples_per_frame;
    let mut analog = vec![Vec::with_capacity(samples); l.channels];
    let mut outputs = empty_outputs(l);
    let marker_labels = marker_labels(l);
    for f in 0..l.frames {
        let start = l.data_offset + f * l.frame_bytes();
        time_s.push(t0 + f as f64 / l.point_rate_hz);
        let mut points = Vec::with_capacity(marker_labels.len());
        let mut next_output = outputs.iter_mut();
        for p in 0..l.points {
            let at = start + p * 4 * vb;
            let mut xyz = [
                value(at, false),
                value(at + vb, false),
                value(at + 2 * vb, false),
            ];
            let residual = value(at + 3 * vb, false);
            if !l.float_data {
                xyz = xyz.map(|v| v * l.point_scale);
            }
            if l.point_output.get(p).copied().flatten().is_some() {
                // A model output: an angle or a moment of exactly 0 is a value, so only the
                // residual and finiteness mark it invalid.
                if let Some(o) = next_output.next() {
                    let invalid = residual < 0.0 || xyz.iter().any(|v| !v.is_finite());
                    o.values.push(if invalid { [f64::NAN; 3] } else { xyz });
                }
                continue;
            }
            // Residual < 0 marks an invalid point (C3D spec, "3D Point Residuals"); an all-zero
            // point is how many writers mark a gap too.
            let missing = residual < 0.0
                || xyz.iter().any(|v| !v.is_finite())
                || xyz.iter().all(|&v| v == 0.0);
            points.push(if missing {
                [f64::NAN; 3]
            } else {
                xyz.map(|v| v * l.units_m)
            });
        }
        frames.push(points);
        // Analog: sample by sample, channel by channel within a sample (C3D spec, "Analog
        // Data Storage"), scaled as (raw − OFFSET)·SCALE·GEN_SCALE ("ANALOG:SCALE").
        let analog_start = start + 4 * l.points * vb;
        for s in 0..l.samples_per_frame {
            for (c, channel) in analog.iter_mut().enumerate() {
                let raw = value(
                    analog_start + (s * l.channels + c) * vb,
                    l.unsigned && !l.float_data,
                );
                channel.push((raw - l.analog_offset[c]) * l.analog_scale[c] * l.gen_scale);
            }
        }
    }
    let markers = MarkerData {
        rate_hz: l.point_rate_hz,
        time_s,
        labels: marker_labels,
        frames,
    };
    (markers, outputs, analog)
}

/// One plate's parameters, resolved to SI and the lab frame.
#[derive(Debug, Clone)]
struct PlateSetup {
    /// 1-based plate number, for notes and errors.
    number: usize,
    kind: i64,
    /// 0-based analog channel of each plate channel (6, or 8 for type 3).
    channels: Vec<usize>,
    corners_m: [Vec3; 4],
    frame: PlateFrame,
    /// ORIGIN, m, plate frame (types 2, 4: sensor origin → surface centre; type 3: a, b, az0).
    origin_m: Vec3,
    /// Type 4: 6×6 calibration matrix, `cal[row][col]`.
    cal: Option<[[f64; 6]; 6]>,
    /// Metres per length unit of the moment (and type-1 Tz) channels.
    moment_m: f64,
    /// Metres per unit of the type-1 COP channels.
    cop_m: f64,
}

/// Reads the FORCE_PLATFORM group (C3D spec, "The FORCE_PLATFORM group"). Empty when the file
/// has no plates.
fn plate_setups(
    b: &Bytes<'_>,
    params: &Params<'_>,
    l: &Layout,
) -> Result<Vec<PlateSetup>, ReadError> {
    let n_plates = match params.scalar_int("FORCE_PLATFORM", "USED")? {
        Some((u, off)) => usize::try_from(u)
            .map_err(|_| b.err(off, "FORCE_PLATFORM:USED", format!("{u} plates")))?,
        None => 0,
    };
    if n_plates == 0 {
        return Ok(Vec::new());
    }
    let group = PlatformGroup::read(b, params, n_plates)?;
    (0..n_plates)
        .map(|i| group.plate_setup(i, b, params, l))
        .collect()
}

/// The FORCE_PLATFORM parameters every plate needs (TYPE, CORNERS, ORIGIN, CHANNEL), kept with
/// their values so that an error about a plate can point at its parameter.
struct PlatformGroup<'p> {
    type_p: &'p Param,
    types: Vec<i64>,
    corners_p: &'p Param,
    corners: Vec<f64>,
    origins: Vec<f64>,
    channel_p: &'p Param,
    channels: Vec<i64>,
    /// CHANNEL's first dimension: the channel slots each plate has.
    channel_rows: usize,
}

impl<'p> PlatformGroup<'p> {
    /// Reads the group and checks that TYPE, CORNERS and ORIGIN hold an entry for each of the
    /// `n_plates` plates (CHANNEL is checked plate by plate, as its rows depend on the type).
    fn read(
        b: &Bytes<'_>,
        params: &'p Params<'_>,
        n_plates: usize,
    ) -> Result<PlatformGroup<'p>, ReadError> {
        let need = |name: &str| {
            params
                .get("FORCE_PLATFORM", name)
                .ok_or_else(|| params.missing("FORCE_PLATFORM", name))
        };
        let type_p = need("TYPE")?;
        let types = params.ints(type_p, false)?;
        let corners_p = need("CORNERS")?;
        let corners = params.floats(corners_p)?;
        let origin_p = need("ORIGIN")?;
        let origins = params.floats(origin_p)?;
        let channel_p = need("CHANNEL")?;
        let channels = params.ints(channel_p, false)?;
        let channel_rows = channel_p.dims.first().copied().unwrap_or(0);
        if types.len() < n_plates {
            let msg = format!("{} entries for {n_plates} plates", types.len());
            return Err(type_p.err(b, msg));
        }
        if corners.len() < 12 * n_plates {
            let msg = format!("{} values for {n_plates} plates × 12", corners.len());
            return Err(corners_p.err(b, msg));
        }
        if origins.len() < 3 * n_plates {
            let msg = format!("{} values for {n_plates} plates × 3", origins.len());
            return Err(origin_p.err(b, msg));
        }
        Ok(PlatformGroup {
            type_p,
            types,
            corners_p,
            corners,
            origins,
            channel_p,
            channels,
            channel_rows,
        })
    }

    /// The setup of plate `i` (0-based): its channels, surface frame, ORIGIN, calibration
    /// matrix (type 4) and the length units of its channels.
    fn plate_setup(
        &self,
        i: usize,
        b: &Bytes<'_>,
        params: &Params<'_>,
        l: &Layout,
    ) -> Result<PlateSetup, ReadError> {
        let number = i + 1;
        let kind = self.types[i];
        let chans = self.plate_channels(i, b, l)?;
        let corner = |k: usize| -> Vec3 {
            let at = 12 * i + 3 * k;
            [self.corners[at], self.corners[at + 1], self.corners[at + 2]].map(|v| v * l.units_m)
        };
        let corners_m = [corner(0), corner(1), corner(2), corner(3)];
        let frame = PlateFrame::from_corners(&corners_m).ok_or_else(|| {
            let msg = format!("plate {number}: corners {corners_m:?} m do not span a plane");
            self.corners_p.err(b, msg)
        })?;
        let o = &self.origins;
        let origin_m = [o[3 * i], o[3 * i + 1], o[3 * i + 2]].map(|v| v * l.units_m);
        let cal = if kind == 4 {
            Some(cal_matrix(b, params, i)?)
        } else {
            None
        };
        // Length units of the channels: ANALOG:UNITS when it names one (`Nmm`, `Nm`, `mm`),
        // else POINT:UNITS, which the C3D spec requires them to share.
        let unit_of = |k: usize, parse: fn(&str) -> Option<f64>| {
            l.analog_units
                .get(chans[k])
                .and_then(|u| parse(u))
                .unwrap_or(l.units_m)
        };
        let moment_m = match kind {
            1 => unit_of(5, moment_metres_per),
            3 => 1.0, // Computed from N and ORIGIN (already in m).
            _ => unit_of(3, moment_metres_per),
        };
        let cop_m = if kind == 1 {
            unit_of(3, metres_per)
        } else {
            1.0
        };
        Ok(PlateSetup {
            number,
            kind,
            channels: chans,
            corners_m,
            frame,
            origin_m,
            cal,
            moment_m,
            cop_m,
        })
    }

    /// The 0-based analog channel of each of plate `i`'s channels: 6 for types 1, 2 and 4, 8
    /// for type 3 (any other type is refused), each one of the file's analog channels.
    fn plate_channels(&self, i: usize, b: &Bytes<'_>, l: &Layout) -> Result<Vec<usize>, ReadError> {
        let number = i + 1;
        let kind = self.types[i];
        let n_ch = match kind {
            1 | 2 | 4 => 6,
            3 => 8,
            _ => {
                let msg = format!("plate {number} is type {kind}; genu reads types 1, 2, 3 and 4");
                return Err(self.type_p.err(b, msg));
            }
        };
        let rows = self.channel_rows;
        if rows < n_ch || self.channels.len() < rows * (i + 1) {
            let msg = format!(
                "plate {number} (type {kind}) needs {n_ch} channels; the parameter is {:?}",
                self.channel_p.dims
            );
            return Err(self.channel_p.err(b, msg));
        }
        let mut chans = Vec::with_capacity(n_ch);
        for k in 0..n_ch {
            let c = self.channels[i * rows + k];
            match usize::try_from(c) {
                Ok(c) if (1..=l.channels).contains(&c) => chans.push(c - 1),
                _ => {
                    let msg = format!(
                        "plate {number} channel {} is {c}, not an analog channel 1..={}",
                        k + 1,
                        l.channels
                    );
                    return Err(self.channel_p.err(b, msg));
                }
            }
        }
        Ok(chans)
    }
}

/// Plate `i`'s 6×6 calibration matrix (type 4), `cal[row][col]`, from FORCE_PLATFORM:CAL_MATRIX.
fn cal_matrix(b: &Bytes<'_>, params: &Params<'_>, i: usize) -> Result<[[f64; 6]; 6], ReadError> {
    let p = params
        .get("FORCE_PLATFORM", "CAL_MATRIX")
        .ok_or_else(|| params.missing("FORCE_PLATFORM", "CAL_MATRIX"))?;
    let vals = params.floats(p)?;
    if p.dims.len() < 2 || p.dims[0] * p.dims[1] != 36 || vals.len() < 36 * (i + 1) {
        let msg = format!(
            "plate {} (type 4) needs a 6×6 matrix; the parameter is {:?}",
            i + 1,
            p.dims
        );
        return Err(p.err(b, msg));
    }
    // Column order (C3D spec, "FORCE_PLATFORM:CAL_MATRIX": CAL_MATRIX(6,1,1) is the last
    // element of the first column): element (row, col) of plate i is 36·i + 6·col + row.
    let mut m = [[0.0; 6]; 6];
    for (row, mrow) in m.iter_mut().enumerate() {
        for (col, x) in mrow.iter_mut().enumerate() {
            *x = vals[36 * i + 6 * col + row];
        }
    }
    Ok(m)
}

/// The FORCE_PLATFORM:ZERO baseline window as analog sample indices, if it names a valid frame
/// range ((0, 0), or last < first, means no baseline removal).
fn zero_window(params: &Params<'_>, l: &Layout) -> Result<Option<(usize, usize)>, ReadError> {
    let Some(p) = params.get("FORCE_PLATFORM", "ZERO") else {
        return Ok(None);
    };
    let z = params.ints(p, false)?;
    Ok(match z.as_slice() {
        [a, e, ..] if *a >= 1 && a <= e && usize::try_from(*e).is_ok_and(|e| e <= l.frames) => {
            Some((
                (*a as usize - 1) * l.samples_per_frame,
                *e as usize * l.samples_per_frame,
            ))
        }
        _ => None,
    })
}

/// Plate-frame wrenches of one plate, in N and N·m, after baseline removal and (type 4)
/// calibration.
fn wrenches(
    s: &PlateSetup,
    analog: &[Vec<f64>],
    zero: Option<(usize, usize)>,
    notes: &mut Vec<String>,
) -> Vec<Wrench> {
    let n = analog.first().map_or(0, Vec::len);
    let mut baseline = [0.0; 8];
    if let Some((a, e)) = zero {
        for (k, &c) in s.channels.iter().enumerate() {
            let window = &analog[c][a..e];
            baseline[k] = window.iter().sum::<f64>() / window.len().max(1) as f64;
        }
    }
    let calibrate = |v: [f64; 6]| match &s.cal {
        Some(m) => m.map(|row| row.iter().zip(&v).map(|(a, b)| a * b).sum()),
        None => v,
    };
    let wrench = |v: [f64; 8]| match s.kind {
        1 => Wrench::Direct {
            force: [v[0], v[1], v[2]],
            cop: [v[3] * s.cop_m, v[4] * s.cop_m, 0.0],
            tz: v[5] * s.moment_m,
        },
        3 => {
            // Kistler 8-channel (C3D spec "TYPE-3"; Kistler "Force plate formulae"): a, b
            // are the sensor offsets; moments about the plate centre at sensor height.
            let (a, b) = (s.origin_m[0], s.origin_m[1]);
            Wrench::AtOrigin {
                force: [v[0] + v[1], v[2] + v[3], v[4] + v[5] + v[6] + v[7]],
                moment: [
                    b * (v[4] + v[5] - v[6] - v[7]),
                    a * (-v[4] + v[5] + v[6] - v[7]),
                    b * (-v[0] + v[1]) + a * (v[2] - v[3]),
                ],
            }
        }
        _ => {
            let w = calibrate([v[0], v[1], v[2], v[3], v[4], v[5]]);
            Wrench::AtOrigin {
                force: [w[0], w[1], w[2]],
                moment: [w[3], w[4], w[5]].map(|m| m * s.moment_m),
            }
        }
    };
    if zero.is_some() {
        let fz = match wrench(baseline) {
            Wrench::AtOrigin { force, .. } | Wrench::Direct { force, .. } => force[2],
        };
        notes.push(format!(
            "plate {}: baseline over the FORCE_PLATFORM:ZERO frames removed (its Fz {fz:.1} N).",
            s.number
        ));
    }
    (0..n)
        .map(|j| {
            let mut v = [0.0; 8];
            for (k, &c) in s.channels.iter().enumerate() {
                v[k] = analog[c][j] - baseline[k];
            }
            wrench(v)
        })
        .collect()
}

/// Plate-frame (force, COP, free moment) per sample, with ORIGIN checked and, where the data
/// prove it wrong, corrected.
fn resolve_origin(
    s: &PlateSetup,
    wrenches: &[Wrench],
    notes: &mut Vec<String>,
) -> Vec<(Vec3, Vec3, f64)> {
    let (frame, n) = (&s.frame, s.number);
    let mut r = s.origin_m;
    match s.kind {
        3 => {
            // ORIGIN(3) of a type-3 plate is az0, the depth of the sensor plane: negative for a
            // z-down plate (C3D spec "TYPE-3").
            if frame.vertical([0.0, 0.0, r[2]]) < 0.0 {
                notes.push(format!(
                    "plate {n}: FORCE_PLATFORM:ORIGIN z = {:.1} mm puts the surface below the sensors; its sign was flipped.",
                    r[2] * 1e3
                ));
                r[2] = -r[2];
            }
            solve(wrenches, [0.0, 0.0, r[2]])
        }
        2 | 4 => {
            // The surface centre lies above the sensor origin. When ORIGIN says otherwise its
            // sign is wrong (Visual3D "FP ORIGIN": a positive z is multiplied by −1; ezc3d does
            // the same).
            if frame.vertical(r) < -1e-6 {
                notes.push(format!(
                    "plate {n}: FORCE_PLATFORM:ORIGIN {} mm puts the surface below the sensor origin; negated (Visual3D FP ORIGIN rule).",
                    mm(r)
                ));
                r = r.map(|v| -v);
            }
            let stored = solve(wrenches, r);
            let flat = frame.vertical(r).abs() < 1e-4;
            if !flat || r[0].hypot(r[1]) < 1e-3 {
                return stored;
            }
            // Vicon stores the Bertec treadmill ORIGIN with the wrong sign and, z being 0, the
            // z rule cannot catch it (Visual3D "FP ORIGIN", Bertec treadmills). The data decide:
            // where do the COPs land?
            let flipped = solve(wrenches, [-r[0], -r[1], r[2]]);
            let (in_stored, loaded) = inside_fraction(frame, &stored);
            let (in_flipped, _) = inside_fraction(frame, &flipped);
            if loaded < 10 || in_stored >= 0.5 {
                return stored;
            }
            if in_flipped >= 0.9 {
                notes.push(format!(
                    "plate {n}: with FORCE_PLATFORM:ORIGIN {} mm as stored, {:.1} % of loaded COP samples fall on \
                     the plate; negated, {:.1} %: using the negated ORIGIN (Vicon stores Bertec treadmill ORIGIN with \
                     the wrong sign; Visual3D FP ORIGIN).",
                    mm(r),
                    100.0 * in_stored,
                    100.0 * in_flipped
                ));
                flipped
            } else {
                notes.push(format!(
                    "plate {n}: only {:.1} % of loaded COP samples fall on the plate (negated ORIGIN: {:.1} %); check \
                     FORCE_PLATFORM:ORIGIN and CORNERS.",
                    100.0 * in_stored,
                    100.0 * in_flipped
                ));
                stored
            }
        }
        _ => solve(wrenches, [0.0; 3]),
    }
}

/// To the lab frame, as force on the body.
///
/// The C3D spec's plates measure the action on the plate, to be negated; but writers differ
/// (Vicon Nexus stores its Bertec channels as the reaction: Fz ≈ −body weight in the z-down
/// plate frame). While loaded the body is pushed up on average, so the data decide; a global
/// sign leaves the COP unchanged and flips force and free moment together.
fn to_body(s: &PlateSetup, solved: &[(Vec3, Vec3, f64)], notes: &mut Vec<String>) -> PlateSeries {
    let frame = &s.frame;
    let upward: f64 = solved
        .iter()
        .filter(|(f, _, _)| f[2].abs() >= UNLOADED_FZ_N)
        .map(|(f, _, _)| -frame.vertical(*f))
        .filter(|v| v.is_finite())
        .sum();
    let sign = if upward < 0.0 {
        notes.push(format!(
            "plate {}: its channels hold the force on the body (as stored, the vertical force pushes the body up), \
             not the force on the plate that the C3D spec describes; used without negation.",
            s.number
        ));
        1.0
    } else {
        -1.0
    };
    let mut series = PlateSeries {
        force_n: Vec::with_capacity(solved.len()),
        cop_m: Vec::with_capacity(solved.len()),
        free_moment_nm: Vec::with_capacity(solved.len()),
    };
    for &(force, cop, tz) in solved {
        series.force_n.push(scale(frame.rotate(force), sign));
        series.cop_m.push(add(frame.centre_m, frame.rotate(cop)));
        series
            .free_moment_nm
            .push(sign * frame.vertical([0.0, 0.0, tz]));
    }
    series
}

/// A sanity check, not a correction: a walking or standing free moment is a few N·m (about 1 %
/// of Fz times 1 m). Much more means an Mz channel that does not share the origin of Mx and My,
/// or a wrong ORIGIN.
fn check_free_moment(number: usize, series: &PlateSeries, notes: &mut Vec<String>) {
    let mut loaded: Vec<(f64, f64)> = series
        .force_n
        .iter()
        .zip(&series.free_moment_nm)
        .filter(|(f, t)| f[2] >= 2.0 * UNLOADED_FZ_N && t.is_finite())
        .map(|(f, t)| (f[2], t.abs()))
        .collect();
    if loaded.len() < 10 {
        return;
    }
    let mid = loaded.len() / 2;
    let fz = loaded
        .select_nth_unstable_by(mid, |a, b| a.0.total_cmp(&b.0))
        .1
        .0;
    let tz = loaded
        .select_nth_unstable_by(mid, |a, b| a.1.total_cmp(&b.1))
        .1
        .1;
    if tz > 0.015 * fz {
        notes.push(format!(
            "plate {number}: median |free moment| {tz:.1} N·m under a median {fz:.0} N load is implausibly large \
             (expected a few N·m): the file's Mz channel may not share the origin of Mx and My."
        ));
    }
}

/// Parses a whole C3D file from memory. `origin` names the file in error messages.
pub fn parse_c3d(data: &[u8], origin: &str) -> Result<C3dData, ReadError> {
    let mut notes = Vec::new();
    let (b, param_start) = open(data, origin)?;
    let header = Header::read(&b)?;
    let param_blocks = usize::from(b.u8(param_start + 2, "parameter section: block count")?);
    let param_block = param_start / BLOCK + 1;
    if header.data_block <= param_block {
        let msg = format!(
            "{}: the data section must follow the parameter section (block {param_block})",
            header.data_block
        );
        return Err(b.err(16, "header: data start block", msg));
    }
    let declared_end = param_start + param_blocks.max(1) * BLOCK;
    if declared_end > data.len() {
        let msg = format!(
            "{param_blocks} blocks end at byte {declared_end}, past the end of the file ({}): truncated",
            data.len()
        );
        return Err(b.err(param_start + 2, "parameter section: block count", msg));
    }
    let data_offset = (header.data_block - 1) * BLOCK;
    let params = Params::parse(&b, param_start, data_offset.min(data.len()))?;
    let layout = Layout::resolve(&b, &header, &params, &mut notes)?;
    layout.check_complete(&b)?;
    let setups = plate_setups(&b, &params, &layout)?;
    let zero = zero_window(&params, &layout)?;

    let (markers, model_outputs, analog) = read_frames(&b, &layout);
    let mut plates = Vec::with_capacity(setups.len());
    for s in &setups {
        let w = wrenches(s, &analog, zero, &mut notes);
        let solved = resolve_origin(s, &w, &mut notes);
        let series = to_body(s, &solved, &mut notes);
        check_free_moment(s.number, &series, &mut notes);
        plates.push(series);
    }
    let t0 = layout.t0_s();
    let n_samples = layout.frames * layout.samples_per_frame;
    let time_s = (0..n_samples)
        .map(|i| t0 + i as f64 / layout.analog_rate_hz)
        .collect();
    let analog = analog
        .into_iter()
        .enumerate()
        .map(|(c, samples)| AnalogChannel {
            label: layout.analog_labels[c].trim().to_string(),
            unit: layout
                .analog_units
                .get(c)
                .map_or("", |u| u.trim())
                .to_string(),
            samples,
        })
        .collect();
    Ok(C3dData {
        analog,
        markers,
        forces: ForceData {
            rate_hz: layout.analog_rate_hz,
            time_s,
            plates,
        },
        analog_rate_hz: layout.analog_rate_hz,
        plate_corners_m: setups.iter().map(|s| s.corners_m).collect(),
        notes,
        model_outputs,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn dec_floats_decode() {
        // 1.0 in VAX F-float is 0x4080 0x0000 (word order), little-endian bytes 80 40 00 00.
        assert_eq!(decode_f32(Processor::Dec, [0x80, 0x40, 0x00, 0x00]), 1.0);
        assert_eq!(decode_f32(Processor::Mips, 1.5f32.to_be_bytes()), 1.5);
    }

    #[test]
    fn cop_of_a_point_load() {
        // 100 N straight down onto a z-down plate at (0.1, −0.2) from the centre: in plate
        // coordinates F = (0, 0, 100) and M = c × F.
        let f = [0.0, 0.0, 100.0];
        let c = [0.1, -0.2, 0.0];
        let (cop, tz) = cop_and_free_moment(f, add(cross(c, f), [0.0, 0.0, 3.0]));
        assert!((cop[0] - 0.1).abs() < 1e-12 && (cop[1] + 0.2).abs() < 1e-12);
        assert!((tz - 3.0).abs() < 1e-12);
    }

    #[test]
    fn rejects_non_c3d() {
        let e = parse_c3d(b"hello", "x.c3d").unwrap_err().to_string();
        assert!(e.starts_with("x.c3d: byte 1: header: key"), "{e}");
    }

    // --- A minimal C3D writer, so every plate type, number format and processor is tested
    // --- against values computed here independently.

    enum Val {
        Int(Vec<i16>),
        Float(Vec<f32>),
        Text(Vec<&'static str>),
    }

    fn enc_u16(p: Processor, v: u16) -> [u8; 2] {
        match p {
            Processor::Mips => v.to_be_bytes(),
            _ => v.to_le_bytes(),
        }
    }

    fn enc_f32(p: Processor, v: f32) -> [u8; 4] {
        match p {
            Processor::Intel => v.to_le_bytes(),
            Processor::Mips => v.to_be_bytes(),
            Processor::Dec => {
                let c = (v * 4.0).to_le_bytes();
                [c[2], c[3], c[0], c[1]]
            }
        }
    }

    struct Synth {
        processor: Processor,
        /// POINT:SCALE; negative means float data.
        scale: f32,
        points: usize,
        channels: usize,
        samples_per_frame: usize,
        frames: usize,
        params: Vec<(&'static str, &'static str, Vec<u8>, Val)>,
        /// Per frame: 4 values per point, then the analog samples, as written.
        data: Vec<f32>,
    }

    impl Synth {
        fn new(
            processor: Processor,
            scale: f32,
            points: usize,
            channels: usize,
            spf: usize,
            frames: usize,
        ) -> Self {
            let mut s = Synth {
                processor,
                scale,
                points,
                channels,
                samples_per_frame: spf,
                frames,
                params: Vec::new(),
                data: Vec::new(),
            };
            s.param("POINT", "USED", vec![], Val::Int(vec![points as i16]));
            s.param("POINT", "SCALE", vec![], Val::Float(vec![scale]));
            s.param("POINT", "RATE", vec![], Val::Float(vec![100.0]));
            s.param("POINT", "UNITS", vec![2], Val::Text(vec!["mm"]));
            let labels: Vec<&'static str> = ["P1", "P2", "P3"][..points].to_vec();
            s.param("POINT", "LABELS", vec![2, points as u8], Val::Text(labels));
            s.param("ANALOG", "USED", vec![], Val::Int(vec![channels as i16]));
            s.param(
                "ANALOG",
                "RATE",
                vec![],
                Val::Float(vec![100.0 * spf as f32]),
            );
            s.param("ANALOG", "GEN_SCALE", vec![], Val::Float(vec![1.0]));
            s.param(
                "ANALOG",
                "SCALE",
                vec![channels as u8],
                Val::Float(vec![1.0; channels]),
            );
            s.param(
                "ANALOG",
                "OFFSET",
                vec![channels as u8],
                Val::Int(vec![0; channels]),
            );
            s
        }

        fn param(&mut self, g: &'static str, n: &'static str, dims: Vec<u8>, v: Val) {
            self.params.retain(|(pg, pn, _, _)| !(*pg == g && *pn == n));
            self.params.push((g, n, dims, v));
        }

        fn bytes(&self) -> Vec<u8> {
            let p = self.processor;
            let mut groups: Vec<&str> = Vec::new();
            for (g, _, _, _) in &self.params {
                if !groups.contains(g) {
                    groups.push(g);
                }
            }
            let mut sec = vec![1u8, 0x50, 0, 83 + p as u8 + 1];
            for (i, g) in groups.iter().enumerate() {
                sec.extend([g.len() as u8, (-(i as i8 + 1)) as u8]);
                sec.extend(g.as_bytes());
                sec.extend(enc_u16(p, 3));
                sec.push(0);
            }
            for (g, n, dims, v) in &self.params {
                let id = groups.iter().position(|x| x == g).unwrap() as u8 + 1;
                let (kind, data): (i8, Vec<u8>) = match v {
                    Val::Int(x) => (2, x.iter().flat_map(|&v| enc_u16(p, v as u16)).collect()),
                    Val::Float(x) => (4, x.iter().flat_map(|&v| enc_f32(p, v)).collect()),
                    Val::Text(x) => {
                        let len = dims[0] as usize;
                        (
                            -1,
                            x.iter()
                                .flat_map(|t| format!("{t:len$}").into_bytes())
                                .collect(),
                        )
                    }
                };
                sec.extend([n.len() as u8, id]);
                sec.extend(n.as_bytes());
                sec.extend(enc_u16(p, (2 + 1 + 1 + dims.len() + data.len() + 1) as u16));
                sec.extend([kind as u8, dims.len() as u8]);
                sec.extend(dims);
                sec.extend(data);
                sec.push(0);
            }
            sec.extend([0, 0]);
            let blocks = sec.len().div_ceil(512);
            sec[2] = blocks as u8;
            sec.resize(blocks * 512, 0);

            let mut h = vec![0u8; 512];
            h[0] = 2;
            h[1] = 0x50;
            let mut word = |w: usize, v: u16| h[2 * w - 2..2 * w].copy_from_slice(&enc_u16(p, v));
            word(2, self.points as u16);
            word(3, (self.channels * self.samples_per_frame) as u16);
            word(4, 1);
            word(5, self.frames as u16);
            word(9, (2 + blocks) as u16);
            word(10, self.samples_per_frame as u16);
            h[12..16].copy_from_slice(&enc_f32(p, self.scale));
            h[20..24].copy_from_slice(&enc_f32(p, 100.0));
            let mut out = h;
            out.extend(sec);
            for &v in &self.data {
                if self.scale < 0.0 {
                    out.extend(enc_f32(p, v));
                } else {
                    out.extend(enc_u16(p, v as i16 as u16));
                }
            }
            out
        }
    }

    /// Corners (mm) of a 400 × 600 mm plate centred at (1000, 500, 0) whose x axis runs along
    /// lab −X and z points down, as Vicon labs are usually set up.
    fn corners_mm() -> Vec<f32> {
        let (x, y) = (1000.0, 500.0);
        vec![
            x - 200.0,
            y + 300.0,
            0.0,
            x + 200.0,
            y + 300.0,
            0.0,
            x + 200.0,
            y - 300.0,
            0.0,
            x - 200.0,
            y - 300.0,
            0.0,
        ]
    }

    /// In the plate frame: the force on the plate (N), its COP on the surface (mm from the
    /// centre) and the free moment about plate z (N·mm) — and what genu must make of them in
    /// the lab: force on the body, COP (m), free moment about +Z (N·m).
    struct Load {
        force: Vec3,
        cop_mm: Vec3,
        tz_nmm: f64,
    }

    const LOAD: Load = Load {
        force: [30.0, -45.0, 700.0],
        cop_mm: [50.0, -120.0, 0.0],
        tz_nmm: 2500.0,
    };

    fn expect_lab(c: &C3dData, load: &Load, sample: usize) {
        let p = &c.forces.plates[0];
        // Plate axes in the lab: x = −X, y = +Y, z = −Z.
        let [fx, fy, fz] = load.force;
        let want_f = [fx, -fy, fz]; // −R·F
        let want_cop = [
            1.0 - load.cop_mm[0] * 1e-3,
            0.5 + load.cop_mm[1] * 1e-3,
            0.0,
        ];
        for k in 0..3 {
            assert!(
                (p.force_n[sample][k] - want_f[k]).abs() < 1e-3,
                "{:?}",
                p.force_n[sample]
            );
            assert!(
                (p.cop_m[sample][k] - want_cop[k]).abs() < 1e-6,
                "{:?} vs {want_cop:?}",
                p.cop_m[sample]
            );
        }
        assert!(
            (p.free_moment_nm[sample] - load.tz_nmm * 1e-3).abs() < 1e-4,
            "{}",
            p.free_moment_nm[sample]
        );
    }

    /// Type-2 channels (N, N·mm at the sensor origin) for `load` with ORIGIN `r` (mm).
    fn type2_channels(load: &Load, r: Vec3) -> [f64; 6] {
        let m_centre = add(cross(load.cop_mm, load.force), [0.0, 0.0, load.tz_nmm]);
        let m_origin = add(m_centre, cross(r, load.force)); // M_c = M_o − r × F
        let f = load.force;
        [f[0], f[1], f[2], m_origin[0], m_origin[1], m_origin[2]]
    }

    fn plate_params(s: &mut Synth, kind: i16, n_ch: usize, origin: [f32; 3]) {
        s.param("FORCE_PLATFORM", "USED", vec![], Val::Int(vec![1]));
        s.param("FORCE_PLATFORM", "TYPE", vec![1], Val::Int(vec![kind]));
        s.param("FORCE_PLATFORM", "ZERO", vec![2], Val::Int(vec![0, 0]));
        s.param(
            "FORCE_PLATFORM",
            "CORNERS",
            vec![3, 4, 1],
            Val::Float(corners_mm()),
        );
        s.param(
            "FORCE_PLATFORM",
            "ORIGIN",
            vec![3, 1],
            Val::Float(origin.to_vec()),
        );
        let ch: Vec<i16> = (1..=n_ch as i16).collect();
        s.param(
            "FORCE_PLATFORM",
            "CHANNEL",
            vec![n_ch as u8, 1],
            Val::Int(ch),
        );
    }

    /// Float file, 1 point, `channels`, 2 samples per frame, 8 frames; frame 0 unloaded.
    fn plate_file(kind: i16, channels: &[f64], origin: [f32; 3]) -> Synth {
        let n = channels.len();
        let mut s = Synth::new(Processor::Intel, -0.1, 1, n, 2, 8);
        plate_params(&mut s, kind, n, origin);
        for f in 0..8 {
            s.data.extend([10.0, 20.0, 30.0, 0.5]);
            for _ in 0..2 {
                s.data.extend(
                    channels
                        .iter()
                        .map(|&v| if f == 0 { 0.0 } else { v as f32 }),
                );
            }
        }
        s
    }

    #[test]
    fn type2_plate_gives_force_on_body_cop_and_free_moment() {
        let r = [2.0, -3.0, -40.0];
        let s = plate_file(2, &type2_channels(&LOAD, r), [2.0, -3.0, -40.0]);
        let c = parse_c3d(&s.bytes(), "t2.c3d").unwrap();
        assert_eq!(
            c.markers.frames[0][0],
            [0.01, 0.02, 0.03].map(|v: f64| v * (0.1f32 / 0.1) as f64)
        );
        assert_eq!(c.forces.time_s.len(), 16);
        assert_eq!(c.forces.time_s[3], 0.015);
        for j in 2..16 {
            expect_lab(&c, &LOAD, j);
        }
        // Unloaded: the plate centre.
        assert_eq!(c.forces.plates[0].cop_m[0], [1.0, 0.5, 0.0]);
        assert!(c.notes.is_empty(), "{:?}", c.notes);
    }

    #[test]
    fn type2_origin_above_the_surface_is_negated() {
        let r = [2.0, -3.0, -40.0];
        let s = plate_file(2, &type2_channels(&LOAD, r), [-2.0, 3.0, 40.0]);
        let c = parse_c3d(&s.bytes(), "t2.c3d").unwrap();
        expect_lab(&c, &LOAD, 5);
        assert!(
            c.notes
                .iter()
                .any(|n| n.contains("below the sensor origin")),
            "{:?}",
            c.notes
        );
    }

    #[test]
    fn type2_reaction_channels_are_detected() {
        // Channels holding the force on the body (Vicon's Bertec convention): all negated.
        let ch = type2_channels(&LOAD, [0.0; 3]).map(|v| -v);
        let c = parse_c3d(&plate_file(2, &ch, [0.0; 3]).bytes(), "t2.c3d").unwrap();
        expect_lab(&c, &LOAD, 4);
        assert!(
            c.notes
                .iter()
                .any(|n| n.contains("hold the force on the body"))
        );
    }

    #[test]
    fn type4_cal_matrix_is_read_in_column_order() {
        // w = C·v with C deliberately non-symmetric: reading it row-major (c3dio) would give
        // the wrong wrench.
        let r = [0.0, 0.0, -35.0];
        let w = type2_channels(&LOAD, r);
        let mut cal = [[0.0f64; 6]; 6];
        for (i, row) in cal.iter_mut().enumerate() {
            row[i] = 100.0 + i as f64;
        }
        cal[0][4] = 7.0;
        cal[2][0] = -3.0;
        cal[5][1] = 11.0;
        // Solve C·v = w (C is lower/upper sparse; iterate Gauss–Seidel to convergence).
        let mut v = [0.0; 6];
        for _ in 0..200 {
            for i in 0..6 {
                let off: f64 = (0..6).filter(|&j| j != i).map(|j| cal[i][j] * v[j]).sum();
                v[i] = (w[i] - off) / cal[i][i];
            }
        }
        let mut s = plate_file(4, &v, [0.0, 0.0, -35.0]);
        let column_order: Vec<f32> = (0..36).map(|k| cal[k % 6][k / 6] as f32).collect();
        s.param(
            "FORCE_PLATFORM",
            "CAL_MATRIX",
            vec![6, 6, 1],
            Val::Float(column_order),
        );
        let c = parse_c3d(&s.bytes(), "t4.c3d").unwrap();
        expect_lab(&c, &LOAD, 3);
    }

    #[test]
    fn type3_kistler_follows_the_manufacturer_formulae() {
        let (a, b, az0) = (120.0f64, 200.0f64, -45.0f64);
        let ch = [12.0, 18.0, -20.0, -25.0, 150.0, 200.0, 180.0, 170.0];
        let s = plate_file(3, &ch, [a as f32, b as f32, az0 as f32]);
        let c = parse_c3d(&s.bytes(), "t3.c3d").unwrap();
        // Kistler "Force plate formulae", written out here independently of the reader.
        let (fx, fy) = (ch[0] + ch[1], ch[2] + ch[3]);
        let fz = ch[4] + ch[5] + ch[6] + ch[7];
        let mx = b * (ch[4] + ch[5] - ch[6] - ch[7]);
        let my = a * (-ch[4] + ch[5] + ch[6] - ch[7]);
        let mz = b * (-ch[0] + ch[1]) + a * (ch[2] - ch[3]);
        let (mx1, my1) = (mx + fy * az0, my - fx * az0);
        let (ax, ay) = (-my1 / fz, mx1 / fz);
        let tz = mz - fy * ax + fx * ay;
        let load = Load {
            force: [fx, fy, fz],
            cop_mm: [ax, ay, 0.0],
            tz_nmm: tz,
        };
        expect_lab(&c, &load, 6);
    }

    #[test]
    fn type1_cop_and_tz_are_direct() {
        let ch = [
            LOAD.force[0],
            LOAD.force[1],
            LOAD.force[2],
            LOAD.cop_mm[0],
            LOAD.cop_mm[1],
            LOAD.tz_nmm,
        ];
        let c = parse_c3d(&plate_file(1, &ch, [0.0, 0.0, -10.0]).bytes(), "t1.c3d").unwrap();
        expect_lab(&c, &LOAD, 7);
    }

    #[test]
    fn integer_data_scales_points_and_analog_on_every_processor() {
        for processor in [Processor::Intel, Processor::Dec, Processor::Mips] {
            let mut s = Synth::new(processor, 0.5, 3, 2, 1, 2);
            s.param("ANALOG", "SCALE", vec![2], Val::Float(vec![0.25, -2.0]));
            s.param("ANALOG", "OFFSET", vec![2], Val::Int(vec![100, -4]));
            s.param("ANALOG", "GEN_SCALE", vec![], Val::Float(vec![2.0]));
            for f in 0..2 {
                let f = f as f32;
                // P1 valid, P2 invalid (residual word < 0), P3 all zero.
                s.data.extend([
                    100.0 + f,
                    -200.0,
                    3000.0,
                    4.0,
                    1.0,
                    2.0,
                    3.0,
                    -1.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ]);
                s.data.extend([300.0, 6.0 + f]);
            }
            let c = parse_c3d(&s.bytes(), "int.c3d").unwrap();
            let m = &c.markers;
            assert_eq!(m.labels, ["P1", "P2", "P3"]);
            assert_eq!(m.frames[1][0], [0.0505, -0.1, 1.5], "{processor:?}");
            assert!(m.frames[0][1][0].is_nan() && m.frames[0][2][0].is_nan());
            assert_eq!(c.analog_rate_hz, 100.0);
            assert!(c.forces.plates.is_empty());
        }
    }

    #[test]
    fn model_outputs_are_kept_apart_from_markers_in_their_own_units() {
        for type_groups in [false, true] {
            let mut s = Synth::new(Processor::Intel, -1.0, 3, 0, 0, 2);
            s.param("POINT", "ANGLES", vec![2, 1], Val::Text(vec!["P2"]));
            s.param("POINT", "ANGLE_UNITS", vec![3], Val::Text(vec!["deg"]));
            s.param("POINT", "MOMENTS", vec![2, 1], Val::Text(vec!["P3"]));
            s.param("POINT", "MOMENT_UNITS", vec![3], Val::Text(vec!["Nmm"]));
            if type_groups {
                // Only ANGLES declared: P3 is then a marker.
                s.param(
                    "POINT",
                    "TYPE_GROUPS",
                    vec![6, 2],
                    Val::Text(vec!["ANGLES", "ANGLE"]),
                );
            }
            for f in 0..2 {
                let f = f as f32;
                // P1 a marker; P2 an angle of exactly 0, then 30°; P3 a moment, invalid in
                // frame 1 (residual < 0).
                s.data.extend([10.0, 20.0, 30.0, 0.0]);
                s.data.extend([30.0 * f, 0.0, 0.0, 0.0]);
                s.data.extend([500.0, -5.0, 1.0, -f]);
            }
            let c = parse_c3d(&s.bytes(), "out.c3d").unwrap();
            let angle = c.model_output("P2").unwrap();
            assert_eq!(
                (angle.group.as_str(), angle.unit.as_str()),
                ("ANGLES", "deg")
            );
            assert_eq!(angle.values, [[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]]);
            if type_groups {
                assert_eq!(c.markers.labels, ["P1", "P3"]);
                assert!(c.model_output("P3").is_none());
            } else {
                assert_eq!(c.markers.labels, ["P1"]);
                let moment = c.model_output("P3").unwrap();
                assert_eq!(moment.unit, "Nmm");
                assert_eq!(moment.values[0], [500.0, -5.0, 1.0]);
                assert!(moment.values[1][0].is_nan());
            }
            assert_eq!(c.markers.frames[1][0], [0.01, 0.02, 0.03]);
            assert_eq!(c.markers.frames[0].len(), c.markers.labels.len());
        }
    }

    #[test]
    fn analog_scaling_is_raw_minus_offset_times_scale_times_gen_scale() {
        let mut s = plate_file(2, &type2_channels(&LOAD, [0.0; 3]), [0.0; 3]);
        // Fz stored raw as 710 with OFFSET 10, SCALE 0.5, GEN_SCALE 2: (710 − 10)·0.5·2 = 700 N,
        // the load's Fz (the other channels: (v − 0)·0.5·2 = v), so the plate reads LOAD again.
        s.param(
            "ANALOG",
            "OFFSET",
            vec![6],
            Val::Int(vec![0, 0, 10, 0, 0, 0]),
        );
        s.param("ANALOG", "SCALE", vec![6], Val::Float(vec![0.5; 6]));
        s.param("ANALOG", "GEN_SCALE", vec![], Val::Float(vec![2.0]));
        let per_frame = 4 + 2 * 6;
        for f in 0..8 {
            for k in 0..2 {
                s.data[f * per_frame + 4 + 6 * k + 2] = if f == 0 { 10.0 } else { 710.0 };
            }
        }
        let c = parse_c3d(&s.bytes(), "scale.c3d").unwrap();
        for j in 2..16 {
            expect_lab(&c, &LOAD, j);
        }
    }

    #[test]
    fn missing_frames_are_an_error_at_the_first_missing_frame() {
        let s = plate_file(2, &type2_channels(&LOAD, [0.0; 3]), [0.0; 3]);
        let bytes = s.bytes();
        let frame_bytes = (4 + 12) * 4;
        let cut = bytes.len() - frame_bytes - 7;
        let e = parse_c3d(&bytes[..cut], "cut.c3d").unwrap_err();
        let ReadError::Byte {
            offset, ref field, ..
        } = e
        else {
            panic!("{e}")
        };
        assert_eq!(offset as usize, bytes.len() - 2 * frame_bytes, "{e}");
        assert_eq!(field, "data section");
        assert!(
            e.to_string().contains("8 frames") && e.to_string().contains("6 whole frames"),
            "{e}"
        );
    }

    #[test]
    fn bertec_origin_sign_is_fixed_from_the_data() {
        // Treadmill-style ORIGIN (a, b, 0) with the true one (−a, −b, 0) stored negated.
        let r_true = [-180.0, -280.0, 0.0];
        let s = plate_file(2, &type2_channels(&LOAD, r_true), [180.0, 280.0, 0.0]);
        let c = parse_c3d(&s.bytes(), "bertec.c3d").unwrap();
        expect_lab(&c, &LOAD, 2);
        assert!(
            c.notes
                .iter()
                .any(|n| n.contains("using the negated ORIGIN")),
            "{:?}",
            c.notes
        );
    }

    /// Fuzz find: a parameter with many dimensions of 255 overflowed the product of its
    /// dimensions (a panic in debug builds). It must be an error naming the parameter.
    #[test]
    fn regression_parameter_dimensions_overflow_is_an_error() {
        let mut s = plate_file(2, &type2_channels(&LOAD, [0.0; 3]), [0.0; 3]);
        s.param("POINT", "HUGE", vec![255; 16], Val::Int(vec![]));
        let e = parse_c3d(&s.bytes(), "dims.c3d").unwrap_err().to_string();
        assert!(
            e.starts_with("dims.c3d: byte ") && e.contains("HUGE: dimensions"),
            "{e}"
        );
    }

    /// Fuzz find: a group id of −128 overflowed when negated (a panic in debug builds).
    #[test]
    fn regression_group_id_minus_128_is_a_group() {
        let mut bytes = plate_file(2, &type2_channels(&LOAD, [0.0; 3]), [0.0; 3]).bytes();
        // The first group entry starts at byte 516: [nchars, −id, name…]; make it id −128.
        bytes[517] = 0x80;
        // Its parameters now belong to no known group, so POINT:… are missing or the file
        // is inconsistent: either way a clean error or Ok, not a panic.
        let r = parse_c3d(&bytes, "g.c3d");
        assert!(r.is_ok() || r.unwrap_err().to_string().starts_with("g.c3d: byte "));
    }

    /// Fuzz find: a text parameter with a zero string length and many further dimensions
    /// overflowed the product of those dimensions.
    #[test]
    fn regression_empty_strings_with_huge_dimensions_are_empty() {
        let mut s = plate_file(2, &type2_channels(&LOAD, [0.0; 3]), [0.0; 3]);
        let mut dims = vec![0u8];
        dims.extend([255; 16]);
        s.param("POINT", "UNITS", dims, Val::Text(vec![]));
        let e = parse_c3d(&s.bytes(), "u.c3d").unwrap_err().to_string();
        assert!(e.contains("POINT:UNITS: unknown length unit ``"), "{e}");
    }
}
