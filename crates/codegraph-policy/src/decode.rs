//! The msgpack-numpy reader.
//!
//! Written by hand (rather than through `rmpv`'s value tree) for two bounds a server facing
//! the network needs: array data is not copied when the message is a shared buffer
//! ([`decode_shared`]: arrays of at least [`SHARE_MIN_BYTES`] become slices of it, so a
//! request costs its frame once, not twice), and the number of values is limited before they
//! are allocated ([`CodecLimits::max_values`]: a 64 MiB frame of one-byte `nil`s would
//! otherwise become gigabytes of tree). Nothing from the wire is trusted: lengths are checked
//! against the bytes left before anything is reserved.

use crate::codec::{CodecError, CodecLimits, DType, NdArray, Value};
use bytes::Bytes;

/// Arrays at least this large share the buffer given to [`decode_shared`]; smaller ones are
/// copied, so they do not keep a large message alive.
pub const SHARE_MIN_BYTES: usize = 64 * 1024;

/// Decodes one message, rejecting malformed input; array data is copied out of `bytes`.
pub fn decode(bytes: &[u8], limits: &CodecLimits) -> Result<Value, CodecError> {
    read(bytes, None, limits)
}

/// [`decode`] of a shared buffer (e.g. a received websocket message): large arrays become
/// zero-copy slices of it.
pub fn decode_shared(bytes: &Bytes, limits: &CodecLimits) -> Result<Value, CodecError> {
    read(bytes, Some(bytes), limits)
}

fn read(bytes: &[u8], shared: Option<&Bytes>, limits: &CodecLimits) -> Result<Value, CodecError> {
    if bytes.len() > limits.max_bytes {
        return Err(CodecError::TooLarge {
            size: bytes.len(),
            limit: limits.max_bytes,
        });
    }
    let mut reader = Reader {
        buf: bytes,
        pos: 0,
        shared,
        limits,
        values: 0,
    };
    let value = reader.value(limits.max_depth)?;
    if reader.pos < bytes.len() {
        return Err(CodecError::Trailing(bytes.len() - reader.pos));
    }
    Ok(value)
}

/// A parsed item: a value, or bytes left unconverted (array data, bin map keys).
enum Item<'a> {
    Value(Value),
    Bin(&'a [u8]),
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    shared: Option<&'a Bytes>,
    limits: &'a CodecLimits,
    values: usize,
}

