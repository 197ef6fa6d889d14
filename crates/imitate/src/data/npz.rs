//! Minimal `.npy` / `.npz` reading and writing: the formats `numpy.save(z)`
//! produce and `numpy.load` reads, so demonstrations travel to and from Python
//! without pickles.
//!
//! Supported dtypes: `<f4`, `<f8` (read as f32), `<i8`, `<i4` (read as i64),
//! `|b1`, `|u1` and `<U{n}` strings.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::Path;

use crate::error::{Error, Result};

/// One array's data.
#[derive(Clone, Debug, PartialEq)]
pub enum ArrayData {
    /// 32-bit floats.
    F32(Vec<f32>),
    /// 64-bit integers.
    I64(Vec<i64>),
    /// Booleans.
    Bool(Vec<bool>),
    /// Bytes.
    U8(Vec<u8>),
    /// A unicode string (stored as a 0-d `<U{n}` array).
    Str(String),
}

/// An n-d array: shape plus row-major data.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    /// Shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// Values.
    pub data: ArrayData,
}

impl Array {
    /// A 1-d or 2-d f32 array.
    pub fn f32(shape: Vec<usize>, v: Vec<f32>) -> Self {
        Array {
            shape,
            data: ArrayData::F32(v),
        }
    }
    /// A 1-d i64 array.
    pub fn i64(v: Vec<i64>) -> Self {
        Array {
            shape: vec![v.len()],
            data: ArrayData::I64(v),
        }
    }
    /// A 1-d bool array.
    pub fn bool(v: Vec<bool>) -> Self {
        Array {
            shape: vec![v.len()],
            data: ArrayData::Bool(v),
        }
    }
    /// A 1-d u8 array.
    pub fn u8(v: Vec<u8>) -> Self {
        Array {
            shape: vec![v.len()],
            data: ArrayData::U8(v),
        }
    }
    /// A 0-d string.
    pub fn string(s: impl Into<String>) -> Self {
        Array {
            shape: vec![],
            data: ArrayData::Str(s.into()),
        }
    }

    fn descr(&self) -> String {
        match &self.data {
            ArrayData::F32(_) => "<f4".into(),
            ArrayData::I64(_) => "<i8".into(),
            ArrayData::Bool(_) => "|b1".into(),
            ArrayData::U8(_) => "|u1".into(),
            ArrayData::Str(s) => format!("<U{}", s.chars().count().max(1)),
        }
    }

