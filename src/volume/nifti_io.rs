//! NIfTI-1 input and output (`.nii`, `.nii.gz`) for label volumes and float maps.
//!
//! The header is parsed by the `nifti` crate; needleplan then validates every field it
//! relies on before allocating anything (dimensions, data type, offset, the size of the
//! data actually present), so a lying or truncated file is refused with a one-line
//! error instead of a panic or a huge allocation. The affine comes from the sform when
//! `sform_code > 0`, else from the qform, else from `pixdim` (NIfTI "method 1").
//! Writing goes through `nifti::WriterOptions` into a temporary file beside the
//! destination, which is then renamed into place, so no half-written file is left.

use std::io::Read;
use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4, DQuat, DVec3, DVec4};
use ndarray::ShapeBuilder;
use nifti::writer::WriterOptions;
use nifti::{NiftiHeader, NiftiType, XForm};

use super::{FloatVolume, Grid, LabelVolume, Volume};
use crate::error::{Error, Result};

/// The largest volume needleplan accepts (voxels); larger headers are refused before
/// any allocation. 1024³ voxels covers a whole head at 0.25 mm.
pub const MAX_VOXELS: usize = 1 << 30;

/// Voxel data as stored in the file, widened to the two kinds needleplan uses.
enum Raw {
    Int(Vec<i64>),
    Float(Vec<f64>),
}

/// Reads a label volume; any integer type is accepted (negative labels are refused).
/// A float file is accepted only when every value is a non-negative integer.
pub fn read_labels(path: &Path) -> Result<LabelVolume> {
    let (grid, raw) = read_raw(path)?;
    let data: Vec<u32> = match raw {
        Raw::Int(v) => {
            let mut out = Vec::with_capacity(v.len());
            for x in v {
                if !(0..=u32::MAX as i64).contains(&x) {
                    return Err(Error::nifti(
                        path,
                        format!("label value {x} is not a non-negative 32-bit integer"),
                    ));
                }
                out.push(x as u32);
            }
            out
        }
        Raw::Float(v) => {
            let mut out = Vec::with_capacity(v.len());
            for x in v {
                if !(x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x <= u32::MAX as f64) {
                    return Err(Error::nifti(
                        path,
                        format!("float value {x} is not an integer label; expected a label volume"),
                    ));
                }
                out.push(x as u32);
            }
            out
        }
    };
    Ok(Volume { grid, data })
}

/// Reads a scalar volume of any numeric type as `f32` (scl_slope / scl_inter applied).
pub fn read_float(path: &Path) -> Result<FloatVolume> {
    let (grid, raw) = read_raw(path)?;
    let data = match raw {
        Raw::Int(v) => v.into_iter().map(|x| x as f32).collect(),
        Raw::Float(v) => v.into_iter().map(|x| x as f32).collect(),
    };
    Ok(Volume { grid, data })
}

/// Reads only the grid (dimensions and affine) of a NIfTI file.
pub fn read_grid(path: &Path) -> Result<Grid> {
    let bytes = read_prefix(path, 348)?;
    let header = parse_header(path, &bytes)?;
    let (grid, _, _) = check_header(path, &header)?;
    Ok(grid)
}

