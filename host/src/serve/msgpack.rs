//! MessagePack, the subset the policy wire uses, decoded from a byte slice without copying.
//!
//! Written here rather than taken from a general decoder because the server decodes
//! untrusted frames: every container's length is checked against the bytes left and against a
//! budget of [`MAX_ELEMENTS`] values per message before anything is allocated, nesting stops
//! at [`MAX_DEPTH`], and strings and binaries borrow from the frame. So a frame of `n` bytes
//! costs at most a few hundred kB of decoded values, whatever it claims.

use std::fmt;

/// Deepest nesting of arrays and maps accepted.
pub const MAX_DEPTH: usize = 8;

/// Most values (container elements, map keys and values) one message may hold.
pub const MAX_ELEMENTS: usize = 4096;

/// A decoded value; strings and binaries borrow from the message.
#[derive(Debug, Clone, PartialEq)]
pub enum Value<'a> {
    /// `nil`.
    Nil,
    /// `true` / `false`.
    Bool(bool),
    /// A signed integer (every integer that fits `i64`).
    Int(i64),
    /// An unsigned integer above `i64::MAX`.
    UInt(u64),
    /// A 32-bit float.
    F32(f32),
    /// A 64-bit float.
    F64(f64),
    /// A UTF-8 string.
    Str(&'a str),
    /// A byte string.
    Bin(&'a [u8]),
    /// An array.
    Array(Vec<Value<'a>>),
    /// A map, in wire order.
    Map(Vec<(Value<'a>, Value<'a>)>),
    /// An extension value (type, data); the wire does not use them, they decode so that an
    /// error can name them.
    Ext(i8, &'a [u8]),
}

impl<'a> Value<'a> {
    /// The text of a string, or of a byte string that is UTF-8 (numpy's msgpack writes map
    /// keys as byte strings).
    pub fn as_text(&self) -> Option<&'a str> {
        match *self {
            Value::Str(s) => Some(s),
            Value::Bin(b) => std::str::from_utf8(b).ok(),
            _ => None,
        }
    }

    /// The entry of a map under `key` (a string or byte-string key).
    pub fn get(&self, key: &str) -> Option<&Value<'a>> {
        match self {
            Value::Map(m) => m.iter().find(|(k, _)| k.as_text() == Some(key)).map(|(_, v)| v),
            _ => None,
        }
    }

    /// The name of the value's kind, for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::Nil => "nil",
            Value::Bool(_) => "bool",
            Value::Int(_) | Value::UInt(_) => "int",
            Value::F32(_) | Value::F64(_) => "float",
            Value::Str(_) => "str",
            Value::Bin(_) => "bytes",
            Value::Array(_) => "array",
            Value::Map(_) => "map",
            Value::Ext(..) => "ext",
        }
    }

    /// The value as an `f64` when it is a number.
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Int(i) => Some(i as f64),
            Value::UInt(u) => Some(u as f64),
            Value::F32(f) => Some(f64::from(f)),
            Value::F64(f) => Some(f),
            _ => None,
        }
    }

    /// The value as an `i64` when it is an integer that fits.
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Int(i) => Some(i),
            _ => None,
        }
    }
}

/// Why a message did not decode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DecodeError {
    /// The message ends inside a value (`needed` more bytes at `offset`).
    Truncated { offset: usize, needed: usize },
    /// A byte that starts no MessagePack value (0xc1).
    BadMarker { offset: usize, marker: u8 },
    /// A string that is not UTF-8.
    BadUtf8 { offset: usize },
    /// Nesting deeper than [`MAX_DEPTH`].
    TooDeep,
    /// More than [`MAX_ELEMENTS`] values in one message.
    TooManyValues,
    /// Bytes left after the first value.
    Trailing { offset: usize },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DecodeError::Truncated { offset, needed } => {
                write!(f, "msgpack: the message ends at byte {offset}, {needed} more bytes expected")
            }
            DecodeError::BadMarker { offset, marker } => {
                write!(f, "msgpack: byte {offset} (0x{marker:02x}) starts no value")
            }
            DecodeError::BadUtf8 { offset } => write!(f, "msgpack: the string at byte {offset} is not UTF-8"),
            DecodeError::TooDeep => write!(f, "msgpack: nested deeper than {MAX_DEPTH} levels"),
            DecodeError::TooManyValues => write!(f, "msgpack: more than {MAX_ELEMENTS} values in one message"),
            DecodeError::Trailing { offset } => write!(f, "msgpack: bytes left after the value, from byte {offset}"),
        }
    }
}