    /// Serialises as a version-1.0 `.npy` file.
    pub fn to_npy(&self) -> Vec<u8> {
        let shape = match self.shape.len() {
            0 => "()".to_string(),
            1 => format!("({},)", self.shape[0]),
            _ => format!(
                "({})",
                self.shape
                    .iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let mut header = format!(
            "{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
            self.descr(),
            shape
        );
        // magic(6) + version(2) + len(2) + header + '\n' must be a multiple of 64.
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        match &self.data {
            ArrayData::F32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            ArrayData::I64(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            ArrayData::Bool(v) => out.extend(v.iter().map(|&b| b as u8)),
            ArrayData::U8(v) => out.extend_from_slice(v),
            ArrayData::Str(s) => {
                s.chars()
                    .for_each(|c| out.extend_from_slice(&(c as u32).to_le_bytes()));
                if s.is_empty() {
                    out.extend_from_slice(&[0; 4]);
                }
            }
        }
        out
    }

    /// Parses a `.npy` file (`name` is used in error messages).
    pub fn from_npy(bytes: &[u8], name: &str) -> std::result::Result<Self, String> {
        if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
            return Err(format!("`{name}` is not an .npy array"));
        }
        let (hlen, start) = match bytes[6] {
            1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
            2 | 3 => {
                if bytes.len() < 12 {
                    return Err(format!("`{name}`: truncated header"));
                }
                (
                    u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                    12,
                )
            }
            v => return Err(format!("`{name}`: unsupported .npy version {v}")),
        };
        let header = std::str::from_utf8(bytes.get(start..start + hlen).ok_or("truncated")?)
            .map_err(|_| format!("`{name}`: header is not text"))?;
        let field = |key: &str| -> std::result::Result<&str, String> {
            let i = header
                .find(&format!("'{key}'"))
                .ok_or(format!("`{name}`: header lacks '{key}'"))?;
            Ok(header[i + key.len() + 2..]
                .trim_start()
                .trim_start_matches(':')
                .trim_start())
        };
        let descr_s = field("descr")?;
        let descr = descr_s
            .trim_start_matches('\'')
            .split('\'')
            .next()
            .unwrap_or("")
            .to_string();
        if field("fortran_order")?.starts_with("True") {
            return Err(format!(
                "`{name}`: Fortran-ordered arrays are not supported"
            ));
        }
        let shape_s = field("shape")?;
        let inner = shape_s
            .strip_prefix('(')
            .and_then(|s| s.split(')').next())
            .ok_or(format!("`{name}`: bad shape"))?;
        let shape = inner
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<usize>()
                    .map_err(|_| format!("`{name}`: bad shape `{inner}`"))
            })
            .collect::<std::result::Result<Vec<_>, _>>()?;
        // A corrupted header can promise any size: multiply without overflow.
        let n: usize = shape
            .iter()
            .try_fold(1usize, |a, &b| a.checked_mul(b))
            .ok_or(format!("`{name}`: shape {shape:?} is too large"))?;
        let body = &bytes[start + hlen..];
        let need = |w: usize| -> std::result::Result<(), String> {
            if n.checked_mul(w).is_none_or(|bytes| body.len() < bytes) {
                Err(format!(
                    "`{name}`: data is shorter than its shape {shape:?}"
                ))
            } else {
                Ok(())
            }
        };
        let data = match descr.as_str() {
            "<f4" => {
                need(4)?;
                ArrayData::F32(
                    body[..n * 4]
                        .chunks_exact(4)
                        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                        .collect(),
                )
            }
            "<f8" => {
                need(8)?;
                ArrayData::F32(
                    body[..n * 8]
                        .chunks_exact(8)
                        .map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32)
                        .collect(),
                )
            }
            "<i8" => {
                need(8)?;
                ArrayData::I64(
                    body[..n * 8]
                        .chunks_exact(8)
                        .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
                        .collect(),
                )
            }
            "<i4" => {
                need(4)?;
                ArrayData::I64(
                    body[..n * 4]
                        .chunks_exact(4)
                        .map(|c| i32::from_le_bytes(c.try_into().unwrap()) as i64)
                        .collect(),
                )
            }
            "|b1" => {
                need(1)?;
                ArrayData::Bool(body[..n].iter().map(|&b| b != 0).collect())
            }
            "|u1" => {
                need(1)?;
                ArrayData::U8(body[..n].to_vec())
            }
            d if d.starts_with("<U") => {
                let w: usize = d[2..]
                    .parse()
                    .map_err(|_| format!("`{name}`: bad dtype {d}"))?;
                if n != 1 {
                    return Err(format!("`{name}`: only scalar strings are supported"));
                }
                need(4 * w)?;
                let s: String = body[..4 * w]
                    .chunks_exact(4)
                    .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
                    .take_while(|&u| u != 0)
                    .filter_map(char::from_u32)
                    .collect();
                ArrayData::Str(s)
            }
            d => return Err(format!("`{name}`: unsupported dtype `{d}`")),
        };
        Ok(Array { shape, data })
    }
}

/// Writes `arrays` as an uncompressed `.npz` (what `numpy.savez` writes).
pub fn write_npz(path: &Path, arrays: &BTreeMap<String, Array>) -> Result<()> {
    // zip needs Seek: build the archive in memory, then write it atomically.
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .large_file(true);
    for (name, arr) in arrays {
        zip.start_file(format!("{name}.npy"), opts)
            .map_err(|e| Error::format(path, e.to_string()))?;
        zip.write_all(&arr.to_npy())
            .map_err(|e| Error::io(path, e))?;
    }
    let buf = zip
        .finish()
        .map_err(|e| Error::format(path, e.to_string()))?
        .into_inner();
    crate::files::write_atomic(path, &buf)
}