fn is_gz(path: &Path, first: &[u8]) -> bool {
    first.starts_with(&[0x1f, 0x8b])
        || path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// Opens the file and returns a reader over its (decompressed) bytes.
fn open(path: &Path) -> Result<Box<dyn Read>> {
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut magic = [0u8; 2];
    let n = f.read(&mut magic).map_err(|e| Error::io(path, e))?;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    if n == 2 && is_gz(path, &magic) {
        Ok(Box::new(flate2::read::MultiGzDecoder::new(
            std::io::BufReader::new(f),
        )))
    } else {
        Ok(Box::new(std::io::BufReader::new(f)))
    }
}

/// Reads up to `n` bytes from the start of the decompressed file.
fn read_prefix(path: &Path, n: usize) -> Result<Vec<u8>> {
    let mut r = open(path)?.take(n as u64);
    let mut buf = Vec::with_capacity(n);
    r.read_to_end(&mut buf)
        .map_err(|e| Error::nifti(path, format!("cannot decompress or read: {e}")))?;
    Ok(buf)
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<NiftiHeader> {
    if bytes.len() < 348 {
        return Err(Error::nifti(
            path,
            format!(
                "truncated: {} bytes, a NIfTI-1 header needs 348",
                bytes.len()
            ),
        ));
    }
    let magic = &bytes[344..348];
    if magic != b"n+1\0" && magic != b"ni1\0" {
        return Err(Error::nifti(
            path,
            format!("wrong magic {magic:?}, expected \"n+1\" (not a NIfTI-1 file)"),
        ));
    }
    let header = NiftiHeader::from_reader(&bytes[..348])
        .map_err(|e| Error::nifti(path, format!("bad NIfTI header: {e}")))?;
    if header.sizeof_hdr != 348 {
        return Err(Error::nifti(
            path,
            format!(
                "not a NIfTI-1 file (sizeof_hdr = {}, expected 348)",
                header.sizeof_hdr
            ),
        ));
    }
    if &header.magic != b"n+1\0" && &header.magic != b"ni1\0" {
        return Err(Error::nifti(
            path,
            format!("wrong magic {:?}, expected \"n+1\"", header.magic),
        ));
    }
    if &header.magic == b"ni1\0" {
        return Err(Error::nifti(
            path,
            "header/image pairs (.hdr/.img) are not supported; convert to a single .nii",
        ));
    }
    Ok(header)
}

/// Validates the header and returns the grid, data type and the data offset.
fn check_header(path: &Path, h: &NiftiHeader) -> Result<(Grid, NiftiType, usize)> {
    let ndim = h.dim[0] as usize;
    if !(1..=7).contains(&ndim) {
        return Err(Error::nifti(
            path,
            format!("dim[0] = {} is not a valid dimensionality", h.dim[0]),
        ));
    }
    let dim: Vec<usize> = h.dim[1..=ndim]
        .iter()
        .map(|&d| d as i16 as i64)
        .map(|d| d.max(0) as usize)
        .collect();
    for (a, &d) in dim.iter().enumerate() {
        if d == 0 || (h.dim[a + 1] as i16) < 0 {
            return Err(Error::nifti(
                path,
                format!(
                    "dimension {} is {} (zero or negative)",
                    a + 1,
                    h.dim[a + 1] as i16
                ),
            ));
        }
    }
    if dim.iter().skip(3).any(|&d| d != 1) {
        return Err(Error::nifti(
            path,
            format!("a 3-D volume is required, got dimensions {dim:?}"),
        ));
    }
    let mut dims = [1usize; 3];
    for (a, d) in dim.iter().take(3).enumerate() {
        dims[a] = *d;
    }
    let nvox = dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d));
    let nvox = match nvox {
        Some(n) if n <= MAX_VOXELS => n,
        _ => {
            return Err(Error::nifti(
                path,
                format!(
                "dimensions {dims:?} exceed the limit of {MAX_VOXELS} voxels; refusing to allocate"
            ),
            ))
        }
    };
    let _ = nvox;
    let dtype = h
        .data_type()
        .map_err(|_| Error::nifti(path, format!("unknown datatype code {}", h.datatype)))?;
    let supported = matches!(
        dtype,
        NiftiType::Uint8
            | NiftiType::Int8
            | NiftiType::Int16
            | NiftiType::Uint16
            | NiftiType::Int32
            | NiftiType::Uint32
            | NiftiType::Int64
            | NiftiType::Uint64
            | NiftiType::Float32
            | NiftiType::Float64
    );
    if !supported {
        return Err(Error::nifti(
            path,
            format!(
                "unsupported datatype {dtype:?}; needleplan reads integer and real scalar volumes"
            ),
        ));
    }
    if h.bitpix as usize != dtype.size_of() * 8 {
        return Err(Error::nifti(
            path,
            format!(
                "bitpix {} does not match datatype {dtype:?} ({} bits)",
                h.bitpix,
                dtype.size_of() * 8
            ),
        ));
    }
    let off = h.vox_offset;
    if !off.is_finite() || off < 348.0 || off.fract() != 0.0 || off > 1.0e9 {
        return Err(Error::nifti(
            path,
            format!("vox_offset {off} is invalid (must be an integer ≥ 348)"),
        ));
    }
    let grid = Grid {
        dims,
        world_from_voxel: affine_of(path, h)?,
    };
    grid.validate()
        .map_err(|e| Error::nifti(path, e.to_string()))?;
    Ok((grid, dtype, off as usize))
}