impl std::error::Error for DecodeError {}

/// Decodes one message: exactly one value, nothing after it.
pub fn decode(bytes: &[u8]) -> Result<Value<'_>, DecodeError> {
    let mut d = Decoder { bytes, pos: 0, budget: MAX_ELEMENTS };
    let v = d.value(0)?;
    if d.pos != bytes.len() {
        return Err(DecodeError::Trailing { offset: d.pos });
    }
    Ok(v)
}

struct Decoder<'a> {
    bytes: &'a [u8],
    pos: usize,
    budget: usize,
}

impl<'a> Decoder<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let left = self.bytes.len() - self.pos;
        if n > left {
            return Err(DecodeError::Truncated { offset: self.bytes.len(), needed: n - left });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn be<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    fn len(&mut self, width: usize) -> Result<usize, DecodeError> {
        Ok(match width {
            1 => usize::from(self.be::<1>()?[0]),
            2 => usize::from(u16::from_be_bytes(self.be()?)),
            _ => u32::from_be_bytes(self.be()?) as usize,
        })
    }

    fn text(&mut self, n: usize) -> Result<Value<'a>, DecodeError> {
        let offset = self.pos;
        let b = self.take(n)?;
        std::str::from_utf8(b).map(Value::Str).map_err(|_| DecodeError::BadUtf8 { offset })
    }

    fn reserve(&mut self, n: usize) -> Result<(), DecodeError> {
        // every element takes at least one byte, so a claim beyond the bytes left is a lie
        if n > self.bytes.len() - self.pos {
            return Err(DecodeError::Truncated { offset: self.bytes.len(), needed: n - (self.bytes.len() - self.pos) });
        }
        self.budget = self.budget.checked_sub(n).ok_or(DecodeError::TooManyValues)?;
        Ok(())
    }

    fn array(&mut self, n: usize, depth: usize) -> Result<Value<'a>, DecodeError> {
        self.reserve(n)?;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            v.push(self.value(depth + 1)?);
        }
        Ok(Value::Array(v))
    }

    fn map(&mut self, n: usize, depth: usize) -> Result<Value<'a>, DecodeError> {
        self.reserve(n.saturating_mul(2))?;
        let mut m = Vec::with_capacity(n);
        for _ in 0..n {
            let k = self.value(depth + 1)?;
            let v = self.value(depth + 1)?;
            m.push((k, v));
        }
        Ok(Value::Map(m))
    }

    fn ext(&mut self, n: usize) -> Result<Value<'a>, DecodeError> {
        let t = self.be::<1>()?[0] as i8;
        Ok(Value::Ext(t, self.take(n)?))
    }

    fn value(&mut self, depth: usize) -> Result<Value<'a>, DecodeError> {
        if depth > MAX_DEPTH {
            return Err(DecodeError::TooDeep);
        }
        let offset = self.pos;
        let m = self.be::<1>()?[0];
        Ok(match m {
            0x00..=0x7f => Value::Int(i64::from(m)),
            0x80..=0x8f => return self.map(usize::from(m & 0x0f), depth),
            0x90..=0x9f => return self.array(usize::from(m & 0x0f), depth),
            0xa0..=0xbf => return self.text(usize::from(m & 0x1f)),
            0xc0 => Value::Nil,
            0xc1 => return Err(DecodeError::BadMarker { offset, marker: m }),
            0xc2 => Value::Bool(false),
            0xc3 => Value::Bool(true),
            0xc4..=0xc6 => {
                let n = self.len(1 << (m - 0xc4))?;
                Value::Bin(self.take(n)?)
            }
            0xc7..=0xc9 => {
                let n = self.len(1 << (m - 0xc7))?;
                return self.ext(n);
            }
            0xca => Value::F32(f32::from_be_bytes(self.be()?)),
            0xcb => Value::F64(f64::from_be_bytes(self.be()?)),
            0xcc => Value::Int(i64::from(self.be::<1>()?[0])),
            0xcd => Value::Int(i64::from(u16::from_be_bytes(self.be()?))),
            0xce => Value::Int(i64::from(u32::from_be_bytes(self.be()?))),
            0xcf => {
                let u = u64::from_be_bytes(self.be()?);
                i64::try_from(u).map_or(Value::UInt(u), Value::Int)
            }
            0xd0 => Value::Int(i64::from(self.be::<1>()?[0] as i8)),
            0xd1 => Value::Int(i64::from(i16::from_be_bytes(self.be()?))),
            0xd2 => Value::Int(i64::from(i32::from_be_bytes(self.be()?))),
            0xd3 => Value::Int(i64::from_be_bytes(self.be()?)),
            0xd4..=0xd8 => return self.ext(1 << (m - 0xd4)),
            0xd9..=0xdb => {
                let n = self.len(1 << (m - 0xd9))?;
                return self.text(n);
            }
            0xdc | 0xdd => {
                let n = self.len(if m == 0xdc { 2 } else { 4 })?;
                return self.array(n, depth);
            }
            0xde | 0xdf => {
                let n = self.len(if m == 0xde { 2 } else { 4 })?;
                return self.map(n, depth);
            }
            0xe0..=0xff => Value::Int(i64::from(m as i8)),
        })
    }
}

