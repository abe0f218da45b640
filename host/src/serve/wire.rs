//! The policy wire: openpi's msgpack-numpy conventions over WebSocket binary frames.
//!
//! A numpy array travels as a map `{b"__ndarray__": true, b"data": <bytes>, b"dtype": "<f4",
//! b"shape": [...]}` (C order), a numpy scalar as `{b"__npgeneric__": true, b"data": x,
//! b"dtype": …}`, as `openpi_client.msgpack_numpy` writes them. The keys of an observation and
//! what each means: `host/SERVE.md`.

use std::fmt;

use super::msgpack::{Encoder, Value};

/// Why an observation or reset message was refused; the message names the key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WireError(pub String);

impl fmt::Display for WireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for WireError {}

macro_rules! wire_err {
    ($($t:tt)*) => { WireError(format!($($t)*)) };
}

/// Element types the wire accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// `|u1`.
    U8,
    /// `<i4`.
    I32,
    /// `<i8`.
    I64,
    /// `<f2`.
    F16,
    /// `<f4`.
    F32,
    /// `<f8`.
    F64,
    /// `|b1`.
    Bool,
}

impl Dtype {
    /// numpy's `dtype.str` of this type (little-endian).
    pub fn numpy(self) -> &'static str {
        match self {
            Dtype::U8 => "|u1",
            Dtype::I32 => "<i4",
            Dtype::I64 => "<i8",
            Dtype::F16 => "<f2",
            Dtype::F32 => "<f4",
            Dtype::F64 => "<f8",
            Dtype::Bool => "|b1",
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Dtype::U8 | Dtype::Bool => 1,
            Dtype::F16 => 2,
            Dtype::I32 | Dtype::F32 => 4,
            Dtype::I64 | Dtype::F64 => 8,
        }
    }

    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "|u1" | "<u1" | "u1" | "uint8" => Dtype::U8,
            "<i4" | "i4" | "int32" => Dtype::I32,
            "<i8" | "i8" | "int64" => Dtype::I64,
            "<f2" | "f2" | "float16" => Dtype::F16,
            "<f4" | "f4" | "float32" => Dtype::F32,
            "<f8" | "f8" | "float64" => Dtype::F64,
            "|b1" | "b1" | "bool" => Dtype::Bool,
            _ => return None,
        })
    }
}

/// A numpy array borrowed from a message.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray<'a> {
    /// Element type.
    pub dtype: Dtype,
    /// Shape (C order).
    pub shape: Vec<usize>,
    /// The elements' bytes, little-endian.
    pub data: &'a [u8],
}

impl<'a> NdArray<'a> {
    /// The array under `key` of a message; `Ok(None)` when the key is absent or nil.
    pub fn field(msg: &Value<'a>, key: &str) -> Result<Option<Self>, WireError> {
        match msg.get(key) {
            None | Some(Value::Nil) => Ok(None),
            Some(v) => NdArray::from_value(v, key).map(Some),
        }
    }

    fn from_value(v: &Value<'a>, key: &str) -> Result<Self, WireError> {
        if v.get("__ndarray__").is_none() {
            return Err(wire_err!(
                "`{key}`: expected a numpy array (msgpack-numpy `__ndarray__` map), got {}",
                v.kind()
            ));
        }
        let dtype_s =
            v.get("dtype").and_then(Value::as_text).ok_or_else(|| wire_err!("`{key}`: array without a dtype"))?;
        let dtype = Dtype::parse(dtype_s)
            .ok_or_else(|| wire_err!("`{key}`: dtype {dtype_s:?} is not supported (|u1 <i4 <i8 <f2 <f4 <f8 |b1)"))?;
        let data = match v.get("data") {
            Some(Value::Bin(b)) => *b,
            _ => return Err(wire_err!("`{key}`: array without its data bytes")),
        };
        let shape = match v.get("shape") {
            Some(Value::Array(dims)) => dims
                .iter()
                .map(|d| d.as_i64().and_then(|d| usize::try_from(d).ok()))
                .collect::<Option<Vec<usize>>>()
                .ok_or_else(|| wire_err!("`{key}`: shape entries must be non-negative integers"))?,
            _ => return Err(wire_err!("`{key}`: array without a shape")),
        };
        let n = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        match n.and_then(|n| n.checked_mul(dtype.size())) {
            Some(bytes) if bytes == data.len() => Ok(NdArray { dtype, shape, data }),
            _ => Err(wire_err!(
                "`{key}`: shape {:?} of {} needs {} bytes, the data has {}",
                shape,
                dtype_s,
                n.map_or("too many".to_owned(), |n| (n.saturating_mul(dtype.size())).to_string()),
                data.len()
            )),
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len() / self.dtype.size()
    }

    /// Whether the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The elements as `f32` (integer, f16 and f64 arrays converted).
    pub fn to_f32(&self) -> Vec<f32> {
        let d = self.data;
        match self.dtype {
            Dtype::U8 => d.iter().map(|&b| f32::from(b)).collect(),
            Dtype::Bool => d.iter().map(|&b| f32::from(u8::from(b != 0))).collect(),
            Dtype::I32 => d.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32).collect(),
            Dtype::I64 => {
                d.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32).collect()
            }
            Dtype::F16 => d.chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
            Dtype::F32 => d.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
            Dtype::F64 => {
                d.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32).collect()
            }
        }
    }

    /// The elements as `i32`; `None` for float arrays or values out of range.
    pub fn to_i32(&self) -> Option<Vec<i32>> {
        let d = self.data;
        match self.dtype {
            Dtype::U8 => Some(d.iter().map(|&b| i32::from(b)).collect()),
            Dtype::I32 => Some(d.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()),
            Dtype::I64 => d
                .chunks_exact(8)
                .map(|c| i32::try_from(i64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).ok())
                .collect(),
            _ => None,
        }
    }
}