/// The header's voxel-to-world affine: sform, else qform, else pixdim scaling.
fn affine_of(path: &Path, h: &NiftiHeader) -> Result<DMat4> {
    let pix = [h.pixdim[1] as f64, h.pixdim[2] as f64, h.pixdim[3] as f64];
    if h.sform_code > 0 {
        let r =
            |row: [f32; 4]| DVec4::new(row[0] as f64, row[1] as f64, row[2] as f64, row[3] as f64);
        let (x, y, z) = (r(h.srow_x), r(h.srow_y), r(h.srow_z));
        return Ok(DMat4::from_cols(
            DVec4::new(x.x, y.x, z.x, 0.0),
            DVec4::new(x.y, y.y, z.y, 0.0),
            DVec4::new(x.z, y.z, z.z, 0.0),
            DVec4::new(x.w, y.w, z.w, 1.0),
        ));
    }
    for (a, &p) in pix.iter().enumerate() {
        if !p.is_finite() || p <= 0.0 {
            return Err(Error::nifti(
                path,
                format!("pixdim[{}] = {p} is not a positive finite spacing", a + 1),
            ));
        }
    }
    if h.qform_code > 0 {
        let (b, c, d) = (h.quatern_b as f64, h.quatern_c as f64, h.quatern_d as f64);
        let a2 = 1.0 - (b * b + c * c + d * d);
        let a = if a2 < 1e-7 { 0.0 } else { a2.sqrt() };
        let q = DQuat::from_xyzw(b, c, d, a).normalize();
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let rot = DMat3::from_quat(q);
        let scale = DMat3::from_diagonal(DVec3::new(pix[0], pix[1], pix[2] * qfac));
        let m = rot * scale;
        let mut out = DMat4::from_mat3(m);
        out.w_axis = DVec4::new(
            h.quatern_x as f64,
            h.quatern_y as f64,
            h.quatern_z as f64,
            1.0,
        );
        return Ok(out);
    }
    Ok(DMat4::from_diagonal(DVec4::new(
        pix[0], pix[1], pix[2], 1.0,
    )))
}

fn read_raw(path: &Path) -> Result<(Grid, Raw)> {
    let mut reader = open(path)?;
    let mut head = vec![0u8; 348];
    let got = read_fully(&mut reader, &mut head)
        .map_err(|e| Error::nifti(path, format!("cannot decompress or read: {e}")))?;
    head.truncate(got);
    let header = parse_header(path, &head)?;
    let (grid, dtype, offset) = check_header(path, &header)?;
    let nvox = grid.len();
    let elem = dtype.size_of();
    let nbytes = nvox * elem;
    // Skip the extensions up to vox_offset.
    // (streamed, not buffered: a lying vox_offset must not make us allocate).
    let want = (offset - 348) as u64;
    let got = std::io::copy(&mut (&mut reader).take(want), &mut std::io::sink())
        .map_err(|e| Error::nifti(path, format!("cannot decompress or read: {e}")))?;
    if got < want {
        return Err(Error::nifti(
            path,
            format!("truncated: file ends before vox_offset {offset}"),
        ));
    }
    // Read in bounded chunks so a lying header cannot make us allocate far more than
    // the file holds.
    let mut data = Vec::with_capacity(nbytes.min(64 << 20));
    let mut chunk = vec![0u8; 1 << 20];
    while data.len() < nbytes {
        let want = (nbytes - data.len()).min(chunk.len());
        let got = read_fully(&mut reader, &mut chunk[..want]).map_err(|e| {
            Error::nifti(path, format!("cannot decompress or read voxel data: {e}"))
        })?;
        data.extend_from_slice(&chunk[..got]);
        if got < want {
            break;
        }
    }
    if data.len() < nbytes {
        return Err(Error::nifti(
            path,
            format!(
                "truncated: header promises {dims:?} voxels of {dtype:?} ({nbytes} bytes), file holds {} bytes of data",
                data.len(),
                dims = grid.dims
            ),
        ));
    }
    let little = header.endianness == nifti::Endianness::Little;
    let slope = header.scl_slope as f64;
    let inter = header.scl_inter as f64;
    let scaled =
        slope != 0.0 && slope.is_finite() && inter.is_finite() && (slope != 1.0 || inter != 0.0);
    let raw = decode(&data, dtype, little);
    let raw = match (raw, scaled) {
        (Raw::Int(v), true) => {
            Raw::Float(v.into_iter().map(|x| x as f64 * slope + inter).collect())
        }
        (Raw::Float(v), true) => Raw::Float(v.into_iter().map(|x| x * slope + inter).collect()),
        (r, false) => r,
    };
    Ok((grid, raw))
}

