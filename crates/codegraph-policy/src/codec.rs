//! The msgpack-numpy message types: [`Value`], [`NdArray`], [`DType`], the decoder's
//! [`CodecLimits`] and its [`CodecError`]. Reading is in `decode.rs`, writing in `encode.rs`.

use bytes::Bytes;
use thiserror::Error;

/// Why a message was rejected.
#[derive(Debug, Error, PartialEq, Eq)]
#[non_exhaustive]
pub enum CodecError {
    /// Not valid msgpack (or truncated).
    #[error("malformed msgpack: {0}")]
    Msgpack(String),
    /// More bytes than the frame limit.
    #[error("message of {size} bytes exceeds the limit of {limit}")]
    TooLarge {
        /// Bytes received.
        size: usize,
        /// The limit.
        limit: usize,
    },
    /// Bytes left after the message.
    #[error("{0} trailing bytes after the message")]
    Trailing(usize),
    /// A map key that is neither a string nor an openpi array marker.
    #[error("map keys must be strings (found {0}); numpy arrays must use bin keys as openpi does")]
    KeyType(String),
    /// An array map with a missing or mistyped field.
    #[error("bad numpy array: {0}")]
    BadArray(String),
    /// A dtype this codec does not carry.
    #[error("unsupported dtype `{0}` (u8, i32, i64, f32, f64, bool: |u1 <i4 <i8 <f4 <f8 |b1)")]
    DType(String),
    /// Data length that does not match shape x itemsize.
    #[error("array data is {got} bytes but shape {shape:?} x {itemsize} bytes needs {expected}")]
    DataLength {
        /// Bytes given.
        got: usize,
        /// Bytes needed.
        expected: usize,
        /// Declared shape.
        shape: Vec<u64>,
        /// Bytes per element.
        itemsize: usize,
    },
    /// A shape with too many elements or dimensions.
    #[error("absurd array shape {0:?}")]
    Shape(Vec<u64>),
}

/// Bounds on what a decoder accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CodecLimits {
    /// Largest message, bytes. Default 512 MiB (openpi has no limit; images are large).
    pub max_bytes: usize,
    /// Deepest nesting of maps and arrays. Default 32.
    pub max_depth: usize,
    /// Most dimensions of an array. Default 8.
    pub max_dims: usize,
    /// Most values (scalars, strings, list items, map keys and values) in one message,
    /// counted before they are allocated. Default 1,048,576 (openpi messages hold tens).
    pub max_values: usize,
}

impl Default for CodecLimits {
    fn default() -> Self {
        Self {
            max_bytes: 512 << 20,
            max_depth: 32,
            max_dims: 8,
            max_values: 1 << 20,
        }
    }
}

/// Element types openpi messages use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    /// `|u1`.
    U8,
    /// `<u2` (e.g. depth in millimetres).
    U16,
    /// `<i4`.
    I32,
    /// `<i8`.
    I64,
    /// `<f4`.
    F32,
    /// `<f8`.
    F64,
    /// `|b1`.
    Bool,
}

impl DType {
    /// numpy's `dtype.str`.
    pub fn numpy_str(self) -> &'static str {
        match self {
            DType::U8 => "|u1",
            DType::U16 => "<u2",
            DType::I32 => "<i4",
            DType::I64 => "<i8",
            DType::F32 => "<f4",
            DType::F64 => "<f8",
            DType::Bool => "|b1",
        }
    }

    /// Parses numpy's `dtype.str` (little-endian only, as every openpi peer sends).
    pub fn parse(s: &str) -> Option<DType> {
        [
            DType::U8,
            DType::U16,
            DType::I32,
            DType::I64,
            DType::F32,
            DType::F64,
            DType::Bool,
        ]
        .into_iter()
        .find(|d| d.numpy_str() == s)
    }

    /// Bytes per element.
    pub fn itemsize(self) -> usize {
        match self {
            DType::U8 | DType::Bool => 1,
            DType::U16 => 2,
            DType::I32 | DType::F32 => 4,
            DType::I64 | DType::F64 => 8,
        }
    }
}

