//! The msgpack writer for [`Value`]s, byte for byte what openpi_client's `msgpack_numpy.packb`
//! writes (the golden tests check it).
//!
//! Written against `rmp`'s primitive writers instead of building an `rmpv::Value` first: that
//! tree cloned every array and the output grew by doubling, so encoding a frame of F bytes
//! peaked near 4F. Here the output is allocated once at its exact size ([`encoded_len`]) and
//! array bytes are copied once; [`encode_into`] writes to any sink (the client streams a
//! request into websocket frames this way, so its encoding never exists whole).

use crate::codec::{NdArray, Value};
use rmp::encode as w;
use std::io::Write;

/// Encodes a message exactly as openpi_client's `msgpack_numpy.packb` would.
pub fn encode(value: &Value) -> Vec<u8> {
    let mut out = Vec::with_capacity(encoded_len(value));
    write(&mut out, value);
    out
}

/// Writes the encoding of `value` to `out`. Write errors are ignored: give a sink that keeps
/// its first error itself (a `Vec` never fails).
pub fn encode_into(out: &mut impl Write, value: &Value) {
    write(out, value);
}

/// The exact length of [`encode`]'s output.
pub fn encoded_len(value: &Value) -> usize {
    match value {
        Value::Nil | Value::Bool(_) => 1,
        Value::Int(i) => int_len(*i),
        Value::Float(_) => 9,
        Value::Str(s) => str_len(s.len()),
        Value::Bin(b) => bin_len(b.len()),
        Value::Array(items) => {
            container_len(items.len()) + items.iter().map(encoded_len).sum::<usize>()
        }
        Value::Map(entries) => {
            container_len(entries.len())
                + entries
                    .iter()
                    .map(|(k, v)| str_len(k.len()) + encoded_len(v))
                    .sum::<usize>()
        }
        Value::NdArray(a) => {
            container_len(4)
                + bin_len(11) // b"__ndarray__"
                + 1
                + bin_len(4) // b"data"
                + bin_len(a.data.len())
                + bin_len(5) // b"dtype"
                + str_len(a.dtype.numpy_str().len())
                + bin_len(5) // b"shape"
                + container_len(a.shape.len())
                + a.shape.iter().map(|&d| int_len(dim(d))).sum::<usize>()
        }
        Value::Scalar(dtype, v) => {
            container_len(3)
                + bin_len(13) // b"__npgeneric__"
                + 1
                + bin_len(4)
                + encoded_len(v)
                + bin_len(5)
                + str_len(dtype.numpy_str().len())
        }
    }
}

fn dim(d: usize) -> i64 {
    i64::try_from(d).unwrap_or(i64::MAX)
}

fn int_len(i: i64) -> usize {
    match i {
        -32..=127 => 1,
        128..=255 | -128..=-33 => 2,
        256..=65_535 | -32_768..=-129 => 3,
        65_536..=4_294_967_295 | -2_147_483_648..=-32_769 => 5,
        _ => 9,
    }
}

fn str_len(n: usize) -> usize {
    n + match n {
        0..=31 => 1,
        32..=255 => 2,
        256..=65_535 => 3,
        _ => 5,
    }
}

fn bin_len(n: usize) -> usize {
    n + match n {
        0..=255 => 2,
        256..=65_535 => 3,
        _ => 5,
    }
}

fn container_len(n: usize) -> usize {
    match n {
        0..=15 => 1,
        16..=65_535 => 3,
        _ => 5,
    }
}

fn len32(n: usize) -> u32 {
    // Frames are bounded far below 4 GiB by the codec limits; msgpack cannot say more.
    u32::try_from(n).unwrap_or(u32::MAX)
}

// Writing into a Vec cannot fail, and other sinks keep their own first error (see
// `encode_into`), so the writers' `Result`s are ignored below.

fn write_int(out: &mut impl Write, i: i64) {
    if i >= 0 {
        let _ = w::write_uint(out, i.unsigned_abs());
    } else {
        let _ = w::write_sint(out, i);
    }
}

