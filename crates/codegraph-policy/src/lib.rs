//! The openpi wire protocol (BRIEF 3.4, verified against openpi_client 0.1.2): msgpack with
//! numpy arrays as **bin-keyed** maps `{b"__ndarray__": true, b"data": bin, b"dtype": str,
//! b"shape": [ints]}` (in that order) and numpy scalars as `{b"__npgeneric__": true, b"data":
//! item, b"dtype": str}`. Decoding rejects malformed input with a typed error; nothing from the
//! wire is trusted (sizes, nesting, data length against shape x itemsize).

mod client;
mod codec;

pub use client::{actions, ActionChunkBroker, ClientConfig, PolicyClient, PolicyError};
pub use codec::{decode, encode, CodecError, CodecLimits, DType, NdArray, Value};