/// Writes MessagePack into a growing buffer (the smallest encoding of each integer, as
/// Python's `msgpack` does).
#[derive(Debug, Default)]
pub struct Encoder {
    /// The bytes written so far.
    pub buf: Vec<u8>,
}

impl Encoder {
    /// An empty encoder.
    pub fn new() -> Self {
        Encoder::default()
    }

    /// `nil`.
    pub fn nil(&mut self) -> &mut Self {
        self.buf.push(0xc0);
        self
    }

    /// A bool.
    pub fn bool(&mut self, b: bool) -> &mut Self {
        self.buf.push(if b { 0xc3 } else { 0xc2 });
        self
    }

    /// An integer.
    pub fn int(&mut self, i: i64) -> &mut Self {
        match i {
            0..=0x7f => self.buf.push(i as u8),
            -32..=-1 => self.buf.push(i as i8 as u8),
            0x80..=0xff => self.buf.extend([0xcc, i as u8]),
            0x100..=0xffff => self.header(0xcd, &(i as u16).to_be_bytes()),
            0x1_0000..=0xffff_ffff => self.header(0xce, &(i as u32).to_be_bytes()),
            -0x80..=-33 => self.buf.extend([0xd0, i as i8 as u8]),
            -0x8000..=-0x81 => self.header(0xd1, &(i as i16).to_be_bytes()),
            -0x8000_0000..=-0x8001 => self.header(0xd2, &(i as i32).to_be_bytes()),
            _ if i > 0 => self.header(0xcf, &(i as u64).to_be_bytes()),
            _ => self.header(0xd3, &i.to_be_bytes()),
        }
        self
    }

    /// A 64-bit float (Python floats are doubles).
    pub fn f64(&mut self, f: f64) -> &mut Self {
        self.header(0xcb, &f.to_be_bytes());
        self
    }

