//! Minimal `.npy` (format 1.0/2.0, C order, little-endian) reader and writer for the
//! dtypes this project exchanges with Python: `<f4`, `|u1`, `<i4`, `<i8`.
//!
//! Golden model I/O and the simulator's datasets are both written in it; `ltm-sim` re-exports
//! it as `ltm_sim::npy`.

use std::fs;
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};

/// An array read from disk.
#[derive(Debug, Clone, PartialEq)]
pub struct Array<T> {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Elements in C order.
    pub data: Vec<T>,
}

/// A dtype this module can read and write.
pub trait Dtype: Copy + Sized {
    /// The numpy `descr` string.
    const DESCR: &'static str;
    /// Size in bytes.
    const SIZE: usize;
    /// Decodes one little-endian element.
    fn from_le(b: &[u8]) -> Self;
    /// Appends one element, little-endian.
    fn put_le(self, out: &mut Vec<u8>);
}

impl Dtype for f32 {
    const DESCR: &'static str = "<f4";
    const SIZE: usize = 4;
    fn from_le(b: &[u8]) -> Self {
        f32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }
    fn put_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl Dtype for u8 {
    const DESCR: &'static str = "|u1";
    const SIZE: usize = 1;
    fn from_le(b: &[u8]) -> Self {
        b[0]
    }
    fn put_le(self, out: &mut Vec<u8>) {
        out.push(self);
    }
}

impl Dtype for i32 {
    const DESCR: &'static str = "<i4";
    const SIZE: usize = 4;
    fn from_le(b: &[u8]) -> Self {
        i32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }
    fn put_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl Dtype for i64 {
    const DESCR: &'static str = "<i8";
    const SIZE: usize = 8;
    fn from_le(b: &[u8]) -> Self {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[..8]);
        i64::from_le_bytes(a)
    }
    fn put_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

fn header_field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header.find(&format!("'{key}':"))? + key.len() + 3;
    Some(header[at..].trim_start())
}

/// Parses `.npy` bytes.
pub fn parse<T: Dtype>(bytes: &[u8]) -> Result<Array<T>> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        bail!("not a .npy file (bad magic)");
    }
    let (hlen, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => bail!("unsupported .npy version {v}"),
    };
    let header = std::str::from_utf8(bytes.get(start..start + hlen).context("truncated .npy header")?)
        .context(".npy header is not UTF-8")?;
    let descr = header_field(header, "descr").context(".npy header has no descr")?;
    if !descr.starts_with(&format!("'{}'", T::DESCR)) {
        bail!("dtype is {}, expected '{}'", descr.split(',').next().unwrap_or(descr), T::DESCR);
    }
    if header_field(header, "fortran_order").is_some_and(|v| v.starts_with("True")) {
        bail!("Fortran-order arrays are not supported");
    }
    let shape_s = header_field(header, "shape").context(".npy header has no shape")?;
    let inner = shape_s.strip_prefix('(').and_then(|s| s.split(')').next()).context("bad shape in .npy header")?;
    let shape: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().with_context(|| format!("bad dimension {s:?}")))
        .collect::<Result<_>>()?;
    let n: usize = shape.iter().product();
    let body = &bytes[start + hlen..];
    if body.len() != n * T::SIZE {
        bail!("data is {} bytes, shape {:?} needs {}", body.len(), shape, n * T::SIZE);
    }
    Ok(Array { shape, data: body.chunks_exact(T::SIZE).map(T::from_le).collect() })
}

/// Reads a `.npy` file.
pub fn read<T: Dtype>(path: impl AsRef<Path>) -> Result<Array<T>> {
    let path = path.as_ref();
    let bytes = fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    parse(&bytes).with_context(|| format!("parsing {}", path.display()))
}

/// Encodes an array as `.npy` (version 1.0) bytes.
pub fn encode<T: Dtype>(shape: &[usize], data: &[T]) -> Result<Vec<u8>> {
    let n: usize = shape.iter().product();
    if n != data.len() {
        bail!("shape {shape:?} holds {n} elements, got {}", data.len());
    }
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_s = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{}', 'fortran_order': False, 'shape': {shape_s}, }}", T::DESCR);
    // Pad so the data starts on a 64-byte boundary, header ends with '\n'.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let hlen = u16::try_from(header.len()).context(".npy header too long")?;
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * T::SIZE);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&hlen.to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        v.put_le(&mut out);
    }
    Ok(out)
}

/// Writes a `.npy` file atomically (temporary file, then rename).
pub fn write<T: Dtype>(path: impl AsRef<Path>, shape: &[usize], data: &[T]) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode(shape, data)?;
    let tmp = path.with_extension("npy.partial");
    let mut f = fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    f.write_all(&bytes)?;
    f.sync_all()?;
    fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_and_errors() {
        let data: Vec<f32> = (0..24).map(|i| i as f32 * 0.5).collect();
        let bytes = encode(&[2, 3, 4], &data).unwrap();
        assert_eq!((10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize) % 64, 0);
        let back: Array<f32> = parse(&bytes).unwrap();
        assert_eq!(back.shape, vec![2, 3, 4]);
        assert_eq!(back.data, data);
        let err = parse::<u8>(&bytes).unwrap_err().to_string();
        assert!(err.contains("dtype"), "{err}");
        assert!(parse::<f32>(&bytes[..bytes.len() - 1]).is_err());
        assert!(parse::<f32>(b"garbage!garbage").is_err());
        assert!(encode(&[5], &data).is_err());
        let one = encode(&[3], &[1i64, 2, 3]).unwrap();
        assert_eq!(parse::<i64>(&one).unwrap().shape, vec![3]);
        let seg = encode(&[2, 2], &[-1i32, 0, 7, i32::MAX]).unwrap();
        assert_eq!(parse::<i32>(&seg).unwrap().data, vec![-1, 0, 7, i32::MAX]);
        assert!(parse::<i64>(&seg).is_err());
    }
}