fn malformed(reason: String) -> CodecError {
    CodecError::Msgpack(reason)
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        let left = self.buf.len() - self.pos;
        if n > left {
            return Err(malformed(format!(
                "truncated: {n} bytes needed at offset {}, {left} left",
                self.pos
            )));
        }
        let out = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn be<const N: usize>(&mut self) -> Result<[u8; N], CodecError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    fn len_u8(&mut self) -> Result<usize, CodecError> {
        Ok(usize::from(self.be::<1>()?[0]))
    }

    fn len_u16(&mut self) -> Result<usize, CodecError> {
        Ok(usize::from(u16::from_be_bytes(self.be()?)))
    }

    fn len_u32(&mut self) -> Result<usize, CodecError> {
        usize::try_from(u32::from_be_bytes(self.be()?))
            .map_err(|_| malformed("length does not fit this platform".into()))
    }

    /// Counts `n` more values against the limit, before anything is allocated for them.
    fn count(&mut self, n: usize) -> Result<(), CodecError> {
        self.values = self.values.saturating_add(n);
        if self.values > self.limits.max_values {
            return Err(malformed(format!(
                "more than {} values in one message",
                self.limits.max_values
            )));
        }
        Ok(())
    }

    fn value(&mut self, depth: usize) -> Result<Value, CodecError> {
        Ok(match self.item(depth)? {
            Item::Value(v) => v,
            Item::Bin(b) => Value::Bin(b.to_vec()),
        })
    }

    fn item(&mut self, depth: usize) -> Result<Item<'a>, CodecError> {
        self.count(1)?;
        let marker = self.be::<1>()?[0];
        let value = match marker {
            0x00..=0x7f => Value::Int(i64::from(marker)),
            0xe0..=0xff => Value::Int(i64::from(marker as i8)),
            0x80..=0x8f => return self.map(usize::from(marker & 0x0f), depth),
            0x90..=0x9f => self.array(usize::from(marker & 0x0f), depth)?,
            0xa0..=0xbf => self.string(usize::from(marker & 0x1f), "string")?,
            0xc0 => Value::Nil,
            0xc2 => Value::Bool(false),
            0xc3 => Value::Bool(true),
            0xc4 => return self.bin(Self::len_u8),
            0xc5 => return self.bin(Self::len_u16),
            0xc6 => return self.bin(Self::len_u32),
            0xc7..=0xc9 | 0xd4..=0xd8 => return Err(self.ext(marker)),
            0xca => Value::Float(f64::from(f32::from_be_bytes(self.be()?))),
            0xcb => Value::Float(f64::from_be_bytes(self.be()?)),
            0xcc => Value::Int(i64::from(self.be::<1>()?[0])),
            0xcd => Value::Int(i64::from(u16::from_be_bytes(self.be()?))),
            0xce => Value::Int(i64::from(u32::from_be_bytes(self.be()?))),
            0xcf => {
                let u = u64::from_be_bytes(self.be()?);
                Value::Int(
                    i64::try_from(u)
                        .map_err(|_| malformed(format!("integer {u} does not fit i64")))?,
                )
            }
            0xd0 => Value::Int(i64::from(i8::from_be_bytes(self.be()?))),
            0xd1 => Value::Int(i64::from(i16::from_be_bytes(self.be()?))),
            0xd2 => Value::Int(i64::from(i32::from_be_bytes(self.be()?))),
            0xd3 => Value::Int(i64::from_be_bytes(self.be()?)),
            0xd9 => {
                let n = self.len_u8()?;
                self.string(n, "string")?
            }
            0xda => {
                let n = self.len_u16()?;
                self.string(n, "string")?
            }
            0xdb => {
                let n = self.len_u32()?;
                self.string(n, "string")?
            }
            0xdc => {
                let n = self.len_u16()?;
                self.array(n, depth)?
            }
            0xdd => {
                let n = self.len_u32()?;
                self.array(n, depth)?
            }
            0xde => {
                let n = self.len_u16()?;
                return self.map(n, depth);
            }
            0xdf => {
                let n = self.len_u32()?;
                return self.map(n, depth);
            }
            0xc1 => return Err(malformed("reserved marker 0xc1".into())),
        };
        Ok(Item::Value(value))
    }

    fn ext(&mut self, marker: u8) -> CodecError {
        let kind = match marker {
            0xc7 => self.len_u8().and_then(|_| self.be::<1>()),
            0xc8 => self.len_u16().and_then(|_| self.be::<1>()),
            0xc9 => self.len_u32().and_then(|_| self.be::<1>()),
            _ => self.be::<1>(),
        };
        match kind {
            Ok([t]) => malformed(format!(
                "msgpack ext type {} is not used by openpi",
                t as i8
            )),
            Err(e) => e,
        }
    }

    fn bin(
        &mut self,
        len: impl FnOnce(&mut Self) -> Result<usize, CodecError>,
    ) -> Result<Item<'a>, CodecError> {
        let n = len(self)?;
        Ok(Item::Bin(self.take(n)?))
    }

    fn string(&mut self, n: usize, what: &str) -> Result<Value, CodecError> {
        let bytes = self.take(n)?;
        let s =
            std::str::from_utf8(bytes).map_err(|_| malformed(format!("{what} is not UTF-8")))?;
        Ok(Value::Str(s.to_owned()))
    }

    fn nested(&self, depth: usize) -> Result<usize, CodecError> {
        depth
            .checked_sub(1)
            .ok_or_else(|| malformed(format!("nesting deeper than {}", self.limits.max_depth)))
    }

    /// Room for `n` items, each at least one byte: never more than the bytes left.
    fn capacity(&self, n: usize) -> usize {
        n.min(self.buf.len() - self.pos)
    }

    fn array(&mut self, n: usize, depth: usize) -> Result<Value, CodecError> {
        let depth = self.nested(depth)?;
        let mut items = Vec::with_capacity(self.capacity(n));
        for _ in 0..n {
            items.push(self.value(depth)?);
        }
        Ok(Value::Array(items))
    }

    fn map(&mut self, n: usize, depth: usize) -> Result<Item<'a>, CodecError> {
        let depth = self.nested(depth)?;
        let mut entries: Vec<(Item<'a>, Item<'a>)> = Vec::with_capacity(self.capacity(n));
        for _ in 0..n {
            let key = self.item(depth)?;
            let value = self.item(depth)?;
            entries.push((key, value));
        }
        let marker = |name: &[u8]| {
            entries
                .iter()
                .any(|(k, _)| matches!(k, Item::Bin(b) if *b == name))
        };
        if marker(b"__ndarray__") {
            return self
                .ndarray(entries)
                .map(|a| Item::Value(Value::NdArray(a)));
        }
        if marker(b"__npgeneric__") {
            return scalar(entries).map(Item::Value);
        }
        let mut out = Vec::with_capacity(entries.len());
        for (k, v) in entries {
            let key = match k {
                Item::Value(Value::Str(s)) => s,
                Item::Value(other) => return Err(CodecError::KeyType(describe(&other))),
                Item::Bin(b) => {
                    return Err(CodecError::KeyType(format!(
                        "bytes {:?}",
                        String::from_utf8_lossy(b)
                    )))
                }
            };
            out.push((key, owned(v)));
        }
        Ok(Item::Value(Value::Map(out)))
    }

    fn ndarray(&self, entries: Vec<(Item<'a>, Item<'a>)>) -> Result<NdArray, CodecError> {
        let f = fields(entries);
        let dtype = dtype_of(f.dtype, "array")?;
        let Some(Item::Bin(data)) = f.data else {
            return Err(CodecError::BadArray("no bin `data`".into()));
        };
        let Some(Item::Value(Value::Array(dims))) = f.shape else {
            return Err(CodecError::BadArray("no `shape` list".into()));
        };
        let shape: Vec<u64> = dims
            .iter()
            .map(|d| match d {
                Value::Int(i) => u64::try_from(*i)
                    .map_err(|_| CodecError::BadArray(format!("shape entry integer {i}"))),
                other => Err(CodecError::BadArray(format!(
                    "shape entry {}",
                    describe(other)
                ))),
            })
            .collect::<Result<_, _>>()?;
        if shape.len() > self.limits.max_dims {
            return Err(CodecError::Shape(shape));
        }
        let count = shape
            .iter()
            .try_fold(1u64, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| CodecError::Shape(shape.clone()))?;
        let expected = count
            .checked_mul(dtype.itemsize() as u64)
            .filter(|&n| n <= self.limits.max_bytes as u64)
            .ok_or_else(|| CodecError::Shape(shape.clone()))?;
        if expected != data.len() as u64 {
            return Err(CodecError::DataLength {
                got: data.len(),
                expected: usize::try_from(expected).unwrap_or(usize::MAX),
                shape,
                itemsize: dtype.itemsize(),
            });
        }
        let data = match self.shared {
            Some(buffer) if data.len() >= SHARE_MIN_BYTES => buffer.slice_ref(data),
            _ => Bytes::copy_from_slice(data),
        };
        Ok(NdArray {
            dtype,
            shape: shape
                .into_iter()
                .map(|d| usize::try_from(d).unwrap_or(usize::MAX))
                .collect(),
            data,
        })
    }
}