/// Writes a numpy array as msgpack-numpy does.
pub fn put_ndarray(e: &mut Encoder, dtype: Dtype, shape: &[usize], data: &[u8]) {
    e.map(4);
    e.bin(b"__ndarray__").bool(true);
    e.bin(b"data").bin(data);
    e.bin(b"dtype").str(dtype.numpy());
    e.bin(b"shape").array(shape.len());
    for &d in shape {
        e.int(d as i64);
    }
}

/// `f32` values as a numpy array.
pub fn put_f32(e: &mut Encoder, shape: &[usize], values: &[f32]) {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    put_ndarray(e, Dtype::F32, shape, &bytes);
}

/// `i32` values as a numpy array.
pub fn put_i32(e: &mut Encoder, shape: &[usize], values: &[i32]) {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    put_ndarray(e, Dtype::I32, shape, &bytes);
}

/// Numbers under `key`: a numpy array (any numeric dtype), a numpy scalar, a list (nested
/// lists flattened) or a single number, as `f32`. `Ok(None)` when absent or nil.
pub fn numbers(msg: &Value<'_>, key: &str) -> Result<Option<Vec<f32>>, WireError> {
    let Some(v) = msg.get(key) else { return Ok(None) };
    if let Value::Nil = v {
        return Ok(None);
    }
    if v.get("__ndarray__").is_some() {
        return Ok(Some(NdArray::from_value(v, key)?.to_f32()));
    }
    let mut out = vec![];
    flatten(v, key, &mut out)?;
    Ok(Some(out))
}

fn flatten(v: &Value<'_>, key: &str, out: &mut Vec<f32>) -> Result<(), WireError> {
    match v {
        Value::Array(items) => items.iter().try_for_each(|x| flatten(x, key, out)),
        _ if v.get("__npgeneric__").is_some() => flatten(v.get("data").unwrap_or(&Value::Nil), key, out),
        _ => {
            let x = v.as_f64().ok_or_else(|| wire_err!("`{key}`: expected numbers, found {}", v.kind()))?;
            out.push(x as f32);
            Ok(())
        }
    }
}

/// Exactly `N` numbers under `key` (see [`numbers`]).
pub fn fixed<const N: usize>(msg: &Value<'_>, key: &str) -> Result<Option<[f32; N]>, WireError> {
    match numbers(msg, key)? {
        None => Ok(None),
        Some(v) => {
            let n = v.len();
            let a: [f32; N] = v.try_into().map_err(|_| wire_err!("`{key}`: expected {N} numbers, got {n}"))?;
            if let Some(i) = a.iter().position(|x| !x.is_finite()) {
                return Err(wire_err!("`{key}`: element {i} is not finite"));
            }
            Ok(Some(a))
        }
    }
}

/// Integer ids under `key`: a numpy integer array or a list of integers.
pub fn ids(msg: &Value<'_>, key: &str) -> Result<Option<Vec<i32>>, WireError> {
    let Some(v) = msg.get(key) else { return Ok(None) };
    match v {
        Value::Nil => Ok(None),
        _ if v.get("__ndarray__").is_some() => NdArray::from_value(v, key)?
            .to_i32()
            .map(Some)
            .ok_or_else(|| wire_err!("`{key}`: expected an integer array")),
        Value::Array(items) => items
            .iter()
            .map(|x| x.as_i64().and_then(|i| i32::try_from(i).ok()))
            .collect::<Option<Vec<i32>>>()
            .map(Some)
            .ok_or_else(|| wire_err!("`{key}`: expected a list of 32-bit integers")),
        _ => Err(wire_err!("`{key}`: expected a list of integers, got {}", v.kind())),
    }
}