type Archive = zip::ZipArchive<std::io::BufReader<std::fs::File>>;

/// Opens an `.npz` archive; also returns the file's length, the most any
/// member can hold.
fn open_npz(path: &Path) -> Result<(Archive, u64)> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let zip = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| Error::format(path, format!("not an .npz (zip) file: {e}")))?;
    Ok((zip, file_len))
}

/// Parses one member; its declared size can be corrupt: never reserve more
/// than the file holds.
fn read_member<R: Read>(
    mut f: zip::read::ZipFile<'_, R>,
    file_len: u64,
    path: &Path,
) -> Result<(String, Array)> {
    let name = f.name().trim_end_matches(".npy").to_string();
    let mut buf = Vec::with_capacity(f.size().min(file_len) as usize);
    f.read_to_end(&mut buf).map_err(|e| Error::io(path, e))?;
    let arr = Array::from_npy(&buf, &name).map_err(|m| Error::format(path, m))?;
    Ok((name, arr))
}

const COMPRESSED: &str =
    "compressed npz files are not supported; use numpy.savez, not savez_compressed";

/// Reads every array of an `.npz` file (stored, i.e. uncompressed, members).
pub fn read_npz(path: &Path) -> Result<BTreeMap<String, Array>> {
    let (mut zip, file_len) = open_npz(path)?;
    let mut out = BTreeMap::new();
    for i in 0..zip.len() {
        let f = zip.by_index(i).map_err(|e| {
            Error::format(path, format!("cannot read member {i} ({COMPRESSED}): {e}"))
        })?;
        let (name, arr) = read_member(f, file_len, path)?;
        out.insert(name, arr);
    }
    Ok(out)
}

/// Reads one array of an `.npz` file (None: no member of that name) without
/// reading the others: a demonstration file's `info` without its gigabyte
/// of rows.
pub fn read_npz_member(path: &Path, name: &str) -> Result<Option<Array>> {
    let (mut zip, file_len) = open_npz(path)?;
    let f = match zip.by_name(&format!("{name}.npy")) {
        Ok(f) => f,
        Err(zip::result::ZipError::FileNotFound) => return Ok(None),
        Err(e) => {
            return Err(Error::format(
                path,
                format!("cannot read member {name} ({COMPRESSED}): {e}"),
            ))
        }
    };
    read_member(f, file_len, path).map(|(_, a)| Some(a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npz_round_trip_all_dtypes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.npz");
        let mut m = BTreeMap::new();
        m.insert(
            "a".into(),
            Array::f32(vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, -6.5]),
        );
        m.insert("b".into(), Array::i64(vec![-1, 0, 7]));
        m.insert("c".into(), Array::bool(vec![true, false]));
        m.insert("d".into(), Array::u8(vec![0, 2]));
        m.insert("e".into(), Array::string("trajectory2d {\"x\": 1} µ"));
        write_npz(&p, &m).unwrap();
        assert_eq!(read_npz(&p).unwrap(), m);
        assert_eq!(read_npz_member(&p, "e").unwrap().as_ref(), m.get("e"));
        assert_eq!(read_npz_member(&p, "z").unwrap(), None);
    }

    #[test]
    fn header_is_64_byte_aligned_and_parses_numpy_style() {
        let b = Array::f32(vec![4], vec![0.0; 4]).to_npy();
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        // A header as numpy writes it for float64.
        let mut raw = b"\x93NUMPY\x01\x00".to_vec();
        let mut h = "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }".to_string();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        raw.extend_from_slice(&(h.len() as u16).to_le_bytes());
        raw.extend_from_slice(h.as_bytes());
        raw.extend_from_slice(&1.5f64.to_le_bytes());
        raw.extend_from_slice(&(-2.0f64).to_le_bytes());
        let a = Array::from_npy(&raw, "x").unwrap();
        assert_eq!(a.data, ArrayData::F32(vec![1.5, -2.0]));
        assert!(Array::from_npy(b"garbage", "x").is_err());
        assert!(Array::from_npy(&raw[..raw.len() - 3], "x")
            .unwrap_err()
            .contains("shorter"));
    }
}