    /// A string.
    pub fn str(&mut self, s: &str) -> &mut Self {
        let n = s.len();
        match n {
            0..=31 => self.buf.push(0xa0 | n as u8),
            32..=0xff => self.buf.extend([0xd9, n as u8]),
            0x100..=0xffff => self.header(0xda, &(n as u16).to_be_bytes()),
            _ => self.header(0xdb, &(n as u32).to_be_bytes()),
        }
        self.buf.extend_from_slice(s.as_bytes());
        self
    }

    /// A byte string.
    pub fn bin(&mut self, b: &[u8]) -> &mut Self {
        let n = b.len();
        match n {
            0..=0xff => self.buf.extend([0xc4, n as u8]),
            0x100..=0xffff => self.header(0xc5, &(n as u16).to_be_bytes()),
            _ => self.header(0xc6, &(n as u32).to_be_bytes()),
        }
        self.buf.extend_from_slice(b);
        self
    }

    /// The header of an array of `n` values (write them next).
    pub fn array(&mut self, n: usize) -> &mut Self {
        match n {
            0..=15 => self.buf.push(0x90 | n as u8),
            16..=0xffff => self.header(0xdc, &(n as u16).to_be_bytes()),
            _ => self.header(0xdd, &(n as u32).to_be_bytes()),
        }
        self
    }

    /// The header of a map of `n` entries (write key, value, key, value… next).
    pub fn map(&mut self, n: usize) -> &mut Self {
        match n {
            0..=15 => self.buf.push(0x80 | n as u8),
            16..=0xffff => self.header(0xde, &(n as u16).to_be_bytes()),
            _ => self.header(0xdf, &(n as u32).to_be_bytes()),
        }
        self
    }

    fn header(&mut self, marker: u8, len: &[u8]) {
        self.buf.push(marker);
        self.buf.extend_from_slice(len);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_round_trips() {
        let mut e = Encoder::new();
        e.map(3).str("a").array(4).nil().bool(true).f64(1.5).bin(&[1, 2, 3]);
        e.bin(b"k").int(-1).str("ints").array(9);
        for i in [0, 127, 128, 65_535, 65_536, -33, -129, -40_000, i64::MIN] {
            e.int(i);
        }
        let v = decode(&e.buf).unwrap();
        assert_eq!(
            v.get("a").unwrap(),
            &Value::Array(vec![Value::Nil, Value::Bool(true), Value::F64(1.5), Value::Bin(&[1, 2, 3])])
        );
        assert_eq!(v.get("k").unwrap().as_i64(), Some(-1));
        let Value::Array(ints) = v.get("ints").unwrap() else { panic!() };
        let back: Vec<i64> = ints.iter().map(|x| x.as_i64().unwrap()).collect();
        assert_eq!(back, [0, 127, 128, 65_535, 65_536, -33, -129, -40_000, i64::MIN]);
    }

    #[test]
    fn a_lying_length_is_refused_before_allocating() {
        // an array claiming 2^32 - 1 elements in a 5-byte message
        assert!(matches!(decode(&[0xdd, 0xff, 0xff, 0xff, 0xff]), Err(DecodeError::Truncated { .. })));
        // a binary claiming 4 GB
        assert!(matches!(decode(&[0xc6, 0xff, 0xff, 0xff, 0xff, 0]), Err(DecodeError::Truncated { .. })));
        // nesting
        assert_eq!(decode(&[0x91; 64]), Err(DecodeError::TooDeep));
        // too many values
        let mut e = Encoder::new();
        e.array(MAX_ELEMENTS + 1);
        for _ in 0..=MAX_ELEMENTS {
            e.nil();
        }
        assert_eq!(decode(&e.buf), Err(DecodeError::TooManyValues));
        assert_eq!(decode(&[0xc1]), Err(DecodeError::BadMarker { offset: 0, marker: 0xc1 }));
        assert_eq!(decode(&[0xc0, 0xc0]), Err(DecodeError::Trailing { offset: 1 }));
        assert_eq!(decode(&[0xa2, 0xff, 0xfe]), Err(DecodeError::BadUtf8 { offset: 1 }));
    }
}