/// A flag under `key` (`true`, or a non-zero number); absent is `false`.
pub fn flag(msg: &Value<'_>, key: &str) -> Result<bool, WireError> {
    match msg.get(key) {
        None | Some(Value::Nil) => Ok(false),
        Some(Value::Bool(b)) => Ok(*b),
        Some(v) if v.get("__npgeneric__").is_some() => {
            Ok(v.get("data").and_then(Value::as_f64).is_some_and(|x| x != 0.0)
                || matches!(v.get("data"), Some(Value::Bool(true))))
        }
        Some(v) => v.as_f64().map(|x| x != 0.0).ok_or_else(|| wire_err!("`{key}`: expected a bool, got {}", v.kind())),
    }
}

/// The text under `key`.
pub fn text<'a>(msg: &Value<'a>, key: &str) -> Result<Option<&'a str>, WireError> {
    match msg.get(key) {
        None | Some(Value::Nil) => Ok(None),
        Some(Value::Str(s)) => Ok(Some(s)),
        Some(v) => Err(wire_err!("`{key}`: expected a string, got {}", v.kind())),
    }
}

/// A non-negative integer under `key` (an int, an integral float, or a numpy scalar).
pub fn uint(msg: &Value<'_>, key: &str) -> Result<Option<u64>, WireError> {
    let v = match msg.get(key) {
        None | Some(Value::Nil) => return Ok(None),
        Some(v) if v.get("__npgeneric__").is_some() => v.get("data").unwrap_or(&Value::Nil),
        Some(v) => v,
    };
    match *v {
        Value::Int(i) if i >= 0 => Ok(Some(i as u64)),
        Value::UInt(u) => Ok(Some(u)),
        _ => Err(wire_err!("`{key}`: expected a non-negative integer, got {}", v.kind())),
    }
}

#[cfg(test)]
mod tests {
    use super::super::msgpack::decode;
    use super::*;

    fn one(f: impl FnOnce(&mut Encoder)) -> Vec<u8> {
        let mut e = Encoder::new();
        e.map(1).str("x");
        f(&mut e);
        e.buf
    }

    #[test]
    fn arrays_decode_and_mismatches_are_named() {
        let b = one(|e| put_f32(e, &[2, 2], &[1.0, 2.0, 3.0, 4.0]));
        let m = decode(&b).unwrap();
        let a = NdArray::field(&m, "x").unwrap().unwrap();
        assert_eq!((a.dtype, a.shape.clone(), a.to_f32()), (Dtype::F32, vec![2, 2], vec![1.0, 2.0, 3.0, 4.0]));
        assert_eq!(fixed::<4>(&m, "x").unwrap(), Some([1.0, 2.0, 3.0, 4.0]));
        assert!(fixed::<3>(&m, "x").unwrap_err().0.contains("expected 3 numbers, got 4"));
        // the shape says 3x2 but the data holds four floats
        let b = one(|e| put_ndarray(e, Dtype::F32, &[3, 2], &[0; 16]));
        let err = NdArray::field(&decode(&b).unwrap(), "x").unwrap_err();
        assert!(err.0.contains("needs 24 bytes, the data has 16"), "{err}");
        // an unsupported dtype
        let mut e = Encoder::new();
        e.map(1).str("x").map(4);
        e.bin(b"__ndarray__")
            .bool(true)
            .bin(b"data")
            .bin(&[0; 8])
            .bin(b"dtype")
            .str("<c8")
            .bin(b"shape")
            .array(1)
            .int(1);
        assert!(NdArray::field(&decode(&e.buf).unwrap(), "x").unwrap_err().0.contains("\"<c8\" is not supported"));
        // a dimension product that overflows
        let b = one(|e| put_ndarray(e, Dtype::F64, &[usize::MAX / 2, 4], &[]));
        assert!(NdArray::field(&decode(&b).unwrap(), "x").is_err());
        // NaN in a fixed-size vector
        let b = one(|e| put_f32(e, &[3], &[0.0, f32::NAN, 1.0]));
        assert!(fixed::<3>(&decode(&b).unwrap(), "x").unwrap_err().0.contains("element 1 is not finite"));
    }

    #[test]
    fn lists_scalars_and_flags() {
        let mut e = Encoder::new();
        e.map(4).str("l").array(2).int(3).f64(4.5).str("ids").array(2).int(7).int(-1);
        e.str("f").bool(true).str("n").int(12);
        let m = decode(&e.buf).unwrap();
        assert_eq!(numbers(&m, "l").unwrap(), Some(vec![3.0, 4.5]));
        assert_eq!(ids(&m, "ids").unwrap(), Some(vec![7, -1]));
        assert!(flag(&m, "f").unwrap());
        assert!(!flag(&m, "absent").unwrap());
        assert_eq!(uint(&m, "n").unwrap(), Some(12));
        assert!(text(&m, "n").unwrap_err().0.contains("expected a string, got int"));
    }
}