/// Reads until `buf` is full or the stream ends; returns the bytes read.
fn read_fully(r: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

fn decode(bytes: &[u8], dtype: NiftiType, little: bool) -> Raw {
    macro_rules! ints {
        ($t:ty) => {{
            let n = std::mem::size_of::<$t>();
            Raw::Int(
                bytes
                    .chunks_exact(n)
                    .map(|c| {
                        let a: [u8; std::mem::size_of::<$t>()] = c.try_into().expect("chunk size");
                        (if little {
                            <$t>::from_le_bytes(a)
                        } else {
                            <$t>::from_be_bytes(a)
                        }) as i64
                    })
                    .collect(),
            )
        }};
    }
    macro_rules! floats {
        ($t:ty) => {{
            let n = std::mem::size_of::<$t>();
            Raw::Float(
                bytes
                    .chunks_exact(n)
                    .map(|c| {
                        let a: [u8; std::mem::size_of::<$t>()] = c.try_into().expect("chunk size");
                        (if little {
                            <$t>::from_le_bytes(a)
                        } else {
                            <$t>::from_be_bytes(a)
                        }) as f64
                    })
                    .collect(),
            )
        }};
    }
    match dtype {
        NiftiType::Uint8 => Raw::Int(bytes.iter().map(|&b| b as i64).collect()),
        NiftiType::Int8 => Raw::Int(bytes.iter().map(|&b| b as i8 as i64).collect()),
        NiftiType::Int16 => ints!(i16),
        NiftiType::Uint16 => ints!(u16),
        NiftiType::Int32 => ints!(i32),
        NiftiType::Uint32 => ints!(u32),
        NiftiType::Int64 => ints!(i64),
        // u64 above i64::MAX wraps negative and is then refused as a label.
        NiftiType::Uint64 => ints!(u64),
        NiftiType::Float32 => floats!(f32),
        NiftiType::Float64 => floats!(f64),
        _ => unreachable!("check_header admits only scalar types"),
    }
}

/// A header carrying the grid's affine as both sform and (where it is a rotation
/// times a scaling) qform, with units of mm, so nibabel and 3D Slicer agree on it.
fn header_for(grid: &Grid, description: &str) -> NiftiHeader {
    let m = grid.world_from_voxel;
    // The nifti crate's default header has qform_code 1; it is set below only when
    // the affine can be expressed as a qform, else readers would see two different
    // transforms.
    let mut h = NiftiHeader {
        sform_code: XForm::ScannerAnat as i16,
        qform_code: 0,
        ..NiftiHeader::default()
    };
    let row = |r: usize| {
        [
            m.col(0)[r] as f32,
            m.col(1)[r] as f32,
            m.col(2)[r] as f32,
            m.col(3)[r] as f32,
        ]
    };
    h.srow_x = row(0);
    h.srow_y = row(1);
    h.srow_z = row(2);
    let sp = grid.spacing();
    h.pixdim = [
        1.0,
        sp.x as f32,
        sp.y as f32,
        sp.z as f32,
        1.0,
        1.0,
        1.0,
        1.0,
    ];
    h.xyzt_units = 2; // NIFTI_UNITS_MM
                      // qform: the rotation part must be orthonormal once spacing is divided out.
    let r = DMat3::from_cols(
        m.x_axis.truncate() / sp.x,
        m.y_axis.truncate() / sp.y,
        m.z_axis.truncate() / sp.z,
    );
    let ortho = (r.transpose() * r - DMat3::IDENTITY)
        .to_cols_array()
        .iter()
        .all(|v| v.abs() < 1e-6);
    if ortho {
        let (r, qfac) = if r.determinant() < 0.0 {
            (DMat3::from_cols(r.x_axis, r.y_axis, -r.z_axis), -1.0)
        } else {
            (r, 1.0)
        };
        let mut q = DQuat::from_mat3(&r).normalize();
        if q.w < 0.0 {
            q = -q;
        }
        h.qform_code = XForm::ScannerAnat as i16;
        h.quatern_b = q.x as f32;
        h.quatern_c = q.y as f32;
        h.quatern_d = q.z as f32;
        h.quatern_x = m.w_axis.x as f32;
        h.quatern_y = m.w_axis.y as f32;
        h.quatern_z = m.w_axis.z as f32;
        h.pixdim[0] = qfac;
    }
    let mut d = description.as_bytes().to_vec();
    d.truncate(79);
    h.descrip = d;
    h
}

/// A temporary path beside `path` that keeps its `.nii` / `.nii.gz` suffix.
pub(crate) fn temp_beside(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // No dots inside the name: the nifti writer rewrites everything after the last dot
    // of the stem, so ".x.nii.partial.nii" would be written as ".x.nii.nii".
    let tmp = format!(
        ".{}_partial_{}_{}",
        name.replace('.', "_"),
        std::process::id(),
        unique()
    );
    let tmp = path.with_file_name(tmp);
    // nifti's writer derives the format from the extension.
    let suffix = if name.ends_with(".nii.gz") {
        ".nii.gz"
    } else if name.ends_with(".nii") {
        ".nii"
    } else {
        ""
    };
    PathBuf::from(format!("{}{}", tmp.display(), suffix))
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}

fn check_out_name(path: &Path) -> Result<()> {
    let name = path.to_string_lossy();
    if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        Ok(())
    } else {
        Err(Error::Input(format!(
            "{}: output NIfTI files must end in .nii or .nii.gz",
            path.display()
        )))
    }
}