fn owned(item: Item<'_>) -> Value {
    match item {
        Item::Value(v) => v,
        Item::Bin(b) => Value::Bin(b.to_vec()),
    }
}

/// A short description of a value, for error messages.
fn describe(v: &Value) -> String {
    match v {
        Value::Int(i) => format!("integer {i}"),
        Value::Nil => "nil".into(),
        Value::Bool(b) => format!("bool {b}"),
        Value::Float(_) => "float".into(),
        Value::Bin(b) => format!("bytes {:?}", String::from_utf8_lossy(b)),
        Value::Array(_) => "array".into(),
        Value::Str(_) => "string".into(),
        Value::Map(_) | Value::NdArray(_) | Value::Scalar(..) => "map".into(),
    }
}

/// The bin-keyed fields of an array or scalar map.
#[derive(Default)]
struct Fields<'a> {
    data: Option<Item<'a>>,
    dtype: Option<Item<'a>>,
    shape: Option<Item<'a>>,
}

fn fields<'a>(entries: Vec<(Item<'a>, Item<'a>)>) -> Fields<'a> {
    let mut f = Fields::default();
    for (k, v) in entries {
        match k {
            Item::Bin(b"data") => f.data = Some(v),
            Item::Bin(b"dtype") => f.dtype = Some(v),
            Item::Bin(b"shape") => f.shape = Some(v),
            _ => {}
        }
    }
    f
}

