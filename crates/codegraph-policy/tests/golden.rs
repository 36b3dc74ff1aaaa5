//! Golden bytes written by Python's `msgpack` with openpi_client's array encoding
//! (`tests/golden/make_golden.py`): decode each, check the values, re-encode byte for byte.

#![allow(clippy::unwrap_used)]

use codegraph_policy::{decode, encode, CodecError, CodecLimits, DType, NdArray, Value};
use proptest::prelude::*;

fn golden(name: &str) -> Vec<u8> {
    std::fs::read(format!(
        "{}/tests/golden/{name}.msgpack",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn round_trip(name: &str) -> Value {
    let bytes = golden(name);
    let value = decode(&bytes, &CodecLimits::default()).unwrap();
    assert_eq!(
        encode(&value),
        bytes,
        "{name}: re-encoding differs from Python's bytes"
    );
    value
}

#[test]
fn metadata_and_requests_round_trip_byte_for_byte() {
    assert_eq!(round_trip("metadata_empty"), Value::Map(vec![]));
    let request = round_trip("request_libero");
    let Some(Value::NdArray(image)) = request.get("observation/image") else {
        panic!("{request:?}")
    };
    assert_eq!(
        (image.dtype, image.shape.clone()),
        (DType::U8, vec![2, 3, 3])
    );
    assert_eq!(image.data, (0..18).collect::<Vec<u8>>());
    let Some(Value::NdArray(state)) = request.get("observation/state") else {
        panic!()
    };
    assert_eq!(state.to_f64(), vec![0.5, -1.0, 2.25]);
    assert_eq!(
        request.get("prompt"),
        Some(&Value::Str("pick up the black cup".into()))
    );
}

#[test]
fn responses_scalars_and_dtypes_round_trip() {
    let response = round_trip("response_actions");
    let Some(Value::NdArray(actions)) = response.get("actions") else {
        panic!()
    };
    assert_eq!(
        (actions.dtype, actions.shape.clone()),
        (DType::F64, vec![2, 3])
    );
    assert_eq!(actions.to_f64(), vec![0.0, 0.25, 0.5, 0.75, 1.0, 1.25]);
    assert_eq!(
        response
            .get("policy_timing")
            .and_then(|t| t.get("infer_ms")),
        Some(&Value::Float(12.5))
    );
    let scalars = round_trip("scalars");
    assert_eq!(
        scalars.get("i"),
        Some(&Value::Scalar(DType::I64, Box::new(Value::Int(-7))))
    );
    assert_eq!(
        scalars.get("f"),
        Some(&Value::Scalar(DType::F32, Box::new(Value::Float(1.5))))
    );
    assert_eq!(
        scalars.get("b"),
        Some(&Value::Scalar(DType::Bool, Box::new(Value::Bool(true))))
    );
    assert_eq!(
        scalars.get("t"),
        Some(&Value::Array(vec![Value::Int(1), Value::Int(2)]))
    );
    let dtypes = round_trip("dtypes");
    let Some(Value::NdArray(empty)) = dtypes.get("f64") else {
        panic!()
    };
    assert_eq!((empty.shape.clone(), empty.data.len()), (vec![0, 4], 0));
    let Some(Value::NdArray(i64s)) = dtypes.get("i64") else {
        panic!()
    };
    assert_eq!(i64s.to_f64(), vec![-(2f64.powi(40)), 3.0]);
}

#[test]
fn malformed_input_is_a_clear_error() {
    let limits = CodecLimits::default();
    // Truncated.
    let bytes = golden("request_libero");
    assert!(matches!(
        decode(&bytes[..bytes.len() - 5], &limits),
        Err(CodecError::Msgpack(_))
    ));
    // Trailing garbage.
    let mut extra = golden("metadata_empty");
    extra.push(0xc0);
    assert_eq!(decode(&extra, &limits), Err(CodecError::Trailing(1)));
    // An integer map key.
    assert!(matches!(
        decode(&[0x81, 0x01, 0xc0], &limits),
        Err(CodecError::KeyType(_))
    ));
    // Data length not matching shape x itemsize.
    let mut bad = NdArray::from_f32(vec![2, 2], &[1.0, 2.0, 3.0, 4.0]);
    bad.data = bad.data.slice(..15);
    let err = decode(&encode(&Value::NdArray(bad)), &limits).unwrap_err();
    assert!(
        matches!(
            err,
            CodecError::DataLength {
                got: 15,
                expected: 16,
                ..
            }
        ),
        "{err}"
    );
    // Absurd shapes.
    let huge = NdArray {
        dtype: DType::F64,
        shape: vec![1 << 40, 1 << 40],
        data: codegraph_policy::Bytes::new(),
    };
    assert!(matches!(
        decode(&encode(&Value::NdArray(huge)), &limits),
        Err(CodecError::Shape(_))
    ));
    // Unsupported dtype.
    let mut swapped = encode(&Value::NdArray(NdArray {
        dtype: DType::U8,
        shape: vec![1],
        data: vec![1].into(),
    }));
    let at = swapped.windows(3).position(|w| w == b"|u1").unwrap();
    swapped[at..at + 3].copy_from_slice(b"<U1");
    assert!(matches!(decode(&swapped, &limits), Err(CodecError::DType(d)) if d == "<U1"));
    // Excessive nesting.
    let mut deep = vec![0x91u8; 100];
    deep.push(0xc0);
    assert!(matches!(
        decode(&deep, &limits),
        Err(CodecError::Msgpack(_))
    ));
    // Too large.
    let small = CodecLimits {
        max_bytes: 8,
        ..limits
    };
    assert!(matches!(
        decode(&golden("scalars"), &small),
        Err(CodecError::TooLarge { .. })
    ));
    // A length prefix claiming 4 GiB of bytes must fail cleanly, not allocate.
    assert!(matches!(
        decode(&[0xc6, 0xff, 0xff, 0xff, 0xff, 1, 2], &limits),
        Err(CodecError::Msgpack(_))
    ));
}

proptest! {
    #[test]
    fn arrays_round_trip(values in prop::collection::vec(-1e6f32..1e6, 0..64), rows in 1usize..4) {
        let n = values.len() / rows * rows;
        let array = NdArray::from_f32(vec![rows, n / rows], &values[..n]);
        let value = Value::Map(vec![("a".into(), Value::NdArray(array.clone())), ("p".into(), Value::Str("x".into()))]);
        let back = decode(&encode(&value), &CodecLimits::default()).unwrap();
        prop_assert_eq!(back, value);
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        let _ = decode(&bytes, &CodecLimits::default());
    }
}