fn write_array<T>(path: &Path, grid: &Grid, data: &[T], description: &str) -> Result<()>
where
    T: nifti::DataElement + bytemuck::Pod,
{
    check_out_name(path)?;
    let [nx, ny, nz] = grid.dims;
    let arr = ndarray::ArrayView3::from_shape((nx, ny, nz).f(), data)
        .map_err(|e| Error::Input(format!("{}: data does not match grid: {e}", path.display())))?;
    let header = header_for(grid, description);
    let tmp = temp_beside(path);
    let res = WriterOptions::new(&tmp)
        .reference_header(&header)
        .write_nifti(&arr);
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(match e {
            nifti::NiftiError::Io(io) => Error::io(path, io),
            e => Error::nifti(path, format!("cannot write: {e}")),
        });
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Writes labels as uint8 when they fit, else uint16, else uint32.
pub fn write_labels(path: &Path, vol: &LabelVolume) -> Result<()> {
    let max = vol.data.iter().copied().max().unwrap_or(0);
    if max <= u8::MAX as u32 {
        let d: Vec<u8> = vol.data.iter().map(|&v| v as u8).collect();
        write_array(path, &vol.grid, &d, "needleplan labels")
    } else if max <= u16::MAX as u32 {
        let d: Vec<u16> = vol.data.iter().map(|&v| v as u16).collect();
        write_array(path, &vol.grid, &d, "needleplan labels")
    } else {
        write_array(path, &vol.grid, &vol.data, "needleplan labels")
    }
}

/// Writes a float map (for example a distance field in mm) as float32.
pub fn write_float(path: &Path, vol: &FloatVolume, description: &str) -> Result<()> {
    write_array(path, &vol.grid, &vol.data, description)
}