fn dtype_of(dtype: Option<Item<'_>>, what: &str) -> Result<DType, CodecError> {
    let Some(Item::Value(Value::Str(s))) = dtype else {
        return Err(CodecError::BadArray(format!(
            "{what} without a str `dtype`"
        )));
    };
    DType::parse(&s).ok_or(CodecError::DType(s))
}

fn scalar(entries: Vec<(Item<'_>, Item<'_>)>) -> Result<Value, CodecError> {
    let f = fields(entries);
    let dtype = dtype_of(f.dtype, "numpy scalar")?;
    let data = f
        .data
        .ok_or_else(|| CodecError::BadArray("numpy scalar without `data`".into()))?;
    Ok(Value::Scalar(dtype, Box::new(owned(data))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::encode;

    fn image(n: usize) -> Value {
        Value::Map(vec![
            (
                "big".into(),
                Value::NdArray(NdArray::from_u8(vec![n], vec![5; n])),
            ),
            (
                "small".into(),
                Value::NdArray(NdArray::from_u8(vec![3], vec![1, 2, 3])),
            ),
        ])
    }

    fn array<'v>(v: &'v Value, key: &str) -> &'v NdArray {
        match v.get(key) {
            Some(Value::NdArray(a)) => a,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn large_arrays_share_the_message_and_small_ones_are_copied() {
        let message = Bytes::from(encode(&image(SHARE_MIN_BYTES)));
        let range = message.as_ptr() as usize..message.as_ptr() as usize + message.len();
        let v = decode_shared(&message, &CodecLimits::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            range.contains(&(array(&v, "big").data.as_ptr() as usize)),
            "shared"
        );
        assert!(
            !range.contains(&(array(&v, "small").data.as_ptr() as usize)),
            "copied"
        );
        let copied = decode(&message, &CodecLimits::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(!range.contains(&(array(&copied, "big").data.as_ptr() as usize)));
        assert_eq!(v, copied);
    }

    #[test]
    fn the_number_of_values_is_bounded_before_allocation() {
        // An array header claiming 2^32 - 1 nils, and 1M of them present.
        let mut bytes = vec![0xdd, 0xff, 0xff, 0xff, 0xff];
        bytes.extend(std::iter::repeat_n(0xc0, 1 << 20));
        let limits = CodecLimits {
            max_values: 1000,
            ..CodecLimits::default()
        };
        let err = decode(&bytes, &limits).unwrap_err();
        assert_eq!(
            err,
            CodecError::Msgpack("more than 1000 values in one message".into())
        );
    }
}
