//! Reading typed arrays out of an `.npz` with errors that name the key.
//!
//! numpy writes floats as f32 or f64 and indices as any integer type; these helpers accept each
//! and convert, so loaders state only the shape they need.

use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use ndarray::{ArrayD, IxDyn};
use ndarray_npy::NpzReader;

use crate::BodyError;

pub struct Npz {
    path: PathBuf,
    bytes: Vec<u8>,
    names: Vec<String>,
}

impl Npz {
    pub fn open(path: &Path) -> Result<Self, BodyError> {
        let bytes = std::fs::read(path).map_err(|source| BodyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut reader = NpzReader::new(Cursor::new(&bytes[..])).map_err(|e| BodyError::NotNpz {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let names = reader.names().map_err(|e| BodyError::NotNpz {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Ok(Npz {
            path: path.to_path_buf(),
            bytes,
            names,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn has(&self, key: &str) -> bool {
        self.names.iter().any(|n| n == key)
    }

    fn missing(&self, key: &str) -> BodyError {
        BodyError::MissingKey {
            path: self.path.clone(),
            key: key.to_string(),
        }
    }

    pub fn bad_shape(&self, key: &str, found: &[usize], expected: impl Into<String>) -> BodyError {
        BodyError::BadShape {
            path: self.path.clone(),
            key: key.to_string(),
            found: found.to_vec(),
            expected: expected.into(),
        }
    }

    pub fn bad_value(&self, key: &str, reason: impl Into<String>) -> BodyError {
        BodyError::BadValue {
            path: self.path.clone(),
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    fn reader(&self) -> Result<NpzReader<Cursor<&[u8]>>, BodyError> {
        NpzReader::new(Cursor::new(&self.bytes[..])).map_err(|e| BodyError::NotNpz {
            path: self.path.clone(),
            reason: e.to_string(),
        })
    }

    /// A float array of any float or integer dtype, as f64; non-finite values are refused.
    pub fn floats(&self, key: &str) -> Result<ArrayD<f64>, BodyError> {
        if !self.has(key) {
            return Err(self.missing(key));
        }
        let mut r = self.reader()?;
        let first_err = match r.by_name::<ndarray::OwnedRepr<f64>, IxDyn>(key) {
            Ok(a) => return self.finite(key, a),
            Err(e) => e.to_string(),
        };
        if let Ok(a) = r.by_name::<ndarray::OwnedRepr<f32>, IxDyn>(key) {
            return self.finite(key, a.mapv(f64::from));
        }
        if let Ok(a) = self.ints(key) {
            return Ok(a.mapv(|x| x as f64));
        }
        Err(BodyError::BadArray {
            path: self.path.clone(),
            key: key.to_string(),
            reason: first_err,
        })
    }

    fn finite(&self, key: &str, a: ArrayD<f64>) -> Result<ArrayD<f64>, BodyError> {
        if a.iter().all(|x| x.is_finite()) {
            Ok(a)
        } else {
            Err(self.bad_value(key, "contains NaN or infinity"))
        }
    }

    /// An integer array of any integer dtype, as i64 (u64/u32 values above i64::MAX wrap to −1,
    /// which is how SMPL's "no parent" marker 2³²−1 is read anyway).
    pub fn ints(&self, key: &str) -> Result<ArrayD<i64>, BodyError> {
        if !self.has(key) {
            return Err(self.missing(key));
        }
        let mut r = self.reader()?;
        macro_rules! try_int {
            ($t:ty, $conv:expr) => {
                if let Ok(a) = r.by_name::<ndarray::OwnedRepr<$t>, IxDyn>(key) {
                    return Ok(a.mapv($conv));
                }
            };
        }
        try_int!(i64, |x| x);
        try_int!(i32, i64::from);
        try_int!(u32, |x: u32| if x == u32::MAX { -1 } else { i64::from(x) });
        try_int!(u64, |x: u64| i64::try_from(x).unwrap_or(-1));
        try_int!(i16, i64::from);
        try_int!(u16, i64::from);
        try_int!(u8, i64::from);
        try_int!(i8, i64::from);
        Err(BodyError::BadArray {
            path: self.path.clone(),
            key: key.to_string(),
            reason: "not an integer array".into(),
        })
    }

    /// A 1-D array of strings (numpy `<U…` or `|S…`), read from the raw `.npy` entry.
    pub fn strings(&self, key: &str) -> Result<Vec<String>, BodyError> {
        if !self.has(key) {
            return Err(self.missing(key));
        }
        let bad = |reason: String| BodyError::BadArray {
            path: self.path.clone(),
            key: key.to_string(),
            reason,
        };
        let mut zip = zip::ZipArchive::new(Cursor::new(&self.bytes[..])).map_err(|e| bad(e.to_string()))?;
        let mut raw = Vec::new();
        let name = format!("{key}.npy");
        let entry_name = if zip.index_for_name(&name).is_some() {
            name
        } else {
            key.to_string()
        };
        let mut entry = zip.by_name(&entry_name).map_err(|e| bad(e.to_string()))?;
        entry.read_to_end(&mut raw).map_err(|e| bad(e.to_string()))?;
        parse_npy_strings(&raw).map_err(bad)
    }
}

/// Parses a 1-D numpy string array: `<Un`/`>Un` (UTF-32) or `|Sn` (bytes).
fn parse_npy_strings(raw: &[u8]) -> Result<Vec<String>, String> {
    if raw.len() < 10 || &raw[..6] != b"\x93NUMPY" {
        return Err("not a .npy entry".into());
    }
    let (header_len, start) = match raw[6] {
        1 => (u16::from_le_bytes([raw[8], raw[9]]) as usize, 10),
        2 | 3 if raw.len() >= 12 => (u32::from_le_bytes([raw[8], raw[9], raw[10], raw[11]]) as usize, 12),
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let header = raw.get(start..start + header_len).ok_or("truncated header")?;
    let header = std::str::from_utf8(header).map_err(|_| "header is not text")?;
    let descr = dict_value(header, "descr").ok_or("no descr in header")?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    let shape = dict_value(header, "shape").ok_or("no shape in header")?;
    let dims: Vec<usize> = shape
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse::<usize>().map_err(|_| format!("bad shape {shape}")))
        .collect::<Result<_, _>>()?;
    if dims.len() != 1 {
        return Err(format!("expected a 1-D string array, shape is {shape}"));
    }
    if header.contains("'fortran_order': True") && dims.len() > 1 {
        return Err("fortran order not supported".into());
    }
    let data = &raw[start + header_len..];
    let (unit, n_chars, big_endian) = match descr.as_bytes().first() {
        Some(b'<') | Some(b'=') if descr[1..].starts_with('U') => (4, descr[2..].parse::<usize>(), false),
        Some(b'>') if descr[1..].starts_with('U') => (4, descr[2..].parse::<usize>(), true),
        Some(b'|') if descr[1..].starts_with('S') => (1, descr[2..].parse::<usize>(), false),
        _ => return Err(format!("dtype {descr} is not a string type")),
    };
    let n_chars = n_chars.map_err(|_| format!("bad dtype {descr}"))?;
    let item = unit * n_chars;
    if data.len() < item * dims[0] {
        return Err("truncated data".into());
    }
    let mut out = Vec::with_capacity(dims[0]);
    for i in 0..dims[0] {
        let bytes = &data[i * item..(i + 1) * item];
        let s: String = if unit == 4 {
            bytes
                .chunks_exact(4)
                .map(|c| {
                    let a = [c[0], c[1], c[2], c[3]];
                    if big_endian {
                        u32::from_be_bytes(a)
                    } else {
                        u32::from_le_bytes(a)
                    }
                })
                .take_while(|&c| c != 0)
                .map(|c| char::from_u32(c).unwrap_or('\u{fffd}'))
                .collect()
        } else {
            bytes.iter().take_while(|&&b| b != 0).map(|&b| b as char).collect()
        };
        out.push(s);
    }
    Ok(out)
}

/// The text of a value in a Python dict literal header (`'key': value,`).
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let pat = format!("'{key}':");
    let i = header.find(&pat)? + pat.len();
    let rest = header[i..].trim_start();
    let end = if rest.starts_with('(') {
        rest.find(')')? + 1
    } else {
        rest.find([',', '}'])?
    };
    Some(rest[..end].trim())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy_header(descr: &str, n: usize) -> Vec<u8> {
        let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({n},), }}");
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(h.len() as u16).to_le_bytes());
        out.extend_from_slice(h.as_bytes());
        out
    }

    #[test]
    fn parses_unicode_and_byte_string_arrays() {
        let mut raw = npy_header("<U6", 2);
        for s in ["Pelvis", "L_Hip"] {
            let mut chars: Vec<u32> = s.chars().map(|c| c as u32).collect();
            chars.resize(6, 0);
            for c in chars {
                raw.extend_from_slice(&c.to_le_bytes());
            }
        }
        assert_eq!(parse_npy_strings(&raw).unwrap(), vec!["Pelvis", "L_Hip"]);
        let mut raw = npy_header("|S4", 2);
        raw.extend_from_slice(b"Neck");
        raw.extend_from_slice(b"Hd\0\0");
        assert_eq!(parse_npy_strings(&raw).unwrap(), vec!["Neck", "Hd"]);
        assert!(parse_npy_strings(&npy_header("<f8", 2)).is_err());
        assert!(parse_npy_strings(b"garbage").is_err());
    }
}