fn write_bin(out: &mut impl Write, b: &[u8]) {
    let _ = w::write_bin(out, b);
}

fn write_str(out: &mut impl Write, s: &str) {
    let _ = w::write_str(out, s);
}

fn write_array_header(out: &mut impl Write) {
    let _ = w::write_map_len(out, 4);
    write_bin(out, b"__ndarray__");
    let _ = w::write_bool(out, true);
    write_bin(out, b"data");
}

fn write_array_tail(out: &mut impl Write, a: &NdArray) {
    write_bin(out, b"dtype");
    write_str(out, a.dtype.numpy_str());
    write_bin(out, b"shape");
    let _ = w::write_array_len(out, len32(a.shape.len()));
    for &d in &a.shape {
        write_int(out, dim(d));
    }
}

fn write(out: &mut impl Write, value: &Value) {
    match value {
        Value::Nil => {
            let _ = w::write_nil(out);
        }
        Value::Bool(b) => {
            let _ = w::write_bool(out, *b);
        }
        Value::Int(i) => write_int(out, *i),
        Value::Float(f) => {
            let _ = w::write_f64(out, *f);
        }
        Value::Str(s) => write_str(out, s),
        Value::Bin(b) => write_bin(out, b),
        Value::Array(items) => {
            let _ = w::write_array_len(out, len32(items.len()));
            for item in items {
                write(out, item);
            }
        }
        Value::Map(entries) => {
            let _ = w::write_map_len(out, len32(entries.len()));
            for (k, v) in entries {
                write_str(out, k);
                write(out, v);
            }
        }
        Value::NdArray(a) => {
            write_array_header(out);
            write_bin(out, &a.data);
            write_array_tail(out, a);
        }
        Value::Scalar(dtype, v) => {
            let _ = w::write_map_len(out, 3);
            write_bin(out, b"__npgeneric__");
            let _ = w::write_bool(out, true);
            write_bin(out, b"data");
            write(out, v);
            write_bin(out, b"dtype");
            write_str(out, dtype.numpy_str());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{CodecLimits, DType};
    use crate::decode::decode;
    use proptest::prelude::*;

    fn leaf() -> impl Strategy<Value = Value> {
        prop_oneof![
            Just(Value::Nil),
            any::<bool>().prop_map(Value::Bool),
            any::<i64>().prop_map(Value::Int),
            prop_oneof![
                Just(0i64),
                Just(127),
                Just(128),
                Just(255),
                Just(256),
                Just(65_535),
                Just(65_536),
                Just(-32),
                Just(-33),
                Just(-128),
                Just(-129),
                Just(i64::MIN)
            ]
            .prop_map(Value::Int),
            any::<f64>()
                .prop_filter("NaN != NaN", |f| !f.is_nan())
                .prop_map(Value::Float),
            "[a-z]{0,40}".prop_map(Value::Str),
            prop::collection::vec(any::<u8>(), 0..300).prop_map(Value::Bin),
            (1usize..40, 1usize..3).prop_map(|(n, c)| Value::NdArray(NdArray {
                dtype: DType::U8,
                shape: vec![n, c],
                data: vec![7; n * c].into(),
            })),
        ]
    }

    fn value() -> impl Strategy<Value = Value> {
        leaf().prop_recursive(3, 64, 20, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..20).prop_map(Value::Array),
                prop::collection::vec(("[a-z/]{1,12}", inner), 0..20).prop_map(Value::Map),
            ]
        })
    }

    proptest! {
        #[test]
        fn the_length_is_exact(v in value()) {
            let bytes = encode(&v);
            prop_assert_eq!(encoded_len(&v), bytes.len());
            prop_assert_eq!(bytes.capacity(), bytes.len(), "allocated once, exactly");
            if matches!(v, Value::Map(_)) {
                let back = decode(&bytes, &CodecLimits::default());
                prop_assert!(back.is_ok(), "{:?}", back);
            }
        }
    }
}