/// A numpy array: C-order little-endian bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    /// Element type.
    pub dtype: DType,
    /// Shape.
    pub shape: Vec<usize>,
    /// `shape.product() * itemsize` bytes. A shared buffer: arrays decoded from a received
    /// message are slices of it (no copy); see [`NdArray::modify`] to change them.
    pub data: Bytes,
}

impl NdArray {
    /// An array from f32 values.
    pub fn from_f32(shape: Vec<usize>, values: &[f32]) -> Self {
        Self {
            dtype: DType::F32,
            shape,
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// Changes the bytes: in place when this array owns them alone, else on a copy that then
    /// replaces them (the message they were sliced from is not written to).
    pub fn modify<R>(&mut self, f: impl FnOnce(&mut [u8]) -> R) -> R {
        let mut bytes = match std::mem::take(&mut self.data).try_into_mut() {
            Ok(unique) => unique,
            Err(shared) => bytes::BytesMut::from(&shared[..]),
        };
        let out = f(&mut bytes);
        self.data = bytes.freeze();
        out
    }

    /// A `|u1` array (e.g. an HWC image) from its bytes.
    pub fn from_u8(shape: Vec<usize>, data: Vec<u8>) -> Self {
        Self {
            dtype: DType::U8,
            shape,
            data: data.into(),
        }
    }

    /// An array from f64 values.
    pub fn from_f64(shape: Vec<usize>, values: &[f64]) -> Self {
        Self {
            dtype: DType::F64,
            shape,
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// The elements as f64 (any numeric dtype).
    pub fn to_f64(&self) -> Vec<f64> {
        let w = self.dtype.itemsize();
        self.data
            .chunks_exact(w)
            .map(|c| match self.dtype {
                DType::U8 => f64::from(c[0]),
                DType::U16 => f64::from(u16::from_le_bytes([c[0], c[1]])),
                DType::Bool => f64::from(u8::from(c[0] != 0)),
                DType::I32 => f64::from(i32::from_le_bytes([c[0], c[1], c[2], c[3]])),
                DType::F32 => f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
                DType::I64 => {
                    i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f64
                }
                DType::F64 => f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]),
            })
            .collect()
    }
}

/// A decoded openpi message value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// `None`.
    Nil,
    /// A bool.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A float (Python floats are f64).
    Float(f64),
    /// A string.
    Str(String),
    /// Bytes.
    Bin(Vec<u8>),
    /// A list or tuple.
    Array(Vec<Value>),
    /// A str-keyed map, in wire order.
    Map(Vec<(String, Value)>),
    /// A numpy array.
    NdArray(NdArray),
    /// A numpy scalar: its dtype and Python value.
    Scalar(DType, Box<Value>),
}

impl Value {
    /// The entry `key` of a map.
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Map(entries) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// The entry `key` of a map, mutably.
    pub fn get_mut(&mut self, key: &str) -> Option<&mut Value> {
        match self {
            Value::Map(entries) => entries.iter_mut().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// Sets `key` of a map (replacing it in place, or appending); no-op on non-maps.
    pub fn insert(&mut self, key: &str, value: Value) {
        if let Value::Map(entries) = self {
            match entries.iter_mut().find(|(k, _)| k == key) {
                Some((_, v)) => *v = value,
                None => entries.push((key.to_owned(), value)),
            }
        }
    }

    /// Removes and returns `key` of a map.
    pub fn remove(&mut self, key: &str) -> Option<Value> {
        match self {
            Value::Map(entries) => {
                let i = entries.iter().position(|(k, _)| k == key)?;
                Some(entries.remove(i).1)
            }
            _ => None,
        }
    }

    /// The string, if this is one.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    /// A number as f64 (ints, floats and numpy scalars of either).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Int(i) => Some(*i as f64),
            Value::Float(f) => Some(*f),
            Value::Bool(b) => Some(f64::from(u8::from(*b))),
            Value::Scalar(_, v) => v.as_f64(),
            _ => None,
        }
    }

    /// A short name of the variant, for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::Nil => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Str(_) => "str",
            Value::Bin(_) => "bytes",
            Value::Array(_) => "list",
            Value::Map(_) => "dict",
            Value::NdArray(_) => "ndarray",
            Value::Scalar(..) => "numpy scalar",
        }
    }
}
